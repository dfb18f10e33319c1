"""Training speed against torch's thread count on CPU: the measurement behind ``torch_threads="auto"``.

The README's quick start (R-MADDPG, ``LstmPolicy``, batches of 32 episodes, 4 updates per 100 steps of each
env, here as 1 update per 25 so that windows stay short on a loaded machine) on 16 batched envs and on one
env, with torch on 1 thread and on every count up to the usable CPUs (torch's default among them), in two
conditions: **quiet** (nothing started by this command; the machine may be shared, so the load average is
recorded) and **loaded** (one CPU-burning process per usable CPU, started by this command, as when other
jobs share the cores). Each model first trains past ``learning_starts``; then windows of ``learn()`` (one
rollout and its update each) are timed in rounds. Reported: median env steps per second, and each count's
ratio to one thread in the same round.
"""

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch as th

from benchmarks.speed.harness import Panel, Run, bar_panels, load_average, median_of, ratio, rounds
from benchmarks.speed.workloads import cpu_burners, thread_window
from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env

#: torch's own count in this process (nothing here sets it outside learn())
TORCH_DEFAULT = th.get_num_threads()
SETTINGS = {
    # the quick start's batches and its 4 updates per 100 steps of each env, as 1 update per 25 steps;
    # training starts after one rollout: an update's cost depends on the batch, not on what it is drawn from
    "model": {"batch_size": 32, "train_freq": 25, "gradient_steps": 1},
    "n_envs": [16, 1],
    "rounds": 3,
    "conditions": {"quiet": 0, "loaded": len(os.sched_getaffinity(0))},
}
QUICK = {"rounds": 1, "conditions": {"quiet": 0}}


def trained_model(n_envs: int, settings: dict[str, Any]) -> RecurrentMADDPG:
    """The quick start's model, trained past ``learning_starts`` on one thread, so every window updates."""
    rollout = settings["train_freq"] * n_envs
    model = RecurrentMADDPG(
        "LstmPolicy",
        make_arrival_vec_env(n_envs, seed=0),
        torch_threads=1,
        device="cpu",
        seed=0,
        learning_starts=rollout,
        **settings,
    )
    model.learn(rollout + 1)
    return model


def measure(run: Run) -> Iterator[tuple[str, Any]]:
    s = run.settings
    counts = sorted({*range(1, len(os.sched_getaffinity(0)) + 1), TORCH_DEFAULT})
    models = {n: trained_model(n, s["model"]) for n in s["n_envs"]}
    window = {n: s["model"]["train_freq"] * n for n in s["n_envs"]}
    yield "torch_default_threads", TORCH_DEFAULT
    conditions = {}
    for condition, burners in s["conditions"].items():
        with cpu_burners(burners):
            start = load_average()
            runs = rounds(
                {
                    (n, t): lambda n=n, t=t: thread_window(models[n], t, window[n])
                    for n in models
                    for t in counts
                },
                s["rounds"],
            )
        conditions[condition] = {
            "cpu_burners": burners,
            "load_average_1min_start": start,
            "load_average_1min_end": load_average(),
            "results": [
                {
                    "n_envs": n,
                    "threads": t,
                    "torch_default": t == TORCH_DEFAULT,
                    "steps_per_s": [r["steps_per_s"] for r in records],
                    "median_steps_per_s": median_of(records, "steps_per_s"),
                    "median_ratio_to_one_thread": ratio(runs, (n, t), (n, 1), "steps_per_s"),
                }
                for (n, t), records in runs.items()
            ],
        }
    yield "conditions", conditions


def plot(report: dict[str, Any], path: Path) -> None:
    """Median steps/s per thread count, one bar per condition, one panel per number of envs; labels are the
    ratios to one thread."""
    panels = []
    for n_envs in report["settings"]["n_envs"]:
        rows = {
            c: [r for r in d["results"] if r["n_envs"] == n_envs] for c, d in report["conditions"].items()
        }
        first = next(iter(rows.values()))
        panels.append(
            Panel(
                f"{n_envs} env{'s' * (n_envs > 1)}: quick-start settings",
                "env steps per second (higher is better)",
                [f"{r['threads']}{' (torch default)' * r['torch_default']}" for r in first],
                {
                    f"{c}: {report['conditions'][c]['cpu_burners']} burners, load "
                    f"{report['conditions'][c]['load_average_1min_start']:.1f}": [
                        r["median_steps_per_s"] for r in rs
                    ]
                    for c, rs in rows.items()
                },
                labels={},
                notes=[],
            )
        )
        for (name, _), rs in zip(panels[-1].series.items(), rows.values()):
            panels[-1].labels[name] = [f"x{r['median_ratio_to_one_thread']:.2f}" for r in rs]
    bar_panels(panels, path, "Training speed by torch thread count (labels: ratio to 1 thread, same round)")
