"""The communication and partial-observation wrappers on mpe2 envs: PettingZoo's API test, what a message
carries, the combined action spaces, bad input, and training through every architecture. The budget rule
itself is tested in test_budget.py, against the arrival env too."""

import numpy as np
import pytest
from conftest import TINY, TINY_NET, VARIANTS
from gymnasium import spaces
from mpe2 import simple_reference_v3, simple_spread_v4
from pettingzoo.test import parallel_api_test
from pettingzoo.utils.wrappers import BaseParallelWrapper

from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.envs.channel import CommChannel, HideObservation, simple_spread_slices

SLICES = simple_spread_slices(3)
TEAMMATES = {name: SLICES[name] for name in ("other agents", "communication")}


def spread(continuous: bool = False, **kwargs) -> simple_spread_v4.parallel_env:
    return simple_spread_v4.parallel_env(N=3, max_cycles=10, continuous_actions=continuous, **kwargs)


def hidden_spread(comm_budget: int | None = 4, continuous: bool = False) -> CommChannel:
    """simple_spread with teammates hidden and a channel carrying the sender's own position."""
    return CommChannel(
        HideObservation(spread(continuous), TEAMMATES), comm_budget, message=SLICES["position"]
    )


@pytest.mark.parametrize(
    "make",
    [
        lambda: hidden_spread(),
        lambda: hidden_spread(None, continuous=True),
        lambda: CommChannel(spread(radius=0.5, knn_mode="masked"), 3, message=lambda obs: 2 * obs[2:4]),
        lambda: CommChannel(spread(num_agent_neighbors=1, continuous=True), 5, n_symbols=3),
        lambda: CommChannel(simple_reference_v3.parallel_env(max_cycles=10), 0, message=slice(0, 2)),
    ],
    ids=[
        "hidden-discrete",
        "hidden-box-unlimited",
        "radius-function",
        "neighbours-symbols-box",
        "reference-0",
    ],
)
def test_parallel_api_test(make):
    parallel_api_test(make(), num_cycles=15)


def test_hide_observation_drops_exactly_the_named_slices():
    base, hidden = spread(), HideObservation(spread(), TEAMMATES)
    full, _ = base.reset(seed=3)
    obs, _ = hidden.reset(seed=3)
    kept = np.r_[0 : SLICES["other agents"].start]  # velocity, position, landmarks
    for agent in base.possible_agents:
        assert hidden.observation_space(agent).shape == (len(kept),)
        np.testing.assert_array_equal(obs[agent], full[agent][kept])
    actions = dict.fromkeys(base.possible_agents, 1)
    full, *_ = base.step(actions)
    obs, *_ = hidden.step(actions)
    np.testing.assert_array_equal(obs["agent_2"], full["agent_2"][kept])


def test_a_message_is_the_senders_observation_after_the_step():
    env = hidden_spread(comm_budget=None)
    obs, _ = env.reset(seed=0)
    assert all(env.delivered(obs[agent], agent) == {} for agent in env.agents)
    base_dim = env.env.observation_space("agent_0").shape[0]
    # agent_0 (index 0) moves right and talks; agent_2 talks; agent_1 is silent.
    obs, _, _, _, infos = env.step({"agent_0": [1, 1], "agent_1": [0, 0], "agent_2": [3, 1]})
    heard = env.delivered(obs["agent_1"], "agent_1")
    assert sorted(heard) == ["agent_0", "agent_2"]
    for sender in heard:
        np.testing.assert_array_equal(heard[sender], obs[sender][SLICES["position"]])
    assert list(env.delivered(obs["agent_0"], "agent_0")) == ["agent_2"]
    # The slots sit after the agent's own observation, in teammate order; the budget is last.
    np.testing.assert_array_equal(obs["agent_1"][base_dim : base_dim + 3], [1.0, *heard["agent_0"]])
    assert obs["agent_1"][-1] == 1.0 and infos["agent_1"]["messages_sent"] == 2
    # A message lasts one step: silence the next step empties the slots.
    obs, *_ = env.step({agent: [0, 0] for agent in env.agents})
    assert all(env.delivered(obs[agent], agent) == {} for agent in env.agents)
    assert all(env.observation_space(agent).contains(obs[agent]) for agent in env.agents)


def test_symbols_arrive_one_hot():
    env = CommChannel(spread(), comm_budget=None, n_symbols=3)
    assert env.action_space("agent_0") == spaces.MultiDiscrete([5, 4])
    env.reset(seed=0)
    obs, *_ = env.step({"agent_0": [0, 3], "agent_1": [0, 1], "agent_2": [0, 0]})
    heard = env.delivered(obs["agent_2"], "agent_2")
    np.testing.assert_array_equal(heard["agent_0"], [0, 0, 1])
    np.testing.assert_array_equal(heard["agent_1"], [1, 0, 0])


