"""The radial model's bounds: exact where they claim to be, ordered as information allows."""

import itertools

import numpy as np
import pytest

from benchmarks.paper.bounds import LEVELS, RadialModel, square_distance_pdf


def test_start_distribution_matches_the_env_starts():
    """The initial distances are those of two uniform points of [-1, 1]^2: mean 1.0428, E[d^2] = 4/3."""
    model = RadialModel("original", cells_per_step=4)
    assert model.start.sum() == pytest.approx(1.0)
    assert model.start @ model.distance == pytest.approx(1.0428, abs=2e-3)
    assert model.start @ model.distance**2 == pytest.approx(4 / 3, abs=2e-3)
    r = np.linspace(0, np.sqrt(2), 20001)
    assert np.trapezoid(square_distance_pdf(r), r) == pytest.approx(1.0, abs=1e-6)


def straight_walk_cost(reward: str, starts: np.ndarray, steps: int = 100, step: float = 0.04) -> float:
    """The straight team's per-step cost, walked out in continuous distances (no grid)."""
    residue = starts % step
    final = np.minimum(residue, step - residue)
    total = 0.0
    for t in range(1, steps + 1):
        d = np.maximum(starts - step * t, final)
        d0, d1 = d[:, None], d[None, :]
        cost = d0 + d1 + abs(d0 - d1) if reward == "paper" else d0**2 + d1**2 + 2 * abs(d0 - d1)
        total += cost.mean()
    return total / steps


@pytest.fixture(scope="module")
def bounds() -> dict[str, dict[str, float]]:
    return {reward: RadialModel(reward, cells_per_step=1).bounds() for reward in ("paper", "original")}


def test_paper_reward_makes_information_worthless(bounds):
    """Under the paper's reward (2 max(d_0, d_1)) walking straight is optimal: every level costs the same,
    and that cost is the straight walk's, computed without the grid."""
    values = [bounds["paper"][level] for level in LEVELS]
    assert max(values) - min(values) < 1e-9


@pytest.mark.parametrize("reward", ["paper", "original"])
def test_straight_level_matches_a_walk_without_grid(reward):
    """On a fine grid the straight team's cost is the continuous walk's, from 1000 quantiles of the starts."""
    r = np.linspace(0, 2 * np.sqrt(2), 200_001)
    cdf = np.cumsum(square_distance_pdf(r / 2) / 2) * (r[1] - r[0])
    starts = np.interp((np.arange(1000) + 0.5) / 1000, cdf / cdf[-1], r)
    model = RadialModel(reward, cells_per_step=8)
    straight = model.memoryless_occupancy(model.straight())
    assert model.team_cost(straight, straight) == pytest.approx(straight_walk_cost(reward, starts), abs=0.003)


def test_authors_reward_orders_the_levels(bounds):
    """Under the authors' reward, waiting for the teammate pays: full < memory < straight, and a memoryless
    agent is never worse than walking straight."""
    b = bounds["original"]
    assert b["full"] < b["memory"] - 0.05 < b["straight"] - 0.05
    assert b["memory"] <= b["memoryless"] <= b["straight"] + 1e-12


TINY = RadialModel("original", cells_per_step=1, steps=3, start_mass=(0.0, 0.4, 0.0, 0.6))


def plan_occupancies(model: RadialModel) -> np.ndarray:
    """Occupancy of every open-loop plan (one move sequence per starting cell)."""
    starts = np.flatnonzero(model.start)
    sequences = list(itertools.product(range(3), repeat=model.steps))
    occupancies = []
    for choice in itertools.product(sequences, repeat=len(starts)):
        paths = np.tile(np.arange(model.n_cells)[:, None], model.steps + 1).T.copy()
        for start, moves in zip(starts, choice):
            cell = start
            for t, move in enumerate(moves):
                cell = model.moves[move, cell]
                paths[t + 1, start] = cell
        occupancies.append(model.occupancy(paths))
    return np.stack(occupancies)


def test_full_information_matches_brute_force():
    """The joint DP against every pair of move sequences, start pair by start pair."""
    best = 0.0
    for i, j in itertools.product(range(TINY.n_cells), repeat=2):
        weight = TINY.start[i] * TINY.start[j]
        if weight == 0:
            continue
        costs = []
        for moves in itertools.product(itertools.product(range(3), repeat=2), repeat=TINY.steps):
            a, b, total = i, j, 0.0
            for m0, m1 in moves:
                a, b = TINY.moves[m0, a], TINY.moves[m1, b]
                total += TINY.cost[a, b]
            costs.append(total)
        best += weight * min(costs)
    assert TINY.full_information() == pytest.approx(best / TINY.steps, abs=1e-12)


def test_memory_level_matches_brute_force():
    """Alternating best responses reach the best pair of open-loop plans found by trying every pair (on
    this grid; in general they are only person-by-person optimal, an achievable upper bound)."""
    occupancies = plan_occupancies(TINY)
    costs = np.einsum("atj,jk,btk->ab", occupancies[:, 1:], TINY.cost, occupancies[:, 1:]) / TINY.steps
    bounds = TINY.bounds()
    assert bounds["memory"] == pytest.approx(costs.min(), abs=1e-12)
    assert bounds["full"] < costs.min() < bounds["memoryless"] <= bounds["straight"]
