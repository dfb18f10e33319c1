"""Seeded arrival rollouts whose observations were recorded before the budget rule moved to
``sb3_rmaddpg/envs/budget.py`` (commit 0586004), in ``tests/data/arrival_observations.npz``."""

import numpy as np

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
