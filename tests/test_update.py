"""The MADDPG update itself: TD targets (per agent, aligned in time, bootstrapped only through truncation,
after burn-in) and the soft target update."""

import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, VARIANTS, CountingEnv, arrival

from sb3_rmaddpg import RecurrentMADDPG

GAMMA, ONLINE_Q = 0.9, 0.5


def filled_model(variant: str, terminate: bool) -> RecurrentMADDPG:
    policy, net_kwargs, kwargs = VARIANTS[variant]
    model = RecurrentMADDPG(
        policy,
        CountingEnv(horizon=4, terminate=terminate),
        gamma=GAMMA,
        policy_kwargs={**TINY_NET, **net_kwargs},
        seed=0,
        **{**TINY, "learning_starts": 1_000},  # only collect
        **kwargs,
    )
    model.learn(24)
    return model


@pytest.mark.parametrize("terminate", [True, False], ids=["terminated", "truncated"])
@pytest.mark.parametrize("variant", ["mlp", "lstm", "burn_in"])
def test_critic_loss_uses_the_td_target(variant, terminate, monkeypatch):
    """With the online critic constant and the target critic reading the step count t off its input,
    the critic loss must be the mean of (Q - r_i - gamma * (1 - terminated) * t_next)^2 per agent."""
    model = filled_model(variant, terminate)
    policy = model.policy
    with th.no_grad():
        policy.critic.head.weight.zero_()
        policy.critic.head.bias.fill_(ONLINE_Q)
    online_q_values = policy.q_values

    def q_values(obs, actions, state, target=False):
        if not target:
            return online_q_values(obs, actions, state)
        q = obs[..., 1].expand(policy.joint.n_agents, *obs.shape[:-1])  # the t of every agent's input
        return q, state

    monkeypatch.setattr(policy, "q_values", q_values)
    np.random.seed(0)
    data = model.replay_buffer.sample(16)
    critic_loss, _ = model._update(data)

    k = model.replay_buffer.burn_in
    t_next = data.observations[:, k:, 1].double() + 1  # the next observation's t, the terminal one included
    mask = data.mask[:, k:].double()
    terminated = (t_next == 4) & bool(terminate)
    np.testing.assert_array_equal(data.dones[:, k:].bool() & mask.bool(), terminated & mask.bool())
    for agent in range(2):
        reward = (agent + 1) * t_next  # step t's reward is t + 1 for agent 0, twice that for agent 1
        target = reward + GAMMA * (~terminated).double() * t_next
        expected = (((ONLINE_Q - target) ** 2) * mask).sum() / mask.sum()
        assert critic_loss[agent] == pytest.approx(expected.item(), rel=1e-5)


def test_targets_follow_by_polyak_averaging():
    model = filled_model("lstm", terminate=False)
    policy, tau = model.policy, model.tau
    target_before = [p.detach().clone() for p in policy.critic_target.parameters()]
    actor_target_before = [p.detach().clone() for p in policy.actors_target.parameters()]
    model._update(model.replay_buffer.sample(8))
    for old, new, online in zip(target_before, policy.critic_target.parameters(), policy.critic.parameters()):
        th.testing.assert_close(new, (1 - tau) * old + tau * online)
    for old, new, online in zip(
        actor_target_before, policy.actors_target.parameters(), policy.actors.parameters()
    ):
        th.testing.assert_close(new, (1 - tau) * old + tau * online)
    assert not all(th.equal(a, b) for a, b in zip(target_before, policy.critic_target.parameters()))


def test_shared_critic_tells_agents_apart() -> None:
    """With one shared critic, each agent's row also carries its one-hot id, so per-agent rewards
    (as in simple_reference) get per-agent values instead of their average."""
    model = RecurrentMADDPG(
        "LstmPolicy", arrival(2), policy_kwargs={**TINY_NET, "share_parameters": True}, **TINY
    )
    obs = th.zeros(3, 5, model.policy.obs_dim)
    actions = th.zeros(3, 5, model.policy.action_dim)
    state = model.policy.initial_state(3).critic
    q, _ = model.policy.q_values(obs, actions, state)
    assert q.shape == (2, 3, 5)
    assert not th.allclose(q[0], q[1]), "identical inputs must still give per-agent values"
