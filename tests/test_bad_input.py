"""Bad input gets a clear error naming the argument; a non-finite or exploding update is undone and stops
training before it reaches the weights or a checkpoint.

The catalogue of bad inputs (with the exception and the message each must give) is in ``bad_inputs.py`` and
``bad_inputs_use.py``; ``bad_input_table.py`` runs the same cases into a table.
"""

import re
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from bad_inputs import ALGORITHM, BOX2, BUFFER, ENVS, POLICY, Case, JointEnv
from bad_inputs import WARNINGS as CONSTRUCTION_WARNINGS
from bad_inputs_use import LOAD, PREDICT
from bad_inputs_use import WARNINGS as PREDICT_WARNINGS
from conftest import (
    TINY,
    TINY_NET,
    BoxTeamEnv,
    NaNRewardWrapper,
    TinyParallelEnv,
    arrival,
    assert_same_params,
    params_of,
)
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.common.divergence import DIVERGENCE_THRESHOLD

ERRORS = ALGORITHM + POLICY + BUFFER + ENVS + PREDICT + LOAD
WARNINGS = CONSTRUCTION_WARNINGS + PREDICT_WARNINGS


def test_the_catalogue_is_large_and_every_id_unique():
    assert len(ERRORS) + len(WARNINGS) >= 150
    assert len({(c.area, c.id) for c in ERRORS + WARNINGS}) == len(ERRORS + WARNINGS)


@pytest.mark.parametrize("case", ERRORS, ids=[f"{c.area}:{c.id}" for c in ERRORS])
def test_bad_input_is_named(case: Case) -> None:
    with pytest.raises(case.error, match=case.match):
        case.run()


@pytest.mark.parametrize("case", WARNINGS, ids=[f"{c.area}:{c.id}" for c in WARNINGS])
def test_doubtful_input_warns(case: Case) -> None:
    with pytest.warns(case.error, match=case.match):
        case.run()


def test_out_of_bounds_is_said_once_per_model():
    model = RecurrentMADDPG("LstmPolicy", BoxTeamEnv(), policy_kwargs=TINY_NET, seed=0)
    inside, outside = np.zeros((2, 3), np.float32), np.full((2, 3), 9.0, np.float32)
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        model.predict(inside)
        assert not record
        for _ in range(3):
            action, _ = model.predict(outside)
    assert len(record) == 1 and "agent_0 has 9 where [-1, 1] is declared" in str(record[0].message)
    assert model.action_space.contains(action)  # a warning, not a refusal


class NaNRewardParallelEnv(TinyParallelEnv):
    """Agent ``b``'s reward turns NaN after some steps; agent ``a``'s stays finite."""

    def __init__(self, after: int) -> None:
        super().__init__(horizon=5)
        self.after, self.steps = after, 0

    def step(self, actions):
        obs, rewards, terminations, truncations, infos = super().step(actions)
        self.steps += 1
        if self.steps >= self.after:
            rewards["b"] = float("nan")
        return obs, rewards, terminations, truncations, infos


def test_nan_loss_names_the_agent_and_the_loss():
    model = RecurrentMADDPG(
        "LstmPolicy", NaNRewardParallelEnv(after=30), policy_kwargs=TINY_NET, seed=0, **TINY
    )
    with pytest.raises(FloatingPointError, match=r"Non-finite critic loss for agent\(s\) \['b'\]"):
        model.learn(500)
    assert 30 <= model.num_timesteps < 500
    assert all(th.isfinite(p).all() for p in params_of(model).values())  # stopped before the step


class Snapshot(BaseCallback):
    """Keeps the bytes of every checkpoint as they were after the latest step."""

    def __init__(self, folder) -> None:
        super().__init__()
        self.folder, self.files = folder, {}

    def _on_step(self) -> bool:
        self.files = {path.name: path.read_bytes() for path in sorted(self.folder.glob("*.zip"))}
        return True


@pytest.mark.parametrize("kwargs", [{}, {"sequence_length": 3}])
def test_nan_rewards_stop_training_leaving_the_last_checkpoint_intact(tmp_path, kwargs):
    env = NaNRewardWrapper(BoxTeamEnv(horizon=5), after=60)
    model = RecurrentMADDPG("LstmPolicy", env, policy_kwargs=TINY_NET, seed=0, **TINY, **kwargs)
    snapshot = Snapshot(tmp_path)
    checkpoint = CheckpointCallback(save_freq=10, save_path=str(tmp_path))
    with pytest.raises(
        FloatingPointError, match=r"Non-finite critic loss for agent\(s\) \['agent_0', 'agent_1'\]"
    ):
        model.learn(1_000, callback=[checkpoint, snapshot])
    assert model.num_timesteps >= 60
    assert all(th.isfinite(p).all() for p in params_of(model).values())
    files = {path.name: path.read_bytes() for path in sorted(tmp_path.glob("*.zip"))}
    assert len(files) >= 6 and files == snapshot.files
    last = max(files, key=lambda name: int(name.split("_")[2]))
    restored = RecurrentMADDPG.load(tmp_path / last)
    assert all(th.isfinite(p).all() for p in params_of(restored).values())
    action, _ = restored.predict(BoxTeamEnv().reset(seed=0)[0], deterministic=True)
    assert np.isfinite(action).all()


