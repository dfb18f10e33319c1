"""The MADDPG update itself: TD targets (per agent, aligned in time, bootstrapped only through truncation,
after burn-in) and the soft target update."""

import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, VARIANTS, CountingEnv, arrival
from gymnasium import spaces

from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.common.distributions import make_codec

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

    def next_q_values(obs, actions, next_obs, next_actions, state):
        return next_obs[..., 1].expand(policy.joint.n_agents, *next_obs.shape[:-1])  # the t of the input

    monkeypatch.setattr(policy, "next_q_values", next_q_values)
    np.random.seed(0)
    data = model.replay_buffer.sample(16)
    critic_loss, _ = model._update(data)

    k = model.replay_buffer.replay.burn_in
    t_next = data.observations[:, k:, 1].double() + 1  # the next observation's t, the terminal one included
    mask = data.mask[:, k:].double()
    terminated = (t_next == 4) & bool(terminate)
    np.testing.assert_array_equal(data.dones[:, k:].bool() & mask.bool(), terminated & mask.bool())
    for agent in range(2):
        reward = (agent + 1) * t_next  # step t's reward is t + 1 for agent 0, twice that for agent 1
        target = reward + GAMMA * (~terminated).double() * t_next
        expected = (((ONLINE_Q - target) ** 2) * mask).sum() / mask.sum()
        assert critic_loss[agent] == pytest.approx(expected.item(), rel=1e-5)


def in_agent_order(policy):
    """The policy's group outputs side by side in agent order: its soft actions without the sampling."""
    return lambda per_group: th.cat(policy.layout.per_agent(per_group), dim=-1)


@pytest.mark.parametrize("variant", ["mlp", "critic_only", "lstm", "burn_in"])
def test_target_actions_are_the_target_actors_at_the_next_observation(variant, monkeypatch):
    """a'_{t+1} given to the target critic is the target actors' action at o_{t+1}: memoryless target
    actors read o_{t+1} alone, recurrent ones reach it unrolled from o_0 over the real observations."""
    model = filled_model(variant, terminate=False)
    policy = model.policy
    monkeypatch.setattr(policy, "soft_actions", in_agent_order(policy))  # the logits, without noise
    seen = {}

    def next_q_values(obs, actions, next_obs, next_actions, state):
        seen["next_actions"] = next_actions
        return th.zeros(policy.joint.n_agents, *next_obs.shape[:-1])

    monkeypatch.setattr(policy, "next_q_values", next_q_values)
    data = model.replay_buffer.sample(8)
    with th.no_grad():
        if policy.actor_state_size:
            history = th.cat([data.observations[:, :1], data.next_observations], dim=1)
            logits, _ = policy.actor_logits(history, data.states.actor, target=True)
            expected = in_agent_order(policy)(logits)[:, 1:]
        else:  # one step at a time, each from o_{t+1} alone
            steps = [
                in_agent_order(policy)(policy.actor_logits(step, data.states.actor, target=True)[0])
                for step in data.next_observations.split(1, dim=1)
            ]
            expected = th.cat(steps, dim=1)
    model._update(data)
    th.testing.assert_close(seen["next_actions"], expected)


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


def accumulating_critic(net, scale: float = 0.5) -> None:
    """Hand-set recurrent critics whose value sums (weighted per column) every action seen so far.

    The first layer passes the action columns on, the LSTM's gates are held open (input, forget and
    output near 1), so its cell adds ``tanh(scale * a_t)`` per step, and the head weighs column ``j`` by
    ``j + 1``: the value at step t moves with every action of the history it was unrolled over.
    """
    n_obs_act = net.body[0].weight.shape[1]
    hidden = net.lstm.hidden_size
    with th.no_grad():
        for p in net.parameters():
            p.zero_()
        n_act = 4  # CountingEnv's two agents, one-hot over 2 actions each, after the 4 observation columns
        for j in range(n_act):
            net.body[0].weight[:, n_obs_act - n_act + j, j] = 1.0
            net.lstm.input_proj.weight[:, j, 2 * hidden + j] = scale
            net.head.weight[:, j, 0] = j + 1.0
        for gate in (0, 1, 3):  # input, forget, output
            net.lstm.input_proj.bias[:, :, gate * hidden : (gate + 1) * hidden] = 10.0


