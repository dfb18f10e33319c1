"""The NumPy acting path (``policy.act`` on CPU) does what the torch actors do, and follows their weights."""

import copy

import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, BoxTeamEnv, TinyParallelEnv
from test_predict import ThreeAgentEnv
from torch import nn

from sb3_rmaddpg import RecurrentMADDPG


def torch_act(policy, obs: th.Tensor, state, deterministic: bool = True):
    """The torch actors' deterministic step: logits, then each codec's own ``act``."""
    with th.no_grad():
        logits, state = policy.actor_logits(obs.unsqueeze(1), state)
        parts = [codec.act(lg[:, :, 0], deterministic) for codec, lg in zip(policy.codecs, logits)]
    actions = [np.empty(0)] * policy.joint.n_agents
    for gi, (action, _) in enumerate(parts):
        values = policy.codecs[gi].to_env(action.numpy())
        for member, agent in enumerate(policy.groups[gi]):
            actions[agent] = values[member]
    return actions, policy._agent_order([encoding for _, encoding in parts]), state


def assert_same_step(policy, obs: th.Tensor, state) -> None:
    actions, encoding, next_state = policy.act(obs, state, deterministic=True)
    expected_actions, expected_encoding, expected_state = torch_act(policy, obs, state)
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
    assert model.policy._numpy_actors() is None
    assert_same_step(model.policy, *random_step(model.policy))
