"""The bad-input catalogue: every case is a call that must fail with a given exception whose message names the
argument (or warn, for the few inputs that may be meant). ``tests/test_bad_input.py`` runs them as tests;
``bad_input_table.py`` runs the same cases and writes the table of outcomes.
"""

import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from conftest import TINY, TINY_NET, BoxTeamEnv, TinyParallelEnv, arrival
from gymnasium import spaces
from stable_baselines3.td3.policies import TD3Policy

from sb3_rmaddpg import MADDPG, ParallelEnvToGym, RecurrentMADDPG
from sb3_rmaddpg.common.buffers import RecurrentSequenceBuffer
from sb3_rmaddpg.common.replay import ReplayConfig
from sb3_rmaddpg.rmaddpg import LstmPolicy


@dataclass(frozen=True)
class Case:
    """One bad input: ``run()`` must raise ``error`` (or warn) with a message matching ``match``."""

    area: str
    id: str
    run: Callable[[], Any]
    error: type[Exception] | type[Warning]
    match: str


def named(name: str, value: Any) -> str:
    """The house-style opening of a validation error: ``name=value is not allowed``."""
    return re.escape(f"{name}={value!r} is not allowed")


def shown(value: Any) -> str:
    """A stable label for a value (classes and functions by name, not by address)."""
    return getattr(value, "__qualname__", None) or repr(value)


def build(policy: str = "LstmPolicy", env: Any = None, net: dict | None = None, **kwargs: Any) -> Callable:
    """A deferred construction of R-MADDPG on a small batched env with tiny settings and ``kwargs``."""

    def run() -> RecurrentMADDPG:
        return RecurrentMADDPG(
            policy,
            arrival(2) if env is None else env,
            **{"policy_kwargs": {**TINY_NET, **(net or {})}, **TINY, **kwargs},
        )

    return run


def schedule(value: float) -> Callable[[float], float]:
    return lambda progress: value


NAN, INF = math.nan, math.inf

V, T = ValueError, TypeError  # a value of the right kind but not allowed; a value of the wrong kind

#: argument -> {error: bad values}
ALGORITHM_VALUES: dict[str, dict[type[Exception], list[Any]]] = {
    "learning_rate": {V: [0, -1e-3, NAN, INF], T: ["0.01", None]},
    "buffer_size": {V: [0, -5, 2.5], T: ["1000", None]},
    "learning_starts": {V: [-1, 2.5], T: ["8", None]},
    "batch_size": {V: [0, -1, 2.5], T: ["4", None, True]},
    "tau": {V: [0, -0.1, 1.5, NAN], T: ["0.01", None]},
    "gamma": {V: [-0.1, 1.01, NAN, INF], T: ["0.9"]},
    "train_freq": {
        V: [0, -1, 2.5, (0, "step"), (-3, "episode"), (4, "epoch"), (4,), (4, "step", 1)],
        T: ["4", None],
    },
    "gradient_steps": {V: [0, -2, 1.5], T: ["1", None]},
    "max_grad_norm": {V: [0, -1.0, NAN, INF], T: ["0.5", None]},
    "actor_regularization": {V: [-1e-3, NAN], T: ["0"]},
    "divergence_threshold": {V: [0, -1.0, NAN], T: ["1e6"]},
    "compile_update": {T: ["yes", 1, None]},
    "sequence_length": {V: [0, -1, 2.5], T: ["4"]},
    "hidden_state": {V: ["last", "Stored"], T: [None, 1]},
    "burn_in": {V: [-1, 2.5], T: ["2"]},
    "stats_window_size": {V: [0, 2.5], T: ["100"]},
    "verbose": {V: [-1], T: ["1"]},
    "seed": {V: [-1, 1.5], T: ["0"]},
}

