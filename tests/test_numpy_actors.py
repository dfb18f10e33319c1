"""The NumPy acting path (``policy.act`` on CPU) does what the torch actors do, and follows their weights."""

import copy

import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, BoxTeamEnv, TinyParallelEnv, arrival
from test_predict import ThreeAgentEnv
from torch import nn

from sb3_rmaddpg import RecurrentMADDPG


def torch_act(policy, obs: th.Tensor, state, deterministic: bool = True):
    """``policy.act`` through the torch actors, as on a GPU (or with layers NumPy has no twin for)."""
    twin = policy._numpy_actors()
    policy._numpy_twin = None
    try:
        return policy.act(obs, state, deterministic)
    finally:
        policy._numpy_twin = twin


def assert_same_step(policy, obs: th.Tensor, state) -> None:
    """The NumPy twin's step is the torch actors' step: the greedy one, and the one sampled after the
    same seed."""
    for deterministic in (True, False):
        np.random.seed(0)
        actions, encoding, next_state = policy.act(obs, state, deterministic)
        np.random.seed(0)
        expected_actions, expected_encoding, expected_state = torch_act(policy, obs, state, deterministic)
        for got, expected in zip(actions, expected_actions):
            np.testing.assert_allclose(got, expected, atol=1e-5)
            assert got.dtype == expected.dtype
        th.testing.assert_close(encoding, expected_encoding, atol=1e-5, rtol=1e-5)
        for got, expected in zip(next_state, expected_state):
            th.testing.assert_close(got, expected, atol=1e-5, rtol=1e-5)


def random_step(policy, n_envs: int = 5, seed: int = 0):
    rng = np.random.default_rng(seed)
    obs = th.as_tensor(rng.uniform(-1, 1, (n_envs, policy.obs_dim)), dtype=th.float32)
    zeros = policy.initial_state(n_envs).actor
    return obs, tuple(part + th.as_tensor(rng.normal(size=part.shape), dtype=th.float32) for part in zeros)


@pytest.mark.parametrize(
    ("policy", "rnn_type"), [("MlpPolicy", "lstm"), ("LstmPolicy", "lstm"), ("LstmPolicy", "gru")]
)
@pytest.mark.parametrize("share_parameters", [False, True])
@pytest.mark.parametrize("env", [ThreeAgentEnv, BoxTeamEnv, TinyParallelEnv])
@pytest.mark.parametrize("activation_fn", [nn.ReLU, nn.Tanh])
def test_numpy_step_equals_torch_step(policy, rnn_type, share_parameters, env, activation_fn):
    kwargs = {**TINY_NET, "share_parameters": share_parameters, "activation_fn": activation_fn}
    kwargs["rnn_type"] = rnn_type
    model = RecurrentMADDPG(policy, env(), policy_kwargs=kwargs, seed=0)
    assert model.policy._numpy_actors() is not None
    assert_same_step(model.policy, *random_step(model.policy))


@pytest.mark.parametrize("rnn_type", ["lstm", "gru"])
def test_saturated_gates_act_as_torch_without_overflow(recwarn, rnn_type):
    """Gate pre-activations far beyond float32's exp range (weights blown up by a bad update) still give
    torch's step, and no overflow warning on every step."""
    kwargs = {**TINY_NET, "rnn_type": rnn_type}
    model = RecurrentMADDPG("LstmPolicy", BoxTeamEnv(), policy_kwargs=kwargs, seed=0)
    with th.no_grad():
        for p in model.policy.actors.parameters():
            p.mul_(1e4)
    assert_same_step(model.policy, *random_step(model.policy))
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_soft_stored_actions_are_the_softmax_of_the_perturbed_logits():
    model = RecurrentMADDPG(
        "MlpPolicy", ThreeAgentEnv(), policy_kwargs={**TINY_NET, "stored_actions": "soft"}, seed=0
    )
    assert_same_step(model.policy, *random_step(model.policy))


