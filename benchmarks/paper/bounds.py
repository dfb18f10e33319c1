"""What each level of information is worth on arrival: a dynamic program on a 1-D radial model of the task.

The model keeps of each agent only its distance to the goal, which one step changes by exactly
``STEP_SIZE`` (toward, with the overshoot folded back, stay, or away), for the env's 100 steps. The two
initial distances are those of the env's starts: both agents and the goal uniform in ``[-1, 1]^2``, so the
distances share the goal and are correlated (a goal near a corner is far from both agents); the model
keeps their joint distribution, exact given the goal and integrated over it. Distances live on a grid of
``cells_per_step`` cells per step, initial ones rounded to the nearest cell. An agent's policy sees its
own start (and the teammate's only with full information), so every occupancy below is conditional on
the agent's start: ``(steps + 1, start cell, cell)``. Per-step team costs, averaged over the episode (the
env's per-step reward, negated):

* ``"paper"``: ``d_0 + d_1 + |d_0 - d_1| = 2 max(d_0, d_1)``;
* ``"original"`` (the authors' code): ``d_0^2 + d_1^2 + 2 |d_0 - d_1|``.

Four levels of information, each an achievable cost of a team of that kind:

* ``full``: both agents know both distances (full observation, or a message every step): the exact joint
  optimum, which bounds every team from below;
* ``memory``: each agent knows its own distance history, no messages: its best plan is open-loop given its
  start, and the team's is found by alternating exact best responses, started from ``memoryless``. Each
  response never raises the cost; the result is person-by-person optimal, an achievable cost that on a
  tiny grid equals the best pair of plans found by trying every pair (tests/test_bounds.py) but in general
  may lie above the best team of this kind;
* ``memoryless``: each agent's move is a function of its current distance only (toward the goal with a
  probability, in quarters, else stay): coordinate descent cell by cell, agent by agent, from ``straight``;
* ``straight``: both walk to the goal and stay (:class:`~sb3_rmaddpg.envs.scripted.StraightToGoal`).

So ``full <= memory <= memoryless <= straight`` by construction. The model moves faster than the 2-D env
(whose axis-aligned steps shorten a diagonal distance by less than a step), so its costs are lower than
the env's; the gaps between levels are what it is for.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sb3_rmaddpg.envs.arrival import STEP_SIZE

LEVELS = ("full", "memory", "memoryless", "straight")
TOWARD, STAY, AWAY = 0, 1, 2


def quarter_disk_area(a: np.ndarray, b: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Area of ``{0 <= x <= a, 0 <= y <= b, x^2 + y^2 <= r^2}`` (broadcast)."""
    r = np.maximum(r, 1e-300)
    far = np.minimum(a, r)
    # Below x = sqrt(r^2 - b^2) the circle is above the rectangle, which caps the height at b.
    capped = np.minimum(np.sqrt(np.maximum(r * r - b * b, 0.0)), far)

    def under_arc(x: np.ndarray) -> np.ndarray:
        return 0.5 * (x * np.sqrt(np.maximum(r * r - x * x, 0.0)) + r * r * np.arcsin(np.minimum(x / r, 1.0)))

    return b * capped + under_arc(far) - under_arc(capped)


def distance_cdf(goal_x: np.ndarray, goal_y: np.ndarray, r: np.ndarray) -> np.ndarray:
    """P(|p - g| <= r) for ``p`` uniform in ``[-1, 1]^2`` and the goal at ``(goal_x, goal_y)`` (broadcast)."""
    sides = [
        (1 - goal_x, 1 - goal_y),
        (1 - goal_x, 1 + goal_y),
        (1 + goal_x, 1 - goal_y),
        (1 + goal_x, 1 + goal_y),
    ]
    return sum(quarter_disk_area(a, b, r) for a, b in sides) / 4


