"""The stacked networks: the native LSTM and GRU kernels compute nn.LSTM's and nn.GRU's math for every
member, and gradient clipping treats each member as a network of its own."""

import pytest
import torch as th
from torch import nn

from sb3_rmaddpg.common import networks
from sb3_rmaddpg.common.networks import GroupGRU, GroupLSTM, GroupNet, clip_grad_norm_per_member

MEMBERS, BATCH, STEPS, IN, HIDDEN = 2, 3, 7, 4, 5


@pytest.fixture(params=["one chunk", "chunked"])
def chunking(request, monkeypatch) -> None:
    """The row-wise LSTM ops in one chunk, or in chunks of 2 rows / 1 episode (uneven splits included)."""
    if request.param == "chunked":
        monkeypatch.setattr(networks, "CHUNK_BYTES", 2 * 16 * HIDDEN)  # 2 rows, or 1 episode, a chunk


def reference_lstms(group: GroupLSTM) -> list[nn.LSTM]:
    """One ``nn.LSTM`` per member of ``group``, holding the same weights."""
    lstms = []
    for member in range(len(group.weight_hh)):
        lstm = nn.LSTM(IN, HIDDEN, batch_first=True).double()
        with th.no_grad():
            lstm.weight_ih_l0.copy_(group.input_proj.weight[member].t())
            lstm.weight_hh_l0.copy_(group.weight_hh[member].t())
            lstm.bias_ih_l0.copy_(group.input_proj.bias[member, 0])
            lstm.bias_hh_l0.zero_()
        lstms.append(lstm)
    return lstms


@pytest.mark.parametrize("n_weights", [MEMBERS, 1], ids=["per-member", "shared"])
@pytest.mark.usefixtures("chunking")
def test_group_lstm_is_nn_lstm(n_weights: int) -> None:
    """Outputs, final state, every step's cell state and all gradients equal nn.LSTM's to 1e-6."""
    th.manual_seed(0)
    group = GroupLSTM(n_weights, IN, HIDDEN).double()
    lstms = reference_lstms(group)
    x = th.randn(MEMBERS, BATCH, STEPS, IN, dtype=th.float64, requires_grad=True)
    h0, c0 = (th.randn(MEMBERS, BATCH, HIDDEN, dtype=th.float64, requires_grad=True) for _ in range(2))
    weights = th.randn(MEMBERS, BATCH, STEPS, HIDDEN, dtype=th.float64)  # a loss that reads every output

    out, (h, c) = group(x, (h0, c0))
    (out * weights).sum().add(h.pow(2).sum() + c.pow(3).sum()).backward()
    expected, cells = [], []
    ref_x, ref_h0, ref_c0 = (t.detach().clone().requires_grad_() for t in (x, h0, c0))
    ref_loss = th.zeros((), dtype=th.float64)
    for member in range(MEMBERS):
        lstm = lstms[member % n_weights]
        ref_out, (ref_h, ref_c) = lstm(ref_x[member], (ref_h0[member][None], ref_c0[member][None]))
        ref_loss = ref_loss + (ref_out * weights[member]).sum() + ref_h.pow(2).sum() + ref_c.pow(3).sum()
        expected.append(ref_out)
        cell, state = [], (ref_h0[member][None], ref_c0[member][None])
        for t in range(STEPS):  # nn.LSTM returns only the last cell state: step it to get every one
            _, state = lstm(ref_x[member][:, t : t + 1], state)
            cell.append(state[1][0])
        cells.append(th.stack(cell, dim=1))
    ref_loss.backward()

    close = {"atol": 1e-6, "rtol": 0.0}
    th.testing.assert_close(out, th.stack(expected), **close)
    th.testing.assert_close(c, th.stack(cells)[:, :, -1], **close)
    th.testing.assert_close(group.cell_states(x, out, (h0, c0)), th.stack(cells).detach(), **close)
    for ours, theirs in ((x, ref_x), (h0, ref_h0), (c0, ref_c0)):
        th.testing.assert_close(ours.grad, theirs.grad, **close)
    grad_ih = th.stack([lstm.weight_ih_l0.grad.t() for lstm in lstms])
    grad_hh = th.stack([lstm.weight_hh_l0.grad.t() for lstm in lstms])
    grad_bias = th.stack([lstm.bias_ih_l0.grad[None] for lstm in lstms])
    th.testing.assert_close(group.input_proj.weight.grad, grad_ih, **close)
    th.testing.assert_close(group.weight_hh.grad, grad_hh, **close)
    th.testing.assert_close(group.input_proj.bias.grad, grad_bias, **close)
    for lstm in lstms:  # our single bias is nn.LSTM's two biases summed: they get one gradient
        th.testing.assert_close(lstm.bias_hh_l0.grad, lstm.bias_ih_l0.grad)


