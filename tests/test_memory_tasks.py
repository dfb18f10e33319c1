"""The memory tasks: the arrival core's memory settings (against their rule and the PettingZoo view), the
ShowFirstSteps wrapper on mpe2, the reference teams, the shared-policy baseline's adapter, and bad values."""

from functools import partial

import numpy as np
import pytest
from mpe2 import simple_spread_v4
from pettingzoo.test import parallel_api_test

from sb3_rmaddpg import make_arrival_vec_env
from sb3_rmaddpg.common.evaluation import evaluate_metrics
from sb3_rmaddpg.envs import ArrivalCore
from sb3_rmaddpg.envs.arrival import NO_MESSAGE
from sb3_rmaddpg.envs.arrival_v0 import parallel_env
from sb3_rmaddpg.envs.channel import HideObservation, ShowFirstSteps
from sb3_rmaddpg.envs.scripted import GoalSeekers
from sb3_rmaddpg.envs.speaker_listener import LISTENER, SpeakerListenerTeam, memory_speaker_listener

SETTINGS = [
    {"goal_steps": 1, "comm_budget": 0},
    {"goal_steps": 3, "comm_budget": 2},
    {"goal_seen_by": "agent_0", "message": "goal", "comm_budget": 1},
    {"goal_seen_by": "agent_0", "message": "goal", "comm_budget": 4, "goal_steps": 2, "n_agents": 3},
    {"observability": "full", "goal_steps": 2, "n_agents": 3},
]


def expected_goal_view(core: ArrivalCore, step: int) -> np.ndarray:
    """The rule, written out: agent i sees the goal at ``step`` iff it is an observer and step < k."""
    observers = (
        np.arange(core.n_agents) == 0 if core.goal_seen_by == "agent_0" else np.ones(core.n_agents, bool)
    )
    shown = observers & (core.goal_steps is None or step < core.goal_steps)
    return np.where(shown[:, None], core.goal[0], NO_MESSAGE)


@pytest.mark.parametrize("settings", SETTINGS, ids=str)
def test_memory_settings_follow_their_rule_and_match_the_pettingzoo_view(settings):
    core, view = ArrivalCore(1, max_steps=12, **settings), parallel_env(max_steps=12, **settings)
    rng = np.random.default_rng(0)
    for seed in (3, 4):  # two episodes: the second checks that reset shows the goal again
        obs, pz_obs = core.reset(seeds=[seed]), view.reset(seed=seed)[0]
        for step in range(12):
            np.testing.assert_allclose(obs[0][:, 2:4], expected_goal_view(core, step), rtol=1e-6)
            np.testing.assert_array_equal(obs[0], np.stack([pz_obs[agent] for agent in view.possible_agents]))
            actions = rng.integers(0, [5, 2], size=(1, core.n_agents, 2))
            obs, reward, _, _ = core.step(actions)
            pz_obs, pz_reward, *_ = view.step({a: actions[0, i] for i, a in enumerate(view.possible_agents)})
            assert reward[0] == pytest.approx(pz_reward["agent_0"])


def test_first_k_steps_hide_exactly_from_step_k_on():
    core = ArrivalCore(2, goal_steps=3, comm_budget=0, max_steps=10)
    obs = core.reset(seeds=0)
    seen = [bool((obs[:, :, 2:4] != NO_MESSAGE).all())]
    for _ in range(6):
        obs = core.step(np.zeros((2, 2, 2), dtype=int))[0]
        seen.append(bool((obs[:, :, 2:4] != NO_MESSAGE).all()))
        assert (obs[:, :, 2:4] == NO_MESSAGE).all() or (obs[:, :, 2:4] != NO_MESSAGE).all()
    assert seen == [True, True, True, False, False, False, False]
    core.reset([1])  # env 1 starts again and sees the goal; env 0 stays hidden
    obs = core.observe()
    np.testing.assert_allclose(obs[1, :, 2:4], np.tile(core.goal[1], (2, 1)), rtol=1e-6)
    assert (obs[0, :, 2:4] == NO_MESSAGE).all()


