"""The paper's hyperparameters (Wang, Everett, How 2019, Section 5.1, and the authors' code), in one place.

:class:`~sb3_rmaddpg.rmaddpg.rmaddpg.RecurrentMADDPG`'s defaults are these values; the zoo's ``paper`` arm
(:mod:`sb3_rmaddpg.zoo.compare_defaults`), the demo and the benchmarks read them from here. The paper counts
in episodes of the arrival task's 100 steps: batches of 256 whole episodes, training from 256 stored
episodes, one update per episode.
"""

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

#: Steps of an arrival episode, the unit of the paper's counts.
EPISODE_STEPS = 100

#: ``RecurrentMADDPG``'s arguments as the paper sets them (read only).
PAPER_HYPERPARAMS: Mapping[str, Any] = MappingProxyType(
    {
        "learning_rate": 0.01,  # Adam, actors and critics
        "tau": 0.01,
        "batch_size": 256,  # whole episodes
        "learning_starts": 256 * EPISODE_STEPS,  # 256 stored episodes
        "gamma": 0.95,
        "train_freq": EPISODE_STEPS,  # steps of each env between updates: one per episode
        "gradient_steps": 1,
        "buffer_size": 1_000_000,
    }
)
