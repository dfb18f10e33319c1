"""Cost of one full R-MADDPG update (``train(1, batch)``: sampling, targets, critic and actor losses,
backward, clipping, Adam, soft target update), this tree against the commits given with ``--peer``.

The arrival task at the package's defaults (the paper's networks and hyperparameters; 2 agents, partial
observation, 20 messages, 100-step episodes), whole-episode batches. Each tree runs in its own subprocess
(:mod:`benchmarks.speed.update_worker`), fills its buffer with the same seeded episodes, then times updates;
each round runs every tree once. Reported per thread count and batch: the medians over rounds of CPU and
wall milliseconds, and the median over rounds of each peer's time over this tree's (this tree's speed-up).
"""

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from benchmarks.speed.harness import (
    ROOT,
    Panel,
    Run,
    bar_panels,
    call_in_tree,
    machine_title,
    median_of,
    peer_trees,
    ratio,
    rounds,
)

WORKER = Path(__file__).with_name("update_worker.py")
SETTINGS = {"batch_episodes": [64, 256], "updates": 3, "rounds": 3, "threads": [1, 2]}
QUICK = {"batch_episodes": [16], "updates": 2, "rounds": 1, "threads": [1]}
PEERS = True


def run_worker(tree: Path, settings: dict[str, Any], threads: int, *options: Any) -> Any:
    """A callable timing :func:`~benchmarks.speed.update_worker.worker` in ``tree`` (``options``: its further
    arguments, as literals)."""
    args = ", ".join(map(repr, [settings["batch_episodes"], settings["updates"], threads, *options]))
    return lambda: call_in_tree(tree, WORKER, f"worker({args})", threads)


def summary(runs: dict[str, list[dict[str, Any]]], batches: list[int], base: str) -> dict[str, Any]:
    """Per batch: every tree's median CPU and wall ms, and ``base``'s speed-up over each other tree."""
    result = {}
    for batch in map(str, batches):
        entry = {}
        for suffix, measure in (("", "cpu"), ("_wall", "wall")):
            for name in runs:
                entry[f"{name}_{measure}_ms"] = median_of(runs[name], batch + suffix)
            for name in runs:
                if name != base:
                    entry[f"{measure}_speedup_vs_{name}"] = ratio(runs, name, base, batch + suffix)
        result[batch] = entry
    return result


def measure(run: Run) -> Iterator[tuple[str, Any]]:
    s = run.settings
    results = []
    with peer_trees(run.peers) as peers:
        trees = {ref: tree for ref, (tree, _) in peers.items()} | {"current": ROOT}
        for threads in s["threads"]:
            runs = rounds({name: run_worker(tree, s, threads) for name, tree in trees.items()}, s["rounds"])
            results.append(
                {
                    "commits": {ref: commit for ref, (_, commit) in peers.items()},
                    "threads": threads,
                    "runs": runs,
                    "summary": summary(runs, s["batch_episodes"], "current"),
                }
            )
    yield "results", results


def plot(report: dict[str, Any], path: Path) -> None:
    """CPU ms per update of every tree per batch and thread count; labels: this tree's speed-ups."""
    results = report["results"]
    names = list(results[0]["runs"])
    rows = [
        (f"{batch} episodes\n{r['threads']} thread(s)", s)
        for r in results
        for batch, s in r["summary"].items()
    ]
    panel = Panel(
        "CPU ms per update (median over rounds)",
        "ms",
        [label for label, _ in rows],
        {name: [s[f"{name}_cpu_ms"] for _, s in rows] for name in names},
        notes=[
            "\n".join(f"{s[f'cpu_speedup_vs_{n}']:.2f}x vs {n}" for n in names if n != "current")
            for _, s in rows
        ],
    )
    bar_panels([panel], path, f"R-MADDPG update, arrival task, 2 agents ({machine_title(report)})")