def test_unflagged_slots_hold_no_message_until_one_arrives():
    """With ``no_message`` (the arrival env's layout) a slot is the content alone, that value when empty."""
    env = CommChannel(HideObservation(spread(), TEAMMATES), 1, message=SLICES["position"], no_message=-5.0)
    obs, _ = env.reset(seed=0)
    base_dim = env.env.observation_space("agent_0").shape[0]
    assert env.observation_space("agent_0").shape == (base_dim + 2 * 2 + 1,)
    np.testing.assert_array_equal(obs["agent_1"][base_dim:-1], -5.0)
    obs, *_ = env.step({"agent_0": [0, 1], "agent_1": [0, 0], "agent_2": [0, 1]})  # one message left
    np.testing.assert_array_equal(obs["agent_1"][base_dim : base_dim + 2], obs["agent_0"][SLICES["position"]])
    np.testing.assert_array_equal(obs["agent_1"][base_dim + 2 : -1], -5.0)
    assert list(env.delivered(obs["agent_1"], "agent_1")) == ["agent_0"] and env.sent.tolist() == [1, 0, 0]
    assert all(env.observation_space(agent).contains(obs[agent]) for agent in env.agents)


def test_box_actions_gain_verbal_entries():
    env = hidden_spread(comm_budget=None, continuous=True)
    space = env.action_space("agent_0")
    assert space.shape == (6,) and space.low[-1] == -1.0 and space.high[-1] == 1.0
    env.reset(seed=0)
    talk, silent = np.array([0, 0, 0, 0, 0, 0.5], np.float32), np.array([0, 0, 0, 0, 0, -0.5], np.float32)
    obs, *_ = env.step({"agent_0": talk, "agent_1": silent, "agent_2": silent})
    assert list(env.delivered(obs["agent_1"], "agent_1")) == ["agent_0"]
    symbols = CommChannel(spread(continuous=True), comm_budget=None, n_symbols=2)
    assert symbols.action_space("agent_0").shape == (5 + 3,)
    symbols.reset(seed=0)
    second = np.array([0] * 5 + [-1, 0.2, 0.9], np.float32)  # argmax 2: symbol 2 of 2
    quiet = np.array([0] * 5 + [0.9, 0.2, -1], np.float32)  # argmax 0: silent
    obs, *_ = symbols.step({"agent_0": second, "agent_1": quiet, "agent_2": quiet})
    heard = symbols.delivered(obs["agent_1"], "agent_1")
    assert list(heard) == ["agent_0"]
    np.testing.assert_array_equal(heard["agent_0"], [0, 1])


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: CommChannel(spread()), "exactly one of message"),
        (lambda: CommChannel(spread(), message=slice(0, 2), n_symbols=2), "exactly one of message"),
        (lambda: CommChannel(spread(), n_symbols=0), "n_symbols"),
        (lambda: CommChannel(spread(), comm_budget=-1, n_symbols=2), "comm_budget"),
        (lambda: CommChannel(spread(), comm_budget=2.5, n_symbols=2), "comm_budget"),
        (lambda: CommChannel(spread(), message=slice(40, 42)), "message=slice"),
        (lambda: CommChannel(spread(), message=[2, 3]), "message must be a slice"),
        (lambda: CommChannel(spread(), n_symbols=2, no_message="-1"), "no_message"),
        (lambda: CommChannel(spread(), n_symbols=2, no_message=True), "no_message"),
        (lambda: CommChannel(spread(), n_symbols=2, no_message=float("nan")), "no_message"),
        (lambda: HideObservation(spread(), {}), "hidden"),
        (lambda: HideObservation(spread(), {"far": slice(30, 40)}), "hidden\\['far'\\]"),
        (lambda: simple_spread_slices(0), "n_agents"),
    ],
)
def test_bad_arguments_name_the_argument(make, match):
    with pytest.raises(ValueError, match=match):
        make()


class DictActions(BaseParallelWrapper):
    """An env whose agents act through a Dict space, which the algorithm cannot learn."""

    def action_space(self, agent: str) -> spaces.Dict:
        return spaces.Dict({"move": spaces.Discrete(5)})


def test_bad_actions_and_spaces_are_refused():
    env = hidden_spread()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"agent_1.*outside its action space"):
        env.step({"agent_0": [0, 0], "agent_1": [0, 2], "agent_2": [0, 0]})
    with pytest.raises(ValueError, match="supports Discrete, 1-D MultiDiscrete and 1-D Box actions"):
        CommChannel(DictActions(spread()), n_symbols=2)


@pytest.mark.parametrize("variant", ["mlp", "lstm", "critic_only", "actor_only"])
@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "box"])
def test_a_wrapped_env_trains_with_every_architecture(variant, continuous):
    policy, policy_kwargs, kwargs = VARIANTS[variant]
    model = RecurrentMADDPG(
        policy,
        lambda: hidden_spread(comm_budget=3, continuous=continuous),
        n_envs=2,
        seed=0,
        policy_kwargs={**TINY_NET, **policy_kwargs},
        **TINY,
        **kwargs,
    )
    model.learn(40)
    assert model._n_updates > 0
    env = hidden_spread(comm_budget=3, continuous=continuous)
    obs, _ = env.reset(seed=1)
    actions, _ = model.predict(obs, deterministic=True)
    assert all(env.action_space(agent).contains(actions[agent]) for agent in env.agents)
    env.step(actions)
