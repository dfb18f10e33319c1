"""Per-agent MLP and LSTM blocks whose weights are stacked over the agents of a group.

A group of ``n_members`` agents with equal spaces runs as one batched forward: every weight has a
leading member axis and inputs are shaped ``(n_members, batch, ...)``. A group whose parameters are
shared has ``n_members=1`` and broadcasts over any number of agents, so sharing is a shape, not a
code path.
"""

import math

import torch as th
from torch import nn

from sb3_rmaddpg.common.type_aliases import LSTMState


class GroupLinear(nn.Module):
    """``n_members`` independent linear layers applied with one (broadcasting) matmul."""

    def __init__(self, n_members: int, in_features: int, out_features: int) -> None:
        super().__init__()
        bound = 1.0 / math.sqrt(in_features)  # nn.Linear's default initialisation
        self.weight = nn.Parameter(th.empty(n_members, in_features, out_features).uniform_(-bound, bound))
        self.bias = nn.Parameter(th.empty(n_members, 1, out_features).uniform_(-bound, bound))

    def forward(self, x: th.Tensor) -> th.Tensor:
        """``x``: ``(members, batch, in)`` -> ``(members, batch, out)``; a shared layer broadcasts."""
        return th.baddbmm(self.bias, x, self.weight.expand(len(x), -1, -1))  # fused bias add


class GroupLSTM(nn.Module):
    """A single-layer LSTM per member; the input projection of all steps is one matmul."""

    def __init__(self, n_members: int, input_size: int, hidden_size: int) -> None:
        super().__init__()
        self.hidden_size = hidden_size
        self.input_proj = GroupLinear(n_members, input_size, 4 * hidden_size)
        bound = 1.0 / math.sqrt(hidden_size)
        self.weight_hh = nn.Parameter(
            th.empty(n_members, hidden_size, 4 * hidden_size).uniform_(-bound, bound)
        )

    def forward(self, x: th.Tensor, state: LSTMState) -> LSTMState:
        """Unroll over time. ``x``: ``(members, batch, time, in)``; state: ``(members, batch, hidden)``.

        :return: ``(h, c)`` after every step, each ``(members, batch, time, hidden)``; ``h`` is the output.
        """
        members, batch, steps, _ = x.shape
        gates_x = self.input_proj(x.reshape(members, batch * steps, -1)).reshape(members, batch, steps, -1)
        h, c = state
        weight_hh = self.weight_hh.expand(members, -1, -1)
        hs, cs = [], []
        # unbind, not gates_x[:, :, t]: a slice's backward allocates the whole tensor at every step
        for gates_t in gates_x.unbind(dim=2):
            i, f, g, o = th.baddbmm(gates_t, h, weight_hh).chunk(4, dim=-1)
            c = th.sigmoid(f) * c + th.sigmoid(i) * th.tanh(g)
            h = th.sigmoid(o) * th.tanh(c)
            hs.append(h)
            cs.append(c)
        return th.stack(hs, dim=2), th.stack(cs, dim=2)


class GroupNet(nn.Module):
    """Fully connected ReLU layers, then an LSTM (or one more ReLU layer of the same width), then linear.

    With ``net_arch=[64]`` and ``hidden_size=64`` the recurrent net is the paper's fc64-LSTM64-linear
    and the non-recurrent one its MLP baseline 64-64-linear: the two differ only in the middle layer.
    """

    def __init__(
        self,
        n_members: int,
        input_dim: int,
        output_dim: int,
        net_arch: list[int],
        hidden_size: int,
        recurrent: bool,
        activation_fn: type[nn.Module] = nn.ReLU,
    ) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        last = input_dim
        for width in net_arch:
            layers += [GroupLinear(n_members, last, width), activation_fn()]
            last = width
        if not recurrent:
            layers += [GroupLinear(n_members, last, hidden_size), activation_fn()]
        self.body = nn.Sequential(*layers)
        self.lstm = GroupLSTM(n_members, last, hidden_size) if recurrent else None
        self.head = GroupLinear(n_members, hidden_size, output_dim)

    @property
    def state_size(self) -> int:
        """Width of the recurrent state (0 when the net has no LSTM)."""
        return self.lstm.hidden_size if self.lstm is not None else 0

    def unroll(self, x: th.Tensor, state: LSTMState) -> tuple[th.Tensor, LSTMState]:
        """``x``: ``(members, batch, time, in)`` -> ``(members, batch, time, out)`` and the state after every
        step, each ``(members, batch, time, hidden)`` (zero-width when the net has no LSTM)."""
        members, batch, steps, _ = x.shape
        features = self.body(x.reshape(members, batch * steps, -1))
        if self.lstm is None:
            empty = features.new_zeros(members, batch, steps, 0)
            states: LSTMState = (empty, empty)
        else:
            states = self.lstm(features.reshape(members, batch, steps, -1), state)
            features = states[0].reshape(members, batch * steps, -1)
        return self.head(features).reshape(members, batch, steps, -1), states

    def forward(self, x: th.Tensor, state: LSTMState) -> tuple[th.Tensor, LSTMState]:
        """``x``: ``(members, batch, time, in)`` -> ``(members, batch, time, out)`` and the final state."""
        out, (h, c) = self.unroll(x, state)
        return out, (h[:, :, -1], c[:, :, -1])


def clip_grad_norm_per_member(module: nn.Module, max_norm: float) -> None:
    """Clip each member's gradient norm separately, as if every agent had its own network.

    Every parameter of a :class:`GroupNet` has a leading member axis, so one agent's large gradient
    never shrinks another's step (what a single ``clip_grad_norm_`` over stacked weights would do).
    """
    grads = [p.grad for p in module.parameters() if p.grad is not None]
    if not grads:
        return
    norms = th.stack([g.flatten(1).pow(2).sum(1) for g in grads]).sum(0).sqrt()
    scale = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(scale.view(-1, *([1] * (g.dim() - 1))))
