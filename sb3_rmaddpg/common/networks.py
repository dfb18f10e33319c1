"""Per-agent MLP and recurrent (LSTM or GRU) blocks whose weights are stacked over the agents of a group.

A group of ``n_members`` agents with equal spaces runs as one batched forward: every weight has a
leading member axis and inputs are shaped ``(n_members, batch, ...)``. A group whose parameters are
shared has ``n_members=1`` and broadcasts over any number of agents, so sharing is a shape, not a
code path.
"""

import math
from typing import ClassVar

import torch as th
from torch import nn

from sb3_rmaddpg.common import validation
from sb3_rmaddpg.common.type_aliases import RNNState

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


class GroupRNN(nn.Module):
    """A single-layer recurrent cell per member, unrolled by torch's native kernel (cuDNN on a GPU; on CPU
    oneDNN's fused LSTM, and for the GRU ATen's C++ loop over steps), one call per member; shared parameters
    fold all members into one batch.

    The weights stay stacked (``input_proj`` is a :class:`GroupLinear` to the gates,
    ``weight_hh`` is ``(members, hidden, n_gates * hidden)``); the kernel reads per-member views of them, so
    saved models and per-member gradient clipping see one stacked parameter per weight. A subclass gives the
    gates, the parts of the state, the kernel call and the elementwise one-step pass.
    """

    #: Gates per hidden unit: ``input_proj`` and ``weight_hh`` are ``n_gates * hidden_size`` wide.
    n_gates: ClassVar[int]
    #: Names of the state's parts, in the order the state tuple holds them.
    state_parts: ClassVar[tuple[str, ...]]

    def __init__(self, n_members: int, input_size: int, hidden_size: int) -> None:
        super().__init__()
        self.hidden_size = hidden_size
        self.input_proj = GroupLinear(n_members, input_size, self.n_gates * hidden_size)
        bound = 1.0 / math.sqrt(hidden_size)
        self.weight_hh = nn.Parameter(
            th.empty(n_members, hidden_size, self.n_gates * hidden_size).uniform_(-bound, bound)
        )

    def _kernel(self, member: int, x: th.Tensor, state: RNNState) -> tuple[th.Tensor, ...]:
        """The native kernel of one member: ``x`` ``(batch, time, in)``, state parts ``(batch, hidden)`` ->
        the output ``(batch, time, hidden)`` and the final state's parts."""
        raise NotImplementedError

    # A compiled update (compile_update) runs the native kernel as it is: inductor would unroll it step by
    # step into the graph, and an update with it inside did not finish compiling in 15 minutes.
    @th.compiler.disable
    def forward(self, x: th.Tensor, state: RNNState) -> tuple[th.Tensor, RNNState]:
        """Unroll over time. ``x``: ``(members, batch, time, in)``; state parts: ``(members, batch, hidden)``.

        :return: the output ``h`` after every step ``(members, batch, time, hidden)`` and the final state.
        """
        members, batch, steps, _ = x.shape
        if len(self.weight_hh) == 1:  # shared parameters: every member is more batch
            out, *final = self._kernel(
                0, x.reshape(members * batch, steps, -1), tuple(s.flatten(0, 1) for s in state)
            )
            return out.view(members, batch, steps, -1), tuple(s.view(members, batch, -1) for s in final)
        runs = [self._kernel(m, x[m], tuple(s[m] for s in state)) for m in range(members)]
        out, *final = (th.stack(parts) for parts in zip(*runs))
        return out, tuple(final)

    def hidden_gates(self, h: th.Tensor, width: int | None = None) -> th.Tensor:
        """``h W_hh`` of states ``(members, ..., hidden)`` -> ``(members, ..., width)``: the gates'
        first ``width`` columns (all gates by default)."""
        weight = self.weight_hh[..., :width].expand(len(h), -1, -1)
        return th.bmm(h.reshape(len(h), -1, h.shape[-1]), weight).view(*h.shape[:-1], -1)

    def step(self, x: th.Tensor, state: RNNState) -> th.Tensor:
        """One step of independent rows: the output ``h`` ``(members, rows, hidden)`` from the input ``x``
        ``(members, rows, in)`` and the state's parts ``(members, rows, hidden)``.

        Elementwise torch ops, not the kernel: batched over members, and its backward (the policy loss's)
        costs a fraction of the kernel's for a one-step sequence.
        """
        raise NotImplementedError

    def states(self, x: th.Tensor, outputs: th.Tensor, state: RNNState) -> RNNState:
        """The state after every step, each part ``(members, batch, time, hidden)``, from the unroll's input
        ``x``, its ``outputs`` and its start ``state``; only ``outputs`` carries a gradient."""
        raise NotImplementedError


