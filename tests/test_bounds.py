"""The radial model's bounds: exact where they claim to be, ordered as information allows."""

import itertools

import numpy as np
import pytest

from benchmarks.paper.bounds import LEVELS, RadialModel


def square_distance_pdf(r: np.ndarray) -> np.ndarray:
    """Density of the distance between two uniform points of the unit square (scaled by 2 for [-1, 1]^2)."""
    r = np.asarray(r, dtype=float)
    inner = 2 * r * (r * r - 4 * r + np.pi)
    with np.errstate(invalid="ignore", divide="ignore"):
        outer = 2 * r * (4 * np.sqrt(r * r - 1) - (r * r + 2 - np.pi) - 4 * np.arccos(1 / r))
    return np.where(r <= 1, inner, np.where(r <= np.sqrt(2), outer, 0.0))


def env_start_distances(samples: int = 200_000, seed: int = 0) -> np.ndarray:
    """``(samples, 2)``: both agents' initial distances to the goal they share, as the env draws them."""
    rng = np.random.default_rng(seed)
    agents, goal = rng.uniform(-1, 1, (samples, 2, 2)), rng.uniform(-1, 1, (samples, 1, 2))
    return np.linalg.norm(agents - goal, axis=-1)


def test_start_distribution_matches_the_env_starts():
    """Each distance is that of two uniform points of [-1, 1]^2 (mean 1.0428, E[d^2] = 4/3), and the two
    share the goal: they are correlated as the env's starts are, which independent draws would miss."""
    model = RadialModel("original", cells_per_step=4, goal_nodes=96)
    assert model.joint.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(model.joint, model.joint.T, atol=1e-15)
    assert model.start @ model.distance == pytest.approx(1.0428, abs=2e-3)
    assert model.start @ model.distance**2 == pytest.approx(4 / 3, abs=2e-3)
    r = np.linspace(0, np.sqrt(2), 20001)
    assert np.trapezoid(square_distance_pdf(r), r) == pytest.approx(1.0, abs=1e-6)
    edges = np.clip((np.arange(model.n_cells + 1) - 0.5) * model.cell, 0, None)
    fine = np.linspace(edges[:-1], edges[1:], 41)
    analytic = np.trapezoid(square_distance_pdf(fine / 2) / 2, fine, axis=0)
    np.testing.assert_allclose(model.start, analytic, atol=3e-6)
    d = env_start_distances()
    both = (model.joint * np.outer(model.distance, model.distance)).sum()
    assert both == pytest.approx((d[:, 0] * d[:, 1]).mean(), abs=5e-3)
    covariance = both - (model.start @ model.distance) ** 2
    assert covariance == pytest.approx(np.cov(d.T)[0, 1], abs=2e-3) and covariance > 0.02  # independent: 0


def straight_walk_cost(reward: str, starts: np.ndarray, steps: int = 100, step: float = 0.04) -> float:
    """The straight team's per-step cost, walked out in continuous distances (no grid) from ``starts``
    ``(episodes, 2)``; each agent ends at its overshoot's residue, as the model's folded steps do."""
    residue = starts % step
    final = np.minimum(residue, step - residue)
    total = 0.0
    for t in range(1, steps + 1):
        d = np.maximum(starts - step * t, final)
        d0, d1 = d[:, 0], d[:, 1]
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
    """On a fine grid the straight team's cost is the continuous walk's from the env's own starts (Monte
    Carlo, s.e. ~0.0007); with independent starts it would be ~0.012 higher."""
    model = RadialModel(reward, cells_per_step=8)
    straight = model.straight_paths()
    walk = straight_walk_cost(reward, env_start_distances())
    assert model.path_cost(straight, straight) == pytest.approx(walk, abs=0.003)


def test_one_cell_per_step_gives_the_audits_numbers(bounds):
    """With one cell per step an agent arrives exactly (no overshoot), the audit's model: under the paper's
    reward every level costs its 0.4577, and under the authors' full information and straight its 0.462
    and 0.578, each within 1% (ours 0.4597, 0.4643, 0.5814). Its memory and memoryless levels (0.526,
    0.567) are below the achievable policies found here (0.554, 0.581)."""
    assert bounds["paper"]["straight"] == pytest.approx(0.4577, rel=1e-2)
    assert bounds["original"]["full"] == pytest.approx(0.462, rel=1e-2)
    assert bounds["original"]["straight"] == pytest.approx(0.578, rel=1e-2)


def test_authors_reward_orders_the_levels(bounds):
    """Under the authors' reward, waiting for the teammate pays: full < memory < straight, and a memoryless
    agent is never worse than walking straight."""
    b = bounds["original"]
    assert b["full"] < b["memory"] - 0.05 < b["straight"] - 0.05
    assert b["memory"] <= b["memoryless"] <= b["straight"] + 1e-12


TINY = RadialModel("original", cells_per_step=1, steps=3, start_mass=(0.0, 0.4, 0.0, 0.6))
# Correlated starts, as the env's: both agents far (cell 3) or both near (cell 1) more often than not.
TINY_CORRELATED = RadialModel(
    "original",
    cells_per_step=1,
    steps=3,
    start_mass=((0, 0, 0, 0), (0, 0.3, 0, 0.1), (0, 0, 0, 0), (0, 0.1, 0, 0.5)),
)


def best_plan_pair(model: RadialModel) -> float:
    """The best team of open-loop plans (one per own start), by trying every pair."""
    occupancies = plan_occupancies(model)
    costs = np.einsum("atic,ij,cd,btjd->ab", occupancies[:, 1:], model.joint, model.cost, occupancies[:, 1:])
    return float(costs.min()) / model.steps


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


@pytest.mark.parametrize("model", [TINY, TINY_CORRELATED], ids=["independent", "correlated"])
def test_full_information_matches_brute_force(model):
    """The joint DP against every pair of move sequences, start pair by start pair."""
    best = 0.0
    for i, j in itertools.product(range(model.n_cells), repeat=2):
        weight = model.joint[i, j]
        if weight == 0:
            continue
        costs = []
        for moves in itertools.product(itertools.product(range(3), repeat=2), repeat=model.steps):
            a, b, total = i, j, 0.0
            for m0, m1 in moves:
                a, b = model.moves[m0, a], model.moves[m1, b]
                total += model.cost[a, b]
            costs.append(total)
        best += weight * min(costs)
    assert model.full_information() == pytest.approx(best / model.steps, abs=1e-12)


def test_memory_level_matches_brute_force():
    """Alternating best responses reach the best pair of open-loop plans found by trying every pair (on
    this grid; in general they are only person-by-person optimal, an achievable upper bound)."""
    bounds = TINY.bounds()
    assert bounds["memory"] == pytest.approx(best_plan_pair(TINY), abs=1e-12)
    assert bounds["full"] < bounds["memory"] < bounds["memoryless"] <= bounds["straight"]


def test_memory_level_is_achievable_with_correlated_starts():
    """With correlated starts the alternation can stop at a person-by-person optimum above the best pair
    of plans (here straight, 0.0192 against 0.0053): the level is an achievable cost, never below the
    best team of its kind nor above walking straight."""
    bounds = TINY_CORRELATED.bounds()
    assert bounds["full"] <= best_plan_pair(TINY_CORRELATED) <= bounds["memory"] <= bounds["straight"]
