"""The policy contract: a policy saved and loaded on its own acts as its model, old zips still load and act as
they did when saved, and :class:`AgentLayout` is the index arithmetic of groups of equal agents."""

import pathlib

import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, arrival
from gymnasium import spaces

from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.common.distributions import make_codec
from sb3_rmaddpg.common.layout import AgentLayout
from sb3_rmaddpg.rmaddpg.policies import LstmPolicy, MlpPolicy

DATA = pathlib.Path(__file__).parent / "data"
POLICIES = {"LstmPolicy": LstmPolicy, "MlpPolicy": MlpPolicy}


def trajectory(venv, steps: int = 12) -> list[tuple[np.ndarray, np.ndarray]]:
    """``(observation, episode_start)`` along ``steps`` seeded random steps of ``venv``, resets included."""
    rng = np.random.default_rng(0)
    obs, starts, out = venv.reset(), np.ones(venv.num_envs, dtype=bool), []
    for _ in range(steps):
        out.append((obs, starts))
        space = venv.action_space
        obs, _, starts, _ = venv.step(rng.integers(0, space.nvec, size=(venv.num_envs, *space.shape)))
    return out


def predictions(actor, steps: list, deterministic: bool = True, seed: int = 5) -> list:
    """``actor.predict`` along ``steps`` with the state carried, from one seed of NumPy's global RNG
    (stochastic actions draw from it)."""
    np.random.seed(seed)
    state, out = None, []
    for obs, starts in steps:
        action, state = actor.predict(obs, state=state, episode_start=starts, deterministic=deterministic)
        out.append((action, state))
    return out


def assert_same_predictions(a: list, b: list) -> None:
    for (action_a, state_a), (action_b, state_b) in zip(a, b, strict=True):
        np.testing.assert_array_equal(action_a, action_b)
        for sa, sb in zip(state_a, state_b, strict=True):
            np.testing.assert_array_equal(sa, sb)


@pytest.mark.parametrize("policy", ["LstmPolicy", "MlpPolicy"])
@pytest.mark.parametrize("observability", ["partial", "full"])
@pytest.mark.parametrize("deterministic", [True, False])
def test_loaded_policy_predicts_as_the_model(tmp_path, policy, observability, deterministic):
    model = RecurrentMADDPG(
        policy, arrival(2, observability=observability), policy_kwargs=TINY_NET, seed=0, **TINY
    )
    model.learn(40)
    model.policy.save(tmp_path / "policy.zip")
    loaded = POLICIES[policy].load(tmp_path / "policy.zip")
    steps = trajectory(arrival(2, seed=3, max_steps=5, observability=observability))
    expected = predictions(model, steps, deterministic)
    assert_same_predictions(expected, predictions(loaded, steps, deterministic))
    if policy == "LstmPolicy":  # the comparison covers a carried (non-zero) state
        assert not np.array_equal(expected[-1][1][0], np.zeros_like(expected[-1][1][0]))


