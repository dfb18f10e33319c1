"""Reference teams for the arrival task, with SB3's recurrent ``predict`` signature so that
:func:`~sb3_rmaddpg.common.evaluation.evaluate_metrics` measures them exactly as a trained model.

A learner's numbers mean little alone: the random team is what any learning must beat, and the scripted
one what the paper's reward asks for without memory or messages.
"""

from typing import Any

import numpy as np


class RandomTeam:
    """Uniformly random actions (moves and messages), the baseline to beat."""

    def __init__(self, action_space: Any, seed: int) -> None:
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(
        self, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, None]:
        return np.stack([self.action_space.sample() for _ in range(len(observation))]), None


class StraightToGoal:
    """A scripted team: every agent steps along its larger gap to the goal and never communicates.

    Under the paper's reward this is optimal up to the jitter at the goal (the team cost is
    ``2 max(d_0, d_1)``, which no waiting lowers) and needs neither memory nor messages: a learner that
    matches it has learned all that reward asks for, whatever it observes. Under the original reward the
    nearer agent should wait, which this team does not.
    """

    def predict(
        self, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, None]:
        gap = observation[..., 2:4] - observation[..., 0:2]  # goal minus own position
        axis = np.abs(gap).argmax(axis=-1)
        forward = np.take_along_axis(gap, axis[..., None], axis=-1)[..., 0] > 0
        physical = np.where(axis == 0, np.where(forward, 1, 2), np.where(forward, 3, 4))
        return np.stack([physical, np.zeros_like(physical)], axis=-1), None
