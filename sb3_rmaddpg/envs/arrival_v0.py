"""
PettingZoo view of the simultaneous-arrival task: agents ``agent_0`` .. ``agent_{n-1}``, each with its own
observation and ``MultiDiscrete([5, 2])`` action, all receiving the team reward.

It adapts :class:`~sb3_rmaddpg.envs.gym_arrival.SimultaneousArrivalEnv`, so seeding, validation and
rendering are the Gymnasium view's and the dynamics the shared core's.
"""

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from sb3_rmaddpg.envs.gym_arrival import SimultaneousArrivalEnv
from sb3_rmaddpg.envs.rendering import RENDER_MODES


class ArrivalParallelEnv(ParallelEnv[str, np.ndarray, np.ndarray]):
    """
    Simultaneous arrival as a PettingZoo ``ParallelEnv``; takes the keyword arguments of
    :class:`~sb3_rmaddpg.envs.gym_arrival.SimultaneousArrivalEnv`.

    Each agent's info holds the team metrics. On truncation ``agents`` becomes empty.
    """

    metadata = {"name": "arrival_v0", "render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        self.env = SimultaneousArrivalEnv(render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        joint_obs, joint_action = self.env.observation_space, self.env.action_space
        self.possible_agents = [f"agent_{i}" for i in range(self.env.core.n_agents)]
        self.agents: list[str] = []
        self.observation_spaces = {
            agent: spaces.Box(joint_obs.low[i], joint_obs.high[i], dtype=np.float32)
            for i, agent in enumerate(self.possible_agents)
        }
        self.action_spaces = {
            agent: spaces.MultiDiscrete(joint_action.nvec[i]) for i, agent in enumerate(self.possible_agents)
        }

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.MultiDiscrete:
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        obs, _ = self.env.reset(seed=seed, options=options)
        self.agents = self.possible_agents[:]
        return dict(zip(self.agents, obs)), {agent: {} for agent in self.agents}

    def step(
        self, actions: dict[str, np.ndarray]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """
        :param actions: one ``[physical, verbal]`` action per live agent
        :raises ValueError: if an agent's action is missing (all agents act every step)
        """
        missing = [agent for agent in self.possible_agents if agent not in actions]
        if missing:
            raise ValueError(f"actions must hold an action for every agent; missing {missing}")
        obs, reward, terminated, truncated, info = self.env.step(
            np.stack([actions[agent] for agent in self.possible_agents])
        )
        agents = self.agents
        if terminated or truncated:
            self.agents = []
        return (
            dict(zip(agents, obs)),
            dict.fromkeys(agents, reward),
            dict.fromkeys(agents, terminated),
            dict.fromkeys(agents, truncated),
            {agent: dict(info) for agent in agents},
        )

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def parallel_env(render_mode: str | None = None, **kwargs: Any) -> ArrivalParallelEnv:
    """Make the PettingZoo view, following PettingZoo's ``<env>_v0.parallel_env`` convention."""
    return ArrivalParallelEnv(render_mode=render_mode, **kwargs)
