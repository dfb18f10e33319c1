"""The replay settings: how stored steps are cut into the sequences a batch holds, and where each starts.

One :class:`ReplayConfig` is built (and so checked) where the algorithm takes its arguments, before any env
is made, and handed to the buffer as it is; the buffer, its files and the update read it and check nothing
again.
"""

from dataclasses import dataclass
from typing import Literal

from sb3_rmaddpg.common import validation

#: Recurrent state at a sequence's start: stored with the step, or zeros.
HiddenStateMode = Literal["stored", "zero"]


@dataclass(frozen=True)
class ReplayConfig:
    """What a replayed sequence is: checked on construction, so a config that exists is a valid one.

    :param sequence_length: steps per sampled sequence after burn-in; ``None`` samples whole episodes
        (from their first step, padded to the longest one in the batch)
    :param hidden_state: recurrent state at a sequence's start: ``"stored"`` (the state the networks had
        when the step was collected, as the paper) or ``"zero"``. Whole episodes always start from
        zeros, so states are stored only when ``sequence_length`` is set.
    :param burn_in: leading steps of each sequence that only warm the recurrent state (R2D2)
    """

    sequence_length: int | None = None
    hidden_state: HiddenStateMode = "stored"
    burn_in: int = 0

    def __post_init__(self) -> None:
        # plain ints (not np.int64), so that the settings go into a buffer file's JSON header as they are
        length = validation.integer("sequence_length", self.sequence_length, minimum=1, none_ok=True)
        validation.choice("hidden_state", self.hidden_state, ("stored", "zero"))
        burn_in = validation.integer("burn_in", self.burn_in, minimum=0)
        validation.require(
            not burn_in or length is not None,
            "burn_in",
            burn_in,
            "0 without a sequence_length: whole episodes start from their true (zero) state, so a burn-in "
            "would only drop each episode's first steps from the loss",
        )
        object.__setattr__(self, "sequence_length", length)
        object.__setattr__(self, "burn_in", burn_in)

    @property
    def stores_states(self) -> bool:
        """Whether steps are stored with the networks' recurrent states: whole episodes always start from
        zeros, and ``hidden_state="zero"`` sequences too, so only stored-state sequences need them."""
        return self.sequence_length is not None and self.hidden_state == "stored"
