"""Tests of the simultaneous-arrival env: observations, reward, seeding and the three views (its budget rule
is tested in test_budget.py, together with the communication wrapper's)."""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test

from sb3_rmaddpg.envs import (
    ENV_ID,
    ArrivalCore,
    ArrivalVecEnv,
    SimultaneousArrivalEnv,
    make_arrival_vec_env,
    register_envs,
)
from sb3_rmaddpg.envs.arrival import STEP_SIZE
from sb3_rmaddpg.envs.arrival_v0 import parallel_env
from sb3_rmaddpg.envs.rendering import render_frame

NONE, PLUS_X, MINUS_X, PLUS_Y, MINUS_Y = range(5)
SILENT, TALK = 0, 1


def joint_actions(physical: int | list[int], verbal: int | list[int], n_envs: int = 1, n_agents: int = 2):
    """Actions ``(n_envs, n_agents, 2)`` with the same per-agent choice in every env."""
    actions = np.empty((n_envs, n_agents, 2), dtype=np.int64)
    actions[..., 0] = physical
    actions[..., 1] = verbal
    return actions


def message_slots(obs: np.ndarray) -> np.ndarray:
    """Teammate slots of ``(..., n_agents, obs_dim)`` observations as ``(..., n_agents, n_agents - 1, 2)``."""
    return obs[..., 4:-1].reshape(*obs.shape[:-1], -1, 2)


def test_partial_message_is_the_senders_position_after_its_move():
    core = ArrivalCore(1, observability="partial")
    obs = core.reset(seeds=2)
    np.testing.assert_array_equal(message_slots(obs), -1.0)
    before = core.positions[0, 0].copy()
    obs, _, _, _ = core.step(joint_actions([PLUS_Y, NONE], [TALK, SILENT]))
    after = (before + np.array([0.0, STEP_SIZE])).astype(np.float32)
    np.testing.assert_array_equal(message_slots(obs)[0, 1, 0], after)
    np.testing.assert_array_equal(message_slots(obs)[0, 0, 0], -1.0)
    obs, _, _, _ = core.step(joint_actions(NONE, SILENT))
    np.testing.assert_array_equal(message_slots(obs), -1.0)


def test_full_observation_always_shows_teammates():
    core = ArrivalCore(1, n_agents=3, observability="full", comm_budget=0)
    obs = core.reset(seeds=3)
    for _ in range(2):
        positions = core.positions[0].astype(np.float32)
        slots = message_slots(obs)[0]
        np.testing.assert_array_equal(slots[0], positions[[1, 2]])
        np.testing.assert_array_equal(slots[1], positions[[0, 2]])
        np.testing.assert_array_equal(slots[2], positions[[0, 1]])
        obs, _, _, _ = core.step(joint_actions(PLUS_X, TALK, n_agents=3))


@pytest.mark.parametrize(
    ("positions", "paper", "original", "team_diff"),
    [
        # distances 0.5 and 1: paper 1.5 + 0.5, original 0.25 + 1 + 2 * 0.5
        ([[0.3, 0.4], [0.0, -1.0]], -2.0, -2.25, 0.5),
        # distances 0.5, 1 and 1: pairs 0.5 + 0.5 + 0
        ([[0.3, 0.4], [0.0, -1.0], [0.6, 0.8]], -3.5, -4.25, 1.0),
    ],
)
def test_reward_matches_the_formula(positions, paper, original, team_diff):
    goal = np.array([0.5, -0.25])
    for reward, expected in (("paper", paper), ("original", original)):
        core = ArrivalCore(1, n_agents=len(positions), reward=reward)
        core.reset(seeds=0)
        core.goal[0] = goal
        core.positions[0] = np.array(positions) + goal
        _, rewards, _, metrics = core.step(joint_actions(NONE, SILENT, n_agents=len(positions)))
        assert rewards.dtype == np.float32
        np.testing.assert_allclose(rewards, expected, rtol=1e-6)
        np.testing.assert_allclose(metrics["team_diff"], team_diff, rtol=1e-12)
        np.testing.assert_allclose(metrics["team_dist"], -paper - team_diff, rtol=1e-12)


def test_reward_uses_the_moved_positions():
    core = ArrivalCore(1)
    core.reset(seeds=0)
    core.goal[0] = [0.0, 0.0]
    core.positions[0] = [[0.5, 0.0], [0.0, -0.5]]
    _, rewards, _, _ = core.step(joint_actions([MINUS_X, PLUS_Y], SILENT))
    np.testing.assert_allclose(rewards, -2 * (0.5 - STEP_SIZE), rtol=1e-6)


