"""TeamReward: every agent gets the team's reward, the team return is unchanged, the rest passes through."""

from functools import partial

import numpy as np
import pytest
from mpe2 import simple_reference_v3, simple_spread_v4
from stable_baselines3.common.vec_env import VecEnv

from benchmarks.harness.evaluation import paired_returns
from sb3_rmaddpg import make_multiagent_vec_env
from sb3_rmaddpg.envs.mpe_scripted import REFERENCE_TEAMS
from sb3_rmaddpg.envs.rewards import TeamReward


@pytest.mark.parametrize("aggregate", ["mean", "sum"])
def test_every_agent_gets_the_mean_or_sum_of_the_steps_rewards(aggregate: str) -> None:
    env, wrapped = (simple_reference_v3.parallel_env(max_cycles=5) for _ in range(2))
    wrapped = TeamReward(wrapped, aggregate=aggregate)
    obs, _ = env.reset(seed=3)
    obs_w, _ = wrapped.reset(seed=3)
    rng = np.random.default_rng(0)
    while env.agents:
        actions = {agent: int(rng.integers(50)) for agent in env.agents}
        obs, rewards, *_ = env.step(actions)
        obs_w, rewards_w, *_ = wrapped.step(actions)
        values = np.array(list(rewards.values()))
        assert len(set(values.round(6))) > 1  # each agent's local term is another distance
        team = values.mean() if aggregate == "mean" else values.sum()
        assert rewards_w == pytest.approx(dict.fromkeys(rewards, team))
        assert all(np.array_equal(obs[a], obs_w[a]) for a in obs)
    np.testing.assert_array_equal(env.state(), wrapped.state())


def test_the_team_return_on_fixed_episodes_is_the_envs_own() -> None:
    """The studies score the mean over agents of their returns; under the mean team reward it is the same."""
    raw = partial(simple_reference_v3.parallel_env, max_cycles=25)

    def make(wrap: bool, n_envs: int, seed: int) -> VecEnv:
        return make_multiagent_vec_env(
            (lambda **kw: TeamReward(raw(**kw))) if wrap else raw, n_envs=n_envs, seed=seed
        )

    team = REFERENCE_TEAMS["simple_reference"]["say the other's goal"]()
    ours, theirs = (paired_returns(team, partial(make, wrap), 20) for wrap in (True, False))
    np.testing.assert_allclose(ours, theirs)


def test_an_unknown_aggregate_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="aggregate must be one of"):
        TeamReward(simple_spread_v4.parallel_env(), aggregate="max")  # type: ignore[arg-type]


def test_the_field_studys_team_learner_trains_every_agent_on_the_team_reward() -> None:
    from benchmarks.studies import field

    for learner, shared in (("rmaddpg", False), ("rmaddpg-team", True), ("rmaddpg-team-nstep3", True)):
        env = field.make_model(learner, "simple_reference", 0).env
        env.reset()
        _, rewards, _, infos = env.step([env.action_space.sample() for _ in range(env.num_envs)])
        per_agent = np.array([info["agent_rewards"] for info in infos])
        np.testing.assert_allclose(per_agent.mean(axis=1), rewards, rtol=1e-6)
        assert np.allclose(per_agent[:, 0], per_agent[:, 1]) == shared