def test_a_budget_of_one_delivers_exactly_one_goal_message():
    core = ArrivalCore(1, goal_seen_by="agent_0", message="goal", comm_budget=1, max_steps=10)
    obs = core.reset(seeds=7)
    assert (obs[0, 1, 2:4] == NO_MESSAGE).all()
    np.testing.assert_allclose(obs[0, 0, 2:4], core.goal[0], rtol=1e-6)
    delivered = []
    for _ in range(10):
        obs, _, _, metrics = core.step(np.array([[[0, 1], [0, 1]]]))  # both ask to speak every step
        delivered.append(obs[0, 1, 4:6].copy())
    heard = [slot for slot in delivered if (slot != NO_MESSAGE).any()]
    assert len(heard) == 1 and metrics["messages_sent"][0] == 1
    np.testing.assert_allclose(heard[0], core.goal[0], rtol=1e-6)


def test_step_before_reset_is_refused():
    core = ArrivalCore(2)
    with pytest.raises(RuntimeError, match="before reset"):
        core.step(np.zeros((2, 2, 2), dtype=int))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"goal_steps": 0}, "goal_steps"),
        ({"goal_steps": 101}, "goal_steps"),
        ({"goal_steps": 2.5}, "goal_steps"),
        ({"goal_seen_by": "agent_1"}, "goal_seen_by"),
        ({"goal_seen_by": "agent_0", "n_agents": 1}, "n_agents"),
        ({"message": "velocity"}, "message"),
        ({"message": "goal", "observability": "full"}, "message='goal' needs observability='partial'"),
    ],
)
def test_bad_memory_settings_name_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ArrivalCore(1, **kwargs)
    with pytest.raises(ValueError, match=match):
        parallel_env(**kwargs)


def spread() -> simple_spread_v4.parallel_env:
    return simple_spread_v4.parallel_env(N=3, max_cycles=10)


@pytest.mark.parametrize(
    "make",
    [
        lambda: memory_speaker_listener(max_cycles=10),
        lambda: ShowFirstSteps(spread(), {"landmarks": slice(4, 10)}, steps=2, agents=["agent_1"]),
        lambda: HideObservation(spread(), {"velocity": slice(0, 2)}, agents=["agent_0", "agent_2"]),
    ],
    ids=["speaker-listener", "show-first-steps", "hide-some-agents"],
)
def test_memory_wrappers_keep_the_parallel_api(make):
    parallel_api_test(make(), num_cycles=15)


def test_show_first_steps_masks_only_the_named_agents_from_step_k():
    env = ShowFirstSteps(spread(), {"landmarks": slice(4, 10)}, steps=2, fill=0.0, agents=["agent_1"])
    raw = spread()
    obs, raw_obs = env.reset(seed=1)[0], raw.reset(seed=1)[0]
    for step in range(5):
        for agent in env.possible_agents:
            masked = agent == "agent_1" and step >= 2
            expected = raw_obs[agent].copy()
            if masked:
                expected[4:10] = 0.0
            np.testing.assert_array_equal(obs[agent], expected)
        actions = dict.fromkeys(env.possible_agents, 1)
        obs, raw_obs = env.step(actions)[0], raw.step(actions)[0]