class GroupLSTM(GroupRNN):
    """LSTM cells (``torch.lstm``), torch's gate order ``i, f, g, o``; the state is ``(h, c)``.

    One bias per gate: ``torch.lstm``'s two biases only ever enter summed, so the hidden one is zero.
    """

    n_gates = 4
    state_parts = ("h", "c")

    def _kernel(self, member: int, x: th.Tensor, state: RNNState) -> tuple[th.Tensor, ...]:
        bias = self.input_proj.bias[member, 0]
        weights = [self.input_proj.weight[member].t(), self.weight_hh[member].t(), bias, th.zeros_like(bias)]
        h, c = (s.unsqueeze(0) for s in state)
        # train: cuDNN keeps what its backward needs only in training mode; on CPU it changes nothing
        out, h, c = th.lstm(x, (h, c), weights, True, 1, 0.0, th.is_grad_enabled(), False, True)
        return out, h.squeeze(0), c.squeeze(0)

    def step(self, x: th.Tensor, state: RNNState) -> th.Tensor:
        i, f, g, o = th.add(self.input_proj(x), self.hidden_gates(state[0])).chunk(4, dim=-1)
        c = th.sigmoid(f) * state[1] + th.sigmoid(i) * th.tanh(g)
        return th.sigmoid(o) * th.tanh(c)

    def states(self, x: th.Tensor, outputs: th.Tensor, state: RNNState) -> RNNState:
        return outputs, self.cell_states(x, outputs, state)

    @th.compiler.disable  # as the kernel: its loop over time would be unrolled into a compiled graph
    @th.no_grad()
    def cell_states(self, x: th.Tensor, outputs: th.Tensor, state: RNNState) -> th.Tensor:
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


class GroupGRU(GroupRNN):
    """GRU cells (``torch.gru``, cuDNN on a GPU), torch's gate order ``r, z, n``; the state is ``(h,)``:
    ``h_t = (1 - z) * n + z * h_{t-1}`` with ``n = tanh(x W_n + b_n + r * (h_{t-1} W_hn + b_hn))``.

    The reset gate scales the hidden part of ``n`` with its bias, so ``b_hn`` (``hidden_bias``) is a
    parameter of its own; the hidden biases of ``r`` and ``z`` would only add to the input ones, so there
    are none. The outputs are the states, so the state after every step costs nothing.
    """

    n_gates = 3
    state_parts = ("h",)

    def __init__(self, n_members: int, input_size: int, hidden_size: int) -> None:
        super().__init__(n_members, input_size, hidden_size)
        bound = 1.0 / math.sqrt(hidden_size)
        self.hidden_bias = nn.Parameter(th.empty(n_members, 1, hidden_size).uniform_(-bound, bound))

    def _kernel(self, member: int, x: th.Tensor, state: RNNState) -> tuple[th.Tensor, ...]:
        hidden_bias = self.hidden_bias[member, 0]
        bias_hh = th.cat([hidden_bias.new_zeros(2 * self.hidden_size), hidden_bias])
        weights = [
            self.input_proj.weight[member].t(),
            self.weight_hh[member].t(),
            self.input_proj.bias[member, 0],
            bias_hh,
        ]
        # train: cuDNN keeps what its backward needs only in training mode; on CPU it changes nothing
        out, h = th.gru(x, state[0].unsqueeze(0), weights, True, 1, 0.0, th.is_grad_enabled(), False, True)
        return out, h.squeeze(0)

    def step(self, x: th.Tensor, state: RNNState) -> th.Tensor:
        h, width = state[0], 2 * self.hidden_size
        input_gates, hidden_gates = self.input_proj(x), self.hidden_gates(h)
        r, z = th.sigmoid(input_gates[..., :width] + hidden_gates[..., :width]).chunk(2, dim=-1)
        n = th.tanh(input_gates[..., width:] + r * (hidden_gates[..., width:] + self.hidden_bias))
        return th.lerp(n, h, z)  # (1 - z) * n + z * h

    def states(self, x: th.Tensor, outputs: th.Tensor, state: RNNState) -> RNNState:
        return (outputs,)


#: The recurrent cells by ``rnn_type``.
RNN_CELLS: dict[str, type[GroupRNN]] = {"lstm": GroupLSTM, "gru": GroupGRU}


