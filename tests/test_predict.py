"""predict: actions in the env's own format, recurrent state carried between calls, reset on episode_start."""

import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, BoxTeamEnv, TinyParallelEnv, arrival
from gymnasium import spaces
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_rmaddpg import RecurrentMADDPG, make_multiagent_vec_env


def box_model(policy: str = "LstmPolicy", **net_kwargs) -> RecurrentMADDPG:
    return RecurrentMADDPG(policy, BoxTeamEnv(), policy_kwargs={**TINY_NET, **net_kwargs}, seed=0)


def two_observations(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    env = BoxTeamEnv()
    obs0, _ = env.reset(seed=seed)
    obs1, *_ = env.step(env.action_space.sample())
    return obs0, obs1


@pytest.mark.parametrize(
    ("policy", "net_kwargs", "recurrent_actor"),
    [
        ("LstmPolicy", {}, True),
        ("LstmPolicy", {"rnn_type": "gru"}, True),
        ("LstmPolicy", {"rnn_type": "gru", "recurrent_actor": False}, False),
        ("LstmPolicy", {"recurrent_critic": False}, True),
        ("LstmPolicy", {"recurrent_actor": False}, False),
        ("MlpPolicy", {}, False),
    ],
)
def test_state_is_carried_and_reset_on_episode_start(policy, net_kwargs, recurrent_actor):
    model = box_model(policy, **net_kwargs)
    obs0, obs1 = two_observations()
    action0, state = model.predict(obs0, deterministic=True)
    assert action0.shape == (2, 2) and model.action_space.contains(action0)
    width, parts = 16 if recurrent_actor else 0, 1 if net_kwargs.get("rnn_type") == "gru" else 2
    assert [s.shape for s in state] == [(2, 1, width)] * parts  # a GRU's state is (h,): no cell state

    carried, carried_state = model.predict(obs1, state=state, deterministic=True)
    fresh, fresh_state = model.predict(obs1, deterministic=True)
    reset, reset_state = model.predict(obs1, state=state, episode_start=np.array([True]), deterministic=True)
    np.testing.assert_array_equal(reset, fresh)
    np.testing.assert_array_equal(reset_state[0], fresh_state[0])
    if recurrent_actor:
        assert not np.allclose(carried, fresh), "the carried state did not change the action"
        assert not np.allclose(carried_state[0], fresh_state[0])
        # not resetting is the same as passing the state on
        kept, _ = model.predict(obs1, state=state, episode_start=np.array([False]), deterministic=True)
        np.testing.assert_array_equal(kept, carried)
    else:
        np.testing.assert_array_equal(carried, fresh)


def test_episode_start_resets_only_the_flagged_envs():
    model = box_model()
    envs = [BoxTeamEnv() for _ in range(3)]
    first = np.stack([env.reset(seed=i)[0] for i, env in enumerate(envs)])
    second = np.stack([env.step(env.action_space.sample())[0] for env in envs])
    _, state = model.predict(first, deterministic=True)
    assert state[0].shape == (2, 3, 16)
    starts = np.array([True, False, True])
    actions, _ = model.predict(second, state=state, episode_start=starts, deterministic=True)
    assert actions.shape == (3, 2, 2)
    for i in range(3):
        own_state = None if starts[i] else tuple(s[:, i : i + 1] for s in state)
        single, _ = model.predict(second[i], state=own_state, deterministic=True)
        np.testing.assert_allclose(actions[i], single, rtol=1e-6, atol=1e-6)


def test_single_and_batched_observations_agree():
    model = RecurrentMADDPG("LstmPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0)
    venv = arrival(2, seed=3)
    obs = venv.reset()
    batched, _ = model.predict(obs, deterministic=True)
    assert batched.shape == (2, 2, 2)
    for i in range(2):
        single, _ = model.predict(obs[i], deterministic=True)
        assert single.shape == (2, 2)
        np.testing.assert_array_equal(single, batched[i])
    venv.step(batched)  # the VecEnv takes them as they are


def test_stochastic_actions_vary_and_stay_in_bounds():
    model = box_model()
    obs0, _ = two_observations()
    deterministic = [model.predict(obs0, deterministic=True)[0] for _ in range(3)]
    np.testing.assert_array_equal(deterministic[0], deterministic[1])
    noisy = np.stack([model.predict(obs0)[0] for _ in range(20)])
    assert np.ptp(noisy, axis=0).min() > 0
    space = model.action_space
    assert np.all(noisy >= space.low) and np.all(noisy <= space.high)


def test_dict_observations_give_dict_actions():
    env = TinyParallelEnv()
    model = RecurrentMADDPG("LstmPolicy", TinyParallelEnv(), policy_kwargs=TINY_NET, seed=0)
    obs, _ = env.reset(seed=0)
    action, state = model.predict(obs, deterministic=True)
    assert set(action) == {"a", "b"}
    assert all(env.action_space(agent).contains(int(value)) for agent, value in action.items())
    venv = make_multiagent_vec_env(TinyParallelEnv, n_envs=2, seed=0)
    batch = venv.reset()
    actions, state = model.predict(batch, state=None, deterministic=True)
    assert len(actions) == 2 and all(set(a) == {"a", "b"} for a in actions)
    assert state[0].shape == (2, 2, 16)
    venv.step(actions)


def test_wrong_observation_shape_is_named():
    model = box_model()
    with pytest.raises(
        ValueError, match=r"observation has shape \(1, 2, 2\) for observation: expected \(2, 3\)"
    ):
        model.predict(np.zeros((1, 2, 2), dtype=np.float32))


def test_evaluate_policy_passes_the_state_through():
    """evaluate_policy feeds predict's state back with episode_start; a recurrent actor must score like a
    manual loop that does the same."""
    model = box_model()
    venv = make_multiagent_vec_env(BoxTeamEnv, n_envs=1, seed=5)
    mean, _ = evaluate_policy(model, venv, n_eval_episodes=2, deterministic=True)
    env, total, state = BoxTeamEnv(), [], None
    for episode in range(2):
        obs, _ = env.reset(seed=5) if episode == 0 else env.reset()
        done, ret, start = False, 0.0, np.array([True])
        while not done:
            action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            ret, done, start = ret + reward, terminated or truncated, np.array([False])
        total.append(ret)
    assert mean == pytest.approx(np.mean(total), rel=1e-5)


class ThreeAgentEnv(TinyParallelEnv):
    """Agents ``a`` and ``c`` alike, ``b`` different: groups that are not contiguous in agent order."""

    def __init__(self) -> None:
        super().__init__()
        self.possible_agents = ["a", "b", "c"]
        self._spaces = {
            "a": (spaces.Box(-1, 1, (2,), np.float32), spaces.Discrete(3)),
            "b": (spaces.Box(-1, 1, (4,), np.float32), spaces.MultiDiscrete([2, 4])),
            "c": (spaces.Box(-1, 1, (2,), np.float32), spaces.Discrete(3)),
        }

    def observation_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent][0]

    def action_space(self, agent: str) -> spaces.Space:
        return self._spaces[agent][1]


def test_interleaved_groups_keep_agent_order():
    model = RecurrentMADDPG("LstmPolicy", ThreeAgentEnv(), policy_kwargs=TINY_NET, seed=0)
    policy = model.policy
    assert policy.groups == [[0, 2], [1]]
    obs = th.as_tensor(np.random.default_rng(0).uniform(-1, 1, (5, 8)), dtype=th.float32)
    actions, encoding, _ = policy.act(obs, policy.initial_state(5).actor, deterministic=True)
    # critic encodings side by side in agent order: a (3), b (2 + 4), c (3)
    np.testing.assert_array_equal(encoding[:, 0:3].argmax(-1), actions[0])
    np.testing.assert_array_equal(encoding[:, 3:5].argmax(-1), actions[1][:, 0])
    np.testing.assert_array_equal(encoding[:, 5:9].argmax(-1), actions[1][:, 1])
    np.testing.assert_array_equal(encoding[:, 9:12].argmax(-1), actions[2])
    # each agent acts on its own columns only: changing b's observation changes only b's logits
    logits, _ = policy.actor_logits(obs.unsqueeze(1), policy.initial_state(5).actor)
    changed = obs.clone()
    changed[:, 2:6] += 1.0
    logits_changed, _ = policy.actor_logits(changed.unsqueeze(1), policy.initial_state(5).actor)
    th.testing.assert_close(logits[0], logits_changed[0])
    assert not th.allclose(logits[1], logits_changed[1])
    # a state carried step by step equals one unroll of both steps: states come back in agent order
    two_steps = th.stack([obs, changed], dim=1)
    unrolled, final = policy.actor_logits(two_steps, policy.initial_state(5).actor)
    _, state = policy.actor_logits(two_steps[:, :1], policy.initial_state(5).actor)
    second, final_stepwise = policy.actor_logits(two_steps[:, 1:], state)
    for whole, step in zip(unrolled, second):
        th.testing.assert_close(whole[:, :, 1:], step)
    th.testing.assert_close(final[0], final_stepwise[0])
    # critic i's action input replaces only agent i's slot
    own = policy.replace_own_actions(th.zeros(5, 1, 12), th.ones(5, 1, 12))
    np.testing.assert_array_equal(own[:, 0, 0].sum(-1), [3, 6, 3])
    np.testing.assert_array_equal(own[1, 0, 0, 3:9], 1.0)
    learn_model = RecurrentMADDPG("LstmPolicy", ThreeAgentEnv(), policy_kwargs=TINY_NET, seed=0, **TINY)
    learn_model.learn(40)
    assert learn_model._n_updates > 0
