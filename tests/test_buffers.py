"""RecurrentSequenceBuffer: episode boundaries, padding, burn-in, start states, terminations, the ring."""

import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, CountingEnv

from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.common.buffers import RecurrentSequenceBuffer
from sb3_rmaddpg.common.replay import ReplayConfig
from sb3_rmaddpg.common.type_aliases import RNNStates

N_AGENTS = 2


def make_buffer(size: int = 100, n_envs: int = 1, **replay) -> RecurrentSequenceBuffer:
    """A buffer of 2-wide observations and 1-wide actions; ``replay`` are :class:`ReplayConfig`'s fields."""
    return RecurrentSequenceBuffer(
        size, n_envs, obs_dim=2, action_dim=1, n_agents=N_AGENTS, replay=ReplayConfig(**replay)
    )


def add_episodes(
    buffer: RecurrentSequenceBuffer,
    lengths: list[int],
    env: int = 0,
    first_id: int = 0,
    ended: bool = True,
) -> None:
    """Add episodes of the given lengths to one env (others get filler). Observation = [episode id, t]."""
    for ep, length in enumerate(lengths):
        for t in range(length):
            obs = np.full((buffer.n_envs, 2), -1.0, dtype=np.float32)
            obs[env] = [first_id + ep, t]
            nxt = obs.copy()
            nxt[env, 1] = t + 1
            end = np.zeros(buffer.n_envs, dtype=bool)
            end[env] = ended and t == length - 1
            start = np.zeros(buffer.n_envs, dtype=bool)
            start[env] = t == 0
            buffer.add(
                obs,
                nxt,
                np.zeros((buffer.n_envs, 1)),
                np.full((buffer.n_envs, N_AGENTS), float(t)),
                terminated=end,
                episode_end=end,
                episode_start=start,
            )


def valid_steps(samples, i: int) -> np.ndarray:
    """The ``[episode id, t]`` observations of sequence ``i`` where the mask is 1."""
    return samples.observations[i][samples.mask[i] > 0].numpy()


def assert_one_episode_each(samples) -> None:
    """Every sequence's valid steps are one prefix, from one episode, at consecutive times."""
    mask = samples.mask.numpy()
    for i in range(len(mask)):
        n = int(mask[i].sum())
        assert n >= 1
        np.testing.assert_array_equal(mask[i, :n], 1.0)  # valid steps first, padding after
        np.testing.assert_array_equal(mask[i, n:], 0.0)
        steps = valid_steps(samples, i)
        assert len(set(steps[:, 0])) == 1, f"sequence {i} crosses episodes: {steps}"
        np.testing.assert_array_equal(np.diff(steps[:, 1]), 1.0)


def test_sequences_never_cross_episode_ends():
    buffer = make_buffer(sequence_length=6)
    add_episodes(buffer, [3, 7, 2, 5, 1, 4])
    np.random.seed(0)
    samples = buffer.sample(200)
    assert samples.observations.shape[:2] == (200, 6)
    assert_one_episode_each(samples)
    # a sequence that starts 2 steps before an episode's end holds exactly those 2 steps
    lengths = samples.mask.sum(1).numpy()
    ep, t = samples.observations[:, 0, 0].numpy(), samples.observations[:, 0, 1].numpy()
    episode_length = np.array([3, 7, 2, 5, 1, 4])[ep.astype(int)]
    np.testing.assert_array_equal(lengths, np.minimum(episode_length - t, 6))


def test_sequence_stops_at_a_new_episode_even_without_an_end_flag():
    """``learn()`` with ``reset_num_timesteps=True`` (or a loaded buffer) resets the env mid-episode: the cut
    episode has no end flag, and the next step is flagged as a start. A sequence must not run into it."""
    buffer = make_buffer(sequence_length=6)
    add_episodes(buffer, [4], first_id=0, ended=False)  # cut by a reset
    add_episodes(buffer, [5], first_id=1)
    np.random.seed(0)
    samples = buffer.sample(100)
    assert_one_episode_each(samples)

    whole = make_buffer()
    add_episodes(whole, [4], first_id=0, ended=False)
    add_episodes(whole, [5], first_id=1)
    assert_one_episode_each(whole.sample(50))


def test_whole_episodes_start_at_episode_starts_and_are_padded():
    buffer = make_buffer(n_envs=2)
    add_episodes(buffer, [3, 6, 2], env=0)
    add_episodes(buffer, [5, 5, 1], env=1, first_id=10)
    np.random.seed(1)
    samples = buffer.sample(100)
    assert_one_episode_each(samples)
    np.testing.assert_array_equal(samples.observations[:, 0, 1], 0.0)  # every sample starts at t=0
    lengths = {0: 3, 1: 6, 2: 2, 10: 5, 11: 5, 12: 1}
    for i in range(100):
        episode = int(samples.observations[i, 0, 0])
        assert samples.mask[i].sum() == lengths[episode]
    # padded to the longest episode sampled, no further
    assert samples.observations.shape[1] == int(samples.mask.sum(1).max())
    assert samples.observations.shape[1] == 6  # 100 draws from 6 episodes include the longest