def test_episode_start_resets_the_state_of_a_loaded_policy(tmp_path):
    model = RecurrentMADDPG("LstmPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0, **TINY)
    model.policy.save(tmp_path / "policy.zip")
    policy = LstmPolicy.load(tmp_path / "policy.zip")
    (first, _), (second, _) = trajectory(arrival(2, seed=3), steps=2)
    _, state = policy.predict(first, deterministic=True)
    fresh, fresh_state = policy.predict(second, deterministic=True)
    carried, carried_state = policy.predict(second, state=state, deterministic=True)
    starts = np.array([True, False])
    reset, reset_state = policy.predict(second, state=state, episode_start=starts, deterministic=True)
    assert not np.array_equal(carried_state[0], fresh_state[0])
    np.testing.assert_array_equal(reset_state[0][:, 0], fresh_state[0][:, 0])  # env 0 starts from zeros
    np.testing.assert_array_equal(reset[0], fresh[0])
    np.testing.assert_array_equal(reset_state[0][:, 1], carried_state[0][:, 1])  # env 1 goes on
    np.testing.assert_array_equal(reset[1], carried[1])
    # SB3's stateless _predict acts from the zero state (it used to raise)
    actions, _ = policy._predict(th.as_tensor(policy.joint.flatten_obs(second)), deterministic=True)
    np.testing.assert_array_equal(policy.joint.to_env_actions(actions), fresh)


@pytest.mark.parametrize("policy", ["LstmPolicy", "MlpPolicy"])
def test_zips_saved_before_the_policy_contract_load_and_act_as_saved(policy):
    """``tests/data/make_legacy_models.py`` wrote these with commit c8f862f (see its docstring)."""
    recorded = np.load(DATA / "legacy_actions.npz")
    steps = list(zip(recorded["observations"], recorded["episode_starts"]))
    model = RecurrentMADDPG.load(DATA / f"legacy_{policy}.zip")
    alone = POLICIES[policy].load(DATA / f"legacy_{policy}_policy.zip")
    for actor in (model, alone):
        got = predictions(actor, steps)
        np.testing.assert_array_equal(np.stack([action for action, _ in got]), recorded[f"{policy}_actions"])
        # Actions exactly; states to float32 rounding (the NumPy logistic has been rewritten since).
        np.testing.assert_allclose(got[-1][1][0], recorded[f"{policy}_state_h"], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(got[-1][1][1], recorded[f"{policy}_state_c"], rtol=1e-6, atol=1e-7)


def box(width: int, low: float = -1.0) -> spaces.Box:
    return spaces.Box(low, 1.0, (width,), np.float32)


def test_layout_of_equal_agents_is_one_group():
    layout = AgentLayout.from_spaces([box(3)] * 3, [spaces.Discrete(5)] * 3)
    assert layout.groups == [[0, 1, 2]]
    assert (layout.n_agents, layout.obs_dim, layout.action_dim) == (3, 9, 15)
    np.testing.assert_array_equal(layout.obs_offsets, [0, 3, 6, 9])
    np.testing.assert_array_equal(layout.obs_columns(0), [[0, 1, 2], [3, 4, 5], [6, 7, 8]])
    np.testing.assert_array_equal(layout.agent_perm, [0, 1, 2])
    assert layout.member_of == [(0, 0), (0, 1), (0, 2)]


def test_layout_of_interleaved_heterogeneous_agents():
    """Agents 0 and 2 alike, 1 different: groups in order of first member, agents restored by the perms."""
    obs = [box(2), box(4), box(2)]
    actions = [spaces.Discrete(3, start=1), spaces.MultiDiscrete([2, 4]), spaces.Discrete(3, start=1)]
    layout = AgentLayout.from_spaces(obs, actions)
    assert layout.groups == [[0, 2], [1]]
    assert layout.obs_dims == [2, 4, 2] and layout.action_dims == [3, 6, 3]
    np.testing.assert_array_equal(layout.group_order, [0, 2, 1])
    np.testing.assert_array_equal(layout.obs_columns(0), [[0, 1], [6, 7]])
    np.testing.assert_array_equal(layout.obs_columns(1), [[2, 3, 4, 5]])
    rows = np.array([10, 11, 12])  # one value per agent, stacked in group order -> agent order
    np.testing.assert_array_equal(rows[layout.group_order][layout.agent_perm], rows)
    joint = np.arange(layout.action_dim)  # a joint action row in agent order
    offsets = layout.action_offsets
    stacks = [np.stack([joint[offsets[a] : offsets[a + 1]] for a in group]) for group in layout.groups]
    np.testing.assert_array_equal(np.concatenate(layout.per_agent(stacks)), joint)
    mask = layout.own_action_mask
    assert mask.shape == (3, 12)
    np.testing.assert_array_equal(mask.sum(axis=1), [3, 6, 3])
    np.testing.assert_array_equal(mask[1].nonzero()[0], np.arange(3, 9))


def test_layout_groups_need_equal_bounds_and_spaces():
    layout = AgentLayout.from_spaces([box(2), box(2, low=0.0), box(2)], [spaces.Discrete(2)] * 3)
    assert layout.groups == [[0, 2], [1]]
    layout = AgentLayout.from_spaces([box(2)] * 2, [spaces.Discrete(2), spaces.Discrete(3)])
    assert layout.groups == [[0], [1]]


@pytest.mark.parametrize(
    "space",
    [spaces.Discrete(4, start=2), spaces.MultiDiscrete([3, 2, 5]), spaces.Box(-2, 3, (2, 3), np.float32)],
)
@pytest.mark.parametrize("stored_actions", ["one_hot", "soft"])
def test_layout_action_widths_are_the_codecs_critic_widths(space, stored_actions):
    layout = AgentLayout.from_spaces([box(1), box(1)], [space, space])
    assert layout.action_dims == [make_codec(space, stored_actions=stored_actions).critic_dim] * 2


def test_layout_refuses_groups_that_miss_or_repeat_an_agent():
    with pytest.raises(ValueError, match="exactly once"):
        AgentLayout([[0, 1], [1]], [2, 2], [3, 3])
    with pytest.raises(ValueError, match="exactly once"):
        AgentLayout([[0]], [2, 2], [3, 3])
