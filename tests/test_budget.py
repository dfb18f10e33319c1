"""The budget rule, one set of cases run against both channels that spend it: the batched arrival core and
the communication wrapper for any PettingZoo env (on mpe2's simple_spread_v4, and on the arrival task itself,
whose PettingZoo view is built through it). Both go through ``sb3_rmaddpg/envs/budget.py``; these tests check
that each reads it out the same way, and that the arrival task built through the wrapper is the batched
core's."""

from pathlib import Path

import numpy as np
import pytest
from arrival_golden import CONFIGS, WrappedArrival, rollout
from gymnasium import spaces
from mpe2 import simple_spread_v4

from sb3_rmaddpg.envs import ArrivalCore
from sb3_rmaddpg.envs.arrival_v0 import parallel_env
from sb3_rmaddpg.envs.budget import deliver_messages
from sb3_rmaddpg.envs.channel import CommChannel, simple_spread_slices
from sb3_rmaddpg.envs.gym_arrival import arrival_spaces


class ArrivalTeam:
    """The arrival core, one env: messages read from its teammate slots (-1 = no message)."""

    def __init__(self, n_agents: int, comm_budget: int | None, max_steps: int) -> None:
        self.core = ArrivalCore(1, n_agents, comm_budget=comm_budget, max_steps=max_steps)
        self.n_agents = n_agents

    def reading(self, obs: np.ndarray, messages_sent: int) -> tuple[np.ndarray, np.ndarray, int]:
        slots = obs[0, :, 4:-1].reshape(self.n_agents, self.n_agents - 1, 2)
        arrived = (slots != -1).all(axis=-1)
        return _by_sender(arrived), obs[0, :, -1], messages_sent

    def reset(self, seed: int) -> tuple[np.ndarray, np.ndarray, int]:
        return self.reading(self.core.reset(seeds=seed), 0)

    def step(self, talk: list[bool]) -> tuple[np.ndarray, np.ndarray, int]:
        actions = np.zeros((1, self.n_agents, 2), dtype=np.int64)
        actions[0, :, 1] = talk
        obs, _, _, metrics = self.core.step(actions)
        return self.reading(obs, int(metrics["messages_sent"][0]))


class WrapperTeam:
    """CommChannel on simple_spread_v4: messages read from the slots' ``arrived`` flags."""

    def __init__(self, n_agents: int, comm_budget: int | None, max_steps: int) -> None:
        base = simple_spread_v4.parallel_env(N=n_agents, max_cycles=max_steps)
        self.env = CommChannel(base, comm_budget, message=simple_spread_slices(n_agents)["position"])
        self.n_agents = n_agents

    def reading(self, obs: dict, messages_sent: int) -> tuple[np.ndarray, np.ndarray, int]:
        agents = self.env.possible_agents
        arrived = np.array(
            [[sender in self.env.delivered(obs[a], a) for sender in agents if sender != a] for a in agents]
        )
        return _by_sender(arrived), np.array([obs[a][-1] for a in agents]), messages_sent

    def reset(self, seed: int) -> tuple[np.ndarray, np.ndarray, int]:
        return self.reading(self.env.reset(seed=seed)[0], 0)

    def step(self, talk: list[bool]) -> tuple[np.ndarray, np.ndarray, int]:
        actions = {agent: np.array([0, int(t)]) for agent, t in zip(self.env.possible_agents, talk)}
        obs, _, _, _, infos = self.env.step(actions)
        return self.reading(obs, infos[self.env.possible_agents[0]]["messages_sent"])


class WrappedArrivalTeam(WrapperTeam):
    """The arrival task's PettingZoo view, built through CommChannel: its slots hold -1 when silent."""

    def __init__(self, n_agents: int, comm_budget: int | None, max_steps: int) -> None:
        arrival = parallel_env(n_agents=n_agents, comm_budget=comm_budget, max_steps=max_steps)
        self.env, self.n_agents = arrival.channel, n_agents


def _by_sender(arrived: np.ndarray) -> np.ndarray:
    """``(receiver, teammate slot)`` flags -> ``(receiver, sender)``, the diagonal False."""
    n = len(arrived)
    out = np.zeros((n, n), dtype=bool)
    for i in range(n):
        out[i, [j for j in range(n) if j != i]] = arrived[i]
    return out


TEAMS = {"arrival": ArrivalTeam, "wrapper": WrapperTeam, "arrival-wrapped": WrappedArrivalTeam}


def test_deliver_messages_lowest_index_first():
    wants = np.array([[True, True, True], [False, True, True], [True, True, True], [True, False, True]])
    sent, n_sent = deliver_messages(wants, np.array([1, 1, 0, 5]))
    expected = [[True, False, False], [False, True, False], [False, False, False], [True, False, True]]
    np.testing.assert_array_equal(sent, expected)
    np.testing.assert_array_equal(n_sent, [1, 1, 0, 2])
    unlimited, n_unlimited = deliver_messages(wants, None)
    np.testing.assert_array_equal(unlimited, wants)
    np.testing.assert_array_equal(n_unlimited, [3, 2, 3, 2])


@pytest.mark.parametrize("team", TEAMS)
@pytest.mark.parametrize("comm_budget", [0, 1, 7, None])
def test_budget_over_an_always_communicating_episode(team, comm_budget):
    channel = TEAMS[team](2, comm_budget, max_steps=10)
    _, budget, _ = channel.reset(seed=0)
    np.testing.assert_array_equal(budget, 0.0 if comm_budget == 0 else 1.0)
    previous = 0
    for t in range(1, 11):
        delivered, budget, sent = channel.step([True, True])
        expected = 2 * t if comm_budget is None else min(2 * t, comm_budget)
        assert sent == expected
        left = 1.0 if comm_budget is None else (comm_budget - expected) / comm_budget if comm_budget else 0.0
        # Every agent sees the budget after this step's messages.
        np.testing.assert_array_equal(budget, np.float32(left))
        # With two agents each delivered message fills exactly one teammate slot.
        assert delivered.sum() == expected - previous
        previous = expected


