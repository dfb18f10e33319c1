"""
The team's shared message budget: the one budget rule of the package.

Both the batched arrival core (:class:`~sb3_rmaddpg.envs.arrival.ArrivalCore`) and the communication wrapper
for any PettingZoo env (:class:`~sb3_rmaddpg.envs.channel.CommChannel`) spend messages through
:class:`TeamBudget`, so the two can never disagree on who gets a message out. It lives in its own NumPy-only
module so that the arrival core does not import PettingZoo.
"""

from collections.abc import Sequence
from functools import cache

import numpy as np


def is_int(value: object) -> bool:
    """An int or NumPy integer, but not a bool (``True`` is not a budget)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def check_comm_budget(comm_budget: object) -> None:
    """
    :raises ValueError: unless ``comm_budget`` is an int >= 0 or None, naming the argument and the value
    """
    if comm_budget is not None and (not is_int(comm_budget) or comm_budget < 0):
        raise ValueError(f"comm_budget must be an int >= 0 or None (unlimited), got {comm_budget!r}")


@cache
def _inclusive_count(n_agents: int) -> np.ndarray:
    """Upper-triangular ones: ``wants @ this`` counts senders up to each agent (np.cumsum is slower here)."""
    return np.triu(np.ones((n_agents, n_agents), dtype=np.int64))


def deliver_messages(wants: np.ndarray, remaining: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """
    Which of this step's communicate actions the team's shared budget allows.

    One communicate action by one agent is one message, delivered to every teammate. Budgets are counted in
    whole messages, so a team never sends more than its budget and never drifts as a float would. When fewer
    messages remain than agents want to send, the lowest agent indices send first (deterministic).

    :param wants: bool ``(n_envs, n_agents)``, the agents that chose to communicate
    :param remaining: int ``(n_envs,)`` messages left, or None for an unlimited budget
    :return: bool ``(n_envs, n_agents)`` of delivered messages and int ``(n_envs,)`` of how many were sent
    """
    senders_so_far = wants @ _inclusive_count(wants.shape[1])
    if remaining is None:
        return wants, senders_so_far[:, -1]
    sent = wants & (senders_so_far <= remaining[:, None])
    return sent, np.minimum(senders_so_far[:, -1], remaining)


class TeamBudget:
    """
    The messages each of ``n_envs`` teams may still send this episode, and how many it sent.

    :param n_envs: number of independent teams
    :param comm_budget: messages per episode shared by a team, 0 for none, None for unlimited
    :raises ValueError: if ``comm_budget`` is not an int >= 0 or None
    """

    def __init__(self, n_envs: int, comm_budget: int | None) -> None:
        check_comm_budget(comm_budget)
        self.comm_budget = comm_budget
        #: int ``(n_envs,)`` messages left, None when unlimited.
        self.remaining = None if comm_budget is None else np.zeros(n_envs, dtype=np.int64)
        #: int ``(n_envs,)`` messages sent this episode.
        self.messages_sent = np.zeros(n_envs, dtype=np.int64)

    def reset(self, env_indices: Sequence[int] | np.ndarray | slice = slice(None)) -> None:
        """Give the teams in ``env_indices`` (all by default) a full budget for a new episode."""
        self.messages_sent[env_indices] = 0
        if self.remaining is not None:
            self.remaining[env_indices] = self.comm_budget

    def spend(self, wants: np.ndarray) -> np.ndarray:
        """
        Send what the budget allows of ``wants`` (bool ``(n_envs, n_agents)``) and return the delivered
        messages, bool ``(n_envs, n_agents)``; see :func:`deliver_messages`.
        """
        sent, n_sent = deliver_messages(wants, self.remaining)
        self.messages_sent += n_sent
        if self.remaining is not None:
            self.remaining -= n_sent
        return sent

    def fraction(self) -> np.ndarray:
        """
        Remaining messages over the episode's budget, 1.0 at reset: the paper's observed budget ``b``.

        A zero budget reads 0.0 (the paper: "no communication allowed, the budget is set to 0.0") and an
        unlimited one always 1.0.
        """
        if self.remaining is None:
            return np.ones(len(self.messages_sent))
        return self.remaining / max(self.comm_budget, 1)
