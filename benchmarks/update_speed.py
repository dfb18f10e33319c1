"""
Cost of one full R-MADDPG update (``train(1, batch)``: sampling, targets, critic and actor losses, backward,
clipping, Adam, soft target update), this tree against a previous commit, side by side in one run.

The arrival task (2 agents, partial observation, 20 messages, 100-step episodes) at the paper's networks
(fc 64, LSTM 64) and settings, whole-episode batches of 64 and 256 episodes. Each implementation runs in
its own subprocess with ``PYTHONPATH`` at its source tree (the previous one is ``git archive``-d into a
temporary folder), fills its buffer with the same seeded episodes, then times updates. The pair alternates
``--rounds`` times so that load drifts hit both alike; reported are per-round medians and the median ratio.

Run from the repository root: ``python -m benchmarks.update_speed [--quick]``; ``train_speed.py`` runs it
as its part 3.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
#: main before the replayed-history critic and the native LSTM kernel (issue 11).
PREVIOUS = "65bc6a7"
ARRIVAL_ENV = {"observability": "partial", "comm_budget": 20, "max_steps": 100}
PAPER = {"learning_rate": 0.01, "gamma": 0.95, "tau": 0.01}


def worker(batch_sizes: list[int], updates: int, threads: int) -> dict[str, float]:
    """Milliseconds per update (median of ``updates``) per batch size, for the sb3_rmaddpg on the path:
    ``"<batch>"`` is the process's CPU time (steady under load with one thread), ``"<batch>_wall"`` wall time.
    """
    import numpy as np
    import torch as th

    from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env

    th.set_num_threads(threads)
    result = {}
    for batch in batch_sizes:
        model = RecurrentMADDPG(
            "LstmPolicy",
            make_arrival_vec_env(16, seed=0, **ARRIVAL_ENV),
            batch_size=batch,
            learning_starts=10**9,  # only collect
            buffer_size=batch * 100,
            seed=0,
            device="cpu",
            **PAPER,
        )
        model.learn(batch * 100)
        np.random.seed(0)
        model.train(1, batch)  # warm-up
        cpu, wall = [], []
        for _ in range(updates):
            start_cpu, start_wall = time.process_time(), time.perf_counter()
            model.train(1, batch)
            cpu.append(time.process_time() - start_cpu)
            wall.append(time.perf_counter() - start_wall)
        result[str(batch)] = 1000 * statistics.median(cpu)
        result[f"{batch}_wall"] = 1000 * statistics.median(wall)
    return result


def run_worker(tree: Path, batch_sizes: list[int], updates: int, threads: int) -> dict[str, Any]:
    """:func:`worker` in a subprocess that imports sb3_rmaddpg from ``tree`` (its working directory and
    ``PYTHONPATH``); this file is loaded by path, so nothing of this tree shadows ``tree``."""
    code = (
        "import importlib.util, json, sb3_rmaddpg; "
        f"spec = importlib.util.spec_from_file_location('update_speed', {__file__!r}); "
        "module = importlib.util.module_from_spec(spec); spec.loader.exec_module(module); "
        f"print(json.dumps({{'sb3_rmaddpg': sb3_rmaddpg.__file__, "
        f"**module.worker({batch_sizes!r}, {updates}, {threads})}}))"
    )
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": str(threads)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tree, env=env, check=True, capture_output=True, text=True
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    if not result["sb3_rmaddpg"].startswith(str(tree)):
        raise RuntimeError(f"the worker for {tree} imported {result['sb3_rmaddpg']}")
    return result


def bench_update(
    previous: str, batch_sizes: list[int], updates: int, rounds: int, threads: int, repo: Path = ROOT
) -> dict[str, Any]:
    """Alternate this tree and commit ``previous`` of ``repo`` for ``rounds`` rounds; medians and the median
    speed-up."""
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(
            ["git", "-C", str(repo), "archive", previous], check=True, capture_output=True
        )
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", previous], check=True, capture_output=True, text=True
        ).stdout.strip()
        trees = {"previous": Path(tmp), "current": ROOT}
        runs: dict[str, list[dict[str, float]]] = {"previous": [], "current": []}
        for i in range(rounds):
            for name in ("previous", "current") if i % 2 == 0 else ("current", "previous"):
                runs[name].append(run_worker(trees[name], batch_sizes, updates, threads))
                print(f"round {i} {name:8s} ms/update: {runs[name][-1]}", flush=True)
    result: dict[str, Any] = {"previous_commit": commit, "threads": threads, "runs": runs, "summary": {}}
    for batch in map(str, batch_sizes):
        summary = {}
        for suffix, name in (("", "cpu"), ("_wall", "wall")):
            key = batch + suffix
            ratios = [p[key] / c[key] for p, c in zip(runs["previous"], runs["current"])]
            summary[f"previous_{name}_ms"] = statistics.median(r[key] for r in runs["previous"])
            summary[f"current_{name}_ms"] = statistics.median(r[key] for r in runs["current"])
            summary[f"{name}_speedup"] = statistics.median(ratios)
        result["summary"][batch] = summary
    return result


def plot(results: list[dict[str, Any]], path: Path, title: str) -> None:
    """Milliseconds per update, previous and current side by side, per batch size and thread count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    labels, x = [], 0
    for result in results:
        for batch, s in result["summary"].items():
            ax.bar(x - 0.2, s["previous_cpu_ms"], 0.4, color="tab:gray", label="previous" if x == 0 else None)
            ax.bar(x + 0.2, s["current_cpu_ms"], 0.4, color="tab:blue", label="current" if x == 0 else None)
            ax.text(x + 0.2, s["current_cpu_ms"], f"{s['cpu_speedup']:.2f}x", ha="center", va="bottom")
            labels.append(f"{batch} episodes\n{result['threads']} thread(s)")
            x += 1
    ax.set_xticks(range(len(labels)), labels)
    ax.set_ylabel("CPU ms per update (median)")
    ax.set_title(title, fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: batch 16, 2 updates, 1 round")
    parser.add_argument("--previous", default=PREVIOUS, help=f"commit to compare with (default {PREVIOUS})")
    parser.add_argument("--repo", type=Path, default=ROOT, help="git repository holding --previous")
    parser.add_argument("--rounds", type=int, help="alternating rounds per implementation (default 3)")
    parser.add_argument("--updates", type=int, help="timed updates per round (default 5)")
    parser.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=[1],
        help="torch thread counts (default 1; CPU time is the "
        "measure, so more threads only tell on a quiet machine)",
    )
    parser.add_argument("--output", type=Path, help="JSON path; the PNG goes beside it")
    args = parser.parse_args()
    batch_sizes = [16] if args.quick else [64, 256]
    rounds, updates = args.rounds or (1 if args.quick else 3), args.updates or (2 if args.quick else 5)
    load_start = os.getloadavg()[0]
    results = [bench_update(args.previous, batch_sizes, updates, rounds, t, args.repo) for t in args.threads]
    output = args.output or RESULTS / ("update_speed_quick.json" if args.quick else "update_speed.json")
    report = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cpu_count": os.cpu_count(),
        "load_average_1min": [load_start, os.getloadavg()[0]],
        "settings": {"batch_episodes": batch_sizes, "updates": updates, "rounds": rounds, "env": ARRIVAL_ENV},
        "results": results,
    }
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(report, indent=2) + "\n")
    title = (
        f"R-MADDPG update, arrival task, 2 agents ({report['date']}, {report['cpu_count']} CPUs, "
        f"load {load_start:.0f}-{os.getloadavg()[0]:.0f})"
    )
    plot(results, output.with_suffix(".png"), title)
    for result in results:
        print(f"threads={result['threads']}: {result['summary']}")
    print(f"wrote {output} and {output.with_suffix('.png')}")


if __name__ == "__main__":
    main()