def test_sampled_actions_follow_the_actors_softmax():
    model = RecurrentMADDPG("MlpPolicy", ThreeAgentEnv(), policy_kwargs=TINY_NET, seed=0)
    policy = model.policy
    obs, state = random_step(policy, n_envs=1)
    obs = obs.expand(20_000, -1).contiguous()
    state = tuple(s.expand(-1, 20_000, -1).contiguous() for s in state)
    actions, encoding, _ = policy.act(obs, state, deterministic=False)
    with th.no_grad():
        logits, _ = policy.actor_logits(obs[:1].unsqueeze(1), tuple(s[:, :1] for s in state))
    probabilities = th.softmax(logits[0][0, 0, 0], dim=-1).numpy()  # agent "a", Discrete(3)
    frequencies = np.bincount(actions[0], minlength=3) / len(actions[0])
    np.testing.assert_allclose(frequencies, probabilities, atol=0.015)
    np.testing.assert_array_equal(
        encoding[:, :3].argmax(-1).numpy(), actions[0]
    )  # one-hot of the action taken


@pytest.mark.parametrize("rnn_type", ["lstm", "gru"])
def test_views_follow_updates_loads_and_copies(rnn_type):
    kwargs = {**TINY_NET, "rnn_type": rnn_type}
    model = RecurrentMADDPG("LstmPolicy", BoxTeamEnv(), policy_kwargs=kwargs, seed=0, **TINY)
    policy = model.policy
    step = random_step(policy)
    policy.act(*step, deterministic=True)  # views built before the weights change
    model.learn(40)  # optimiser steps and soft updates write into the parameters
    assert_same_step(policy, *step)
    other = RecurrentMADDPG("LstmPolicy", BoxTeamEnv(), policy_kwargs=kwargs, seed=1)
    policy.load_state_dict(other.policy.state_dict())
    assert_same_step(policy, *step)
    twin = copy.deepcopy(policy)
    with th.no_grad():
        for p in twin.actors.parameters():
            p.mul_(2.0)
    assert_same_step(twin, *step)
    assert_same_step(policy, *step)  # the original is left as it was


def test_layers_without_a_numpy_twin_act_in_torch():
    model = RecurrentMADDPG(
        "MlpPolicy", BoxTeamEnv(), policy_kwargs={**TINY_NET, "activation_fn": nn.ELU}, seed=0
    )
    policy = model.policy
    assert policy._numpy_actors() is None
    obs, state = random_step(policy)
    _, encoding, _ = policy.act(obs, state, deterministic=True)
    with th.no_grad():
        logits, _ = policy.actor_logits(obs.unsqueeze(1), state)
    th.testing.assert_close(encoding, th.tanh(th.cat(policy.layout.per_agent(logits), dim=-1))[:, 0])


DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not th.cuda.is_available(), reason="no GPU"))]


@pytest.mark.parametrize(
    ("policy", "rnn_type"), [("MlpPolicy", "lstm"), ("LstmPolicy", "lstm"), ("LstmPolicy", "gru")]
)
@pytest.mark.parametrize("env", [arrival, BoxTeamEnv])
@pytest.mark.parametrize("torch_device", DEVICES)
def test_a_seed_samples_the_same_rollout_on_either_path(policy, rnn_type, env, torch_device):
    """One seed, one rollout: the torch actors (on ``torch_device``) and the NumPy twin sample the same
    actions, because the codecs act on either path's logits alike and draw from one generator."""
    steps, kwargs = 32, {**TINY_NET, "rnn_type": rnn_type}  # 8 rollouts of train_freq=4 steps
    runs = {}
    for path in ("numpy", "torch"):
        device = "cpu" if path == "numpy" else torch_device
        model = RecurrentMADDPG(
            policy, env(), policy_kwargs=kwargs, device=device, seed=0, **{**TINY, "learning_starts": 1_000}
        )
        if path == "torch":
            model.policy._numpy_twin = None
        model.learn(steps)
        assert (model.policy._numpy_actors() is not None) == (path == "numpy")
        runs[path] = model.replay_buffer
    numpy_run, torch_run = runs["numpy"], runs["torch"]
    rows = numpy_run.size()
    assert rows * numpy_run.n_envs == steps and torch_run.size() == rows
    np.testing.assert_allclose(torch_run.actions[:rows], numpy_run.actions[:rows], atol=1e-5)
    np.testing.assert_allclose(torch_run.observations[:rows], numpy_run.observations[:rows], atol=1e-5)
    assert numpy_run.actions[:rows].std(axis=0).max() > 0.05  # sampled actions, not one repeated