class NaNObservationWrapper(gym.ObservationWrapper):
    """Agent 1's observation turns NaN, to check the error names that agent."""

    def observation(self, observation):
        observation = np.array(observation, copy=True)
        observation[1, 0] = np.nan
        return observation


def test_nan_observation_names_the_agent() -> None:
    env = NaNObservationWrapper(gym.make("sb3_rmaddpg/SimultaneousArrival-v0", max_steps=5))
    model = RecurrentMADDPG("LstmPolicy", env, policy_kwargs=TINY_NET, **TINY)
    with pytest.raises(ValueError, match=r"Non-finite observation .* \['agent_1'\]"):
        model.learn(10)


def optimiser_state(model) -> dict[str, th.Tensor]:
    """Every tensor of the actors' and critics' Adam state, by optimiser, parameter and name."""
    state = {}
    for name in ("actor_optimizer", "critic_optimizer"):
        for index, values in getattr(model.policy, name).state_dict()["state"].items():
            state.update({f"{name}.{index}.{key}": value.clone() for key, value in values.items()})
    return state


@pytest.mark.parametrize("learning_rate", [1e30, 1e10])
@pytest.mark.parametrize("policy", ["MlpPolicy", "LstmPolicy"])
def test_an_exploding_update_never_reaches_the_weights_or_a_checkpoint(tmp_path, policy, learning_rate):
    model = RecurrentMADDPG(
        policy, arrival(2), learning_rate=learning_rate, policy_kwargs=TINY_NET, seed=0, **TINY
    )
    before = params_of(model)
    checkpoint = CheckpointCallback(save_freq=1, save_path=str(tmp_path))
    with pytest.raises(FloatingPointError, match=r"[Uu]pdate 0\b.*The update was undone"):
        model.learn(200, callback=checkpoint)
    assert_same_params(params_of(model), before)  # critic step of an MLP critic included
    assert not optimiser_state(model)  # Adam's state is as before the first step: empty
    saved = sorted(tmp_path.glob("*.zip"), key=lambda path: int(path.stem.split("_")[2]))
    assert saved
    assert_same_params(params_of(RecurrentMADDPG.load(saved[-1])), before)


