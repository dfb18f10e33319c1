"""
Cost of one full R-MADDPG update (``train(1, batch)``: sampling, targets, critic and actor losses, backward,
clipping, Adam, soft target update), this tree against previous commits, side by side in one run.

The arrival task (2 agents, partial observation, 20 messages, 100-step episodes) at the paper's networks
(fc 64, LSTM 64) and settings, whole-episode batches of 64 and 256 episodes. Each implementation runs in
its own subprocess with ``PYTHONPATH`` at its source tree (the previous one is ``git archive``-d into a
temporary folder), fills its buffer with the same seeded episodes, then times updates. Each round runs every
implementation once, the order rotating from round to round so that load drifts hit all alike; reported are
the medians over rounds, the median over rounds of each ratio to this tree, and the load average per run.
The default baselines are the commit before issue 11 (the replayed-history critic and the native LSTM) and
the one after it, before the update's one-step values ran as batched elementwise ops.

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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
#: main before issue 11 (counterfactual critic histories, Python-loop LSTM), then main after issue 11's first
#: stage (replayed histories, the native LSTM kernel, its one-step values through the kernel too).
PREVIOUS = ("65bc6a7", "ba22048")
ARRIVAL_ENV = {"observability": "partial", "comm_budget": 20, "max_steps": 100}
PAPER = {"learning_rate": 0.01, "gamma": 0.95, "tau": 0.01}


def filled_model(
    batch: int,
    policy_kwargs: dict[str, Any] | None = None,
    model_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
) -> Any:
    """An R-MADDPG (the paper's settings, then ``model_kwargs``) whose buffer holds ``batch`` seeded arrival
    episodes and which has not been updated yet."""
    from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env

    model = RecurrentMADDPG(
        "LstmPolicy",
        make_arrival_vec_env(16, seed=0, **ARRIVAL_ENV),
        batch_size=batch,
        learning_starts=10**9,  # only collect
        buffer_size=batch * 100,
        seed=0,
        device=device,
        policy_kwargs=policy_kwargs,
        **{**PAPER, **(model_kwargs or {})},
    )
    model.learn(batch * 100)
    return model


def worker(
    batch_sizes: list[int],
    updates: int,
    threads: int,
    policy_kwargs: dict[str, Any] | None = None,
    model_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
) -> dict[str, float]:
    """Milliseconds per update (median of ``updates``) per batch size, for the sb3_rmaddpg on the path:
    ``"<batch>"`` is the process's CPU time (steady under load with one thread), ``"<batch>_wall"`` wall time
    (the measure on a GPU: every update ends by copying its losses to the host), ``"<batch>_first_s"`` the
    first update's wall seconds (a compiled update's compile time). ``policy_kwargs`` and ``model_kwargs`` go
    to the R-MADDPG model, whose defaults are the paper's.
    """
    import numpy as np
    import torch as th

    th.set_num_threads(threads)
    result = {}
    for batch in batch_sizes:
        model = filled_model(batch, policy_kwargs, model_kwargs, device)
        np.random.seed(0)
        start_wall = time.perf_counter()
        model.train(1, batch)  # warm-up
        result[f"{batch}_first_s"] = time.perf_counter() - start_wall
        cpu, wall = [], []
        for _ in range(updates):
            start_cpu, start_wall = time.process_time(), time.perf_counter()
            model.train(1, batch)
            cpu.append(time.process_time() - start_cpu)
            wall.append(time.perf_counter() - start_wall)
        result[str(batch)] = 1000 * statistics.median(cpu)
        result[f"{batch}_wall"] = 1000 * statistics.median(wall)
    return result


def call_in_tree(tree: Path, module_file: str, call: str, threads: int) -> dict[str, Any]:
    """``call`` (e.g. ``"worker([64], 3, 1)"``) of the benchmark module at ``module_file``, in a subprocess
    that imports sb3_rmaddpg from ``tree`` (its working directory and ``PYTHONPATH``) with ``threads`` OpenMP
    threads; the module is loaded by path, so nothing of this tree shadows ``tree``. Its JSON result.

    :raises RuntimeError: if the subprocess imported sb3_rmaddpg from anywhere else
    """
    code = (
        "import importlib.util, json, sb3_rmaddpg; "
        f"spec = importlib.util.spec_from_file_location({Path(module_file).stem!r}, {module_file!r}); "
        "module = importlib.util.module_from_spec(spec); spec.loader.exec_module(module); "
        f"print(json.dumps({{'sb3_rmaddpg': sb3_rmaddpg.__file__, **module.{call}}}))"
    )
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": str(threads)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tree, env=env, check=True, capture_output=True, text=True
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    if not result["sb3_rmaddpg"].startswith(str(tree)):
        raise RuntimeError(f"the worker for {tree} imported {result['sb3_rmaddpg']}")
    return result


def export_tree(repo: Path, commit: str, directory: Path) -> str:
    """Write ``commit``'s files (``git archive``) into ``directory``; the commit's full hash."""
    full = subprocess.run(
        ["git", "-C", str(repo), "rev-parse", commit], check=True, capture_output=True, text=True
    ).stdout.strip()
    archive = subprocess.run(["git", "-C", str(repo), "archive", full], check=True, capture_output=True)
    directory.mkdir(parents=True, exist_ok=True)
    subprocess.run(["tar", "-x", "-C", str(directory)], input=archive.stdout, check=True)
    return full


def run_worker(
    tree: Path, batch_sizes: list[int], updates: int, threads: int, *options: Any
) -> dict[str, Any]:
    """:func:`worker` run by :func:`call_in_tree`; ``options`` are its further arguments (literals)."""
    args = ", ".join(map(repr, [batch_sizes, updates, threads, *options]))
    return call_in_tree(tree, __file__, f"worker({args})", threads)


def bench_update(
    previous: Sequence[str],
    batch_sizes: list[int],
    updates: int,
    rounds: int,
    threads: int,
    repo: Path = ROOT,
) -> dict[str, Any]:
    """Run this tree and each commit of ``previous`` (of ``repo``) once per round for ``rounds`` rounds;
    medians, the load average of every run and the median speed-up of this tree over each commit."""
    with tempfile.TemporaryDirectory() as tmp:
        trees, commits = {}, {}
        for name in previous:
            trees[name] = Path(tmp) / name
            commits[name] = export_tree(repo, name, trees[name])
        trees["current"] = ROOT
        names = list(trees)
        runs: dict[str, list[dict[str, float]]] = {name: [] for name in names}
        for i in range(rounds):
            for name in names[i % len(names) :] + names[: i % len(names)]:
                result = run_worker(trees[name], batch_sizes, updates, threads)
                runs[name].append({**result, "load_average_1min": os.getloadavg()[0]})
                print(f"round {i} {name:8s} ms/update: {runs[name][-1]}", flush=True)
    result: dict[str, Any] = {"commits": commits, "threads": threads, "runs": runs, "summary": {}}
    for batch in map(str, batch_sizes):
        summary: dict[str, Any] = {}
        for suffix, measure in (("", "cpu"), ("_wall", "wall")):
            key = batch + suffix
            for name in names:
                summary[f"{name}_{measure}_ms"] = statistics.median(r[key] for r in runs[name])
            for name in previous:
                ratios = [p[key] / c[key] for p, c in zip(runs[name], runs["current"])]
                summary[f"{measure}_speedup_vs_{name}"] = statistics.median(ratios)
        result["summary"][batch] = summary
    return result


def plot(results: list[dict[str, Any]], path: Path, title: str) -> None:
    """CPU milliseconds per update of every implementation side by side, per batch size and thread count;
    labels are this tree's speed-up over each previous commit."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results[0]["runs"])
    colours = dict(zip(names, ["tab:gray", "tab:orange", "tab:green", "tab:purple"][: len(names) - 1]))
    colours["current"] = "tab:blue"
    width = 0.8 / len(names)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    labels: list[str] = []
    for result in results:
        for batch, s in result["summary"].items():
            x = len(labels)
            for j, name in enumerate(names):
                commit = result["commits"].get(name, name)
                label = name if commit.startswith(name) else f"{name} ({commit[:7]})"
                ax.bar(
                    x + (j - (len(names) - 1) / 2) * width,
                    s[f"{name}_cpu_ms"],
                    width,
                    color=colours[name],
                    label=label if x == 0 else None,
                )
            speedups = "\n".join(f"{s[f'cpu_speedup_vs_{n}']:.2f}x vs {n}" for n in names if n != "current")
            top = max(s[f"{n}_cpu_ms"] for n in names)
            ax.text(x, top, speedups, ha="center", va="bottom", fontsize=8)
            labels.append(f"{batch} episodes\n{result['threads']} thread(s)")
    ax.set_xticks(range(len(labels)), labels)
    ax.set_ylabel("CPU ms per update (median over rounds)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    ax.margins(y=0.15)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: batch 16, 2 updates, 1 round")
    parser.add_argument(
        "--previous",
        nargs="+",
        default=list(PREVIOUS),
        help=f"commits to compare with (default {' '.join(PREVIOUS)})",
    )
    parser.add_argument("--repo", type=Path, default=ROOT, help="git repository holding --previous")
    parser.add_argument("--rounds", type=int, help="alternating rounds per implementation (default 3)")
    parser.add_argument("--updates", type=int, help="timed updates per round (default 3)")
    parser.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=[1, 2],
        help="torch thread counts (default 1 2; CPU time is the "
        "measure, wall time tells for more threads on a quiet machine only)",
    )
    parser.add_argument("--output", type=Path, help="JSON path; the PNG goes beside it")
    args = parser.parse_args()
    batch_sizes = [16] if args.quick else [64, 256]
    rounds, updates = args.rounds or (1 if args.quick else 3), args.updates or (2 if args.quick else 3)
    from benchmarks.env_speed import machine_info  # here: workers load this file inside other trees

    machine = machine_info()
    results = [bench_update(args.previous, batch_sizes, updates, rounds, t, args.repo) for t in args.threads]
    machine["load_average_1min_end"] = os.getloadavg()[0]
    output = args.output or RESULTS / ("update_speed_quick.json" if args.quick else "update_speed.json")
    report = {
        "machine": machine,
        "settings": {"batch_episodes": batch_sizes, "updates": updates, "rounds": rounds, "env": ARRIVAL_ENV},
        "results": results,
    }
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(report, indent=2) + "\n")
    title = (
        f"R-MADDPG update, arrival task, 2 agents ({machine['date'][:16]} UTC, "
        f"{machine['usable_cpus']} CPUs, "
        f"load {machine['load_average_1min']:.0f}-{machine['load_average_1min_end']:.0f})"
    )
    plot(results, output.with_suffix(".png"), title)
    for result in results:
        print(f"threads={result['threads']}: {result['summary']}")
    print(f"wrote {output} and {output.with_suffix('.png')}")


if __name__ == "__main__":
    main()
