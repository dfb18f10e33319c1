"""kill -9 during checkpoint saves: every kill leaves a loadable model + replay buffer pair (the newest or
the one before it), and the next save removes the killed writer's temporary file.

A child process (forked, so it needs no imports) saves one checkpoint of a model with a 7 MB buffer
and announces each save on a pipe; the parent kills it a seeded random delay after the announcement of the
save it aims at, within that save's measured duration, then resumes from :func:`latest_checkpoint`.
"""

import os
import select
import shutil
import signal
import statistics
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import arrival, make_model
from stable_baselines3.common import callbacks as sb3_callbacks

from sb3_rmaddpg import CheckpointCallback, RecurrentMADDPG, latest_checkpoint
from sb3_rmaddpg.common.buffers import STEP_ARRAYS
from sb3_rmaddpg.common.utils import TMP_SUFFIX

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="kills a forked child")

STEPS = 100  # num_timesteps from one checkpoint to the next
ROWS = 5_000  # stored steps per env: 7 MB of buffer file


@pytest.fixture(scope="module")
def model() -> RecurrentMADDPG:
    """A model whose buffer (6,000 steps per env, stored LSTM states) holds ROWS random steps per env."""
    model = make_model("stored", buffer_size=12_000)
    buffer, rng = model.replay_buffer, np.random.default_rng(0)
    arrays = {}
    for name in STEP_ARRAYS:
        shape = (ROWS, *getattr(buffer, name).shape[1:])
        is_flag = getattr(buffer, name).dtype == bool
        arrays[name] = rng.random(shape) < 0.1 if is_flag else rng.standard_normal(shape, dtype=np.float32)
    buffer.restore({**arrays, "episode_length": np.ones(2, dtype=np.int64)}, ROWS, False, 10)
    return model


def save_durations(model: RecurrentMADDPG, folder: Path) -> dict[str, float]:
    """Median seconds of each save, measured here so that the kills' delays follow this machine's speed."""
    saves = {
        "model": lambda: model.save(folder / "m.zip"),
        "buffer": lambda: model.save_replay_buffer(folder / "b.pkl"),
    }
    durations = {}
    for kind, save in saves.items():
        times = []
        for _ in range(3):
            start = time.perf_counter()
            save()
            times.append(time.perf_counter() - start)
        durations[kind] = statistics.median(times)
    return durations


def save_loop(model: RecurrentMADDPG, folder: Path, callback_class: type, fd: int) -> None:
    """The child: one checkpoint at STEPS steps, each save announced as ``"<kind> <steps>\\n"``."""
    callback = callback_class(1, str(folder), save_replay_buffer=True)
    callback.init_callback(model)
    cls = type(model)  # patched in this child only: the model's own attributes are what it saves
    for kind, save in (("model", cls.save), ("buffer", cls.save_replay_buffer)):

        def announced(self, path, kind=kind, save=save) -> None:
            os.write(fd, f"{kind} {self.num_timesteps}\n".encode())
            save(self, path)

        setattr(cls, save.__name__, announced)
    model.num_timesteps += STEPS
    callback.on_step()
    time.sleep(600)  # killed here at the latest: a later checkpoint would hide where the kill landed


def wait_for(fd: int, line: str, timeout: float = 60.0) -> None:
    received, deadline = b"", time.monotonic() + timeout
    while line.encode() + b"\n" not in received:
        ready, _, _ = select.select([fd], [], [], max(deadline - time.monotonic(), 0))
        chunk = os.read(fd, 4096) if ready else b""
        assert chunk, f"the saving child ended or stalled before announcing {line!r}: {received!r}"
        received += chunk


def kill_during(model: RecurrentMADDPG, folder: Path, callback_class: type, line: str, delay: float) -> None:
    """Run :func:`save_loop` in a child and kill it ``delay`` seconds after it announces ``line``."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            os.close(read_fd)
            save_loop(model, folder, callback_class, write_fd)
        except BaseException as error:  # shown by wait_for
            os.write(write_fd, f"{error!r}".encode())
        finally:
            os._exit(0)
    os.close(write_fd)
    try:
        wait_for(read_fd, line)
        time.sleep(delay)
    finally:
        os.kill(pid, signal.SIGKILL)
        os.waitpid(pid, 0)
        os.close(read_fd)


@pytest.mark.parametrize(
    ("callback_class", "kind", "kills"),
    [
        (CheckpointCallback, "model", 20),
        (CheckpointCallback, "buffer", 20),
        (sb3_callbacks.CheckpointCallback, "buffer", 10),
    ],
    ids=["model_save", "buffer_save", "sb3_callback_buffer_save"],
)
def test_kill_during_checkpoint_leaves_a_loadable_pair(model, tmp_path, callback_class, kind, kills):
    durations = save_durations(model, tmp_path)
    first = tmp_path / "first"  # the checkpoint at 0 steps, before the child's
    model.num_timesteps = 0
    callback = CheckpointCallback(1, str(first), save_replay_buffer=True)
    callback.init_callback(model)
    callback.on_step()
    rng = np.random.default_rng([kills, len(kind)])
    interrupted, temporary_left = 0, 0
    for kill in range(kills):
        folder = tmp_path / str(kill)
        shutil.copytree(first, folder, copy_function=os.link)
        target = STEPS  # the child's first checkpoint; the one before is ``first``
        kill_during(model, folder, callback_class, f"{kind} {target}", rng.uniform(0, durations[kind]))

        names = {path.name for path in folder.iterdir()}
        kind_files = {
            "model": f"rl_model_{target}_steps.zip",
            "buffer": f"rl_model_replay_buffer_{target}_steps.pkl",
        }
        target_file = kind_files[kind]
        interrupted += target_file not in names
        temporary_left += any(name.endswith(TMP_SUFFIX) for name in names)
        checkpoint = latest_checkpoint(folder)
        assert checkpoint is not None and checkpoint.steps in (target, target - STEPS), (kill, names)
        newest_model = max(int(name.split("_")[2]) for name in names if name.endswith("_steps.zip"))
        if callback_class is CheckpointCallback:  # the newest model zip always has its buffer
            assert checkpoint.steps == newest_model, (kill, names)
        resumed = RecurrentMADDPG.load(checkpoint.model, env=arrival(2))
        resumed.load_replay_buffer(checkpoint.replay_buffer)
        assert resumed.num_timesteps == checkpoint.steps
        for name in STEP_ARRAYS:
            assert np.array_equal(getattr(resumed.replay_buffer, name), getattr(model.replay_buffer, name)), (
                name
            )
        resumed.save(folder / "resumed.zip")  # the next save: no stale temporary file survives it
        assert not [name for name in os.listdir(folder) if name.endswith(TMP_SUFFIX)], kill
        shutil.rmtree(folder)
    print(
        f"{kills} kills in {kind} saves: {interrupted} interrupted it, {temporary_left} left a temporary file"
    )
    assert interrupted >= kills // 4  # the kills do land inside the saves
    if kind == "buffer":
        assert temporary_left >= 1  # and the cleanup of a killed writer's file is exercised
