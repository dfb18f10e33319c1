"""The bad-input catalogue, part 2: ``predict`` and ``load`` (part 1, :mod:`bad_inputs`: constructors)."""

import math
import tempfile
import zipfile
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from bad_inputs import Case, named
from conftest import TINY_NET, BoxTeamEnv, TinyParallelEnv, arrival
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_rmaddpg import MADDPG, RecurrentMADDPG

NAN, INF = math.nan, math.inf


@cache
def joint_model() -> RecurrentMADDPG:
    """An R-MADDPG on a joint-space env (observation (2, 3), LSTM width 16)."""
    return RecurrentMADDPG("LstmPolicy", BoxTeamEnv(), policy_kwargs=TINY_NET, seed=0)


@cache
def dict_model() -> RecurrentMADDPG:
    """An R-MADDPG on a PettingZoo env (agents 'a' and 'b', observation (2,) each)."""
    return RecurrentMADDPG("LstmPolicy", TinyParallelEnv(), policy_kwargs=TINY_NET, seed=0)


@cache
def gru_model() -> RecurrentMADDPG:
    """An R-MADDPG of GRUs: its state is (h,), with no cell state."""
    kwargs = {**TINY_NET, "rnn_type": "gru"}
    return RecurrentMADDPG("LstmPolicy", BoxTeamEnv(), policy_kwargs=kwargs, seed=0)


@cache
def mlp_model() -> RecurrentMADDPG:
    """MADDPG: its actors have no state, so the state it takes is zero-width."""
    return RecurrentMADDPG("MlpPolicy", BoxTeamEnv(), policy_kwargs=TINY_NET, seed=0)


OBS = np.zeros((2, 3), np.float32)
H = np.zeros((2, 1, 16), np.float32)


def predict(model: Callable[[], RecurrentMADDPG], observation: Any = OBS, **kwargs: Any) -> Callable:
    return lambda: model().predict(observation, **kwargs)


def with_nan(array: np.ndarray, value: float = NAN) -> np.ndarray:
    array = array.copy()
    array.flat[-1] = value
    return array


