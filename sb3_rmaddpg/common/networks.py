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

#: Bytes of one member's gates per chunk of the row-wise LSTM ops on CPU: about a core's L2 cache, where a
#: whole batch (25,600 rows of 4 x 64 gates at 256 episodes) streams from memory at every elementwise op.
CHUNK_BYTES = 2**20


def chunks(n: int, rows_per_item: int, hidden: int, device: th.device) -> list[slice]:
    """Slices of ``n`` items (rows, or episodes of ``rows_per_item`` steps) whose gates fill about
    :data:`CHUNK_BYTES`, on CPU; one slice elsewhere, where large kernels are what is fast."""
    if device.type != "cpu":
        return [slice(0, n)]
    size = max(1, CHUNK_BYTES // (16 * hidden * rows_per_item))
    return [slice(start, start + size) for start in range(0, n, size)]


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
    """A single-layer LSTM per member, unrolled by torch's native LSTM kernel (``torch.lstm``: one fused C++
    loop on CPU, cuDNN on a GPU), one call per member; shared parameters fold all members into one batch.

    The weights keep their stacked layout (``input_proj`` is a :class:`GroupLinear` to the four gates
    ``i, f, g, o``, ``weight_hh`` is ``(members, hidden, 4 * hidden)``); the kernel reads per-member views
    of them, so saved models and per-member gradient clipping see the same parameters as ever.
    """

    def __init__(self, n_members: int, input_size: int, hidden_size: int) -> None:
        super().__init__()
        self.hidden_size = hidden_size
        self.input_proj = GroupLinear(n_members, input_size, 4 * hidden_size)
        bound = 1.0 / math.sqrt(hidden_size)
        self.weight_hh = nn.Parameter(
            th.empty(n_members, hidden_size, 4 * hidden_size).uniform_(-bound, bound)
        )

    def _kernel(self, member: int, x: th.Tensor, h: th.Tensor, c: th.Tensor) -> tuple[th.Tensor, ...]:
        """``torch.lstm`` of one member: ``x`` ``(batch, time, in)``, ``h``, ``c`` ``(batch, hidden)``."""
        bias = self.input_proj.bias[member, 0]
        weights = [self.input_proj.weight[member].t(), self.weight_hh[member].t(), bias, th.zeros_like(bias)]
        out, h, c = th.lstm(x, (h.unsqueeze(0), c.unsqueeze(0)), weights, True, 1, 0.0, False, False, True)
        return out, h.squeeze(0), c.squeeze(0)

    def forward(self, x: th.Tensor, state: LSTMState) -> tuple[th.Tensor, LSTMState]:
        """Unroll over time. ``x``: ``(members, batch, time, in)``; state: ``(members, batch, hidden)``.

        :return: the output ``h`` after every step ``(members, batch, time, hidden)`` and the final state.
        """
        members, batch, steps, _ = x.shape
        if len(self.weight_hh) == 1:  # shared parameters: every member is more batch
            out, h, c = self._kernel(
                0, x.reshape(members * batch, steps, -1), *(s.flatten(0, 1) for s in state)
            )
            return out.view(members, batch, steps, -1), (
                h.view(members, batch, -1),
                c.view(members, batch, -1),
            )
        runs = [self._kernel(m, x[m], state[0][m], state[1][m]) for m in range(members)]
        out, h, c = (th.stack(parts) for parts in zip(*runs))
        return out, (h, c)

    def hidden_gates(self, h: th.Tensor, width: int | None = None) -> th.Tensor:
        """``h W_hh`` of states ``(members, ..., hidden)`` -> ``(members, ..., width)``: the gates'
        first ``width`` columns (all four gates by default)."""
        weight = self.weight_hh[..., :width].expand(len(h), -1, -1)
        return th.bmm(h.reshape(len(h), -1, h.shape[-1]), weight).view(*h.shape[:-1], -1)

    def step(self, x: th.Tensor, hidden_gates: th.Tensor, c: th.Tensor) -> th.Tensor:
        """One LSTM step of independent rows: the output ``h`` ``(members, rows, hidden)`` from the input
        ``x`` ``(members, rows, in)``, the state's :meth:`hidden_gates` and cell state ``c``.

        Elementwise torch ops, not the kernel: batched over members, and its backward (the policy loss's)
        costs a fraction of the kernel's for a one-step sequence.
        """
        i, f, g, o = th.add(self.input_proj(x), hidden_gates).chunk(4, dim=-1)
        c = th.sigmoid(f) * c + th.sigmoid(i) * th.tanh(g)
        return th.sigmoid(o) * th.tanh(c)

    @th.no_grad()
    def cell_states(self, x: th.Tensor, outputs: th.Tensor, state: LSTMState) -> th.Tensor:
        """The cell state after every step ``(members, batch, time, hidden)``, without gradient.

        The kernel returns only the last one; the outputs fix every step's gates, so one matmul gives them
        all and only the elementwise ``c_t = f_t * c_{t-1} + i_t * g_t`` is left to loop over.
        The gates are computed a chunk of episodes at a time (:func:`chunks`).
        """
        members, batch, steps, hidden = *x.shape[:3], self.hidden_size
        width = 3 * hidden  # the output gate does not enter c
        weight = self.input_proj.weight[..., :width].expand(members, -1, -1)
        forget, new = (x.new_empty(members, batch, steps, hidden) for _ in range(2))
        for episodes in chunks(batch, steps, hidden, x.device):
            h_before = th.cat([state[0][:, episodes, None], outputs[:, episodes, :-1]], dim=2)
            chunk_gates = self.hidden_gates(h_before, width)
            x_chunk = x[:, episodes].reshape(members, -1, x.shape[-1])
            gates = th.baddbmm(self.input_proj.bias[..., :width], x_chunk, weight)
            gates = gates.view(chunk_gates.shape).add_(chunk_gates)
            gates[..., : 2 * hidden].sigmoid_()
            gates[..., 2 * hidden :].tanh_()
            forget[:, episodes] = gates[..., hidden : 2 * hidden]
            th.mul(gates[..., :hidden], gates[..., 2 * hidden :], out=new[:, episodes])
        cells, c = th.empty_like(new), state[1]
        for t in range(steps):
            c = th.addcmul(new[:, :, t], forget[:, :, t], c, out=cells[:, :, t])
        return cells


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

    def _per_step(self, layers: nn.Module, x: th.Tensor) -> th.Tensor:
        """Time-distributed ``layers``: ``(members, batch, time, in)`` -> ``(members, batch, time, out)``."""
        members, batch, steps, _ = x.shape
        return layers(x.reshape(members, batch * steps, -1)).reshape(members, batch, steps, -1)

    def unroll(self, x: th.Tensor, state: LSTMState) -> tuple[th.Tensor, LSTMState]:
        """``x``: ``(members, batch, time, in)`` -> ``(members, batch, time, out)`` and the state after every
        step, each ``(members, batch, time, hidden)`` (zero-width when the net has no LSTM); the cell
        states carry no gradient."""
        features = self._per_step(self.body, x)
        if self.lstm is None:
            empty = features.new_zeros(*features.shape[:3], 0)
            return self._per_step(self.head, features), (empty, empty)
        outputs, _ = self.lstm(features, state)
        return self._per_step(self.head, outputs), (outputs, self.lstm.cell_states(features, outputs, state))

    def step(self, x: th.Tensor, state: LSTMState) -> th.Tensor:
        """One step of independent rows: ``x`` ``(members, rows, in)`` from ``state`` ``(members, rows,
        hidden)`` -> ``(members, rows, out)``; the new state is not kept."""
        lstm = self.lstm
        if lstm is None:
            return self.head(self.body(x))
        parts = [
            self.head(
                lstm.step(self.body(x[:, rows]), lstm.hidden_gates(state[0][:, rows]), state[1][:, rows])
            )
            for rows in chunks(x.shape[1], 1, lstm.hidden_size, x.device)
        ]
        return th.cat(parts, dim=1)

    @th.no_grad()
    def branch(self, x: th.Tensor, x_next: th.Tensor, state: LSTMState) -> th.Tensor:
        """Unroll over ``x`` ``(members, batch, time, in)`` and take ``x_next[:, :, t]`` one step from the
        state after step ``t``: ``(members, batch, time, out)``, without gradient.

        :meth:`unroll` then :meth:`step` compute the same; this runs a chunk of episodes at a time.
        """
        if self.lstm is None:
            return self._per_step(self.head, self._per_step(self.body, x_next))
        features = self._per_step(self.body, x)
        outputs, _ = self.lstm(features, state)
        cells = self.lstm.cell_states(features, outputs, state)
        members, batch, steps, _ = x.shape
        out = x.new_empty(members, batch, steps, self.head.weight.shape[-1])

        def rows(t: th.Tensor, episodes: slice) -> th.Tensor:
            return t[:, episodes].reshape(members, -1, t.shape[-1])

        for episodes in chunks(batch, steps, self.lstm.hidden_size, x.device):
            h = self.lstm.step(
                self.body(rows(x_next, episodes)),
                self.lstm.hidden_gates(rows(outputs, episodes)),
                rows(cells, episodes),
            )
            out[:, episodes] = self.head(h).view(members, -1, steps, out.shape[-1])
        return out

    def forward(self, x: th.Tensor, state: LSTMState) -> tuple[th.Tensor, LSTMState]:
        """``x``: ``(members, batch, time, in)`` -> ``(members, batch, time, out)`` and the final state."""
        features = self._per_step(self.body, x)
        if self.lstm is not None:
            features, state = self.lstm(features, state)
        return self._per_step(self.head, features), state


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