ALGORITHM = [
    Case("algorithm", f"{name}={shown(value)}", build(**{name: value}), error, named(name, value))
    for name, by_error in ALGORITHM_VALUES.items()
    for error, values in by_error.items()
    for value in values
]
_ALGORITHM_ROWS = [
    ("learning_rate=schedule(-1)", build(learning_rate=schedule(-1.0)), ValueError, "learning_rate="),
    ("learning_rate=schedule(nan)", build(learning_rate=schedule(NAN)), ValueError, "learning_rate="),
    ("learning_rate=schedule('x')", build(learning_rate=schedule("x")), ValueError, "learning_rate="),
    ("burn_in=4 without sequence_length", build(burn_in=4), ValueError, named("burn_in", 4)),
    ("policy='CnnPolicy'", build("CnnPolicy"), ValueError, named("policy", "CnnPolicy")),
    ("policy=42", build(42), TypeError, named("policy", 42)),
    ("policy=None", build(None), TypeError, named("policy", None)),
    ("policy=TD3Policy", build(TD3Policy), TypeError, "policy=stable_baselines3.td3.policies.TD3Policy"),
    (
        "MADDPG policy='LstmPolicy'",
        lambda: MADDPG("LstmPolicy", arrival(2)),
        ValueError,
        named("policy", "LstmPolicy"),
    ),
    (
        "MADDPG policy=LstmPolicy",
        lambda: MADDPG(LstmPolicy, arrival(2)),
        TypeError,
        "policy=sb3_rmaddpg.rmaddpg.policies.LstmPolicy is not allowed",
    ),
    ("policy_kwargs=list", build(policy_kwargs=[("net_arch", [16])]), TypeError, "policy_kwargs="),
    ("policy_kwargs='x'", build(policy_kwargs="x"), TypeError, named("policy_kwargs", "x")),
    ("unknown keyword", build(learning_rte=0.1), TypeError, "learning_rte"),
]
ALGORITHM += [Case("algorithm", *row) for row in _ALGORITHM_ROWS]

#: policy_kwargs -> {error: bad values}
POLICY_VALUES: dict[str, dict[type[Exception], list[Any]]] = {
    "lstm_hidden_size": {V: [0, -1, 2.5], T: ["16", None]},
    "net_arch": {V: [[16, 0], [16, 2.5], [True], [-8]], T: [{"pi": [16], "qf": [16]}, "16", 16]},
    "recurrent_critic": {T: ["yes", 1, None]},
    "share_parameters": {T: ["no", None]},
    "gumbel_temperature": {V: [0.0, -1.0, NAN, INF], T: ["1"]},
    "exploration_noise": {V: [-0.1, NAN], T: ["x"]},
    "activation_fn": {T: ["relu", th.relu, None]},
    "rnn_type": {V: ["GRU", "rnn", ""], T: [None, th.nn.GRU]},
    "optimizer_class": {T: ["adam", th.nn.Linear]},
    "optimizer_kwargs": {T: ["lr", [1]]},
}
POLICY = [
    Case("policy", f"{name}={shown(value)}", build(net={name: value}), error, re.escape(f"{name}="))
    for name, by_error in POLICY_VALUES.items()
    for error, values in by_error.items()
    for value in values
]
_POLICY_ROWS = [
    (
        "MlpPolicy recurrent_actor=True",
        build("MlpPolicy", net={"recurrent_actor": True}),
        ValueError,
        "recurrent_actor",
    ),
    (
        "MlpPolicy recurrent_critic=True",
        build("MlpPolicy", net={"recurrent_critic": True}),
        ValueError,
        "recurrent_critic",
    ),
    (
        "LstmPolicy without recurrence",
        build(net={"recurrent_actor": False, "recurrent_critic": False}),
        ValueError,
        "recurrent_actor=False and recurrent_critic=False",
    ),
    (
        "LstmPolicy recurrent_actor='yes'",
        build(net={"recurrent_actor": "yes"}),
        TypeError,
        "recurrent_actor=",
    ),
    (
        "gumbel_temperature=0 with Box actions",
        build(env=BoxTeamEnv(), net={"gumbel_temperature": 0.0}),
        ValueError,
        "gumbel_temperature=",
    ),
    ("unknown policy keyword", build(net={"lstm_size": 8}), TypeError, "lstm_size"),
]
POLICY += [Case("policy", *row) for row in _POLICY_ROWS]


def buffer(**kwargs: Any) -> Callable:
    settings = {"buffer_size": 100, "n_envs": 1, "obs_dim": 2, "action_dim": 1, "n_agents": 2, **kwargs}
    return lambda: RecurrentSequenceBuffer(**settings)


def replay(**kwargs: Any) -> Callable:
    """The buffer's replay settings, checked once where they are built."""
    return lambda: ReplayConfig(**kwargs)


def learn(steps: int, **kwargs: Any) -> Callable:
    """Construct on 10-step episodes (2 envs) and learn: for rules that only data can check."""
    return lambda: build(**kwargs)().learn(steps)


