"""Reference teams for the arrival task, with SB3's recurrent ``predict`` signature so that
:func:`~sb3_rmaddpg.common.evaluation.evaluate_metrics` measures them exactly as a trained model.

A learner's numbers mean little alone: the random team is what any learning must beat, and the scripted
one (:class:`~sb3_rmaddpg.envs.scripted.StraightToGoal`, re-exported here) what the paper's reward asks for
without memory or messages.
"""

from typing import Any

import numpy as np

from sb3_rmaddpg.envs.scripted import StraightToGoal

__all__ = ["RandomTeam", "StraightToGoal"]


class RandomTeam:
    """Uniformly random actions (moves and messages), the baseline to beat."""

    def __init__(self, action_space: Any, seed: int) -> None:
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(
        self, observation: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, None]:
        return np.stack([self.action_space.sample() for _ in range(len(observation))]), None
