"""The GPU check: the recurrent update on CUDA (cuDNN's LSTM and GRU kernels) against CPU, a short CUDA
training end to end, and a model saved on the GPU that acts the same once loaded on the CPU.

1. **Update speed**: the :mod:`benchmarks.speed.update` workload for LSTM and GRU on CUDA and on the CPU
   with 1 thread and with every core, each run in its own subprocess; wall ms per update (each update ends
   by copying its losses to the host, so it is synchronous) and the CUDA speed-ups.
2. **Training**: R-MADDPG learns the arrival task on CUDA for a few thousand steps (16 envs) with each cell;
   its wall time, updates made, the last training returns and any warning torch gave (such as cuDNN's about
   weights that are not one contiguous block).
3. **Save on GPU, load on CPU**: that model is saved, loaded with ``device="cpu"`` and both act greedily
   along the same arrival trajectory (state carried, episode starts passed): the actions must be the same.

About 3-4 minutes on one GPU; on a machine without CUDA it exits at once, saying so.
"""

import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch as th

from benchmarks.speed.harness import ROOT, Run
from benchmarks.speed.update import run_worker
from benchmarks.speed.workloads import train_and_reload

RNN_TYPES = ("lstm", "gru")
SETTINGS = {
    "batch_episodes": [64, 256],
    "updates": 5,
    # 16 envs of 100-step episodes, updates from the 16th episode, one update per episode
    "training": {
        "n_envs": 16,
        "total_timesteps": 6_400,
        "learning_starts": 1_600,
        "batch_size": 64,
        "gradient_steps": 16,
        "train_freq": 100,
    },
}
QUICK = {"batch_episodes": [16], "updates": 2, "training": {**SETTINGS["training"], "total_timesteps": 3_200}}


def no_cuda_message() -> str | None:
    """Why this check cannot run here, or None when a CUDA device is there."""
    if th.cuda.is_available():
        return None
    return (
        f"No CUDA device: torch {th.__version__} (CUDA build: {th.version.cuda or 'none'}) sees no GPU, so "
        "the GPU check cannot run here. Run `python -m benchmarks.speed gpu` on a machine with one."
    )


def measure(run: Run) -> Iterator[tuple[str, Any]]:
    reason = no_cuda_message()
    if reason is not None:
        sys.exit(reason)
    s = run.settings
    yield (
        "cuda",
        {"gpu": th.cuda.get_device_name(0), "cuda": th.version.cuda, "cudnn": th.backends.cudnn.version()},
    )
    cores = len(os.sched_getaffinity(0))
    targets = {"cuda": ("cuda", 1), "cpu_1_thread": ("cpu", 1), f"cpu_{cores}_threads": ("cpu", cores)}
    speed: dict[str, Any] = {}
    for rnn_type in RNN_TYPES:
        for target, (device, threads) in targets.items():
            speed[f"{rnn_type}_{target}"] = run_worker(ROOT, s, threads, {"rnn_type": rnn_type}, {}, device)()
        for batch in map(str, s["batch_episodes"]):
            cuda = speed[f"{rnn_type}_cuda"][f"{batch}_wall"]
            for target in list(targets)[1:]:
                speed[f"{rnn_type}_{batch}_cuda_speedup_vs_{target}"] = (
                    speed[f"{rnn_type}_{target}"][f"{batch}_wall"] / cuda
                )
    yield "update_speed", speed
    with tempfile.TemporaryDirectory() as tmp:
        training = {
            rnn_type: train_and_reload(rnn_type, "cuda", s["training"], Path(tmp)) for rnn_type in RNN_TYPES
        }
    same = all(t["same_greedy_actions_after_cpu_load"] for t in training.values())
    print(f"save on GPU / load on CPU gives the same greedy actions: {same}")
    yield "training", training