def test_each_physical_action_moves_exactly_one_step():
    moves = {NONE: (0, 0), PLUS_X: (1, 0), MINUS_X: (-1, 0), PLUS_Y: (0, 1), MINUS_Y: (0, -1)}
    core = ArrivalCore(len(moves))
    core.reset(seeds=4)
    start = core.positions.copy()
    actions = np.zeros((len(moves), 2, 2), dtype=np.int64)
    actions[..., 0] = np.array(list(moves))[:, None]  # env k: both agents take physical action k
    core.step(actions)
    expected = STEP_SIZE * np.array(list(moves.values()), dtype=float)[:, None, :]
    np.testing.assert_allclose(core.positions - start, np.broadcast_to(expected, start.shape), atol=1e-15)
    # No momentum: standing still after a move keeps the position.
    moved = core.positions.copy()
    core.step(joint_actions(NONE, SILENT, n_envs=len(moves)))
    np.testing.assert_array_equal(core.positions, moved)


def test_truncation_at_max_steps():
    env = SimultaneousArrivalEnv(max_steps=5)
    env.reset(seed=0)
    flags = [env.step(env.action_space.sample())[2:4] for _ in range(5)]
    assert flags == [(False, False)] * 4 + [(False, True)]


def test_observations_stay_in_the_space_at_the_edge():
    env = SimultaneousArrivalEnv(max_steps=100)
    obs, _ = env.reset(seed=5)
    for _ in range(100):
        obs, *_ = env.step(joint_actions(MINUS_X, TALK)[0])
        assert env.observation_space.contains(obs)


def rollout(env: SimultaneousArrivalEnv, seed: int, actions: np.ndarray) -> list:
    trajectory = [env.reset(seed=seed)[0]]
    for action in actions:
        obs, reward, _, truncated, info = env.step(action)
        trajectory += [obs, reward, info]
        if truncated:
            trajectory.append(env.reset()[0])
    return trajectory


def random_actions(n_steps: int, n_envs: int = 1, seed: int = 0, n_agents: int = 2) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, [5, 2], size=(n_steps, n_envs, n_agents, 2))


def test_seeding_reproduces():
    actions = random_actions(12)[:, 0]
    env = SimultaneousArrivalEnv(max_steps=5)
    first, again, other = rollout(env, 7, actions), rollout(env, 7, actions), rollout(env, 8, actions)
    np.testing.assert_equal(first, again)
    assert not np.array_equal(first[0], other[0])
    # A batch seeded s gives env k the seed s + k, whatever the batch size.
    small, large = ArrivalCore(2).reset(seeds=3), ArrivalCore(5).reset(seeds=3)
    np.testing.assert_array_equal(small, large[:2])
    np.testing.assert_array_equal(large[4], env.reset(seed=7)[0])


@pytest.mark.parametrize(
    "duplicate", [lambda core: pickle.loads(pickle.dumps(core)), copy.deepcopy], ids=["pickle", "deepcopy"]
)
def test_a_copied_core_resets_and_steps_like_the_original(duplicate):
    """A copy taken mid-episode continues exactly as the original, resets included (the positions and goal
    must stay views of the copy's own state, not arrays of their own)."""
    core = ArrivalCore(3, n_agents=3, comm_budget=4, max_steps=4)
    core.reset(seeds=1)
    actions = random_actions(12, n_envs=3, n_agents=3)
    core.step(actions[0])
    clone = duplicate(core)
    for k, batch in enumerate(actions[1:]):
        expected, got = core.step(batch), clone.step(batch)
        for want, have in zip(expected[:3], got[:3]):
            np.testing.assert_array_equal(have, want)
        for key in expected[3]:
            np.testing.assert_array_equal(got[3][key], expected[3][key])
        done = np.flatnonzero(expected[2]) if k != 1 else [1]  # a reset mid-episode too
        if len(done):
            np.testing.assert_array_equal(clone.reset(done), core.reset(done))
        np.testing.assert_array_equal(clone.positions, core.positions)
        np.testing.assert_array_equal(clone.goal, core.goal)
    assert not np.shares_memory(clone.positions, core.positions)


def test_the_three_views_agree():
    n_envs, seed, max_steps = 3, 11, 4
    actions = random_actions(9, n_envs)
    vec_env = make_arrival_vec_env(n_envs, seed=seed, max_steps=max_steps)
    vec_obs = [vec_env.reset()]
    vec_steps = [vec_env.step(batch) for batch in actions]
    for k in range(n_envs):
        gym_env = SimultaneousArrivalEnv(max_steps=max_steps)
        zoo_env = parallel_env(max_steps=max_steps)
        gym_obs, _ = gym_env.reset(seed=seed + k)
        zoo_obs, _ = zoo_env.reset(seed=seed + k)
        np.testing.assert_array_equal(vec_obs[0][k], gym_obs)
        np.testing.assert_array_equal(np.stack(list(zoo_obs.values())), gym_obs)
        for batch, (obs, rewards, dones, infos) in zip(actions, vec_steps):
            gym_obs, gym_reward, _, truncated, gym_info = gym_env.step(batch[k])
            zoo_obs, zoo_rewards, _, _, zoo_infos = zoo_env.step(dict(zip(zoo_env.possible_agents, batch[k])))
            assert rewards[k] == np.float32(gym_reward) and set(zoo_rewards.values()) == {gym_reward}
            assert all(info == gym_info for info in zoo_infos.values())
            assert {key: infos[k][key] for key in gym_info} == gym_info
            np.testing.assert_array_equal(np.stack(list(zoo_obs.values())), gym_obs)
            assert dones[k] == truncated
            if truncated:
                np.testing.assert_array_equal(infos[k]["terminal_observation"], gym_obs)
                gym_obs, _ = gym_env.reset()
                zoo_env.reset()
            np.testing.assert_array_equal(obs[k], gym_obs)