def reference_grus(group: GroupGRU) -> list[nn.GRU]:
    """One ``nn.GRU`` per member of ``group``, holding the same weights (the r and z hidden biases zero)."""
    grus = []
    for member in range(len(group.weight_hh)):
        gru = nn.GRU(IN, HIDDEN, batch_first=True).double()
        with th.no_grad():
            gru.weight_ih_l0.copy_(group.input_proj.weight[member].t())
            gru.weight_hh_l0.copy_(group.weight_hh[member].t())
            gru.bias_ih_l0.copy_(group.input_proj.bias[member, 0])
            gru.bias_hh_l0.zero_()
            gru.bias_hh_l0[2 * HIDDEN :] = group.hidden_bias[member, 0]
        grus.append(gru)
    return grus


@pytest.mark.parametrize("n_weights", [MEMBERS, 1], ids=["per-member", "shared"])
def test_group_gru_is_nn_gru(n_weights: int) -> None:
    """Outputs, final state and all gradients equal nn.GRU's to 1e-6; the state is h alone."""
    th.manual_seed(0)
    group = GroupGRU(n_weights, IN, HIDDEN).double()
    grus = reference_grus(group)
    x = th.randn(MEMBERS, BATCH, STEPS, IN, dtype=th.float64, requires_grad=True)
    h0 = th.randn(MEMBERS, BATCH, HIDDEN, dtype=th.float64, requires_grad=True)
    weights = th.randn(MEMBERS, BATCH, STEPS, HIDDEN, dtype=th.float64)  # a loss that reads every output

    out, final = group(x, (h0,))
    assert len(final) == 1
    (out * weights).sum().add(final[0].pow(3).sum()).backward()
    ref_x, ref_h0 = (t.detach().clone().requires_grad_() for t in (x, h0))
    expected, ref_loss = [], th.zeros((), dtype=th.float64)
    for member in range(MEMBERS):
        ref_out, ref_h = grus[member % n_weights](ref_x[member], ref_h0[member][None])
        ref_loss = ref_loss + (ref_out * weights[member]).sum() + ref_h.pow(3).sum()
        expected.append(ref_out)
    ref_loss.backward()

    close = {"atol": 1e-6, "rtol": 0.0}
    th.testing.assert_close(out, th.stack(expected), **close)
    th.testing.assert_close(final[0], out[:, :, -1], **close)
    th.testing.assert_close(group.states(x, out, (h0,))[0], out)
    for ours, theirs in ((x, ref_x), (h0, ref_h0)):
        th.testing.assert_close(ours.grad, theirs.grad, **close)
    grad_ih = th.stack([gru.weight_ih_l0.grad.t() for gru in grus])
    grad_hh = th.stack([gru.weight_hh_l0.grad.t() for gru in grus])
    grad_bias = th.stack([gru.bias_ih_l0.grad[None] for gru in grus])
    grad_hidden_bias = th.stack([gru.bias_hh_l0.grad[None, 2 * HIDDEN :] for gru in grus])
    th.testing.assert_close(group.input_proj.weight.grad, grad_ih, **close)
    th.testing.assert_close(group.weight_hh.grad, grad_hh, **close)
    th.testing.assert_close(group.input_proj.bias.grad, grad_bias, **close)
    th.testing.assert_close(group.hidden_bias.grad, grad_hidden_bias, **close)


def test_a_bad_rnn_type_is_named() -> None:
    with pytest.raises(
        ValueError, match="rnn_type='rnn' is not allowed: rnn_type must be one of 'lstm', 'gru'"
    ):
        GroupNet(MEMBERS, IN, 1, [8], HIDDEN, recurrent=True, rnn_type="rnn")


