"""Multi-step TD targets over replayed sequences: n-step returns and λ-returns.

Both are one recursion over the one-step targets ``y_t = r_t + gamma * (1 - done_t) * Q'_t`` (``Q'_t`` the
target critics' value of step ``t``'s next observation):

    G_t = y_t + gamma * w * (1 - done_t) * cont_t * (G_{t+1} - Q'_t)

where ``cont_t`` says step ``t + 1`` is in the same sequence (the mask's next entry). With ``w = lambda``
and ``G`` the λ-return of ``t + 1`` this is the λ-return (one backward pass over the sequence); with
``w = 1`` and ``G_{t+1}`` the (n-1)-step return it is the n-step one (n - 1 passes). Where the sequence
stops (an episode's end, a cut at ``sequence_length``, padding), ``cont_t = 0`` leaves the one-step target:
a terminated end gets no bootstrap and a truncated or cut one bootstraps from ``Q'`` at its last step, as
the one-step target does. So ``n_steps=1`` and ``td_lambda=0`` are the one-step target exactly.

The returns follow the replayed actions, with no off-policy correction (as R2D2 and Ape-X use n-step
returns): they value the behaviour that filled the buffer for a few steps, a bias traded for values that
travel n steps (or about ``1 / (1 - lambda)``) per update instead of one.
"""

import torch as th


def _backup(
    targets: th.Tensor, next_values: th.Tensor, carry: th.Tensor, later: th.Tensor, weight: float
) -> th.Tensor:
    """``targets + weight * carry * (later shifted back one step - next_values)``, zero where ``carry`` is."""
    ahead = th.cat([later[..., 1:], th.zeros_like(later[..., :1])], dim=-1)
    return targets + weight * th.where(carry > 0, ahead - next_values, th.zeros_like(ahead))


def _carry(not_done: th.Tensor, mask: th.Tensor) -> th.Tensor:
    """``(1 - done_t) * cont_t``: 1 where step ``t + 1`` continues step ``t``'s episode in the sequence."""
    cont = th.cat([mask[:, 1:], th.zeros_like(mask[:, :1])], dim=1)
    return not_done * cont


def n_step_targets(
    targets: th.Tensor,
    next_values: th.Tensor,
    not_done: th.Tensor,
    mask: th.Tensor,
    gamma: float,
    n_steps: int,
) -> th.Tensor:
    """n-step returns from the one-step ``targets``.

    :param targets: one-step targets ``(n_agents, batch, time)``
    :param next_values: the target critics' values ``Q'_t`` in them, shaped alike
    :param not_done: ``1 - terminated`` ``(batch, time)``
    :param mask: 1 on the sequence's steps, 0 on padding ``(batch, time)``
    :return: ``sum_{j<m} gamma^j r_{t+j} + gamma^m (1 - done) Q'_{t+m-1}``, ``m`` the smaller of ``n_steps``
        and the steps left in the sequence from ``t``
    """
    carry, returns = _carry(not_done, mask), targets
    for _ in range(n_steps - 1):
        returns = _backup(targets, next_values, carry, returns, gamma)
    return returns


def lambda_targets(
    targets: th.Tensor,
    next_values: th.Tensor,
    not_done: th.Tensor,
    mask: th.Tensor,
    gamma: float,
    td_lambda: float,
) -> th.Tensor:
    """λ-returns from the one-step ``targets``, one backward pass (arguments as :func:`n_step_targets`).

    :return: ``G_t = r_t + gamma (1 - done_t) ((1 - lambda) Q'_t + lambda G_{t+1})``, ``G`` the one-step
        target at the sequence's last step
    """
    carry = _carry(not_done, mask)
    returns = targets.clone()
    for t in range(targets.shape[-1] - 2, -1, -1):
        step = slice(t, t + 2)
        returns[..., t] = _backup(
            targets[..., step], next_values[..., step], carry[:, step], returns[..., step], gamma * td_lambda
        )[..., 0]
    return returns