#: (n_agents, comm_budget, who wants to talk each step, who gets a message out each step)
CASES = {
    "simultaneous senders, one left: lowest index": (
        3,
        3,
        [[1, 1, 0], [1, 1, 1], [1, 1, 1]],
        [[1, 1, 0], [1, 0, 0], [0, 0, 0]],
    ),
    "the first willing sender, not agent 0": (
        3,
        2,
        [[0, 0, 1], [0, 1, 1], [1, 1, 1]],
        [[0, 0, 1], [0, 1, 0], [0, 0, 0]],
    ),
    "zero budget: nothing ever": (3, 0, [[1, 1, 1], [0, 1, 0]], [[0, 0, 0], [0, 0, 0]]),
    "unlimited: everyone, every step": (4, None, [[1, 1, 1, 1], [0, 1, 0, 1]], [[1, 1, 1, 1], [0, 1, 0, 1]]),
    "silence spends nothing": (2, 1, [[0, 0], [0, 0], [0, 1], [1, 1]], [[0, 0], [0, 0], [0, 1], [0, 0]]),
}


@pytest.mark.parametrize("team", TEAMS)
@pytest.mark.parametrize("case", CASES)
def test_who_gets_a_message_out(team, case):
    n_agents, comm_budget, talks, outs = CASES[case]
    channel = TEAMS[team](n_agents, comm_budget, max_steps=10)
    delivered, _, _ = channel.reset(seed=1)
    assert not delivered.any()
    total = 0
    for talk, out in zip(talks, outs):
        delivered, budget, sent = channel.step([bool(t) for t in talk])
        out = np.array(out, dtype=bool)
        # A delivered message reaches every teammate and no one else.
        expected = np.tile(out, (n_agents, 1)) & ~np.eye(n_agents, dtype=bool)
        np.testing.assert_array_equal(delivered, expected)
        total += int(out.sum())
        assert sent == total
        left = 1.0 if comm_budget is None else (comm_budget - total) / comm_budget if comm_budget else 0.0
        np.testing.assert_allclose(budget, left, rtol=1e-6)


@pytest.mark.parametrize("name", CONFIGS)
def test_arrival_observations_unchanged_since_the_budget_moved(name):
    """The arrival core gives exactly the observations recorded before it spent its budget through
    ``budget.TeamBudget`` (commit 0586004), for the same seeds and actions, resets included."""
    recorded = np.load(Path(__file__).parent / "data" / "arrival_observations.npz")[name]
    np.testing.assert_array_equal(rollout(ArrivalCore, **CONFIGS[name]), recorded)


@pytest.mark.parametrize("name", CONFIGS)
def test_arrival_built_through_the_wrappers_gives_the_recorded_observations(name):
    """The PettingZoo arrival env (base env + HideObservation + CommChannel) replays the recorded batched
    observations exactly, for the same seeds and actions, resets included."""
    recorded = np.load(Path(__file__).parent / "data" / "arrival_observations.npz")[name]
    np.testing.assert_array_equal(rollout(WrappedArrival, **CONFIGS[name]), recorded)


@pytest.mark.parametrize(
    "config",
    [{**config, "reward": reward} for config, reward in zip(CONFIGS.values(), ["paper", "original"] * 3)],
    ids=list(CONFIGS),
)
def test_arrival_built_through_the_wrappers_equals_the_batched_core(config):
    """Spaces, observations, rewards, truncations and the budget arithmetic (messages sent, budget left) of
    the wrapper path equal the vectorised core's step for step: the batched VecEnv may keep its fast path."""
    n_envs, max_steps = 3, 6
    core, wrapped = (
        ArrivalCore(n_envs, max_steps=max_steps, **config),
        WrappedArrival(n_envs, max_steps=max_steps, **config),
    )
    obs_space, action_space = arrival_spaces(core)
    for i, agent in enumerate(wrapped.envs[0].possible_agents):
        space = wrapped.envs[0].observation_space(agent)
        np.testing.assert_array_equal(space.low, obs_space.low[i])
        np.testing.assert_array_equal(space.high, obs_space.high[i])
        assert wrapped.envs[0].action_space(agent) == spaces.MultiDiscrete(action_space.nvec[i])
    np.testing.assert_array_equal(wrapped.reset(seeds=5), core.reset(seeds=5))
    rng = np.random.default_rng(0)
    for _ in range(2 * max_steps + 1):
        # Mostly talking, so that small budgets run out with simultaneous senders.
        actions = np.stack(
            [rng.integers(0, 5, (n_envs, core.n_agents)), rng.random((n_envs, core.n_agents)) < 0.7], -1
        )
        expected, got = core.step(actions.astype(np.int64)), wrapped.step(actions.astype(np.int64))
        for want, have in zip(expected[:3], got[:3]):
            np.testing.assert_array_equal(have, want)
        assert expected[3].keys() == got[3].keys()
        for key in expected[3]:
            np.testing.assert_array_equal(got[3][key], expected[3][key], err_msg=key)
        if expected[2].any():
            np.testing.assert_array_equal(
                wrapped.reset(np.flatnonzero(expected[2])), core.reset(np.flatnonzero(expected[2]))
            )
