"""Replay-buffer files: only the stored steps, the same samples after loading, clear errors for wrong files,
no stale temporary files, and checkpoints whose newest complete pair always resumes."""

import glob
import io
import json
import os
import pickle
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import torch as th
from conftest import BoxTeamEnv, arrival, make_model
from stable_baselines3.common import callbacks as sb3_callbacks

from sb3_rmaddpg import CheckpointCallback, RecurrentMADDPG, latest_checkpoint
from sb3_rmaddpg.common.buffers import STEP_ARRAYS
from sb3_rmaddpg.common.save_util import HEADER
from sb3_rmaddpg.common.utils import TMP_SUFFIX, write_atomically


def stored_bytes(model: RecurrentMADDPG) -> int:
    return sum(array.nbytes for array in model.replay_buffer.stored().values())


def sample_with_seed(model: RecurrentMADDPG, seed: int = 0) -> list[th.Tensor]:
    np.random.seed(seed)
    batch = model.replay_buffer.sample(8)
    return [*batch[:6], *batch.states.actor, *batch.states.critic]


def assert_same_buffers(a: RecurrentMADDPG, b: RecurrentMADDPG) -> None:
    for name in ("pos", "full", "max_episode_length", "buffer_size"):
        assert getattr(a.replay_buffer, name) == getattr(b.replay_buffer, name), name
    for name in (*STEP_ARRAYS, "_episode_length"):
        np.testing.assert_array_equal(getattr(a.replay_buffer, name), getattr(b.replay_buffer, name), name)
    for x, y in zip(sample_with_seed(a), sample_with_seed(b)):
        assert th.equal(x, y)


def test_file_size_grows_with_stored_steps(tmp_path):
    # 50,000 steps per env, 70 MB preallocated; collection only
    model = make_model("stored", buffer_size=100_000, learning_starts=1_000_000)
    capacity = sum(getattr(model.replay_buffer, name).nbytes for name in STEP_ARRAYS)
    sizes = []
    for steps in (20, 200):
        model.learn(steps, reset_num_timesteps=False)
        model.save_replay_buffer(tmp_path / f"{steps}.pkl")
        size = os.path.getsize(tmp_path / f"{steps}.pkl")
        assert stored_bytes(model) <= size <= stored_bytes(model) + 16_384  # the arrays + header and zip
        sizes.append(size)
    assert sizes[0] < sizes[1] < capacity / 200


def test_full_ring_saves_all_and_loads_the_same(tmp_path):
    model = make_model("stored", buffer_size=60)  # 30 steps per env: wraps around in 100 steps
    model.learn(100)
    assert model.replay_buffer.full and model.replay_buffer.pos != 0
    model.save_replay_buffer(tmp_path / "buffer")
    capacity = sum(getattr(model.replay_buffer, name).nbytes for name in STEP_ARRAYS)
    assert capacity <= os.path.getsize(tmp_path / "buffer.pkl") <= capacity + 16_384
    other = make_model("stored", buffer_size=60, seed=1)
    other.load_replay_buffer(tmp_path / "buffer")
    assert_same_buffers(model, other)


@pytest.mark.parametrize("variant", ["lstm", "mlp", "stored", "burn_in", "zero"])
def test_save_load_gives_the_same_samples(tmp_path, variant):
    model = make_model(variant)
    model.learn(40)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    expected = sample_with_seed(model)
    other = make_model(variant, seed=1)
    other.learn(20)  # a buffer with other contents, replaced whole
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    assert_same_buffers(model, other)
    for x, y in zip(expected, sample_with_seed(other)):
        assert th.equal(x, y)
    steps = other.num_timesteps
    other.learn(20, reset_num_timesteps=False)  # and it goes on filling from there
    added = (other.num_timesteps - steps) // 2
    assert other.replay_buffer.pos == model.replay_buffer.pos + added
    stored = model.replay_buffer.pos
    np.testing.assert_array_equal(other.replay_buffer.actions[:stored], model.replay_buffer.actions[:stored])


