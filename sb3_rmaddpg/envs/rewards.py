"""
Every agent trained on the team's reward, for any PettingZoo ``ParallelEnv``.

The package's critics each learn their own agent's reward, as MADDPG does. Where a task mixes a local and a
global reward (mpe2's ``simple_reference_v3`` and ``simple_spread_v4``: ``local_ratio=0.5``), an agent's
own reward can weigh its own actions less than a teammate's: in ``simple_reference`` agent i's local reward
is the distance of the *other* agent to the landmark that only i sees, so i's moves carry a quarter of its
reward. The field's learners train on one common reward instead (EPyMARL's ``common_reward``, the sum over
agents by default; MAPPO's shared rewards). :class:`TeamReward` gives every agent the team's reward, the mean
over the agents' rewards of each step (or their sum, as EPyMARL): the team's return, the mean over agents of
their returns, is unchanged, so an evaluation on the wrapped env scores the same as on the env itself.
"""

from typing import Any, Literal

import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

AGGREGATES = ("mean", "sum")


class TeamReward(BaseParallelWrapper):
    """
    Give every agent the team's reward of each step: the mean (default) or the sum over the agents that are
    rewarded in that step. Observations, actions, ends, infos and ``state()`` pass through unchanged.

    :param env: a ParallelEnv
    :param aggregate: ``"mean"`` keeps a single agent's scale and the team return of the studies (the mean
        over agents); ``"sum"`` is EPyMARL's common reward
    :raises ValueError: if ``aggregate`` is neither
    """

    def __init__(self, env: ParallelEnv, aggregate: Literal["mean", "sum"] = "mean") -> None:
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}")
        super().__init__(env)
        self.aggregate = aggregate

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        obs, rewards, terminations, truncations, infos = self.env.step(actions)
        if rewards:
            values = np.fromiter(rewards.values(), dtype=float, count=len(rewards))
            team = float(values.mean() if self.aggregate == "mean" else values.sum())
            rewards = dict.fromkeys(rewards, team)
        return obs, rewards, terminations, truncations, infos
