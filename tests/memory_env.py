"""A small memory task for tests: each agent sees a cue only at the first step and must recall it last.

Observation per agent: ``[cue, steps_left / horizon]`` where ``cue`` is +-1 at the first step and 0
afterwards. Each agent picks one of two actions; at the last step the team reward is the fraction
of agents whose action matches their own cue, 0 at every other step. A memoryless policy scores
0.5 in expectation, one that remembers scores 1.0.
"""

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class CueMemoryEnv(gym.Env):
    def __init__(self, n_agents: int = 2, horizon: int = 4) -> None:
        self.n_agents, self.horizon = n_agents, horizon
        self.observation_space = spaces.Box(-1.0, 1.0, shape=(n_agents, 2), dtype=np.float32)
        self.action_space = spaces.MultiDiscrete([2] * n_agents)
        self._cue = np.zeros(n_agents, dtype=np.int64)
        self._t = 0

    def _obs(self) -> np.ndarray:
        cue = (2.0 * self._cue - 1.0) if self._t == 0 else np.zeros(self.n_agents)
        left = np.full(self.n_agents, (self.horizon - self._t) / self.horizon)
        return np.stack([cue, left], axis=1).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._cue = self.np_random.integers(0, 2, size=self.n_agents)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        self._t += 1
        last = self._t == self.horizon
        reward = float(np.mean(np.asarray(action) == self._cue)) if last else 0.0
        return self._obs(), reward, False, last, {"correct": reward if last else 0.0}
