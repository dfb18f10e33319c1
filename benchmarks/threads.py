"""
Training speed against torch's thread count on CPU: the measurement behind ``torch_threads="auto"``.

The README's quick start (R-MADDPG, ``LstmPolicy``, batches of 32 episodes, 4 updates per 100 steps of each
env, here as 1 update per 25 so that windows stay short on a loaded machine) on 16 batched envs and on one
env, with torch on 1 thread and on every count up to the usable CPUs (torch's default among them), in two
conditions: **quiet** (nothing started by this script; the machine may be shared, so the load average is
recorded) and **loaded** (one CPU-burning process per usable CPU, started by this script, as when other
jobs share the cores). Each model first trains past ``learning_starts``; then windows of ``learn()`` that
include updates are timed, round-robin over the configurations so that load drifts hit them all alike.
Reported: median env steps per second over the windows, and each count's ratio to one thread in the same
round.

Run from the repository root: ``python -m benchmarks.threads [--repeats 3]``; writes
``benchmarks/results/threads.json`` and ``threads.png``.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib
import torch as th

from benchmarks.env_speed import machine_info
from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env

matplotlib.use("Agg")
import matplotlib.pyplot as plt

RESULTS = Path(__file__).parent / "results"
#: the quick start's batches and its 4 updates per 100 steps of each env, as 1 update per 25 steps so that
#: a window (one rollout) stays short on a loaded machine
TRAIN_FREQ = 25
QUICK_START = {"batch_size": 32, "learning_starts": 3_200, "train_freq": TRAIN_FREQ, "gradient_steps": 1}
ENV_KWARGS = {"observability": "partial", "comm_budget": 20}
#: env steps per timed window: one rollout (and its update) of 16 envs and of one env
WINDOW_STEPS = {16: 400, 1: 25}
#: torch's own count in this process (nothing here sets it outside learn())
TORCH_DEFAULT = th.get_num_threads()


@contextmanager
def cpu_burners(n: int) -> Iterator[list[int]]:
    """``n`` busy-looping processes for the block's duration (the 'loaded' condition); their pids."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        time.sleep(1.0)  # let them reach the scheduler before timing starts
        yield [proc.pid for proc in procs]
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def make_model(n_envs: int, seed: int) -> RecurrentMADDPG:
    """The quick start's model, trained past ``learning_starts`` (on one thread) so every window updates.

    Training starts after one rollout (whole episodes, sampled with replacement), not after 3,200 steps:
    an update's cost depends on the batch, not on how many episodes it is drawn from. The thread count
    is set per window (``torch_threads`` applies when ``learn`` starts), so one model serves all counts.
    """
    model = RecurrentMADDPG(
        "LstmPolicy",
        make_arrival_vec_env(n_envs, seed=seed, **ENV_KWARGS),
        torch_threads=1,
        device="cpu",
        seed=seed,
        **{**QUICK_START, "learning_starts": TRAIN_FREQ * n_envs},
    )
    model.learn(TRAIN_FREQ * n_envs + 1)
    return model


def measure(
    models: dict[int, RecurrentMADDPG], thread_counts: list[int], repeats: int
) -> list[dict[str, Any]]:
    """Steps per second of every (n_envs, thread count) over ``repeats`` round-robin windows."""
    rates: dict[tuple[int, int], list[float]] = {(n, t): [] for n in models for t in thread_counts}
    for repeat in range(repeats):
        for config in rates:
            model = models[config[0]]
            model.torch_threads = config[1]
            start_steps, start = model.num_timesteps, time.perf_counter()
            model.learn(WINDOW_STEPS[config[0]], reset_num_timesteps=False)
            rates[config].append((model.num_timesteps - start_steps) / (time.perf_counter() - start))
            print(
                f"  n_envs={config[0]:2d} threads={label(config[1]):>12} repeat {repeat}: "
                f"{rates[config][-1]:7.1f} steps/s"
            )
    results = []
    for (n_envs, threads), values in rates.items():
        one = rates[(n_envs, 1)]
        results.append(
            {
                "n_envs": n_envs,
                "threads": threads,
                "torch_default": threads == TORCH_DEFAULT,
                "steps_per_s": values,
                "median_steps_per_s": statistics.median(values),
                "median_ratio_to_one_thread": statistics.median(v / o for v, o in zip(values, one)),
            }
        )
    return results