def test_burn_in_adds_steps_before_the_sequence():
    buffer = make_buffer(sequence_length=3, burn_in=2)
    add_episodes(buffer, [20])
    np.random.seed(0)
    samples = buffer.sample(50)
    assert samples.observations.shape[1] == 5
    full = samples.observations[:, 0, 1] <= 15  # starts with 5 steps to go
    assert full.any()
    np.testing.assert_array_equal(samples.mask[full], 1.0)


def test_burn_in_needs_sequences():
    with pytest.raises(ValueError, match=r"burn_in.*sequence_length"):
        make_buffer(burn_in=2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"hidden_state": "last"}, "hidden_state"),
        ({"sequence_length": 0}, "sequence_length"),
        ({"sequence_length": 4, "burn_in": -1}, "burn_in"),
    ],
)
def test_bad_buffer_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_buffer(**kwargs)


def test_empty_buffer_cannot_be_sampled():
    with pytest.raises(RuntimeError, match="empty"):
        make_buffer(sequence_length=2).sample(1)


def states_for_step(step: int, n_envs: int, size: int) -> RNNStates:
    """Distinct (h, c) per step, env and agent, so a sampled start state names where it came from."""
    base = th.arange(N_AGENTS * n_envs * size, dtype=th.float32).view(N_AGENTS, n_envs, size)
    return RNNStates((base + 1000 * step, -(base + 1000 * step)), (base + 0.5 + 1000 * step, base))


@pytest.mark.parametrize("mode", ["stored", "zero"])
def test_stored_and_zero_start_states(mode):
    n_envs, size = 2, 3
    buffer = RecurrentSequenceBuffer(
        50,
        n_envs,
        obs_dim=1,
        action_dim=1,
        n_agents=N_AGENTS,
        actor_state_size=size,
        critic_state_size=size,
        replay=ReplayConfig(sequence_length=2, hidden_state=mode),
    )
    for step in range(10):
        buffer.add(
            np.full((n_envs, 1), step),
            np.full((n_envs, 1), step + 1),
            np.zeros((n_envs, 1)),
            np.zeros((n_envs, N_AGENTS)),
            terminated=np.zeros(n_envs, bool),
            episode_end=np.zeros(n_envs, bool),
            episode_start=np.full(n_envs, step == 0),
            states=states_for_step(step, n_envs, size),
        )
    assert buffer.stores_states == (mode == "stored")
    np.random.seed(0)
    samples = buffer.sample(16)
    for sampled in (*samples.states.actor, *samples.states.critic):
        assert sampled.shape == (N_AGENTS, 16, size)
    if mode == "zero":
        assert all(th.count_nonzero(s) == 0 for s in (*samples.states.actor, *samples.states.critic))
        return
    steps = samples.observations[:, 0, 0].long()
    # the env of each sequence is not in the sample; recover it from the stored state's layout
    for i, step in enumerate(steps.tolist()):
        expected = states_for_step(step, n_envs, size)
        env = [e for e in range(n_envs) if th.equal(expected.actor[0][:, e], samples.states.actor[0][:, i])]
        assert len(env) == 1, f"sample {i}'s actor h is no stored state of step {step}"
        env = env[0]
        assert th.equal(samples.states.actor[1][:, i], expected.actor[1][:, env])
        assert th.equal(samples.states.critic[0][:, i], expected.critic[0][:, env])
        assert th.equal(samples.states.critic[1][:, i], expected.critic[1][:, env])


def test_ring_wraps_around_keeping_order():
    buffer = make_buffer(size=8, sequence_length=5)
    add_episodes(buffer, [13])  # one long episode: rows 0-4 are overwritten by steps 8-12
    assert buffer.full and buffer.pos == 5 and buffer.size() == 8
    np.testing.assert_array_equal(buffer.observations[:, 0, 1], [8, 9, 10, 11, 12, 5, 6, 7])
    np.random.seed(0)
    samples = buffer.sample(200)
    assert_one_episode_each(samples)
    starts = samples.observations[:, 0, 1].numpy()
    assert set(starts) == set(range(5, 13))  # every stored step can start a sequence
    lengths = samples.mask.sum(1).numpy()
    # sequences run across the physical end of the array and stop at the newest step (t = 12)
    np.testing.assert_array_equal(lengths, np.minimum(13 - starts, 5))
    wrapped = starts == 6
    np.testing.assert_array_equal(samples.observations[wrapped][0, :, 1], [6, 7, 8, 9, 10])

    whole = make_buffer(size=8)
    add_episodes(whole, [6, 5])  # the first episode's start is overwritten
    samples = whole.sample(20)
    np.testing.assert_array_equal(samples.observations[:, 0], np.tile([1, 0], (20, 1)))
    np.testing.assert_array_equal(samples.mask.sum(1), 5)