class GroupNet(nn.Module):
    """Fully connected ReLU layers, then an LSTM or a GRU (or one more ReLU layer of the same width), then
    linear.

    With ``net_arch=[64]`` and ``hidden_size=64`` the recurrent net is the paper's fc64-LSTM64-linear
    and the non-recurrent one its MLP baseline 64-64-linear: the two differ only in the middle layer.
    The cell is the attribute named by ``rnn_type`` (``lstm`` or ``gru``), so an LSTM's parameters keep
    their ``lstm.`` names whatever other cells exist, and saved LSTM models load. A net without recurrence
    still carries zero-width states with ``rnn_type``'s parts, so a policy's actors and critics have states
    of one shape.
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
        rnn_type: str = "lstm",
    ) -> None:
        super().__init__()
        self.rnn_type = validation.choice("rnn_type", rnn_type, tuple(RNN_CELLS))
        layers: list[nn.Module] = []
        last = input_dim
        for width in net_arch:
            layers += [GroupLinear(n_members, last, width), activation_fn()]
            last = width
        if not recurrent:
            layers += [GroupLinear(n_members, last, hidden_size), activation_fn()]
        self.body = nn.Sequential(*layers)
        setattr(self, rnn_type, RNN_CELLS[rnn_type](n_members, last, hidden_size) if recurrent else None)
        self.head = GroupLinear(n_members, hidden_size, output_dim)

    @property
    def rnn(self) -> GroupRNN | None:
        """The recurrent cell (None when the net has none)."""
        return getattr(self, self.rnn_type)

    @property
    def state_size(self) -> int:
        """Width of the recurrent state (0 when the net has no recurrent cell)."""
        return self.rnn.hidden_size if self.rnn is not None else 0

    @property
    def state_parts(self) -> tuple[str, ...]:
        """Names of the state's parts: ``("h", "c")`` for an LSTM, ``("h",)`` for a GRU."""
        return RNN_CELLS[self.rnn_type].state_parts

    def _per_step(self, layers: nn.Module, x: th.Tensor) -> th.Tensor:
        """Time-distributed ``layers``: ``(members, batch, time, in)`` -> ``(members, batch, time, out)``."""
        members, batch, steps, _ = x.shape
        return layers(x.reshape(members, batch * steps, -1)).reshape(members, batch, steps, -1)

    def unroll(self, x: th.Tensor, state: RNNState) -> tuple[th.Tensor, RNNState]:
        """``x``: ``(members, batch, time, in)`` -> ``(members, batch, time, out)`` and the state after every
        step, each part ``(members, batch, time, hidden)`` (zero-width when the net has no recurrent cell);
        only ``h`` carries a gradient."""
        features = self._per_step(self.body, x)
        if self.rnn is None:
            empty = features.new_zeros(*features.shape[:3], 0)
            return self._per_step(self.head, features), tuple(empty for _ in self.state_parts)
        outputs, _ = self.rnn(features, state)
        return self._per_step(self.head, outputs), self.rnn.states(features, outputs, state)

    def step(self, x: th.Tensor, state: RNNState) -> th.Tensor:
        """One step of independent rows: ``x`` ``(members, rows, in)`` from ``state`` (parts ``(members,
        rows, hidden)``) -> ``(members, rows, out)``; the new state is not kept."""
        rnn = self.rnn
        if rnn is None:
            return self.head(self.body(x))
        parts = [
            self.head(rnn.step(self.body(x[:, rows]), tuple(s[:, rows] for s in state)))
            for rows in chunks(x.shape[1], 1, rnn.hidden_size, x.device)
        ]
        return th.cat(parts, dim=1)

    @th.no_grad()
    def branch(self, x: th.Tensor, x_next: th.Tensor, state: RNNState) -> th.Tensor:
        """Unroll over ``x`` ``(members, batch, time, in)`` and take ``x_next[:, :, t]`` one step from the
        state after step ``t``: ``(members, batch, time, out)``, without gradient.

        :meth:`unroll` then :meth:`step` compute the same; this runs a chunk of episodes at a time.
        """
        rnn = self.rnn
        if rnn is None:
            return self._per_step(self.head, self._per_step(self.body, x_next))
        features = self._per_step(self.body, x)
        outputs, _ = rnn(features, state)
        after = rnn.states(features, outputs, state)
        members, batch, steps, _ = x.shape
        out = x.new_empty(members, batch, steps, self.head.weight.shape[-1])

        def rows(t: th.Tensor, episodes: slice) -> th.Tensor:
            return t[:, episodes].reshape(members, -1, t.shape[-1])

        for episodes in chunks(batch, steps, rnn.hidden_size, x.device):
            h = rnn.step(self.body(rows(x_next, episodes)), tuple(rows(s, episodes) for s in after))
            out[:, episodes] = self.head(h).view(members, -1, steps, out.shape[-1])
        return out

    def forward(self, x: th.Tensor, state: RNNState) -> tuple[th.Tensor, RNNState]:
        """``x``: ``(members, batch, time, in)`` -> ``(members, batch, time, out)`` and the final state."""
        features = self._per_step(self.body, x)
        if self.rnn is not None:
            features, state = self.rnn(features, state)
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