def label(threads: int) -> str:
    return f"{threads} (default)" if threads == TORCH_DEFAULT else str(threads)


def plot(report: dict[str, Any], path: Path) -> None:
    """Median steps/s per thread count, quiet and loaded, one panel per number of envs."""
    fig, axes = plt.subplots(1, len(WINDOW_STEPS), figsize=(11, 3.8))
    for ax, n_envs in zip(axes, WINDOW_STEPS):
        for offset, (condition, data) in zip((-0.2, 0.2), report["conditions"].items()):
            rows = [r for r in data["results"] if r["n_envs"] == n_envs]
            load = data["load_average_1min_start"]
            xs = [i + offset for i in range(len(rows))]
            ax.bar(
                xs,
                [r["median_steps_per_s"] for r in rows],
                width=0.4,
                label=f"{condition}: {data['cpu_burners']} CPU burners, load {load:.1f}",
            )
            for x, r in zip(xs, rows):
                ax.text(
                    x,
                    r["median_steps_per_s"],
                    f"x{r['median_ratio_to_one_thread']:.2f}",
                    ha="center",
                    va="bottom",
                    fontsize=8,
                )
        ax.set_xticks(
            range(len(rows)),
            [f"{r['threads']}{' (torch default)' if r['torch_default'] else ''}" for r in rows],
        )
        ax.set(
            title=f"{n_envs} env{'s' if n_envs > 1 else ''}: quick-start settings",
            xlabel="torch threads",
            ylabel="env steps per second (higher is better)",
        )
        ax.grid(axis="y", alpha=0.3)
        ax.set_ylim(top=ax.get_ylim()[1] * 1.3)  # room for the legend above the bars
    axes[0].legend(fontsize=8, title="condition (1-min load avg before burners)", title_fontsize=8, ncols=2)
    fig.suptitle("Training speed by torch thread count (labels: ratio to 1 thread, same round)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--repeats", type=int, default=3, help="timed windows per configuration; the median is reported"
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output", type=Path, default=RESULTS / "threads.json")
    args = parser.parse_args()

    usable = len(os.sched_getaffinity(0))
    thread_counts = sorted({*range(1, usable + 1), TORCH_DEFAULT})
    report: dict[str, Any] = {
        "machine": machine_info(),
        "torch_default_threads": TORCH_DEFAULT,
        "settings": {
            **QUICK_START,
            **ENV_KWARGS,
            "policy": "LstmPolicy",
            "window_steps": WINDOW_STEPS,
            "repeats": args.repeats,
        },
        "conditions": {},
    }
    models = {n_envs: make_model(n_envs, args.seed) for n_envs in WINDOW_STEPS}
    for condition, burners in (("quiet", 0), ("loaded", usable)):
        with cpu_burners(burners) as pids:
            print(f"{condition}: {burners} CPU burners {pids}, load average {os.getloadavg()[0]:.1f}")
            start_load = os.getloadavg()[0]
            results = measure(models, thread_counts, args.repeats)
            report["conditions"][condition] = {
                "cpu_burners": burners,
                "load_average_1min_start": start_load,
                "load_average_1min_end": os.getloadavg()[0],
                "results": results,
            }
    for condition, data in report["conditions"].items():
        for r in data["results"]:
            print(
                f"{condition:>7} n_envs={r['n_envs']:2d} threads={label(r['threads']):>12} "
                f"{r['median_steps_per_s']:7.0f} steps/s, x{r['median_ratio_to_one_thread']:.2f} vs 1 thread"
            )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    plot(report, args.output.with_suffix(".png"))
    print(f"wrote {args.output} and {args.output.with_suffix('.png')}")


if __name__ == "__main__":
    main()
