"""The authors' observation shift, reproduced as an explicit option of the ``authors-bug`` experiment.

In the authors' ``maddpg/experiments/train.py`` (rosewang2008/rmaddpg), ``obs_n = new_obs_n`` (line 241)
sits inside the loop ``for i, agent in enumerate(trainers)`` that stores each agent's transition (lines
215-241). Agent 0 therefore stores ``(o_t, a_t, r_t, o_{t+1})``, but every later agent stores
``(o_{t+1}, a_t, r_t, o_{t+1})``: its "current" observation is already the next one. Actions, rewards,
next observations and the recurrent states stored at acting time (computed from the true ``o_t`` before
the loop) are unaffected.

This module is never used by the package: only runs whose :class:`~benchmarks.paper.experiments.RunSpec`
has ``authors_bug=True`` get it, and their directories are named ``...-authorsbug``.
"""

import numpy as np

from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.common.buffers import RecurrentSequenceBuffer


class ShiftedObservationBuffer(RecurrentSequenceBuffer):
    """The package's buffer, storing agents ``1..n-1``'s next observation in place of their observation.

    It adds no state, so a buffer saved and loaded through the model's API keeps its contents; call
    :func:`inject_observation_shift` again after loading, since the class is what carries the bug.
    """

    def add(self, obs: np.ndarray, next_obs: np.ndarray, *args, **kwargs) -> None:  # type: ignore[override]
        width = obs.shape[-1] // self.n_agents  # arrival's agents all observe as many values
        shifted = obs.copy()
        shifted[:, width:] = next_obs[:, width:]
        super().add(shifted, next_obs, *args, **kwargs)


def inject_observation_shift(model: RecurrentMADDPG) -> RecurrentMADDPG:
    """Make ``model`` store transitions as the authors' training loop did; returns ``model``.

    The buffer's class is swapped rather than the buffer rebuilt so that a buffer loaded from a checkpoint
    keeps what it holds.
    """
    if type(model.replay_buffer) is not RecurrentSequenceBuffer and not isinstance(
        model.replay_buffer, ShiftedObservationBuffer
    ):
        raise TypeError(f"cannot inject the shift into a {type(model.replay_buffer).__name__}")
    model.replay_buffer.__class__ = ShiftedObservationBuffer
    return model
