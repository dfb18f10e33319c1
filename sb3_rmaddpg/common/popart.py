"""PopArt (van Hasselt et al. 2016, "Learning values across many orders of magnitude"): critics that regress
normalised values while their unnormalised outputs stay put as the statistics move.

Why PopArt and not a running normalisation of the targets alone: a critic trained on targets normalised by
running statistics means something else each time they move, so its values (and the TD targets its target
network gives, and the actors' gradients) jump with every change of the statistics. PopArt moves the
critic's last linear layer with them (``W' = W sigma / sigma'``, ``b' = (sigma b + mu - mu') / sigma'``), so
``sigma * head(x) + mu`` is exactly what it was, and only the loss sees the scale: a critic loss in units of
the returns' spread, whatever the reward's scale.
"""

import torch as th
from torch import nn

from sb3_rmaddpg.common.networks import GroupLinear

#: Step size of the running statistics. Early on it is ``1 / updates`` (the mean of the batches so far), so
#: the first batch sets the scale instead of the initial (0, 1) lingering for ``1 / STEP`` updates.
STEP = 1e-3
#: Bounds of the scale, against a spread of zero (constant targets) and overflow.
MIN_STD, MAX_STD = 1e-4, 1e6


class PopArt(nn.Module):
    """Running mean and standard deviation of the targets of ``n_members`` critics, and the output-preserving
    rescaling of their heads. The statistics are buffers, saved with the policy.

    :param n_members: critics with their own statistics (one per agent, or one for a shared critic)
    """

    def __init__(self, n_members: int) -> None:
        super().__init__()
        self.register_buffer("mean", th.zeros(n_members))
        self.register_buffer("std", th.ones(n_members))
        # updates so far, counted up to 1 / STEP only (where the step stops shrinking): a weight-sized number,
        # which the update guard's divergence check can read like the rest
        self.register_buffer("count", th.zeros(()))

    def forward(self, normalised: th.Tensor) -> th.Tensor:
        """Unnormalised values of head outputs ``(members, ...)`` (a shared member broadcasts)."""
        shape = (-1,) + (1,) * (normalised.dim() - 1)
        return normalised * self.std.view(shape) + self.mean.view(shape)

    def scale(self, n_agents: int) -> th.Tensor:
        """The standard deviation per agent, ``(n_agents, 1, 1)``: what divides a critic's errors."""
        return self.std.view(-1, 1, 1).expand(n_agents, 1, 1)

    @th.no_grad()
    def update(self, targets: th.Tensor, mask: th.Tensor, heads: list[GroupLinear]) -> None:
        """Move the statistics towards the masked ``targets`` ``(n_agents, batch, time)`` (pooled over the
        agents of a shared critic) and rescale ``heads`` (every critic's, online and target) to match."""
        weights = mask.expand_as(targets).reshape(len(self.mean), -1)
        values = targets.reshape(len(self.mean), -1)
        total = weights.sum(1).clamp(min=1.0)
        first, second = (values * weights).sum(1) / total, (values**2 * weights).sum(1) / total
        if self.count < 1.0 / STEP:
            self.count += 1
        step = max(STEP, 1.0 / float(self.count))
        old_mean, old_std = self.mean.clone(), self.std.clone()
        new_mean = old_mean + step * (first - old_mean)
        new_second = old_std**2 + old_mean**2 + step * (second - old_std**2 - old_mean**2)
        new_std = (new_second - new_mean**2).clamp(min=MIN_STD**2).sqrt().clamp(MIN_STD, MAX_STD)
        for head in heads:
            head.weight.mul_((old_std / new_std).view(-1, 1, 1))
            head.bias.mul_(old_std.view(-1, 1, 1)).add_((old_mean - new_mean).view(-1, 1, 1))
            head.bias.div_(new_std.view(-1, 1, 1))
        self.mean.copy_(new_mean)
        self.std.copy_(new_std)