def test_file_object_roundtrip():
    model = make_model()
    model.learn(40)
    file = io.BytesIO()
    model.save_replay_buffer(file)
    file.seek(0)
    other = make_model(seed=1)
    other.load_replay_buffer(file)
    assert_same_buffers(model, other)


@pytest.mark.parametrize("capacity", [40, 400])
def test_load_into_another_capacity_keeps_the_newest_steps_in_order(tmp_path, capacity):
    model = make_model("stored", buffer_size=60)
    model.learn(100)  # wrapped: the oldest stored step is at pos
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = make_model("stored", buffer_size=capacity)
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    kept = min(30, capacity // 2)
    oldest_first = np.roll(model.replay_buffer.observations, -model.replay_buffer.pos, axis=0)
    np.testing.assert_array_equal(other.replay_buffer.observations[:kept], oldest_first[30 - kept :])
    assert other.replay_buffer.size() == kept
    assert other.replay_buffer.pos == kept % other.replay_buffer.buffer_size


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A buffer file of a two-agent, two-env model with stored states, and a model zip."""
    folder = tmp_path_factory.mktemp("saved")
    model = make_model("stored")
    model.learn(40)
    model.save_replay_buffer(folder / "buffer.pkl")
    model.save(folder / "model.zip")
    return folder


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (
            lambda: make_model("stored", env=arrival(2, n_agents=3)),
            r"observation_space is .* in the file but",
        ),
        (lambda: make_model("stored", env=arrival(3)), r"n_envs is 2 in the file but 3 in the model"),
        (lambda: make_model("lstm"), r"stored_state_sizes is \[16, 16\] in the file but \[0, 0\]"),
        (lambda: make_model("stored", env=BoxTeamEnv), r"action_space is 'MultiDiscrete.* but 'Box"),
    ],
    ids=["n_agents", "n_envs", "stored_states", "box_actions"],
)
def test_load_from_another_model_is_refused(saved, make, message):
    model = make()
    before = model.replay_buffer
    with pytest.raises(
        ValueError, match=r"Cannot load the replay buffer .*buffer.pkl into this RecurrentMADDPG: "
    ):
        model.load_replay_buffer(saved / "buffer.pkl")
    with pytest.raises(ValueError, match=message):
        model.load_replay_buffer(saved / "buffer.pkl")
    assert model.replay_buffer is before  # a refused file changes nothing


def write_corrupt(saved, tmp_path, kind: str):
    data = (saved / "buffer.pkl").read_bytes()
    path = tmp_path / f"{kind}.pkl"
    if kind == "model_zip":
        path.write_bytes((saved / "model.zip").read_bytes())
    elif kind == "random_bytes":
        path.write_bytes(np.random.default_rng(0).bytes(4096))
    elif kind == "pickle":
        path.write_bytes(pickle.dumps({"pos": 0}))
    elif kind == "empty":
        path.write_bytes(b"")
    elif kind.startswith("truncated"):
        path.write_bytes(data[: int(len(data) * float(kind.split("_")[1]))])
    elif kind == "bit_flip":  # inside the observations' data: only the zip's CRC can tell
        flipped = bytearray(data)
        flipped[data.index(b"observations.npy") + 400] ^= 0xFF
        path.write_bytes(bytes(flipped))
    elif kind == "newer_version":
        with zipfile.ZipFile(saved / "buffer.pkl") as old, zipfile.ZipFile(path, "w") as new:
            for item in old.infolist():
                content = old.read(item)
                if item.filename == HEADER:
                    content = json.dumps({**json.loads(content), "version": 99}).encode()
                new.writestr(item, content)
    return path


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("model_zip", "it is a model zip"),
        ("random_bytes", "not a replay buffer file"),
        ("pickle", "not a replay buffer file"),
        ("empty", "not a replay buffer file"),
        ("truncated_0.1", "not a replay buffer file"),
        ("truncated_0.5", "not a replay buffer file"),
        ("truncated_0.999", "not a replay buffer file"),
        ("bit_flip", "damaged file"),
        ("newer_version", "format version 99"),
    ],
)
def test_load_of_a_wrong_file_names_it(saved, tmp_path, kind, message):
    path = write_corrupt(saved, tmp_path, kind)
    model = make_model("stored")
    with pytest.raises(ValueError, match=rf"Cannot load a replay buffer from {path}: .*{message}"):
        model.load_replay_buffer(path)


def test_load_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"No replay buffer file at .*missing \(nor .*missing.pkl\)"):
        make_model().load_replay_buffer(tmp_path / "missing")


def test_failed_buffer_save_keeps_the_previous_file(tmp_path, monkeypatch):
    model = make_model()
    model.learn(20)
    path = tmp_path / "buffer.pkl"
    model.save_replay_buffer(path)
    before = path.read_bytes()

    def full_disk(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np.lib.format, "write_array", full_disk)
    with pytest.raises(OSError, match="disk full"):
        model.save_replay_buffer(path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["buffer.pkl"]


def test_next_save_removes_stale_temporary_files_only(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    alive = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        stale = tmp_path / f".model.zip.{dead.pid}{TMP_SUFFIX}"
        of_another_target = tmp_path / f".rl_model_100_steps.zip.{dead.pid}{TMP_SUFFIX}"
        in_progress = tmp_path / f".model.zip.{alive.pid}{TMP_SUFFIX}"
        not_ours = tmp_path / f".notes.{dead.pid}.tmp"
        for path in (stale, of_another_target, in_progress, not_ours):
            path.write_bytes(b"x" * 1000)
        write_atomically(tmp_path / "model.zip", b"new")
        assert sorted(os.listdir(tmp_path)) == sorted([in_progress.name, not_ours.name, "model.zip"])
    finally:
        alive.kill()
        alive.wait()


def test_checkpoints_resume_from_the_newest_complete_pair(tmp_path):
    model = make_model("stored")
    ours = CheckpointCallback(25, str(tmp_path / "ours"), save_replay_buffer=True)
    sb3 = sb3_callbacks.CheckpointCallback(25, str(tmp_path / "sb3"), save_replay_buffer=True)
    model.learn(200, callback=[ours, sb3])
    for folder in ("ours", "sb3"):
        names = sorted(os.listdir(tmp_path / folder))
        assert len(names) == 8 and not any(name.endswith(".tmp") for name in names)
        checkpoint = latest_checkpoint(tmp_path / folder)
        assert checkpoint.steps == 200
        assert checkpoint.model == tmp_path / folder / "rl_model_200_steps.zip"
        assert checkpoint.replay_buffer == tmp_path / folder / "rl_model_replay_buffer_200_steps.pkl"
    # what a kill leaves with SB3's order (model, then buffer): the newest model without its buffer
    (tmp_path / "sb3" / "rl_model_replay_buffer_200_steps.pkl").unlink()
    assert latest_checkpoint(tmp_path / "sb3").steps == 150
    assert latest_checkpoint(tmp_path / "sb3", replay_buffer=False).steps == 200
    # a buffer copied in halfway by some other tool
    path = tmp_path / "sb3" / "rl_model_replay_buffer_150_steps.pkl"
    path.write_bytes(path.read_bytes()[:-100])
    checkpoint = latest_checkpoint(tmp_path / "sb3")
    assert checkpoint.steps == 100
    resumed = RecurrentMADDPG.load(checkpoint.model, env=arrival(2))
    resumed.load_replay_buffer(checkpoint.replay_buffer)
    assert resumed.num_timesteps == 100 and resumed.replay_buffer.size() == 49
    assert latest_checkpoint(tmp_path / "empty") is None
    assert latest_checkpoint(tmp_path / "ours", name_prefix="other") is None
    assert glob.glob(str(tmp_path / "*" / f"*{TMP_SUFFIX}")) == []
