"""Paired evaluation for any env: every policy plays the same fixed episodes, and seed-level statistics.

Episode k of every evaluation starts from the env seeded ``EVAL_SEED_OFFSET + k``, so two teams' returns can
be compared episode by episode. The return (the sum of the team reward, what every learner optimises) comes
first; the env's own info metrics come beside it.
"""

from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from sb3_rmaddpg.common.evaluation import evaluate_metrics
from sb3_rmaddpg.experiment import EVAL_SEED_OFFSET

#: ``(n_envs, seed) -> VecEnv``: a study's env for evaluation, env k seeded ``seed + k``.
MakeEnv = Callable[[int, int], VecEnv]


def paired_returns(policy: Any, make_env: MakeEnv, episodes: int) -> np.ndarray:
    """Greedy returns of ``policy`` on the ``episodes`` fixed episodes, one env each, in episode order.

    One episode per env, all of the same length (the studies' tasks truncate at a fixed step), so that
    SB3's ``evaluate_policy`` finishes them together and in env order.

    :raises RuntimeError: if the episodes did not all end at the same step
    """
    metrics = evaluate_metrics(policy, make_env(episodes, EVAL_SEED_OFFSET), episodes, deterministic=True)
    if len(np.unique(metrics["length"])) != 1:
        raise RuntimeError(
            f"paired evaluation needs episodes of one length, got {np.unique(metrics['length'])}"
        )
    return metrics["reward"]


def mean_and_error(values: np.ndarray) -> tuple[float, float]:
    """Mean and standard error (0 for a single value)."""
    values = np.asarray(values, dtype=float)
    error = values.std(ddof=1) / np.sqrt(len(values)) if len(values) > 1 else 0.0
    return float(values.mean()), float(error)


def versus(seed_means: np.ndarray, other: np.ndarray) -> tuple[float, float]:
    """Difference of two learners' seed means of the return, ± the standard error of that difference over
    seeds (independent seeds: the errors add in quadrature)."""
    (a, ea), (b, eb) = mean_and_error(seed_means), mean_and_error(other)
    return a - b, float(np.hypot(ea, eb))
