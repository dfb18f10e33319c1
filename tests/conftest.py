"""Shared helpers for the algorithm tests: tiny settings, small envs made to probe one behaviour each."""

from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env

#: The smallest settings that still train: a few updates within a few dozen steps.
TINY_NET = {"net_arch": [16], "lstm_hidden_size": 16}
TINY = {"learning_starts": 8, "batch_size": 4, "train_freq": 4, "gradient_steps": 1, "buffer_size": 1_000}

#: (policy, policy_kwargs, algorithm kwargs) of every variant the issue lists.
VARIANTS = {
    "mlp": ("MlpPolicy", {}, {}),
    "lstm": ("LstmPolicy", {}, {}),
    "critic_only": ("LstmPolicy", {"recurrent_actor": False}, {}),
    "actor_only": ("LstmPolicy", {"recurrent_critic": False}, {}),
    "shared": ("LstmPolicy", {"share_parameters": True}, {}),
    "burn_in": ("LstmPolicy", {}, {"sequence_length": 4, "burn_in": 2}),
    "stored": ("LstmPolicy", {}, {"sequence_length": 4, "hidden_state": "stored"}),
    "zero": ("LstmPolicy", {}, {"sequence_length": 4, "hidden_state": "zero"}),
    "gru": ("LstmPolicy", {"rnn_type": "gru"}, {}),
    "gru_stored": ("LstmPolicy", {"rnn_type": "gru"}, {"sequence_length": 4, "hidden_state": "stored"}),
}


@pytest.fixture(autouse=True, scope="session")
def _one_thread() -> None:
    """Tiny nets run fastest on one thread, and the test machine's cores are shared."""
    th.set_num_threads(1)


def arrival(n_envs: int = 2, seed: int = 0, max_steps: int = 10, **kwargs: Any):
    """The batched arrival env with short episodes."""
    return make_arrival_vec_env(n_envs, seed=seed, max_steps=max_steps, **kwargs)


def make_model(variant: str = "lstm", env: Any = None, seed: int = 0, **kwargs: Any) -> RecurrentMADDPG:
    """A tiny model of one of :data:`VARIANTS`, on ``arrival(2)`` unless ``env`` is given (a class or
    callable gets two copies); ``kwargs`` override the tiny settings."""
    policy, net_kwargs, variant_kwargs = VARIANTS[variant]
    return RecurrentMADDPG(
        policy,
        arrival(2) if env is None else env,
        policy_kwargs={**TINY_NET, **net_kwargs},
        n_envs=2 if callable(env) else 1,
        seed=seed,
        **{**TINY, **variant_kwargs, **kwargs},
    )


def params_of(model) -> dict[str, th.Tensor]:
    """A detached copy of every network parameter (online and target)."""
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def assert_same_params(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert th.equal(a[key], b[key]), key


class BoxTeamEnv(gym.Env):
    """Joint-space env with Box actions: each agent should output ``target`` (seen in its observation).

    Observation ``Box(n_agents, 3)``: ``[target_x, target_y, t / horizon]``; action ``Box(n_agents, 2)`` in
    asymmetric bounds so that scaling mistakes show. Reward is minus the mean distance to the targets.
    """

    def __init__(self, n_agents: int = 2, horizon: int = 6, terminate_at: int | None = None) -> None:
        self.n_agents, self.horizon, self.terminate_at = n_agents, horizon, terminate_at
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(n_agents, 3), dtype=np.float32)
        self.action_space = spaces.Box(
            np.tile([-2.0, 0.0], (n_agents, 1)).astype(np.float32),
            np.tile([3.0, 1.0], (n_agents, 1)).astype(np.float32),
            dtype=np.float32,
        )
        self._t = 0
        self._target = np.zeros((n_agents, 2), dtype=np.float32)

    def _obs(self) -> np.ndarray:
        t = np.full((self.n_agents, 1), self._t / self.horizon, dtype=np.float32)
        return np.concatenate([self._target, t], axis=1)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._target = self.np_random.uniform(-1, 1, size=(self.n_agents, 2)).astype(np.float32)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        assert self.action_space.contains(np.asarray(action, dtype=np.float32)), action
        self._t += 1
        reward = -float(np.abs(np.asarray(action) - self._target).mean())
        terminated = self.terminate_at is not None and self._t == self.terminate_at
        truncated = not terminated and self._t == self.horizon
        return self._obs(), reward, terminated, truncated, {"step_reward": reward}


class CountingEnv(gym.Env):
    """Joint-space env whose observation is ``[episode_id, t]`` for every agent, to trace replayed steps.

    Episodes last ``horizon`` steps, then terminate (``terminate=True``) or truncate. The reward of step t
    (counted from 1) is t; ``info["agent_rewards"]`` gives agent i the reward ``(i + 1) * t``.
    """

    def __init__(self, horizon: int = 5, terminate: bool = False, n_agents: int = 2) -> None:
        self.horizon, self.terminate, self.n_agents = horizon, terminate, n_agents
        self.observation_space = spaces.Box(0.0, 1e6, shape=(n_agents, 2), dtype=np.float32)
        self.action_space = spaces.MultiDiscrete([2] * n_agents)
        self._episode, self._t = -1, 0

    def _obs(self) -> np.ndarray:
        return np.tile(np.array([self._episode, self._t], dtype=np.float32), (self.n_agents, 1))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._episode += 1
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._t += 1
        end = self._t == self.horizon
        info = {"agent_rewards": np.arange(1, self.n_agents + 1, dtype=np.float32) * self._t}
        return self._obs(), float(self._t), end and self.terminate, end and not self.terminate, info


class TinyParallelEnv(ParallelEnv):
    """A two-agent ParallelEnv whose spaces (and an optional mid-episode agent drop) are set by the test."""

    metadata = {"name": "tiny_v0"}

    def __init__(
        self,
        observation_space: spaces.Space | None = None,
        action_space: spaces.Space | None = None,
        drop_agent_at: int | None = None,
        horizon: int = 8,
    ) -> None:
        self.possible_agents = ["a", "b"]
        self._obs_space = observation_space or spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._act_space = action_space or spaces.Discrete(3)
        self.drop_agent_at, self.horizon = drop_agent_at, horizon
        self.agents: list[str] = []
        self._t = 0

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.agents = list(self.possible_agents)
        self._t = 0
        for agent in self.agents:
            self.observation_space(agent).seed(seed)
        return {a: self.observation_space(a).sample() for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self._t += 1
        dropping = self.drop_agent_at is not None and self._t == self.drop_agent_at
        truncated = self._t == self.horizon
        obs = {a: self.observation_space(a).sample() for a in self.agents}
        rewards = dict.fromkeys(self.agents, 0.0)
        terminations = {a: dropping and a == "b" for a in self.agents}
        truncations = dict.fromkeys(self.agents, truncated)
        infos = {a: {} for a in self.agents}
        if dropping:
            self.agents = ["a"]
        if truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos


class NaNRewardWrapper(gym.Wrapper):
    """Returns NaN rewards from step ``after`` on (counted over the wrapper's life, across episodes)."""

    def __init__(self, env: gym.Env, after: int) -> None:
        super().__init__(env)
        self.after, self.steps = after, 0

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.steps += 1
        return obs, (float("nan") if self.steps >= self.after else reward), terminated, truncated, info
