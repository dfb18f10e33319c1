"""The reference teams of ``sb3_rmaddpg.envs.scripted`` on hand-made arrival observations and on envs."""

import numpy as np
from mpe2 import simple_spread_v4

from sb3_rmaddpg import make_arrival_vec_env, make_multiagent_vec_env
from sb3_rmaddpg.envs.arrival import STEP_SIZE
from sb3_rmaddpg.envs.scripted import RandomTeam, StandStill, StraightToGoal

# [own x, own y, goal x, goal y, teammate slot (x, y), budget] of two agents in one env
OBS = np.array(
    [
        [[0.0, 0.0, 0.5, -0.2, -1.0, -1.0, 1.0], [0.5, -0.2 + STEP_SIZE / 4, 0.5, -0.2, -1.0, -1.0, 1.0]],
    ]
)


def test_straight_to_goal_steps_along_the_larger_gap_and_may_stop_there() -> None:
    actions, state = StraightToGoal().predict(OBS)
    assert state is None
    # agent 0: +x is the larger gap; agent 1 is within half a step of the goal, yet steps (-y) and jitters
    assert actions.tolist() == [[[1, 0], [4, 0]]]
    stopping, _ = StraightToGoal(stop_at_goal=True).predict(OBS)
    assert stopping.tolist() == [[[1, 0], [0, 0]]]


def test_stand_still_never_moves_nor_speaks() -> None:
    actions, _ = StandStill().predict(np.repeat(OBS, 3, axis=0))
    assert actions.shape == (3, 2, 2) and not actions.any()


def test_random_team_is_seeded_and_acts_in_the_env() -> None:
    env = make_arrival_vec_env(4, seed=0)
    obs = env.reset()
    first, _ = RandomTeam(env.action_space, seed=3).predict(obs, None, None, False)
    again, _ = RandomTeam(env.action_space, seed=3).predict(obs, None, None, False)
    other, _ = RandomTeam(env.action_space, seed=4).predict(obs, None, None, False)
    assert first.shape == (4, *env.action_space.shape) and (first == again).all() and (first != other).any()
    assert all(env.action_space.contains(action) for action in first)
    env.step(first)


def test_random_team_acts_in_envs_with_dict_spaces() -> None:
    """A PettingZoo env's joint spaces are Dicts: one sample per env, as a list (the VecEnv's format)."""
    env = make_multiagent_vec_env(simple_spread_v4.parallel_env, n_envs=3, seed=0, env_kwargs={"N": 2})
    actions, _ = RandomTeam(env.action_space, seed=0).predict(env.reset(), None, None, False)
    assert isinstance(actions, list) and len(actions) == 3
    assert all(env.action_space.contains(action) for action in actions)
    env.step(actions)
