"""Seeded arrival rollouts whose observations were recorded before the budget rule moved to
``sb3_rmaddpg/envs/budget.py`` (commit 0586004), in ``tests/data/arrival_observations.npz``."""

import numpy as np

from sb3_rmaddpg.envs.arrival_v0 import parallel_env

#: Configurations recorded: budgets 0, small (runs out mid-episode with simultaneous senders), None.
CONFIGS = {
    "partial_2_budget_3": {"n_agents": 2, "observability": "partial", "comm_budget": 3},
    "partial_3_budget_4": {"n_agents": 3, "observability": "partial", "comm_budget": 4},
    "partial_3_budget_0": {"n_agents": 3, "observability": "partial", "comm_budget": 0},
    "partial_2_unlimited": {"n_agents": 2, "observability": "partial", "comm_budget": None},
    "full_3_budget_2": {"n_agents": 3, "observability": "full", "comm_budget": 2},
}


def rollout(core_cls: type, n_envs: int = 3, steps: int = 25, max_steps: int = 10, **kwargs) -> np.ndarray:
    """Observations ``(steps + 1, n_envs, n_agents, obs_dim)`` under seeded random actions, with resets."""
    core = core_cls(n_envs, max_steps=max_steps, **kwargs)
    rng = np.random.default_rng(123)
    observations = [core.reset(seeds=7)]
    for _ in range(steps):
        actions = rng.integers(0, [5, 2], size=(n_envs, core.n_agents, 2))
        obs, _, truncated, _ = core.step(actions)
        if truncated.any():
            obs = core.reset(np.flatnonzero(truncated))
        observations.append(obs)
    return np.stack(observations)


class WrappedArrival:
    """``n_envs`` PettingZoo arrival envs (built through HideObservation and CommChannel) behind the batched
    core's ``reset`` / ``step`` interface, so that :func:`rollout` and side-by-side checks run both paths."""

    def __init__(self, n_envs: int, n_agents: int = 2, **kwargs) -> None:
        self.envs = [parallel_env(n_agents=n_agents, **kwargs) for _ in range(n_envs)]
        self.n_agents = n_agents
        self.obs: list[np.ndarray] = [np.empty(0)] * n_envs

    def _stack(self, obs: dict) -> np.ndarray:
        return np.stack([obs[agent] for agent in self.envs[0].possible_agents])

    def reset(self, env_indices=None, seeds=None) -> np.ndarray:
        for k in range(len(self.envs)) if env_indices is None else env_indices:
            obs, _ = self.envs[k].reset(seed=None if seeds is None else seeds + k)
            self.obs[k] = self._stack(obs)
        return np.stack(self.obs)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        rewards, truncated, infos = [], [], []
        for k, env in enumerate(self.envs):
            obs, reward, _, truncation, info = env.step(dict(zip(env.possible_agents, actions[k])))
            self.obs[k] = self._stack(obs)
            rewards.append(reward["agent_0"])
            truncated.append(truncation["agent_0"])
            infos.append(info["agent_0"])
        metrics = {key: np.array([info[key] for info in infos]) for key in infos[0]}
        return np.stack(self.obs), np.array(rewards, dtype=np.float32), np.array(truncated), metrics