DICT_OBS = {"a": np.zeros(2, np.float32), "b": np.zeros(2, np.float32)}
_PREDICT_ROWS = [
    (
        "NaN observation",
        predict(joint_model, with_nan(OBS)),
        ValueError,
        r"Non-finite observation .*\['agent_1'\]",
    ),
    ("inf observation", predict(joint_model, with_nan(OBS, INF)), ValueError, r"Non-finite observation"),
    (
        "NaN in a batch",
        predict(joint_model, with_nan(np.zeros((3, 2, 3), np.float32))),
        ValueError,
        r"Non-finite observation",
    ),
    (
        "observation (2, 4)",
        predict(joint_model, np.zeros((2, 4))),
        ValueError,
        r"observation has shape \(2, 4\)",
    ),
    ("observation (3,)", predict(joint_model, np.zeros(3)), ValueError, r"observation has shape \(3,\)"),
    ("observation (6,) flat", predict(joint_model, np.zeros(6)), ValueError, r"observation has shape \(6,\)"),
    (
        "observation (1, 3, 2)",
        predict(joint_model, np.zeros((1, 3, 2))),
        ValueError,
        r"observation has shape \(1, 3, 2\)",
    ),
    ("observation scalar", predict(joint_model, 0.5), ValueError, r"observation has shape \(\)"),
    ("observation string", predict(joint_model, "obs"), TypeError, named("observation", "obs")),
    ("observation None", predict(joint_model, None), TypeError, named("observation", None)),
    ("observation ragged", predict(joint_model, [[0, 0, 0], [0, 0]]), TypeError, "observation="),
    ("observation dict for a joint env", predict(joint_model, DICT_OBS), TypeError, "observation="),
    (
        "dict obs missing an agent",
        predict(dict_model, {"a": np.zeros(2)}),
        TypeError,
        r"observation must be a dict keyed by agent .*\['a'\]",
    ),
    (
        "dict obs unknown agent",
        predict(dict_model, {**DICT_OBS, "c": np.zeros(2)}),
        TypeError,
        r"observation must be a dict keyed by agent .*; got a dict with keys \['a', 'b', 'c'\]$",
    ),
    (
        "dict obs as an array",
        predict(dict_model, np.zeros((2, 2))),
        TypeError,
        r"dict keyed by agent with keys \['a', 'b'\] .*; got ndarray of shape \(2, 2\)$",
    ),
    (
        "dict obs wrong shape",
        predict(dict_model, {"a": np.zeros(3), "b": np.zeros(2)}),
        ValueError,
        r"observation has shape \(3,\) for a",
    ),
    (
        "dict obs batched for one agent",
        predict(dict_model, {"a": np.zeros((4, 2)), "b": np.zeros(2)}),
        ValueError,
        "observation is batched for some agents",
    ),
    (
        "dict obs NaN",
        predict(dict_model, {"a": np.zeros(2), "b": np.array([0.0, NAN])}),
        ValueError,
        r"Non-finite observation .*\['b'\]",
    ),
    (
        "state wrong width",
        predict(joint_model, state=(np.zeros((2, 1, 8)),) * 2),
        ValueError,
        r"state\[0\]=<array of shape \(2, 1, 8\)>",
    ),
    (
        "state wrong n_envs",
        predict(joint_model, state=(np.zeros((2, 3, 16)),) * 2),
        ValueError,
        r"state\[0\]=<array of shape \(2, 3, 16\)>",
    ),
    (
        "state wrong n_agents",
        predict(joint_model, state=(np.zeros((3, 1, 16)),) * 2),
        ValueError,
        r"state\[0\]=<array of shape \(3, 1, 16\)>",
    ),
    (
        "state c wrong",
        predict(joint_model, state=(H, np.zeros((2, 1)))),
        ValueError,
        r"state\[1\]=<array of shape \(2, 1\)>",
    ),
    (
        "state NaN",
        predict(joint_model, state=(H, with_nan(H))),
        ValueError,
        r"state\[1\]=<array holding NaN or inf>",
    ),
    ("state one array", predict(joint_model, state=H), TypeError, "state must be a pair"),
    ("state three arrays", predict(joint_model, state=(H, H, H)), TypeError, "state must be a pair"),
    ("state strings", predict(joint_model, state=("h", "c")), TypeError, named("state[0]", "h")),
    ("GRU state (h, c)", predict(gru_model, state=(H, H)), TypeError, r"state must be a 1-tuple \(h,\)"),
    ("GRU state h alone", predict(gru_model, state=H), TypeError, r"state must be a 1-tuple \(h,\)"),
    (
        "MADDPG state of width 16",
        predict(mlp_model, state=(H, H)),
        ValueError,
        r"state\[0\]=.*shaped \(2, 1, 0\)",
    ),
    ("episode_start='yes'", predict(joint_model, episode_start="yes"), TypeError, "episode_start="),
    (
        "episode_start for 2 envs",
        predict(joint_model, episode_start=np.array([True, False])),
        ValueError,
        r"episode_start=.*shaped \(1,\)",
    ),
    (
        "episode_start=2",
        predict(joint_model, episode_start=np.array([2])),
        ValueError,
        named("episode_start", np.array([2])),
    ),
    ("episode_start=[None]", predict(joint_model, episode_start=[None]), TypeError, "episode_start="),
    (
        "episode_start 2-D",
        predict(joint_model, episode_start=np.ones((1, 1), bool)),
        ValueError,
        "episode_start=",
    ),
    (
        "deterministic='yes'",
        predict(joint_model, deterministic="yes"),
        TypeError,
        named("deterministic", "yes"),
    ),
]
PREDICT = [Case("predict", *row) for row in _PREDICT_ROWS]