def test_vec_env_auto_resets_like_sb3():
    vec_env = ArrivalVecEnv(2, max_steps=2)
    gym_env = SimultaneousArrivalEnv(max_steps=2)
    assert vec_env.observation_space == gym_env.observation_space
    assert vec_env.action_space == gym_env.action_space
    vec_env.seed(0)
    first = vec_env.reset()
    obs, _, dones, infos = vec_env.step(joint_actions(PLUS_X, TALK, n_envs=2))
    assert not dones.any() and "terminal_observation" not in infos[0]
    obs, rewards, dones, infos = vec_env.step(joint_actions(PLUS_X, TALK, n_envs=2))
    assert dones.all() and rewards.dtype == np.float32 and isinstance(infos, list)
    for k in range(2):
        assert infos[k]["TimeLimit.truncated"] is True
        np.testing.assert_allclose(
            infos[k]["terminal_observation"][:, 0], first[k, :, 0] + 2 * STEP_SIZE, rtol=1e-6
        )
        assert isinstance(infos[k]["messages_sent"], int) and infos[k]["messages_sent"] == 4
    assert not np.array_equal(obs, first) and (message_slots(obs) == -1).all() and (obs[..., -1] == 1).all()
    assert not vec_env.core.sent.any()  # a renderer shows no message on a fresh episode


def test_vec_env_shares_attributes():
    vec_env = ArrivalVecEnv(3)
    assert vec_env.get_attr("render_mode") == [None] * 3
    assert vec_env.env_is_wrapped(gym.Wrapper, indices=[0, 2]) == [False, False]
    vec_env.set_attr("render_mode", "rgb_array")
    assert vec_env.get_attr("render_mode", indices=1) == ["rgb_array"]
    with pytest.raises(ValueError, match="indices"):
        vec_env.set_attr("render_mode", None, indices=[1])


def test_gymnasium_and_pettingzoo_checkers():
    check_env(SimultaneousArrivalEnv(n_agents=3, comm_budget=None))
    register_envs()
    register_envs()
    check_env(gym.make(ENV_ID, render_mode="rgb_array", max_steps=10).unwrapped)
    parallel_api_test(parallel_env(max_steps=20), num_cycles=30)
    zoo_env = parallel_env(max_steps=1)
    zoo_env.reset(seed=0)
    zoo_env.step({agent: zoo_env.action_space(agent).sample() for agent in zoo_env.agents})
    assert zoo_env.agents == []


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"n_agents": 1}, "n_agents"),
        ({"n_agents": 2.0}, "n_agents"),
        ({"observability": "none"}, "observability"),
        ({"comm_budget": -1}, "comm_budget"),
        ({"comm_budget": 2.5}, "comm_budget"),
        ({"max_steps": 0}, "max_steps"),
        ({"reward": "sparse"}, "reward"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_arguments_name_the_argument(kwargs, name):
    for make in (SimultaneousArrivalEnv, parallel_env, lambda **kw: ArrivalVecEnv(2, **kw)):
        with pytest.raises(ValueError, match=name):
            make(**kwargs)


@pytest.mark.parametrize(
    ("action", "message"),
    [
        (np.zeros((3, 2), dtype=int), "shape"),
        (np.zeros((2, 2)), "integer"),
        ([[5, 0], [0, 0]], r"\[0, 5\)"),
        ([[-1, 0], [0, 0]], r"\[0, 5\)"),
        ([[0, 2], [0, 0]], r"\[0, 2\)"),
    ],
)
def test_bad_actions_raise(action, message):
    env = SimultaneousArrivalEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_rendering():
    env = SimultaneousArrivalEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 4  # background, goal and two agents
    env.step(joint_actions(PLUS_X, SILENT)[0])
    assert not np.array_equal(env.render(), frame)
    core = env.core
    silent = render_frame(core.positions[0], core.goal[0], np.array([False, False]))
    ringed = render_frame(core.positions[0], core.goal[0], np.array([True, False]))
    assert (ringed != silent).any(axis=-1).sum() > 50
    with pytest.warns(UserWarning, match="render_mode"):
        assert SimultaneousArrivalEnv().render() is None
    images = ArrivalVecEnv(2, render_mode="rgb_array").get_images()
    assert len(images) == 2 and images[0].shape == frame.shape
    # The PettingZoo view rings the agents whose message its channel delivered in the last step.
    zoo_env = parallel_env(render_mode="rgb_array")
    zoo_env.reset(seed=0)
    zoo_env.step({"agent_0": [PLUS_X, TALK], "agent_1": [NONE, SILENT]})
    core = zoo_env.base.env.core
    ringed = render_frame(core.positions[0], core.goal[0], np.array([True, False]))
    np.testing.assert_array_equal(zoo_env.render(), ringed)
