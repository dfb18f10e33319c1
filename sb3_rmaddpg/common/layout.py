"""Where each agent's inputs and outputs sit in the flat joint arrays, and which agents run as one group.

Everything past the env boundary is flat: an observation row is the agents' flattened observations side by
side, a stored action row their critic encodings side by side, both in agent order. Networks, though, run per
*group*: agents with equal (observation, action) spaces share one stacked network (see
:mod:`~sb3_rmaddpg.common.networks`), and groups need not be contiguous in agent order (agents ``a`` and
``c`` alike, ``b`` different). :class:`AgentLayout` is that arithmetic and nothing else: pure NumPy, built
from the per-agent spaces, so it is tested on hand-made spaces without a network.
"""

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from gymnasium import spaces


@dataclass(frozen=True)
class AgentLayout:
    """Groups of equal agents and the index arithmetic between agent order and group order.

    The arrays are computed once and cached (the acting hot path reads :attr:`member_of` every step);
    treat them as read-only.

    Build it with :meth:`from_spaces`. Agent ``i``'s observation is columns
    ``obs_offsets[i]:obs_offsets[i + 1]`` of a flat observation row, its action columns
    ``action_offsets[i]:action_offsets[i + 1]`` of a flat action row.

    :param groups: agents with equal spaces, each group in agent order, groups by first member
    :param obs_dims: each agent's flattened observation width
    :param action_dims: each agent's action width as the critic sees it
    """

    groups: list[list[int]]
    obs_dims: list[int]
    action_dims: list[int]

    def __post_init__(self) -> None:
        agents = sorted(a for group in self.groups for a in group)
        if agents != list(range(len(self.obs_dims))) or len(self.action_dims) != len(self.obs_dims):
            raise ValueError(
                f"groups {self.groups} must hold every agent 0..{len(self.obs_dims) - 1} exactly once, with "
                f"an observation and action width each (got {self.obs_dims} and {self.action_dims})"
            )

    @classmethod
    def from_spaces(
        cls, observation_spaces: Sequence[spaces.Space], action_spaces: Sequence[spaces.Space]
    ) -> "AgentLayout":
        """Group agents whose observation and action spaces are equal (bounds included).

        Widths are gymnasium's ``flatdim``: an observation's number of values, an action's one-hot width
        per categorical part or its number of box values, which is the width every codec of
        :mod:`~sb3_rmaddpg.common.distributions` gives the critic.
        """
        groups: list[list[int]] = []
        for agent, pair in enumerate(zip(observation_spaces, action_spaces)):
            group = next((g for g in groups if (observation_spaces[g[0]], action_spaces[g[0]]) == pair), None)
            if group is None:
                groups.append([agent])
            else:
                group.append(agent)
        return cls(
            groups,
            [spaces.flatdim(s) for s in observation_spaces],
            [spaces.flatdim(s) for s in action_spaces],
        )

    @property
    def n_agents(self) -> int:
        """Number of agents."""
        return len(self.obs_dims)

    @cached_property
    def obs_offsets(self) -> np.ndarray:
        """``(n_agents + 1,)``: where each agent's observation starts in a flat row, then the row's width."""
        return np.cumsum([0, *self.obs_dims])

    @cached_property
    def action_offsets(self) -> np.ndarray:
        """``(n_agents + 1,)``: where each agent's action starts in a flat row, then the row's width."""
        return np.cumsum([0, *self.action_dims])

    @property
    def obs_dim(self) -> int:
        """Width of a flat joint observation row."""
        return int(self.obs_offsets[-1])

    @property
    def action_dim(self) -> int:
        """Width of a flat joint action row."""
        return int(self.action_offsets[-1])

    @cached_property
    def group_order(self) -> np.ndarray:
        """The agents group after group: row ``j`` of a group-ordered stack is agent ``group_order[j]``."""
        return np.array([agent for group in self.groups for agent in group], dtype=np.int64)

    @cached_property
    def agent_perm(self) -> np.ndarray:
        """Rows stacked in group order -> agent order (``stacked[agent_perm]``)."""
        return np.argsort(self.group_order)

    def obs_columns(self, group: int) -> np.ndarray:
        """The flat observation columns of each member of ``group``, shaped ``(members, obs_width)``."""
        return np.stack([np.arange(self.obs_offsets[a], self.obs_offsets[a + 1]) for a in self.groups[group]])

    @cached_property
    def member_of(self) -> list[tuple[int, int]]:
        """``(group, member)`` of each agent, in agent order: where its row sits in its group's stack."""
        where = {agent: (g, m) for g, group in enumerate(self.groups) for m, agent in enumerate(group)}
        return [where[agent] for agent in range(self.n_agents)]

    def per_agent(self, per_group: Sequence[Any]) -> list[Any]:
        """Group stacks (group ``g``'s shaped ``(members, ...)``, arrays or tensors) -> each agent's row, in
        agent order: concatenated along the last axis, the agents' actions side by side as the buffer stores
        them and the critics take them. The one ordering of the torch and the NumPy acting paths and of the
        update's soft actions."""
        return [per_group[g][m] for g, m in self.member_of]

    @cached_property
    def own_action_mask(self) -> np.ndarray:
        """``(n_agents, action_dim)``: 1 on agent ``i``'s own columns of the joint action, in row ``i``."""
        mask = np.zeros((self.n_agents, self.action_dim), dtype=np.float32)
        for agent in range(self.n_agents):
            mask[agent, self.action_offsets[agent] : self.action_offsets[agent + 1]] = 1.0
        return mask
