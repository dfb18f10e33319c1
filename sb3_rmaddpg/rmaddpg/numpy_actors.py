"""The actors' forward pass for one step, in NumPy on views of the torch weights: the acting hot path on CPU.

Acting is one tiny forward per env step (3 agents, 64-64 nets, one env: a few thousand multiply-adds). torch
spends many times longer dispatching its small ops (indexing, three batched matmuls, activations,
concatenations, ``no_grad``) than NumPy takes for the same arithmetic, the largest part of a rollout step's
overhead when profiled. So on CPU the rollout loop and ``predict`` run the actors here.

The arrays are views of the parameters' own storage (``Parameter.detach().numpy()`` shares memory), so an
optimiser step, a soft update or ``load_state_dict`` writes into them and nothing is ever synchronised. The
views are rebuilt when a parameter's storage moves (a deep copy, a parameter replaced). The arithmetic is
:class:`~sb3_rmaddpg.common.networks.GroupNet`'s (ReLU/Tanh layers, the LSTM cell with torch's gate order
``i, f, g, o``, the GRU cell with ``r, z, n``); only the logits are computed here, and the codecs turn them
into actions on either path. ``tests/test_predict.py`` and ``tests/test_numpy_actors.py`` check both paths
agree.
"""

from typing import Any

import numpy as np
import torch as th
from torch import nn

from sb3_rmaddpg.common.layout import AgentLayout
from sb3_rmaddpg.common.networks import GroupGRU, GroupLinear, GroupLSTM, GroupNet
from sb3_rmaddpg.common.type_aliases import RNNState


def _sigmoid(x: np.ndarray) -> np.ndarray:
    """The logistic function as ``(1 + tanh(x / 2)) / 2``: equal to ``1 / (1 + exp(-x))``, but no
    ``exp`` to overflow (and warn) on a large negative gate pre-activation."""
    return 0.5 + 0.5 * np.tanh(0.5 * x)


#: Activations with a NumPy twin; a policy with another one acts in torch.
ACTIVATIONS = {nn.ReLU: lambda x: np.maximum(x, 0.0, out=x), nn.Tanh: np.tanh, nn.Sigmoid: _sigmoid}

Arrays = tuple[np.ndarray, ...]


def _lstm_step(
    x: np.ndarray, state: Arrays, weight: np.ndarray, bias: np.ndarray, weight_hh: np.ndarray
) -> Arrays:
    """:meth:`GroupLSTM.step`, keeping the new ``(h, c)``."""
    i, f, g, o = np.split(x @ weight + bias + state[0] @ weight_hh, 4, axis=-1)
    c = _sigmoid(f) * state[1] + _sigmoid(i) * np.tanh(g)
    return _sigmoid(o) * np.tanh(c), c


def _gru_step(
    x: np.ndarray,
    state: Arrays,
    weight: np.ndarray,
    bias: np.ndarray,
    weight_hh: np.ndarray,
    hidden_bias: np.ndarray,
) -> Arrays:
    """:meth:`GroupGRU.step`, keeping the new ``(h,)``."""
    h = state[0]
    (x_r, x_z, x_n), (h_r, h_z, h_n) = (np.split(a, 3, axis=-1) for a in (x @ weight + bias, h @ weight_hh))
    r, z = _sigmoid(x_r + h_r), _sigmoid(x_z + h_z)
    n = np.tanh(x_n + r * (h_n + hidden_bias))
    return (n + z * (h - n),)


#: The NumPy step of each recurrent cell, and which of its parameters it takes (after the input projection's).
CELLS = {GroupLSTM: (_lstm_step, ("weight_hh",)), GroupGRU: (_gru_step, ("weight_hh", "hidden_bias"))}


class NumpyActors:
    """Every group's actor as NumPy arrays, for :meth:`RMADDPGPolicy.act` on CPU (the step
    :meth:`~sb3_rmaddpg.common.policies.MultiAgentRecurrentPolicy.act` promises, at NumPy's cost).

    :param actors: the policy's ``actors`` (one :class:`GroupNet` per group of ``layout``)
    :param layout: the policy's groups and where each agent's observation sits
    """

    def __init__(self, actors: nn.ModuleList, layout: AgentLayout) -> None:
        self.actors, self.groups = actors, layout.groups
        self.obs_index = [layout.obs_columns(g) for g in range(len(layout.groups))]
        self.params = list(actors.parameters())
        self._ptrs: tuple[int, ...] | None = None
        self._layers: list[list[tuple[str, Any]]] = []

    @staticmethod
    def supports(actors: nn.ModuleList) -> bool:
        """Whether every layer has a NumPy twin (else the policy's actors run in torch)."""
        return all(
            isinstance(m, (GroupNet, GroupLinear, nn.Sequential)) or type(m) in (*ACTIVATIONS, *CELLS)
            for actor in actors
            for m in actor.modules()
        )

    def __getstate__(self) -> dict[str, Any]:
        """Copies and pickles rebuild the views from their own parameters."""
        return {**self.__dict__, "_ptrs": None, "_layers": []}

    def _views(self) -> list[list[tuple[str, Any]]]:
        ptrs = tuple(p.data_ptr() for p in self.params)
        if ptrs != self._ptrs:
            self._layers = [self._describe(actor) for actor in self.actors]
            self._ptrs = ptrs
        return self._layers

    @staticmethod
    def _describe(actor: GroupNet) -> list[tuple[str, Any]]:
        def arrays(*tensors: th.Tensor) -> tuple[np.ndarray, ...]:
            return tuple(t.detach().numpy() for t in tensors)

        layers: list[tuple[str, Any]] = []
        for module in [*actor.body, *([actor.rnn] if actor.rnn is not None else []), actor.head]:
            if isinstance(module, GroupLinear):
                layers.append(("linear", arrays(module.weight, module.bias)))
            elif type(module) in CELLS:
                step, names = CELLS[type(module)]
                proj = module.input_proj
                weights = arrays(proj.weight, proj.bias, *(getattr(module, name) for name in names))
                layers.append(("cell", (step, weights)))
            else:
                layers.append(("activation", ACTIVATIONS[type(module)]))
        return layers

    def logits(self, obs: np.ndarray, state: Arrays) -> tuple[list[np.ndarray], Arrays]:
        """``obs`` ``(n_envs, obs_dim)`` -> per group ``(members, n_envs, logits_dim)``, and the next state,
        each part ``(n_agents, n_envs, hidden)`` (given in agent order, returned in agent order)."""
        state = tuple(part.copy() for part in state)
        out = []
        for layers, cols, agents in zip(self._views(), self.obs_index, self.groups):
            x = obs[:, cols].transpose(1, 0, 2)  # (members, n_envs, obs_dim)
            for kind, params in layers:
                if kind == "linear":
                    x = x @ params[0] + params[1]
                elif kind == "activation":
                    x = params(x)
                else:
                    step, weights = params
                    new = step(x, tuple(part[agents] for part in state), *weights)
                    for part, value in zip(state, new):
                        part[agents] = value
                    x = new[0]
            out.append(x)
        return out, state


def as_arrays(state: RNNState) -> Arrays:
    """A torch state on CPU as arrays, without a copy."""
    return tuple(part.numpy() for part in state)