@dataclass(frozen=True)
class RadialModel:
    """The radial model of two agents for ``steps`` steps, on a grid of ``cells_per_step`` cells per step.

    :param reward: ``"paper"`` or ``"original"``
    :param cells_per_step: grid cells per step (the grid's resolution)
    :param steps: episode length
    :param start_mass: probability of each pair of starting cells, as rows (or of each starting cell, the
        two starts then independent); by default the env's initial distances
    :param goal_nodes: Gauss-Legendre nodes per axis of the integral over the goal's position
    """

    reward: str = "original"
    cells_per_step: int = 8
    steps: int = 100
    start_mass: tuple[float, ...] | tuple[tuple[float, ...], ...] | None = None
    goal_nodes: int = 24

    @cached_property
    def n_cells(self) -> int:
        if self.start_mass is not None:
            return len(self.start_mass) + self.cells_per_step
        return int(np.ceil(2 * np.sqrt(2) / self.cell)) + 1 + self.cells_per_step

    @property
    def cell(self) -> float:
        return STEP_SIZE / self.cells_per_step

    @cached_property
    def distance(self) -> np.ndarray:
        return np.arange(self.n_cells) * self.cell

    @cached_property
    def joint(self) -> np.ndarray:
        """``(n_cells, n_cells)``: probability of each pair of starting cells. Given the goal the two
        distances are independent, so the joint is the goal-average of the outer product of the distance's
        distributions (exact per goal; by symmetry the goal ranges over one quadrant)."""
        mass = np.zeros((self.n_cells, self.n_cells))
        if self.start_mass is not None:
            given = np.asarray(self.start_mass, dtype=float)
            given = np.outer(given, given) if given.ndim == 1 else given
            mass[: len(given), : len(given)] = given
            return mass / mass.sum()
        nodes, weights = np.polynomial.legendre.leggauss(self.goal_nodes)
        nodes, weights = (nodes + 1) / 2, weights / 2
        goal_x, goal_y = (axis.reshape(-1, 1) for axis in np.meshgrid(nodes, nodes))
        edges = np.clip((np.arange(self.n_cells + 1) - 0.5) * self.cell, 0, None)
        per_goal = np.diff(distance_cdf(goal_x, goal_y, edges), axis=1)  # the last edge is past 2 sqrt(2)
        goal_weight = np.outer(weights, weights).reshape(-1)
        mass = np.einsum("g,gi,gj->ij", goal_weight, per_goal, per_goal)
        return mass / mass.sum()

    @cached_property
    def start(self) -> np.ndarray:
        """Probability of each starting cell of one agent (the joint's marginal)."""
        return self.joint.sum(1)

    @cached_property
    def moves(self) -> np.ndarray:
        """``(3, n_cells)``: the cell each move (toward, stay, away) leads to from each cell."""
        cells = np.arange(self.n_cells)
        return np.stack(
            [
                np.abs(cells - self.cells_per_step),
                cells,
                np.minimum(cells + self.cells_per_step, self.n_cells - 1),
            ]
        )

    @cached_property
    def cost(self) -> np.ndarray:
        """``(n_cells, n_cells)``: per-step team cost of agent 0 in cell i and agent 1 in cell j."""
        d0, d1 = self.distance[:, None], self.distance[None, :]
        if self.reward == "paper":
            return d0 + d1 + np.abs(d0 - d1)
        if self.reward == "original":
            return d0**2 + d1**2 + 2 * np.abs(d0 - d1)
        raise ValueError(f"reward must be 'paper' or 'original', got {self.reward!r}")

    def full_information(self) -> float:
        """Per-step cost of the exact joint optimum. The minimum over both agents' moves separates, since
        each agent's move only picks a row or a column of the next value."""
        value = np.zeros((self.n_cells, self.n_cells))
        for _ in range(self.steps):
            ahead = self.cost + value
            best_second = np.min([ahead[:, self.moves[a]] for a in range(3)], axis=0)
            value = np.min([best_second[self.moves[a]] for a in range(3)], axis=0)
        return float((self.joint * value).sum()) / self.steps

    def straight_paths(self) -> np.ndarray:
        """``(steps + 1, n_cells)``: each start's cells when walking straight to the goal and staying."""
        cells = np.arange(self.n_cells)
        step = np.where(self.straight() > 0, self.moves[TOWARD], cells)
        paths = [cells]
        for _ in range(self.steps):
            paths.append(step[paths[-1]])
        return np.stack(paths)

    def path_cost(self, first: np.ndarray, second: np.ndarray) -> float:
        """Per-step cost of two deterministic agents, from their paths (one per start)."""
        return (
            sum(float((self.joint * self.cost[np.ix_(a, b)]).sum()) for a, b in zip(first[1:], second[1:]))
            / self.steps
        )

    def occupancy(self, paths: np.ndarray) -> np.ndarray:
        """``(steps + 1, n_cells, n_cells)``: where one agent is at each step given its start, from its
        paths (one per start)."""
        occupancy = np.zeros((len(paths), self.n_cells, self.n_cells))
        steps, starts = np.indices(paths.shape)
        occupancy[steps, starts, paths] = 1.0
        return occupancy

    def memoryless_occupancy(self, toward: np.ndarray) -> np.ndarray:
        """Occupancy of a memoryless agent that steps toward the goal with probability ``toward[cell]`` and
        else stays (a Markov chain on the cells), from every start."""
        transition = np.diag(1 - toward)
        np.add.at(transition, (np.arange(self.n_cells), self.moves[TOWARD]), toward)
        occupancy = [np.eye(self.n_cells)]
        for _ in range(self.steps):
            occupancy.append(occupancy[-1] @ transition)
        return np.stack(occupancy)

    def pressure(self, other: np.ndarray, agent: int) -> np.ndarray:
        """``(steps + 1, n_cells, n_cells)``: the expected team cost, weighted by the start's probability,
        of ``agent`` in each cell at each step given its start, against the other agent's occupancy."""
        if agent == 0:
            return self.joint @ other @ self.cost.T
        return self.joint.T @ other @ self.cost

    def team_cost(self, first: np.ndarray, second: np.ndarray) -> float:
        """Per-step cost of two agents with (start-conditional) occupancies ``first`` and ``second``."""
        return float((first[1:] * self.pressure(second, 0)[1:]).sum()) / self.steps

    def straight(self) -> np.ndarray:
        """Toward the goal wherever a step does not overshoot it by more than it closes (as probabilities)."""
        return (self.moves[TOWARD] < np.arange(self.n_cells)).astype(float)

    def best_plan(self, pressure: np.ndarray) -> np.ndarray:
        """Occupancy of the exact best open-loop plans from every start against ``pressure`` (a
        deterministic single-agent DP over step and cell, one per start)."""
        value = np.zeros((self.n_cells, self.n_cells))
        choices = []
        for t in range(self.steps, 0, -1):
            options = (pressure[t] + value)[:, self.moves]
            choices.append(options.argmin(1))
            value = options.min(1)
        starts = np.arange(self.n_cells)
        paths = [starts]
        for choice in reversed(choices):
            paths.append(self.moves[choice[starts, paths[-1]], paths[-1]])
        return self.occupancy(np.stack(paths))

    def memoryless_cost(self, toward: np.ndarray, pressure: np.ndarray) -> float:
        """Expected cost against ``pressure`` of the memoryless policy ``toward``, backward over the steps
        (each start's value kept apart, since the pressure depends on the start)."""
        value = np.zeros((self.n_cells, self.n_cells))
        ahead = self.moves[TOWARD]
        for t in range(self.steps, 0, -1):
            here = pressure[t] + value
            value = here * (1 - toward) + here[:, ahead] * toward
        return float(np.trace(value))

    def best_memoryless(self, pressure: np.ndarray, toward: np.ndarray) -> np.ndarray:
        """Coordinate descent, cell by cell, on the probability of stepping toward the goal (in quarters)
        against ``pressure``, from ``toward``. Randomising matters: a memoryless agent can only wait for a
        teammate by moving slowly, which no deterministic policy of the distance can express."""
        toward = toward.copy()
        reachable = self.start > 0
        best, improved = self.memoryless_cost(toward, pressure), True
        while improved:
            improved = False
            for cell in np.flatnonzero(reachable | (self.distance < STEP_SIZE)):
                for level in (0.0, 0.25, 0.5, 0.75, 1.0):
                    if level == toward[cell]:
                        continue
                    candidate = toward.copy()
                    candidate[cell] = level
                    value = self.memoryless_cost(candidate, pressure)
                    if value < best - 1e-12:
                        toward, best, improved = candidate, value, True
        return toward

    def alternate(self, respond, agents: list) -> tuple[list, float]:
        """Best responses of agent 0, then 1, until a round no longer lowers the team cost; the last
        round's agents and their team cost."""
        previous = np.inf
        while True:
            for agent in (0, 1):
                agents[agent] = respond(agent, agents)
            current = self.team_cost(*(self._occupancy(a) for a in agents))
            if current > previous - 1e-12:
                return agents, current
            previous = current

    def _occupancy(self, agent: np.ndarray) -> np.ndarray:
        """An agent's occupancy: its own (open-loop plans) or its memoryless policy's."""
        return agent if agent.ndim == 3 else self.memoryless_occupancy(agent)

    def bounds(self) -> dict[str, float]:
        """Per-step cost of each level of information, ``LEVELS`` in order."""
        memoryless, memoryless_level = self.alternate(
            lambda agent, agents: self.best_memoryless(
                self.pressure(self._occupancy(agents[1 - agent]), agent), agents[agent]
            ),
            [self.straight(), self.straight()],
        )
        _, memory_level = self.alternate(
            lambda agent, agents: self.best_plan(self.pressure(self._occupancy(agents[1 - agent]), agent)),
            list(memoryless),
        )
        straight = self.straight_paths()
        return {
            "full": self.full_information(),
            "memory": min(memory_level, memoryless_level),
            "memoryless": memoryless_level,
            "straight": self.path_cost(straight, straight),
        }