@pytest.mark.parametrize("variant", ["lstm", "critic_only", "burn_in"])
def test_recurrent_critic_history_is_the_replayed_one(variant, monkeypatch):
    """The TD target and the policy-loss value at step t come from the *replayed* history: they move when a
    replayed action before t changes, and not when a target or current action before t changes."""
    policy_name, net_kwargs, kwargs = VARIANTS[variant]
    model = RecurrentMADDPG(
        policy_name,
        CountingEnv(horizon=8),
        policy_kwargs={**TINY_NET, **net_kwargs},
        seed=0,
        **{**TINY, "learning_starts": 1_000},
        **kwargs,
    )
    model.learn(64)
    policy, k, t = model.policy, model.replay_buffer.replay.burn_in, 2
    np.random.seed(0)
    data = model.replay_buffer.sample(16)
    only_t = th.zeros_like(data.mask)
    only_t[:, k + t] = 1.0
    data = data._replace(mask=data.mask * only_t)  # the losses read step t alone
    assert data.mask.sum() > 0
    own_columns = policy.own_action_mask[0].bool()  # agent 0's slot of the joint action
    replayed_flipped = data.actions.clone()
    replayed_flipped[:, : k + t, own_columns] = 1.0 - replayed_flipped[:, : k + t, own_columns]
    original_soft_actions = policy.soft_actions

    def soft_actions_flipped_before_t(logits):
        actions = original_soft_actions(logits).clone()
        past = k + t + 1 if actions.shape[1] == data.actions.shape[1] + 1 else t  # target: a'_{t+1} is new
        actions[:, :past] = 1.0 - actions[:, :past]
        return actions

    def losses(batch, flip_soft: bool, online_constant: bool) -> tuple[np.ndarray, np.ndarray]:
        policy.load_state_dict(start)
        if online_constant:  # the critic loss then reads the target alone
            with th.no_grad():
                policy.critic.head.weight.zero_()
                policy.critic.head.bias.fill_(100.0)
        monkeypatch.setattr(
            policy, "soft_actions", soft_actions_flipped_before_t if flip_soft else original_soft_actions
        )
        th.manual_seed(0)
        return model._update(batch)

    accumulating_critic(policy.critic)
    accumulating_critic(policy.critic_target)
    for group in policy.critic_optimizer.param_groups:
        group["lr"] = 0.0  # the policy loss then sees the hand-set critic
    start = {key: value.clone() for key, value in policy.state_dict().items()}

    target = losses(data, flip_soft=False, online_constant=True)[0]
    target_replayed = losses(data._replace(actions=replayed_flipped), flip_soft=False, online_constant=True)[
        0
    ]
    target_soft = losses(data, flip_soft=True, online_constant=True)[0]
    assert abs(target_replayed[0] - target[0]) > 1e-3, "the target must follow the replayed history"
    assert target_soft[0] == pytest.approx(target[0], rel=1e-6), "past target actions must not enter"

    value = losses(data, flip_soft=False, online_constant=False)[1]
    value_replayed = losses(data._replace(actions=replayed_flipped), flip_soft=False, online_constant=False)[
        1
    ]
    value_soft = losses(data, flip_soft=True, online_constant=False)[1]
    assert abs(value_replayed[0] - value[0]) > 1e-3, "the policy loss must follow agent 0's replayed history"
    assert value_soft[0] == pytest.approx(value[0], rel=1e-6), "agent 0's past current actions must not enter"


def test_stored_actions_soft_or_one_hot() -> None:
    """``stored_actions="soft"`` stores the Gumbel-softmax sample whose argmax was executed; ``"one_hot"``
    stores the executed action; either way the same noise gives the same action."""
    codecs = {
        mode: make_codec(spaces.MultiDiscrete([5, 2]), stored_actions=mode) for mode in ("one_hot", "soft")
    }
    logits = np.random.default_rng(0).standard_normal((6, 7)).astype(np.float32)
    actions, encodings = {}, {}
    for mode, codec in codecs.items():
        np.random.seed(0)
        actions[mode], encodings[mode] = codec.act(logits, deterministic=False)
    np.testing.assert_array_equal(actions["soft"], actions["one_hot"])
    for index, part in enumerate((slice(0, 5), slice(5, 7))):
        soft, one_hot = encodings["soft"][:, part], encodings["one_hot"][:, part]
        np.testing.assert_allclose(soft.sum(-1), np.ones(6), rtol=1e-6)
        np.testing.assert_array_equal(soft.argmax(-1), actions["soft"][:, index])
        np.testing.assert_array_equal(one_hot.argmax(-1), actions["soft"][:, index])
        assert ((soft > 0) & (soft < 1)).all() and set(np.unique(one_hot).tolist()) == {0.0, 1.0}
    model = RecurrentMADDPG(
        "LstmPolicy", arrival(2), policy_kwargs={**TINY_NET, "stored_actions": "soft"}, **TINY
    )
    model.learn(16)
    stored = th.as_tensor(model.replay_buffer.actions[: model.replay_buffer.pos])
    assert ((stored > 0) & (stored < 1)).all()
    with pytest.raises(
        ValueError,
        match="stored_actions='hard' is not allowed: stored_actions must be one of 'one_hot', 'soft'",
    ):
        RecurrentMADDPG("LstmPolicy", arrival(2), policy_kwargs={"stored_actions": "hard"})