@pytest.mark.parametrize(
    ("policy", "net_kwargs", "kwargs", "actor_width", "critic_width"),
    [
        ("LstmPolicy", {}, {}, 0, 0),  # whole episodes start from zeros: nothing to store
        ("LstmPolicy", {}, {"sequence_length": 3, "hidden_state": "zero"}, 0, 0),
        ("LstmPolicy", {}, {"sequence_length": 3}, 16, 16),
        ("LstmPolicy", {"recurrent_actor": False}, {"sequence_length": 3}, 0, 16),
        ("LstmPolicy", {"recurrent_critic": False}, {"sequence_length": 3}, 16, 0),
        ("MlpPolicy", {}, {"sequence_length": 3}, 0, 0),
    ],
)
def test_memory_grows_with_what_is_stored(policy, net_kwargs, kwargs, actor_width, critic_width):
    model = RecurrentMADDPG(
        policy,
        CountingEnv(),
        buffer_size=64,
        policy_kwargs={**TINY_NET, **net_kwargs},
        **kwargs,
    )
    buffer = model.replay_buffer
    assert buffer.actor_states.shape == (64, 1, 2, 2, actor_width)
    assert buffer.critic_states.shape == (64, 1, 2, 2, critic_width)
    assert buffer.actor_states.nbytes == 64 * 2 * 2 * actor_width * 4
    assert buffer.critic_states.nbytes == 64 * 2 * 2 * critic_width * 4


@pytest.mark.parametrize("terminate", [True, False])
def test_termination_stops_bootstrapping_and_truncation_does_not(terminate):
    horizon = 4
    model = RecurrentMADDPG(
        "MlpPolicy",
        CountingEnv(horizon, terminate),
        policy_kwargs=TINY_NET,
        **{**TINY, "learning_starts": 100},
    )
    model.learn(3 * horizon)
    buffer = model.replay_buffer
    t = buffer.observations[:12, 0, 1]
    last = t == horizon - 1
    np.testing.assert_array_equal(buffer.episode_end[:12, 0], last)
    np.testing.assert_array_equal(buffer.terminated[:12, 0], last & terminate)
    np.testing.assert_array_equal(buffer.episode_start[:12, 0], t == 0)
    # the next observation of the last step is the terminal one, not the next episode's first
    np.testing.assert_array_equal(buffer.next_observations[:12, 0, 1], t + 1)
    samples = buffer.sample(32)
    t_sampled = samples.observations[..., 1]
    expected_done = (t_sampled == horizon - 1) & (samples.mask > 0) & terminate
    np.testing.assert_array_equal(samples.dones * samples.mask, expected_done.float())
    np.testing.assert_array_equal(samples.rewards[..., 0] * samples.mask, (t_sampled + 1) * samples.mask)


@pytest.mark.parametrize("rnn_type", ["lstm", "gru"])
def test_rollout_stores_the_states_it_acted_with(rnn_type):
    """The stored start state of step t is the actor's (critic's) state after t steps of its episode: its
    (h, c), or a GRU's h alone."""
    model = RecurrentMADDPG(
        "LstmPolicy",
        CountingEnv(horizon=5),
        sequence_length=3,
        policy_kwargs={**TINY_NET, "rnn_type": rnn_type},
        **{**TINY, "learning_starts": 1_000},  # no training: the weights that acted are those we replay with
        seed=0,
    )
    model.learn(10)
    buffer, policy = model.replay_buffer, model.policy
    parts = 2 if rnn_type == "lstm" else 1
    assert buffer.actor_states.shape[2] == buffer.critic_states.shape[2] == parts
    assert all(len(part) == parts for part in buffer.sample(4).states)
    obs = th.as_tensor(buffer.observations[:10, 0])  # two episodes of 5 steps, env 0
    actions = th.as_tensor(buffer.actions[:10, 0])
    for first in (0, 5):
        state = policy.initial_state(1)
        actor_state, critic_state = state
        for t in range(first, first + 5):
            stored_actor = th.as_tensor(buffer.actor_states[t, 0])  # (parts, n_agents, H)
            stored_critic = th.as_tensor(buffer.critic_states[t, 0])
            th.testing.assert_close(stored_actor, th.stack(actor_state)[:, :, 0])
            th.testing.assert_close(stored_critic, th.stack(critic_state)[:, :, 0])
            with th.no_grad():
                _, actor_state = policy.actor_logits(obs[t].view(1, 1, -1), actor_state)
                step_obs, step_action = obs[t].view(1, 1, -1), actions[t].view(1, 1, -1)
                _, critic_state = policy.q_values(step_obs, step_action, critic_state)
        if first == 0:
            assert th.count_nonzero(th.as_tensor(buffer.actor_states[4, 0])) > 0  # mid-episode: not zeros
    np.testing.assert_array_equal(buffer.actor_states[5, 0], 0.0)  # episode start: reset