_BUFFER_ROWS = [
    ("buffer_size=0", buffer(buffer_size=0), ValueError, named("buffer_size", 0)),
    ("buffer_size=-1", buffer(buffer_size=-1), ValueError, named("buffer_size", -1)),
    ("buffer_size=1.5", buffer(buffer_size=1.5), ValueError, named("buffer_size", 1.5)),
    ("n_envs=0", buffer(n_envs=0), ValueError, named("n_envs", 0)),
    ("sequence_length=2.5", replay(sequence_length=2.5), ValueError, named("sequence_length", 2.5)),
    ("hidden_state='last'", replay(hidden_state="last"), ValueError, named("hidden_state", "last")),
    ("burn_in=-1", replay(sequence_length=4, burn_in=-1), ValueError, named("burn_in", -1)),
    ("burn_in without sequences", replay(burn_in=2), ValueError, named("burn_in", 2)),
    (
        "buffer_size < one episode (whole episodes)",
        learn(40, buffer_size=10),
        ValueError,
        "buffer_size=10 is not allowed",
    ),
    ("burn_in = episode length", learn(60, sequence_length=4, burn_in=10), ValueError, named("burn_in", 10)),
    ("burn_in > episode length", learn(60, sequence_length=2, burn_in=12), ValueError, named("burn_in", 12)),
]
BUFFER = [Case("buffer", *row) for row in _BUFFER_ROWS]


class JointEnv(gym.Env):
    """A Gymnasium env with whatever spaces the test gives it."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, obs: Any = None) -> None:
        self.observation_space, self.action_space, self.obs = observation_space, action_space, obs

    def _obs(self) -> Any:
        return self.observation_space.sample() if self.obs is None else self.obs

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return self._obs(), {}

    def step(self, action):
        return self._obs(), 0.0, False, False, {}


BOX2 = spaces.Box(-1.0, 1.0, shape=(2, 3), dtype=np.float32)


class WrongShapeParallelEnv(TinyParallelEnv):
    """Agent ``b``'s observations after a step are (3,), where its space declares (2,)."""

    def step(self, actions):
        obs, *rest = super().step(actions)
        return {**obs, "b": np.zeros(3, np.float32)}, *rest


def wrong_shape(obs_shape: tuple[int, ...]) -> JointEnv:
    return JointEnv(BOX2, spaces.MultiDiscrete([2, 2]), obs=np.zeros(obs_shape, np.float32))


def construct(env: Any, **kwargs: Any) -> Callable:
    return lambda: RecurrentMADDPG("LstmPolicy", env, policy_kwargs=TINY_NET, **{**TINY, **kwargs})


def parallel_step(action: Any) -> Callable:
    def run() -> Any:
        env = ParallelEnvToGym(TinyParallelEnv())
        env.reset(seed=0)
        return env.step(action)

    return run