def test_a_failed_update_restores_the_state_of_the_update_before():
    model = RecurrentMADDPG("LstmPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0, **TINY)
    model.learn(40)
    assert model._n_updates > 0
    good_params, good_adam, updates = params_of(model), optimiser_state(model), model._n_updates
    model.lr_schedule = lambda _: 1e30
    with pytest.raises(FloatingPointError, match=rf"Update {updates} would have made the"):
        model.learn(40, reset_num_timesteps=False)
    assert model._n_updates == updates
    assert_same_params(params_of(model), good_params)
    adam = optimiser_state(model)
    assert adam.keys() == good_adam.keys() and all(th.equal(adam[k], good_adam[k]) for k in adam)
    model.lr_schedule = lambda _: 1e-3  # and training goes on from there
    model.learn(40, reset_num_timesteps=False)
    assert model._n_updates > updates


def test_divergence_threshold_is_the_one_given():
    assert DIVERGENCE_THRESHOLD == 1e6
    model = RecurrentMADDPG(
        "MlpPolicy", arrival(2), divergence_threshold=1e-3, policy_kwargs=TINY_NET, seed=0, **TINY
    )
    with pytest.raises(FloatingPointError, match=r"larger than divergence_threshold=0.001 in absolute value"):
        model.learn(40)


def doubts(run) -> list[str]:
    """The messages of the UserWarnings ``run()`` gives, each shown however often it repeats."""
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        run()
    return [str(w.message) for w in record if issubclass(w.category, UserWarning)]


def test_a_batch_of_more_episodes_than_stored_is_said_once_naming_both():
    """The issue's case: 25-step speaker-listener episodes, at most 40 in buffer_size=1000, batches of 512."""
    from mpe2 import simple_speaker_listener_v4

    env = simple_speaker_listener_v4.parallel_env(max_cycles=25)
    settings = dict(batch_size=512, buffer_size=1000, learning_starts=200, train_freq=100, gradient_steps=1)
    model = RecurrentMADDPG("MlpPolicy", env, policy_kwargs=TINY_NET, seed=0, **settings)
    said = [m for m in doubts(lambda: model.learn(500)) if "batch_size" in m]
    assert len(said) == 1 and model._n_updates == 3
    assert said[0].startswith("batch_size=512 is more than the 12 episodes stored in the replay buffer")
    assert "at most 40 of 25 steps fit in buffer_size=1,000" in said[0]
    assert "raise buffer_size to at least 12,800 steps" in said[0]


def test_a_batch_within_the_stored_episodes_is_not_doubted():
    model = RecurrentMADDPG(
        "MlpPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0, **{**TINY, "batch_size": 2}
    )
    assert not [m for m in doubts(lambda: model.learn(80)) if "batch_size" in m]


def test_a_sequence_longer_than_the_episodes_is_said_once():
    """sequence_length=500 with 20-step episodes samples sequences of at most 20 steps: meant only by
    mistake, but an env whose episodes vary may mean it, so a warning."""
    settings = {**TINY, "learning_starts": 40, "batch_size": 2}
    model = RecurrentMADDPG(
        "LstmPolicy", BoxTeamEnv(horizon=20), policy_kwargs=TINY_NET, sequence_length=500, seed=0, **settings
    )
    said = [m for m in doubts(lambda: model.learn(80)) if "sequence_length" in m]
    assert said == [
        "sequence_length=500 is longer than any episode stored (the longest has 20 steps): sequences stop at "
        "their episode's end, so none is longer than 20 steps. Set sequence_length to at most the episode "
        "length, or None for whole episodes. Said once per model."
    ]
    assert model.replay_buffer.sample(2).mask.shape[1] <= 20


@pytest.mark.parametrize("device", ["cuda", "cuda:0", th.device("cuda")])
def test_cuda_without_a_gpu_warns_and_trains_on_the_cpu(monkeypatch, tmp_path, device):
    """SB3 falls back to the CPU silently; a warning (not a refusal: the same script may run where a GPU
    is), once per model, at construction and at load."""
    monkeypatch.setattr(th.cuda, "is_available", lambda: False)
    match = f"device={str(device)!r} is asked for but CUDA is not available here: the model trains on the CPU"
    with pytest.warns(UserWarning, match=re.escape(match)) as record:
        model = RecurrentMADDPG("MlpPolicy", BoxTeamEnv(), policy_kwargs=TINY_NET, device=device)
    assert model.device.type == "cpu" and len([w for w in record if "CUDA" in str(w.message)]) == 1
    model.save(tmp_path / "model")
    with pytest.warns(UserWarning, match=re.escape(match)):
        RecurrentMADDPG.load(tmp_path / "model", device=device)
    assert not [
        m for m in doubts(lambda: RecurrentMADDPG("MlpPolicy", BoxTeamEnv(), device="cpu")) if "CUDA" in m
    ]


def test_image_observations_are_said_once_per_model():
    """The issue's case, Box(2, 32, 32, 3) of uint8: one warning naming both agents and the 3,072 inputs
    each (the env's early check and the policy both see the spaces; only the policy says it)."""
    space = spaces.Box(0, 255, (2, 32, 32, 3), np.uint8)
    said = doubts(lambda: RecurrentMADDPG("MlpPolicy", JointEnv(space, spaces.MultiDiscrete([2, 2]))))
    images = [m for m in said if "images" in m]
    assert len(images) == 1 and "['agent_0', 'agent_1'] look like images" in images[0]
    assert "flattened to 3072 + 3072 inputs" in images[0]


def test_observations_far_outside_the_bounds_are_said_once_per_model():
    """The issue's case: observations 100x the declared bound, every step of a learn()."""
    obs = np.full((2, 3), 100.0, np.float32)
    model = RecurrentMADDPG("MlpPolicy", JointEnv(BOX2, spaces.MultiDiscrete([2, 2]), obs=obs), **TINY)
    said = [m for m in doubts(lambda: model.learn(40)) if "bounds" in m]
    assert len(said) == 1 and "agent_0 has 100 where [-1, 1] is declared" in said[0]


def test_the_gymnasium_arrival_env_refuses_steps_past_truncation():
    """gym.make's order enforcing checks only the first reset: 25 steps past a 10-step episode moved the
    agents on, off the episode, without a word."""
    env = gym.make("sb3_rmaddpg/SimultaneousArrival-v0", max_steps=10)
    env.reset(seed=0)
    action = env.action_space.sample()
    for _ in range(10):
        *_, truncated, _ = env.step(action)
    assert truncated
    with pytest.raises(
        RuntimeError, match=r"step\(\) called after the episode was truncated \(max_steps=10\)"
    ):
        env.step(action)
    env.reset(seed=1)
    env.step(action)  # a new episode steps again