def test_speaker_listener_hears_the_first_word_only_and_has_no_velocity():
    env = memory_speaker_listener(max_cycles=10)
    assert env.observation_space(LISTENER).shape == (9,)  # 11 less the velocity
    env.reset(seed=0)
    heard = [env.step({"speaker_0": 2, LISTENER: 0})[0][LISTENER][6:9] for _ in range(4)]
    np.testing.assert_array_equal(heard[0], [0, 0, 1])  # the word of step 0, in the observation of step 1
    assert all((word == 0).all() for word in heard[1:])


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ShowFirstSteps(spread(), {"goal": slice(0, 2)}, steps=0), "steps must be an int >= 1"),
        (lambda: ShowFirstSteps(spread(), {"goal": slice(0, 2)}, steps=11), "episode length 10"),
        (lambda: ShowFirstSteps(spread(), {"goal": slice(0, 2)}, agents=["agent_9"]), "agents must be"),
        (lambda: ShowFirstSteps(spread(), {}, steps=1), "shown must be a non-empty mapping"),
        (lambda: ShowFirstSteps(spread(), {"goal": slice(40, 50)}), r"shown\['goal'\]"),
        (lambda: HideObservation(spread(), {"v": slice(0, 2)}, agents=[]), "agents must be"),
        (lambda: memory_speaker_listener(message_steps=0, max_cycles=10), "steps must be"),
    ],
)
def test_bad_wrapper_arguments_name_the_argument(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_remembering_teams_beat_the_memoryless_ones_where_the_task_needs_memory():
    """The references' order is what makes the tasks memory tasks: a memoryless team pays for forgetting."""

    def score(team, **settings):
        env = make_arrival_vec_env(40, seed=1_000_000, max_steps=100, **settings)
        return evaluate_metrics(team, env, 40)["reward"].mean()

    first_step = {"goal_steps": 1, "comm_budget": 0}
    assert score(GoalSeekers(True), **first_step) > score(GoalSeekers(False), **first_step) + 50
    one_message = {"goal_seen_by": "agent_0", "message": "goal", "comm_budget": 1}
    remember, forget = GoalSeekers(True, goal_messages=True), GoalSeekers(False, goal_messages=True)
    assert score(remember, **one_message) > score(forget, **one_message) + 50
    # With a message every step the memoryless team does as well: communication replaces memory.
    every_step = {**one_message, "comm_budget": 100}
    assert score(forget, **every_step) == pytest.approx(score(remember, **every_step), abs=1.0)


def test_the_remembering_listener_beats_the_memoryless_one():
    from sb3_rmaddpg.common.env_adapter import make_multiagent_vec_env

    def score(team):
        env = make_multiagent_vec_env(
            partial(memory_speaker_listener, max_cycles=25), n_envs=40, seed=1_000_000
        )
        return evaluate_metrics(team, env, 40)["reward"].mean()

    assert score(SpeakerListenerTeam(memory=True)) > score(SpeakerListenerTeam(memory=False)) + 3


def test_the_shared_policy_baseline_seeds_reproducibly():
    sb3_contrib = pytest.importorskip("sb3_contrib")
    from sb3_rmaddpg.baselines import SharedPolicyTeam, SharedPolicyVecEnv, shared_policy_vec_env

    make = partial(parallel_env, goal_steps=1, comm_budget=0, max_steps=20)

    def trained_actions():
        env = shared_policy_vec_env(make, 2, seed=0)
        model = sb3_contrib.RecurrentPPO(
            "MlpLstmPolicy",
            env,
            n_steps=16,
            batch_size=32,
            n_epochs=1,
            seed=0,
            policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]},
        )
        model.learn(64)
        probe = SharedPolicyVecEnv(make, 3)
        probe.seed(5)
        return model, model.predict(probe.reset(), deterministic=False)[0]

    (model, first), (_, second) = trained_actions(), trained_actions()
    np.testing.assert_array_equal(first, second)
    # The team adapter acts as the agents-as-envs env does, on the batched core's identical observations.
    team_obs = make_arrival_vec_env(3, seed=5, goal_steps=1, comm_budget=0, max_steps=20).reset()
    probe = SharedPolicyVecEnv(make, 3)
    probe.seed(5)
    agent_obs = probe.reset()
    np.testing.assert_array_equal(team_obs.reshape(6, -1), agent_obs)
    team_actions, _ = SharedPolicyTeam(model).predict(team_obs, None, np.ones(3, bool), deterministic=True)
    np.testing.assert_array_equal(
        team_actions.reshape(6, -1), model.predict(agent_obs, deterministic=True)[0]
    )


def test_the_shared_policy_env_marks_truncation_for_bootstrapping():
    pytest.importorskip("supersuit")
    from sb3_rmaddpg.baselines import SharedPolicyVecEnv

    env = SharedPolicyVecEnv(partial(parallel_env, max_steps=3), 2)
    env.seed(0)
    env.reset()
    for _ in range(3):
        _, _, dones, infos = env.step(np.zeros((4, 2), dtype=int))
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
