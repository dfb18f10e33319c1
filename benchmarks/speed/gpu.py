"""The GPU check: the recurrent update on CUDA (cuDNN's LSTM and GRU kernels) against CPU, a short CUDA
training end to end, and a model saved on the GPU that acts the same once loaded on the CPU.

1. **Update speed**: :func:`benchmarks.update_speed.worker` (one R-MADDPG update on the arrival task, 2
   agents, the paper's networks and settings) for LSTM and GRU, at 64 and 256 episodes, on CUDA and on the
   CPU with 1 thread and with every core; each run in its own subprocess. Wall milliseconds per update
   (median of the timed updates; each update ends by copying its losses to the host, so it is synchronous).
2. **Training**: R-MADDPG learns the arrival task on CUDA for a few thousand steps (16 envs) with each cell;
   its wall time, updates made, the last training returns and any warning torch gave (such as cuDNN's about
   weights that are not one contiguous block).
3. **Save on GPU, load on CPU**: that model is saved, loaded with ``device="cpu"`` and both act greedily
   along the same arrival trajectory (state carried, episode starts passed): the actions must be the same.

Everything goes to one JSON (``benchmarks/results/gpu_check.json``). About 3-4 minutes on one GPU; on a
machine without CUDA it exits at once, saying so. Run from the repository root:
``python -m benchmarks.speed gpu [--quick]``.
"""

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from benchmarks.update_speed import ARRIVAL_ENV, RESULTS, ROOT, run_worker

RNN_TYPES = ("lstm", "gru")
#: The short training: 16 envs of 100-step episodes, updates from the 16th episode, one update per episode.
TRAINING = {
    "n_envs": 16,
    "total_timesteps": 6_400,
    "learning_starts": 1_600,
    "batch_size": 64,
    "gradient_steps": 16,
    "train_freq": 100,
}


def no_cuda_message() -> str | None:
    """Why this check cannot run here, or None when a CUDA device is there."""
    if th.cuda.is_available():
        return None
    return (
        f"No CUDA device: torch {th.__version__} (CUDA build: {th.version.cuda or 'none'}) sees no GPU, so "
        "the GPU check cannot run here. Run `python -m benchmarks.speed gpu` on a machine with one."
    )


def update_speed(batch_sizes: list[int], updates: int) -> dict[str, Any]:
    """Wall ms per update for each cell on CUDA, on 1 CPU thread and on every core (subprocesses)."""
    cores = len(os.sched_getaffinity(0))
    targets = {"cuda": ("cuda", 1), "cpu_1_thread": ("cpu", 1), f"cpu_{cores}_threads": ("cpu", cores)}
    result: dict[str, Any] = {}
    for rnn_type in RNN_TYPES:
        for target, (device, threads) in targets.items():
            run = run_worker(ROOT, batch_sizes, updates, threads, {"rnn_type": rnn_type}, {}, device)
            result[f"{rnn_type}_{target}"] = run
            print(f"{rnn_type} {target}: {run}", flush=True)
        for batch in map(str, batch_sizes):
            cuda = result[f"{rnn_type}_cuda"][f"{batch}_wall"]
            for target in targets:
                if target != "cuda":
                    speedup = result[f"{rnn_type}_{target}"][f"{batch}_wall"] / cuda
                    result[f"{rnn_type}_{batch}_cuda_speedup_vs_{target}"] = speedup
    return result


def greedy_rollout(model: Any, steps: int = 30, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Greedy actions along a seeded arrival trajectory (2 envs, state carried, resets flagged) and the
    actors' final state, its parts stacked."""
    from sb3_rmaddpg import make_arrival_vec_env

    venv = make_arrival_vec_env(2, seed=seed, **{**ARRIVAL_ENV, "max_steps": 10})
    obs, state, starts, actions = venv.reset(), None, np.ones(2, dtype=bool), []
    for _ in range(steps):
        action, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        actions.append(action)
        obs, _, starts, _ = venv.step(action)
    return np.stack(actions), np.stack(state)


def train_and_reload(rnn_type: str, device: str, settings: dict[str, Any], directory: Path) -> dict[str, Any]:
    """Train on ``device`` with ``settings`` (:data:`TRAINING`), save, load on the CPU and compare greedy
    rollouts; what happened, as JSON-ready values."""
    from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env

    settings = dict(settings)
    n_envs, total = settings.pop("n_envs"), settings.pop("total_timesteps")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = RecurrentMADDPG(
            "LstmPolicy",
            make_arrival_vec_env(n_envs, seed=0, **ARRIVAL_ENV),
            policy_kwargs={"rnn_type": rnn_type},
            device=device,
            seed=0,
            **settings,
        )
        start = time.perf_counter()
        model.learn(total)
        wall = time.perf_counter() - start
        path = directory / f"{rnn_type}.zip"
        model.save(path)
        loaded = RecurrentMADDPG.load(path, device="cpu")
        actions, state = greedy_rollout(model)
        loaded_actions, loaded_state = greedy_rollout(loaded)
    returns = [info["r"] for info in model.ep_info_buffer]
    return {
        "device": str(model.device),
        "loaded_device": str(loaded.device),
        "wall_s": wall,
        "steps": model.num_timesteps,
        "updates": model._n_updates,
        "last_returns_mean": float(np.mean(returns)) if returns else None,
        "episodes": len(returns),
        "same_greedy_actions_after_cpu_load": bool(np.array_equal(actions, loaded_actions)),
        "greedy_actions_compared": int(actions.size),
        "max_state_difference_after_cpu_load": float(np.abs(state - loaded_state).max()),
        "warnings": sorted({f"{w.category.__name__}: {w.message}" for w in caught}),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.speed gpu",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: batch 16, 2 updates, 1,600+ steps")
    parser.add_argument("--output", type=Path, help="JSON path (default benchmarks/results/gpu_check.json)")
    args = parser.parse_args(argv)
    reason = no_cuda_message()
    if reason is not None:
        sys.exit(reason)
    from benchmarks.env_speed import machine_info

    started = time.perf_counter()
    batch_sizes, updates = ([16], 2) if args.quick else ([64, 256], 5)
    training = {**TRAINING, "total_timesteps": 3_200} if args.quick else TRAINING
    report: dict[str, Any] = {
        "machine": {**machine_info(), "gpu": th.cuda.get_device_name(0), "cuda": th.version.cuda},
        "cudnn": th.backends.cudnn.version(),
        "settings": {"batch_episodes": batch_sizes, "updates": updates, "training": training},
        "update_speed": update_speed(batch_sizes, updates),
    }
    with tempfile.TemporaryDirectory() as tmp:
        report["training"] = {
            rnn_type: train_and_reload(rnn_type, "cuda", training, Path(tmp)) for rnn_type in RNN_TYPES
        }
    report["wall_s"] = time.perf_counter() - started
    output = args.output or RESULTS / ("gpu_check_quick.json" if args.quick else "gpu_check.json")
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report["training"], indent=2))
    same = all(t["same_greedy_actions_after_cpu_load"] for t in report["training"].values())
    print(f"save on GPU / load on CPU gives the same greedy actions: {same}; wrote {output}")