@cache
def files() -> Path:
    """A folder with a saved R-MADDPG, its first half, a copy without its weights, a copy with a damaged
    member, an SB3 TD3, random bytes and an empty file."""
    from stable_baselines3 import TD3

    folder = Path(tempfile.mkdtemp(prefix="bad-input-"))
    RecurrentMADDPG("LstmPolicy", arrival(2), policy_kwargs=TINY_NET).save(folder / "rmaddpg.zip")
    saved = (folder / "rmaddpg.zip").read_bytes()
    (folder / "half.zip").write_bytes(saved[: len(saved) // 2])
    with zipfile.ZipFile(folder / "rmaddpg.zip") as archive:
        with zipfile.ZipFile(folder / "no_policy.zip", "w") as copy:
            for member in archive.infolist():
                if member.filename != "policy.pth":
                    copy.writestr(member, archive.read(member))
        data = archive.getinfo("data")
    flipped = bytearray(saved)  # one byte of the "data" member (stored uncompressed) changed
    flipped[data.header_offset + 30 + len(data.filename) + 5] ^= 0xFF
    (folder / "flipped.zip").write_bytes(bytes(flipped))
    TD3("MlpPolicy", "Pendulum-v1", buffer_size=10).save(folder / "td3.zip")
    (folder / "random.zip").write_bytes(np.random.default_rng(0).bytes(2000))
    (folder / "empty.zip").write_bytes(b"")
    return folder


def load(algorithm: type[RecurrentMADDPG], name: str, **kwargs: Any) -> Callable:
    return lambda: algorithm.load(files() / name, **kwargs)


_LOAD_ROWS = [
    (
        "TD3 zip into RecurrentMADDPG",
        load(RecurrentMADDPG, "td3.zip"),
        ValueError,
        r"Cannot load a RecurrentMADDPG from .*td3.zip: policy=stable_baselines3.td3.policies.TD3Policy",
    ),
    (
        "TD3 zip into MADDPG",
        load(MADDPG, "td3.zip"),
        ValueError,
        r"Cannot load a MADDPG from .*td3.zip: policy=stable_baselines3",
    ),
    (
        "R-MADDPG (LstmPolicy) zip into MADDPG",
        load(MADDPG, "rmaddpg.zip"),
        ValueError,
        r"Cannot load a MADDPG from .*rmaddpg.zip: policy=sb3_rmaddpg.rmaddpg.policies.LstmPolicy",
    ),
    (
        "missing file",
        load(RecurrentMADDPG, "missing.zip"),
        FileNotFoundError,
        r"No saved RecurrentMADDPG at .*missing.zip",
    ),
    (
        "random bytes",
        load(RecurrentMADDPG, "random.zip"),
        ValueError,
        r"Cannot load a RecurrentMADDPG from .*random.zip: not a complete zip file: truncated or corrupt",
    ),
    (
        "empty file",
        load(RecurrentMADDPG, "empty.zip"),
        ValueError,
        r"Cannot load a RecurrentMADDPG from .*empty.zip: not a complete zip file: truncated or corrupt",
    ),
    (
        "zip cut in half",
        load(RecurrentMADDPG, "half.zip"),
        ValueError,
        r"Cannot load a RecurrentMADDPG from .*half.zip: truncated or corrupt: it has no 'data' member",
    ),
    (
        "zip without policy.pth",
        load(RecurrentMADDPG, "no_policy.zip"),
        ValueError,
        r"Cannot load a RecurrentMADDPG from .*no_policy.zip: the zip has no 'policy.pth' member",
    ),
    (
        "zip with a damaged member",
        load(RecurrentMADDPG, "flipped.zip"),
        ValueError,
        r"Cannot load a RecurrentMADDPG from .*flipped.zip: corrupt: its member 'data' fails the zip's CRC",
    ),
    (
        "env with other spaces",
        load(RecurrentMADDPG, "rmaddpg.zip", env=DummyVecEnv([BoxTeamEnv])),
        ValueError,
        r"Cannot load a RecurrentMADDPG from .*rmaddpg.zip: Observation spaces do not match",
    ),
]
LOAD = [Case("load", *row) for row in _LOAD_ROWS]


WARNINGS = [
    Case(
        "predict",
        "observation outside the bounds",
        lambda: joint_model().predict(np.full((2, 3), 9.0, np.float32)),
        UserWarning,
        "Observation outside the observation space's bounds",
    )
]
