"""What each level of information is worth on arrival: a dynamic program on a 1-D radial model of the task.

The model keeps of each agent only its distance to the goal, which one step changes by exactly
``STEP_SIZE`` (toward, with the overshoot folded back, stay, or away), for the env's 100 steps; initial
distances are independent draws of the distance between two uniform points of ``[-1, 1]^2`` (the env's
starts). Distances live on a grid of ``cells_per_step`` cells per step, initial ones rounded to the nearest
cell. Per-step team costs, averaged over the episode (the env's per-step reward, negated):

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


def square_distance_pdf(r: np.ndarray) -> np.ndarray:
    """Density of the distance between two uniform points of the unit square (scaled by 2 for [-1, 1]^2)."""
    r = np.asarray(r, dtype=float)
    inner = 2 * r * (r * r - 4 * r + np.pi)
    with np.errstate(invalid="ignore", divide="ignore"):
        outer = 2 * r * (4 * np.sqrt(r * r - 1) - (r * r + 2 - np.pi) - 4 * np.arccos(1 / r))
    return np.where(r <= 1, inner, np.where(r <= np.sqrt(2), outer, 0.0))


@dataclass(frozen=True)
class RadialModel:
    """The radial model of two agents for ``steps`` steps, on a grid of ``cells_per_step`` cells per step.

    :param reward: ``"paper"`` or ``"original"``
    :param cells_per_step: grid cells per step (the grid's resolution)
    :param steps: episode length
    :param start_mass: probability of each starting cell (by default, the env's initial distances)
    """

    reward: str = "original"
    cells_per_step: int = 8
    steps: int = 100
    start_mass: tuple[float, ...] | None = None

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
    def start(self) -> np.ndarray:
        """Probability of each starting cell: the density integrated over the cell (Simpson, 40 panels)."""
        if self.start_mass is not None:
            mass = np.zeros(self.n_cells)
            mass[: len(self.start_mass)] = self.start_mass
            return mass / mass.sum()
        edges = np.clip((np.arange(self.n_cells + 1) - 0.5) * self.cell, 0, None)
        nodes = edges[:-1, None] + (edges[1:] - edges[:-1])[:, None] * np.linspace(0, 1, 81)
        density = square_distance_pdf(nodes / 2) / 2
        weights = np.r_[1, np.tile([4, 2], 39), 4, 1] / 240
        mass = (density * weights).sum(1) * (edges[1:] - edges[:-1])
        return mass / mass.sum()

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
        return float(self.start @ value @ self.start) / self.steps

    def occupancy(self, paths: np.ndarray) -> np.ndarray:
        """``(steps + 1, n_cells)``: where one agent is at each step, from its paths (one per start)."""
        return np.stack([np.bincount(row, self.start, self.n_cells) for row in paths])

    def memoryless_occupancy(self, toward: np.ndarray) -> np.ndarray:
        """Occupancy of a memoryless agent that steps toward the goal with probability ``toward[cell]`` and
        else stays (a Markov chain on the cells)."""
        occupancy = [self.start]
        for _ in range(self.steps):
            mass = occupancy[-1]
            occupancy.append(
                np.bincount(self.moves[TOWARD], mass * toward, self.n_cells) + mass * (1 - toward)
            )
        return np.stack(occupancy)

    def team_cost(self, first: np.ndarray, second: np.ndarray) -> float:
        """Per-step cost of two agents with occupancies ``first`` and ``second`` (starts independent)."""
        return float(np.einsum("ti,ij,tj->", first[1:], self.cost, second[1:])) / self.steps

    def straight(self) -> np.ndarray:
        """Toward the goal wherever a step does not overshoot it by more than it closes (as probabilities)."""
        return (self.moves[TOWARD] < np.arange(self.n_cells)).astype(float)

    def pressure(self, other: np.ndarray, agent: int) -> np.ndarray:
        """``(steps + 1, n_cells)``: the expected team cost of ``agent`` in each cell at each step, against
        the other agent's occupancy."""
        return other @ (self.cost.T if agent == 0 else self.cost)

    def best_plan(self, pressure: np.ndarray) -> np.ndarray:
        """Occupancy of the exact best open-loop plans from every cell against ``pressure`` (a deterministic
        single-agent DP over step and cell)."""
        value = np.zeros(self.n_cells)
        choices = []
        for t in range(self.steps, 0, -1):
            options = (pressure[t] + value)[self.moves]
            choices.append(options.argmin(0))
            value = options.min(0)
        paths = [np.arange(self.n_cells)]
        for choice in reversed(choices):
            paths.append(self.moves[choice[paths[-1]], paths[-1]])
        return self.occupancy(np.stack(paths))

    def best_memoryless(self, pressure: np.ndarray, toward: np.ndarray) -> np.ndarray:
        """Coordinate descent, cell by cell, on the probability of stepping toward the goal (in quarters)
        against ``pressure``, from ``toward``. Randomising matters: a memoryless agent can only wait for a
        teammate by moving slowly, which no deterministic policy of the distance can express."""
        toward = toward.copy()
        reachable = self.start > 0

        def cost_of(candidate: np.ndarray) -> float:
            return float((self.memoryless_occupancy(candidate)[1:] * pressure[1:]).sum())

        best, improved = cost_of(toward), True
        while improved:
            improved = False
            for cell in np.flatnonzero(reachable | (self.distance < STEP_SIZE)):
                for level in (0.0, 0.25, 0.5, 0.75, 1.0):
                    if level == toward[cell]:
                        continue
                    candidate = toward.copy()
                    candidate[cell] = level
                    value = cost_of(candidate)
                    if value < best - 1e-12:
                        toward, best, improved = candidate, value, True
        return toward

    def alternate(self, respond, agents: list) -> list:
        """Best responses of agent 0, then 1, until a round no longer lowers the team cost."""
        previous = np.inf
        while True:
            for agent in (0, 1):
                agents[agent] = respond(agent, agents)
            current = self.team_cost(*(self._occupancy(a) for a in agents))
            if current > previous - 1e-12:
                return agents
            previous = current

    def _occupancy(self, agent: np.ndarray) -> np.ndarray:
        return agent if agent.ndim == 2 else self.memoryless_occupancy(agent)

    def bounds(self) -> dict[str, float]:
        """Per-step cost of each level of information, ``LEVELS`` in order."""
        straight = self.memoryless_occupancy(self.straight())
        memoryless = self.alternate(
            lambda agent, agents: self.best_memoryless(
                self.pressure(self._occupancy(agents[1 - agent]), agent), agents[agent]
            ),
            [self.straight(), self.straight()],
        )
        occupancies = [self.memoryless_occupancy(policy) for policy in memoryless]
        memory = self.alternate(
            lambda agent, agents: self.best_plan(self.pressure(agents[1 - agent], agent)), list(occupancies)
        )
        return {
            "full": self.full_information(),
            "memory": min(self.team_cost(*memory), self.team_cost(*occupancies)),
            "memoryless": self.team_cost(*occupancies),
            "straight": self.team_cost(straight, straight),
        }
