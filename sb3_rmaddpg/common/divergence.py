"""An update either lands whole and sane, or not at all.

A learning rate far too large does not give a non-finite *loss* at once: the first Adam step moves every
weight by about the learning rate, and only the next forward pass overflows. So a check of the losses
alone lets one update push the weights to 1e30 (and a checkpoint save them) before anything is said.
:class:`UpdateGuard` copies the weights and optimiser state before an update, checks every weight after
it, and on a non-finite or exploding weight (or a ``FloatingPointError`` raised inside the update, say
by a loss check between the critic's and the actors' steps) puts the copy back before raising.
"""

from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import torch as th
from torch import nn

#: Largest absolute value any weight may reach before an update counts as *exploding*. Trained weights of
#: these networks stay of order 1 (Adam moves each by about the learning rate per update), so 1e6 is
#: never reached by a run that learns, and is reached by the first update of a learning rate of 1e6 or
#: more (and within a few hundred of one of 1e4). Set ``divergence_threshold`` to change it.
DIVERGENCE_THRESHOLD = 1e6


class UpdateGuard:
    """Undo an update of ``module`` and its ``optimizers`` that leaves a weight non-finite or above
    ``threshold`` in absolute value.

    :param module: every tensor of its ``state_dict`` is copied and checked (online and target networks)
    :param optimizers: their per-parameter state (Adam's moments) is copied too
    :param threshold: see :data:`DIVERGENCE_THRESHOLD`
    """

    #: What a failed update leaves behind (said with every error).
    undone = (
        "The update was undone: the weights and optimiser state are those from before it, and no "
        "checkpoint holds its result. Lower the learning rate, or check the env's observations and rewards "
        "for NaN/inf."
    )

    def __init__(self, module: nn.Module, optimizers: list[th.optim.Optimizer], threshold: float) -> None:
        self.module, self.optimizers, self.threshold = module, optimizers, threshold

    def _snapshot(self) -> tuple[list[th.Tensor], list[dict[Any, dict[str, Any]]]]:
        weights = [t.detach().clone() for t in self.module.state_dict().values()]
        states = [
            {
                p: {k: v.clone() if isinstance(v, th.Tensor) else v for k, v in s.items()}
                for p, s in o.state.items()
            }
            for o in self.optimizers
        ]
        return weights, states

    def _restore(self, snapshot: tuple[list[th.Tensor], list[dict[Any, dict[str, Any]]]]) -> None:
        weights, states = snapshot
        with th.no_grad():
            for tensor, saved in zip(self.module.state_dict().values(), weights):
                tensor.copy_(saved)
        for optimizer, state in zip(self.optimizers, states):
            optimizer.state = defaultdict(dict, state)

    def diverged(self) -> dict[str, tuple[list[int], float]]:
        """Weights past the threshold: name -> (indices along the leading member axis, largest magnitude)."""
        tensors = self.module.state_dict()
        largest = th.stack([t.detach().abs().max() for t in tensors.values() if t.numel()])
        if bool((largest <= self.threshold).all()):  # one sync in the usual case; NaN fails the test
            return {}
        bad = {}
        for name, tensor in tensors.items():
            ok = tensor.detach().abs() <= self.threshold
            if not bool(ok.all()):
                members = (~ok).flatten(1).any(1) if tensor.dim() > 1 else ~ok
                bad[name] = (
                    th.nonzero(members).flatten().tolist(),
                    float(tensor.detach().abs().nan_to_num(th.inf).max()),
                )
        return bad

    @contextmanager
    def update(
        self, label: str, describe: Callable[[dict[str, tuple[list[int], float]]], str]
    ) -> Iterator[None]:
        """Run one update; on divergence restore the weights from before it and raise a FloatingPointError.

        :param label: the update, for the error (``"Update 12"``)
        :param describe: ``describe(diverged)`` -> the networks and agents whose weights went too far
        """
        snapshot = self._snapshot()
        try:
            yield
        except FloatingPointError as error:
            self._restore(snapshot)
            raise FloatingPointError(f"{error} {self.undone}") from error
        bad = self.diverged()
        if bad:
            self._restore(snapshot)
            worst = max(bad, key=lambda name: bad[name][1])
            raise FloatingPointError(
                f"{label} would have made {describe(bad)} non-finite or larger than divergence_threshold="
                f"{self.threshold:g} in absolute value (largest |w| {bad[worst][1]:.3g}, in {worst}). "
                f"{self.undone}"
            )