@pytest.mark.parametrize("rnn_type", ["lstm", "gru"])
def test_unroll_states_are_the_forward_states(rnn_type: str) -> None:
    """GroupNet.unroll's state after step t is the state forward returns after a sequence of t + 1 steps."""
    th.manual_seed(0)
    net = GroupNet(MEMBERS, IN, 1, [8], HIDDEN, recurrent=True, rnn_type=rnn_type)
    x = th.randn(MEMBERS, BATCH, STEPS, IN)
    start = tuple(th.randn(MEMBERS, BATCH, HIDDEN) for _ in net.state_parts)
    out, states = net.unroll(x, start)
    assert len(states) == len(start) == (2 if rnn_type == "lstm" else 1)
    for t in (0, 3, STEPS - 1):
        prefix_out, final = net(x[:, :, : t + 1], start)
        th.testing.assert_close(out[:, :, : t + 1], prefix_out)
        for part, final_part in zip(states, final, strict=True):
            th.testing.assert_close(part[:, :, t], final_part)


def test_gradient_clipping_is_per_member() -> None:
    """A member's large gradient is clipped to max_norm over all its parameters; the other's is untouched."""
    net = GroupNet(MEMBERS, IN, 1, [8], HIDDEN, recurrent=True)
    for p in net.parameters():
        p.grad = th.randn_like(p) * th.tensor([100.0, 1e-3]).view(-1, *([1] * (p.dim() - 1)))
    small_before = [p.grad[1].clone() for p in net.parameters()]
    clip_grad_norm_per_member(net, max_norm=0.5)
    norms = th.stack([p.grad.flatten(1).pow(2).sum(1) for p in net.parameters()]).sum(0).sqrt()
    assert norms[0].item() == pytest.approx(0.5, rel=1e-5)
    for before, p in zip(small_before, net.parameters()):
        assert th.equal(p.grad[1], before)


@pytest.mark.parametrize("rnn_type", ["lstm", "gru", None], ids=["lstm", "gru", "mlp"])
@pytest.mark.parametrize("n_weights", [MEMBERS, 1], ids=["per-member", "shared"])
@pytest.mark.usefixtures("chunking")
def test_step_and_branch_are_forward_steps(rnn_type: str | None, n_weights: int) -> None:
    """GroupNet.step (the policy loss's one-step values) and GroupNet.branch (the TD target's) compute
    what forward computes for one more step from the same state, and step's input gradient is forward's."""
    th.manual_seed(0)
    recurrent = rnn_type is not None
    net = GroupNet(n_weights, IN, 1, [8], HIDDEN, recurrent=recurrent, rnn_type=rnn_type or "lstm").double()
    x, x_next = (th.randn(MEMBERS, BATCH, STEPS, IN, dtype=th.float64) for _ in range(2))
    start = tuple(th.randn(MEMBERS, BATCH, HIDDEN, dtype=th.float64) for _ in net.state_parts)
    net.requires_grad_(False)  # as in the policy loss: only the input's gradient
    _, after = net.unroll(x, start)
    branches = net.branch(x, x_next, start)
    rows = (MEMBERS, BATCH * STEPS, -1)
    x_rows = x_next.reshape(rows).requires_grad_()
    states = tuple(part.reshape(rows) for part in after) if recurrent else start
    stepped = net.step(x_rows, states)
    stepped.pow(2).sum().backward()
    close = {"atol": 1e-6, "rtol": 0.0}
    for t in range(STEPS):
        state = tuple(part[:, :, t] for part in after) if recurrent else start
        x_t = x_next[:, :, t : t + 1].clone().requires_grad_()
        expected, _ = net(x_t, state)
        expected.pow(2).sum().backward()
        th.testing.assert_close(branches[:, :, t], expected[:, :, 0].detach(), **close)
        per_step = (MEMBERS, BATCH, STEPS, -1)
        th.testing.assert_close(stepped.view(per_step)[:, :, t], expected[:, :, 0], **close)
        th.testing.assert_close(x_rows.grad.view(per_step)[:, :, t], x_t.grad[:, :, 0], **close)
