"""Per-episode means of an env's numeric ``info`` values: the paper's measures (team distance, difference of
distances, messages) are per-step terms averaged over each episode, not the return SB3 logs.

:class:`EpisodeMetrics` is the one accumulator behind all of them: the training logs
(:class:`~sb3_rmaddpg.common.off_policy.MultiAgentOffPolicyAlgorithm`'s ``ep_metric_buffer``), evaluation
(:func:`~sb3_rmaddpg.common.evaluation.evaluate_metrics`) and the zoo's evaluation callbacks, so a training
curve and an evaluation of the same episodes give the same numbers.
"""

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from sb3_rmaddpg.common.env_adapter import metric_keys


class EpisodeEnd(NamedTuple):
    """One finished episode of one env."""

    #: index of the env it ran in
    env: int
    #: the per-step mean over the episode of each numeric info value
    means: dict[str, float]
    #: each value at the episode's last step (what a counter such as ``messages_sent`` means)
    last: dict[str, Any]


class EpisodeMetrics:
    """Running sums of the numeric ``info`` values (:func:`~sb3_rmaddpg.common.env_adapter.metric_keys`) of
    ``n_envs`` envs stepped together, handed back as episode means when an episode ends.

    The metrics are the numeric keys of the first info of each :meth:`add`; an env whose info lacks one
    adds NaN, so a mean never silently skips a step. A step whose keys differ from those tracked restarts
    every sum (an env that changes its metrics mid-run starts counting afresh).
    """

    def __init__(self, n_envs: int) -> None:
        self.n_envs = n_envs
        self._sums: dict[str, np.ndarray] = {}
        self._steps = np.zeros(n_envs)

    def add(
        self, infos: Sequence[dict[str, Any]], dones: Sequence[bool], envs: Sequence[int] | None = None
    ) -> list[EpisodeEnd]:
        """Add one step of the envs ``envs`` (default: all, ``infos[k]`` being env ``k``'s).

        :param infos: the step's infos, one per env of ``envs``
        :param dones: whether that step ended each env's episode
        :param envs: the env indices ``infos`` belong to, for callers that see one env at a time (SB3's
            ``evaluate_policy`` callback)
        :return: the episodes this step ended, in the order of ``infos``
        """
        keys = metric_keys(infos[0])
        if not keys and not self._sums:  # the env reports no metrics (most steps of most envs)
            return []
        if set(keys) != set(self._sums):
            self._sums = {key: np.zeros(self.n_envs) for key in keys}
            self._steps = np.zeros(self.n_envs)
        index = slice(None) if envs is None else np.asarray(envs)
        for key in keys:
            self._sums[key][index] += [info.get(key, np.nan) for info in infos]
        self._steps[index] += 1
        ended = []
        for position in np.flatnonzero(dones):
            env = int(position if envs is None else envs[position])
            means = {key: self._sums[key][env] / self._steps[env] for key in keys}
            ended.append(EpisodeEnd(env, means, {key: infos[position].get(key, np.nan) for key in keys}))
            for key in keys:
                self._sums[key][env] = 0.0
            self._steps[env] = 0
        return ended
