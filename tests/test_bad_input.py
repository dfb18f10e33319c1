"""Bad input gets a clear error naming the problem; a non-finite loss stops training before it does harm."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, BoxTeamEnv, NaNRewardWrapper, TinyParallelEnv, arrival, params_of
from gymnasium import spaces
from mpe2 import simple_spread_v4
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

from sb3_rmaddpg import RecurrentMADDPG


class JointEnv(gym.Env):
    """A Gymnasium env with whatever spaces the test gives it."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space) -> None:
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


BOX2 = spaces.Box(-1.0, 1.0, shape=(2, 3), dtype=np.float32)


@pytest.mark.parametrize(
    ("env", "error", "match"),
    [
        ("CartPole-v1", ValueError, r"Not a multi-agent env: observation space Box\(.*\(4,\)"),
        (lambda: gym.make("CartPole-v1"), ValueError, "Not a multi-agent env"),
        (
            JointEnv(spaces.Box(-1, 1, (1, 3)), spaces.MultiDiscrete([[2]])),
            ValueError,
            "at least 2 agents, got 1",
        ),
        (
            JointEnv(spaces.Discrete(4), spaces.MultiDiscrete([2, 2])),
            ValueError,
            "observation space Discrete",
        ),
        (
            JointEnv(BOX2, spaces.Tuple([spaces.Discrete(2), spaces.Discrete(2)])),
            ValueError,
            "Not a multi-agent env: action space Tuple",
        ),
        (
            JointEnv(BOX2, spaces.MultiDiscrete([2, 2, 2])),
            ValueError,
            "action space MultiDiscrete.*for 2 agents",
        ),
        (
            TinyParallelEnv(observation_space=spaces.Discrete(4)),
            ValueError,
            "Unsupported observation space for a: Discrete",
        ),
        (
            TinyParallelEnv(action_space=spaces.Tuple([spaces.Discrete(2), spaces.Discrete(3)])),
            ValueError,
            "Unsupported action space Tuple",
        ),
        (
            TinyParallelEnv(action_space=spaces.Box(-np.inf, np.inf, shape=(2,))),
            ValueError,
            "Box action spaces need finite bounds",
        ),
        (simple_spread_v4.env(), TypeError, "AEC envs are not supported; pass the parallel version"),
        (42, TypeError, "Unsupported env int"),
    ],
    ids=[
        "cartpole-id",
        "cartpole-callable",
        "one-agent",
        "discrete-obs",
        "tuple-actions",
        "actions-without-agent-axis",
        "discrete-obs-parallel",
        "tuple-actions-parallel",
        "unbounded-box",
        "aec",
        "not-an-env",
    ],
)
def test_unsupported_envs_are_named(env, error, match):
    with pytest.raises(error, match=match):
        RecurrentMADDPG("LstmPolicy", env, policy_kwargs=TINY_NET)


def test_agents_changing_mid_episode_are_named():
    model = RecurrentMADDPG("LstmPolicy", TinyParallelEnv(drop_agent_at=3), policy_kwargs=TINY_NET, **TINY)
    with pytest.raises(RuntimeError, match=r"Agents changed during an episode: \['b'\] ended while"):
        model.learn(20)


def test_n_envs_needs_something_that_makes_envs():
    with pytest.raises(ValueError, match="n_envs=2 needs an env id or a callable"):
        RecurrentMADDPG("LstmPolicy", BoxTeamEnv(), n_envs=2)


@pytest.mark.parametrize(
    ("policy", "net_kwargs", "kwargs", "match"),
    [
        ("CnnPolicy", {}, {}, r"Unknown policy 'CnnPolicy'; choose one of \['LstmPolicy', 'MlpPolicy'\]"),
        ("MlpPolicy", {"recurrent_actor": True}, {}, "MlpPolicy has no recurrence"),
        ("MlpPolicy", {"recurrent_critic": True}, {}, "MlpPolicy has no recurrence"),
        (
            "LstmPolicy",
            {"recurrent_actor": False, "recurrent_critic": False},
            {},
            "LstmPolicy with recurrent_actor=False and recurrent_critic=False has no recurrence",
        ),
        ("LstmPolicy", {"lstm_hidden_size": 0}, {}, "lstm_hidden_size must be >= 1"),
        ("LstmPolicy", {"net_arch": {"pi": [16], "qf": [16]}}, {}, "net_arch must be a list of layer widths"),
        ("MlpPolicy", {"net_arch": [16, 0]}, {}, r"net_arch must be a list .* got \[16, 0\]"),
        ("LstmPolicy", {"gumbel_temperature": 0.0}, {}, "gumbel_temperature must be > 0"),
        ("LstmPolicy", {}, {"hidden_state": "last"}, "hidden_state must be 'stored' or 'zero'"),
        ("LstmPolicy", {}, {"sequence_length": 0}, "sequence_length must be None"),
        ("LstmPolicy", {}, {"burn_in": 4}, "burn_in=4 needs a sequence_length"),
        ("LstmPolicy", {}, {"batch_size": 0}, "batch_size must be >= 1"),
    ],
)
def test_contradictory_settings_are_named(policy, net_kwargs, kwargs, match):
    with pytest.raises(ValueError, match=match):
        RecurrentMADDPG(policy, arrival(2), policy_kwargs={**TINY_NET, **net_kwargs}, **kwargs)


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


def test_vec_env_rejects_copy_arguments() -> None:
    with pytest.raises(ValueError, match="already built with 2 envs"):
        RecurrentMADDPG("MlpPolicy", arrival(2), n_envs=4, policy_kwargs=TINY_NET, **TINY)


def test_episodic_train_freq_needs_one_env() -> None:
    model = RecurrentMADDPG(
        "MlpPolicy", arrival(2), policy_kwargs=TINY_NET, **{**TINY, "train_freq": (1, "episode")}
    )
    with pytest.raises(ValueError, match="train_freq counted in episodes needs a single env"):
        model.learn(20)