_ENVS_ROWS = [
    (
        "cartpole-id",
        construct("CartPole-v1"),
        ValueError,
        r"Not a multi-agent env: observation space Box\(.*\(4,\)",
    ),
    ("cartpole-callable", construct(lambda: gym.make("CartPole-v1")), ValueError, "Not a multi-agent env"),
    (
        "one-agent",
        construct(JointEnv(spaces.Box(-1, 1, (1, 3)), spaces.MultiDiscrete([[2]]))),
        ValueError,
        "at least 2 agents, got 1",
    ),
    (
        "discrete-obs",
        construct(JointEnv(spaces.Discrete(4), spaces.MultiDiscrete([2, 2]))),
        ValueError,
        "observation space Discrete",
    ),
    (
        "tuple-actions",
        construct(JointEnv(BOX2, spaces.Tuple([spaces.Discrete(2), spaces.Discrete(2)]))),
        ValueError,
        "Not a multi-agent env: action space Tuple",
    ),
    (
        "actions-without-agent-axis",
        construct(JointEnv(BOX2, spaces.MultiDiscrete([2, 2, 2]))),
        ValueError,
        "action space MultiDiscrete.*for 2 agents",
    ),
    (
        "discrete-obs-parallel",
        construct(TinyParallelEnv(observation_space=spaces.Discrete(4))),
        ValueError,
        "Unsupported observation space for a: Discrete",
    ),
    (
        "tuple-actions-parallel",
        construct(TinyParallelEnv(action_space=spaces.Tuple([spaces.Discrete(2), spaces.Discrete(3)]))),
        ValueError,
        "Unsupported action space Tuple",
    ),
    (
        "unbounded-box",
        construct(TinyParallelEnv(action_space=spaces.Box(-np.inf, np.inf, shape=(2,)))),
        ValueError,
        "Box action spaces need finite bounds",
    ),
    (
        "aec",
        lambda: construct(__import__("mpe2").simple_spread_v4.env())(),
        TypeError,
        "AEC envs are not supported",
    ),
    ("not-an-env", construct(42), TypeError, "Unsupported env int"),
    ("env=None", construct(None), ValueError, named("env", None)),
    ("unknown id", construct("NoSuchEnv-v0"), gym.error.NameNotFound, "NoSuchEnv"),
    (
        "n_envs=0 with an id",
        construct("sb3_rmaddpg/SimultaneousArrival-v0", n_envs=0),
        ValueError,
        named("n_envs", 0),
    ),
    (
        "n_envs=-2 with an id",
        construct("sb3_rmaddpg/SimultaneousArrival-v0", n_envs=-2),
        ValueError,
        named("n_envs", -2),
    ),
    (
        "n_envs=1.5 with an id",
        construct("sb3_rmaddpg/SimultaneousArrival-v0", n_envs=1.5),
        ValueError,
        named("n_envs", 1.5),
    ),
    (
        "n_envs=2 with an instance",
        construct(BoxTeamEnv(), n_envs=2),
        ValueError,
        "n_envs=2 needs an env id or a callable",
    ),
    (
        "n_envs=4 with a 2-env VecEnv",
        construct(arrival(2), n_envs=4),
        ValueError,
        "n_envs, env_kwargs and vec_env_cls .* already built with 2 envs",
    ),
    (
        "env_kwargs='x'",
        construct("sb3_rmaddpg/SimultaneousArrival-v0", env_kwargs="x"),
        TypeError,
        named("env_kwargs", "x"),
    ),
    (
        "env_kwargs unknown key",
        construct("sb3_rmaddpg/SimultaneousArrival-v0", env_kwargs={"max_step": 5}),
        TypeError,
        "max_step",
    ),
    (
        "vec_env_cls=int",
        construct("sb3_rmaddpg/SimultaneousArrival-v0", vec_env_cls=int),
        TypeError,
        "vec_env_cls=",
    ),
    (
        "vec_env_cls='DummyVecEnv'",
        construct("sb3_rmaddpg/SimultaneousArrival-v0", vec_env_cls="DummyVecEnv"),
        TypeError,
        "vec_env_cls=",
    ),
    (
        "action dict with an unknown agent",
        parallel_step({"a": 0, "b": 1, "c": 2}),
        ValueError,
        r"action must have one entry per agent .*unknown agent\(s\) \['c'\]",
    ),
    (
        "action dict missing an agent",
        parallel_step({"a": 0}),
        ValueError,
        r"action must have one entry per agent .*missing \['b'\]",
    ),
    ("action not a dict", parallel_step([0, 1]), TypeError, "action must be a dict keyed by agent"),
    (
        "agents changing mid-episode",
        lambda: construct(TinyParallelEnv(drop_agent_at=3))().learn(20),
        RuntimeError,
        r"Agents changed during an episode: \['b'\] ended while",
    ),
    (
        "observations (2, 4) where (2, 3) is declared",
        lambda: construct(wrong_shape((2, 4)))().learn(4),
        ValueError,
        r"The observation of agent_0 at reset has shape \(4,\) where the env's observation_space declares "
        r"\(3,\)",
    ),
    (
        "observations (2, 4) from a callable's envs",
        lambda: construct(lambda: wrong_shape((2, 4)), n_envs=2)().learn(4),
        ValueError,
        r"The observation of agent_0 at reset has shape \(4,\)",
    ),
    (
        "observations of 3 agents where 2 are declared",
        lambda: construct(wrong_shape((3, 3)))().learn(4),
        ValueError,
        r"observation at reset has shape \(3, 3\) where its observation_space declares \(2, 3\) "
        r"\(2 agents of \(3,\)\)",
    ),
    (
        "a PettingZoo agent's observation not its space's shape",
        lambda: construct(WrongShapeParallelEnv())().learn(4),
        ValueError,
        r"The observation of b after a step has shape \(3,\) where the env's observation_space declares "
        r"\(2,\)",
    ),
    (
        "episodic train_freq with 2 envs",
        lambda: construct(arrival(2), train_freq=(1, "episode"))().learn(20),
        ValueError,
        "train_freq counted in episodes needs a single env",
    ),
]
ENVS = [Case("envs", *row) for row in _ENVS_ROWS]

WIDE = spaces.Box(-1.0, 1.0, shape=(2, 3), dtype=np.float32)
#: Inputs that may be meant, so they warn (once per model) instead of failing.
_WARNINGS_ROWS = [
    (
        "uint8 image observations",
        construct(JointEnv(spaces.Box(0, 255, (2, 4, 4, 3), np.uint8), spaces.MultiDiscrete([2, 2]))),
        UserWarning,
        r"observations of \['agent_0', 'agent_1'\] look like images "
        r"\(agent_0: Box\(0, 255, \(4, 4, 3\), uint8\)",
    ),
    (
        "observations far outside the bounds",
        lambda: construct(
            JointEnv(WIDE, spaces.MultiDiscrete([2, 2]), obs=np.full((2, 3), 50.0, np.float32))
        )().learn(4),
        UserWarning,
        "Observation outside the observation space's bounds: agent_0 has 50",
    ),
]
WARNINGS = [Case("envs", *row) for row in _WARNINGS_ROWS]
