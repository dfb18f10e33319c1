"""The fixed episodes on which a peer library's policy is scored beside ours, and the team return it is
scored by: what every peer runner (:mod:`benchmarks.speed.agilerl_maddpg`,
:mod:`benchmarks.speed.epymarl_maddpg`) shares. It imports only NumPy, so that a peer's own virtual
environment, where this package is not installed, can import it."""

from collections.abc import Callable
from typing import Any

import numpy as np

#: A copy of sb3_rmaddpg.experiment.EVAL_SEED_OFFSET (``tests/test_speed_spread.py`` checks it): episode k of
#: every evaluation is the env reset with seed ``EVAL_SEED_OFFSET + k``, as in the MPE study's ``returns_of``.
EVAL_SEED_OFFSET = 1_000_000

#: One episode's actor: observations keyed by agent -> actions keyed by agent.
Actor = Callable[[dict[str, np.ndarray]], dict[str, Any]]
#: A policy: a fresh actor for each episode (a recurrent actor's state starts anew).
Policy = Callable[[], Actor]


def team_returns(policy: Policy, make_env: Callable[[], Any], episodes: int) -> np.ndarray:
    """Team returns (the sum over steps of the mean over agents of their rewards) of ``policy`` on the first
    ``episodes`` fixed episodes of the PettingZoo parallel envs ``make_env`` makes, in order.

    Bit for bit :func:`benchmarks.studies.mpe.returns_of`'s sums: the same seeds, and per step the float32
    mean our adapter takes over its agents in sorted order (its Dict space's), summed in float64; so both
    sides are scored on the same episodes by the same rule.
    """
    env = make_env()
    agents = sorted(env.possible_agents)
    returns = np.zeros(episodes)
    for episode in range(episodes):
        obs, _ = env.reset(seed=EVAL_SEED_OFFSET + episode)
        act, total = policy(), 0.0
        while env.agents:
            obs, rewards, _, _, _ = env.step(act(obs))
            total += float(np.float32(sum(float(rewards[a]) for a in agents) / len(agents)))
        returns[episode] = total
    env.close()
    return returns
