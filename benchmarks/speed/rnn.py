"""GRU against LSTM and compiled against eager: one R-MADDPG update (the :mod:`benchmarks.speed.update`
workload, arrival task, whole-episode batches), measured side by side in one run.

Four configurations of this tree, ``lstm``, ``gru``, ``lstm_compiled`` and ``gru_compiled``
(``compile_update=True``), and each ``--peer`` commit at its defaults (LSTM, eager), each run in its own
subprocess once per round. Reported per batch size: the medians over rounds, the median per-round ratios (GRU
over LSTM, compiled over eager, each over every peer) and a compiled configuration's compile time (its first
update's wall time less the eager one's). Then, within one process each, GRU against LSTM and compiled
against eager timed by alternating updates (the ratios least hit by a shared machine's load drifts), the
numerical difference of compiled against eager (losses and weights after 3 updates from the same model and
batches), and a profile of one eager update of each cell, which says what compiling can reach: the native
LSTM/GRU kernels stay eager.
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
from benchmarks.speed.update import WORKER, run_worker

RNN_TYPES = ("lstm", "gru")
#: name -> (policy_kwargs, model_kwargs) of this tree's configurations
CONFIGS = {
    f"{rnn_type}{'_compiled' * compiled}": (
        {"rnn_type": rnn_type},
        {"compile_update": True} if compiled else {},
    )
    for compiled in (False, True)
    for rnn_type in RNN_TYPES
}
SETTINGS = {
    "batch_episodes": [64],
    "updates": 3,
    "rounds": 3,
    "threads": 1,
    "compile": True,
    "alternating": 6,
}
QUICK = {"batch_episodes": [16], "updates": 2, "rounds": 1, "alternating": 2}
PEERS = True


def ratios(names: list[str], peers: list[str]) -> dict[str, tuple[str, str]]:
    """ratio name -> (baseline, the configuration it is the speed-up of), for those measured."""
    pairs = {"gru_vs_lstm": ("lstm", "gru")}
    pairs |= {f"{r}_compiled_vs_eager": (r, f"{r}_compiled") for r in RNN_TYPES}
    pairs |= {f"{name}_vs_{peer}": (peer, name) for peer in peers for name in CONFIGS}
    return {key: pair for key, pair in pairs.items() if set(pair) <= set(names)}


def summary(runs: dict[str, list[dict[str, Any]]], batches: list[int], peers: list[str]) -> dict[str, Any]:
    result = {}
    for batch in map(str, batches):
        entry: dict[str, Any] = {}
        for suffix, measure in (("", "cpu"), ("_wall", "wall")):
            entry |= {
                f"{name}_{measure}_ms": median_of(records, batch + suffix) for name, records in runs.items()
            }
            for key, (base, fast) in ratios(list(runs), peers).items():
                entry[f"{measure}_{key}"] = ratio(runs, base, fast, batch + suffix)
        for name in runs:
            if name.endswith("_compiled"):
                first = [
                    {"s": c[f"{batch}_first_s"] - e[f"{batch}_first_s"]}
                    for c, e in zip(runs[name], runs[name.removesuffix("_compiled")])
                ]
                entry[f"{name}_compile_s"] = median_of(first, "s")
        result[batch] = entry
    return result


def measure(run: Run) -> Iterator[tuple[str, Any]]:
    s = run.settings
    batch = s["batch_episodes"][0]
    names = [name for name in CONFIGS if s["compile"] or not name.endswith("_compiled")]
    with peer_trees(run.peers) as peers:
        configs = {ref: run_worker(tree, s, s["threads"]) for ref, (tree, _) in peers.items()}
        configs |= {name: run_worker(ROOT, s, s["threads"], *CONFIGS[name]) for name in names}
        runs = rounds(configs, s["rounds"])
        commits = {ref: commit for ref, (_, commit) in peers.items()}
    yield (
        "result",
        {"commits": commits, "runs": runs, "summary": summary(runs, s["batch_episodes"], run.peers)},
    )

    def in_tree(call: str) -> dict[str, Any]:
        return call_in_tree(ROOT, WORKER, call, 1)

    eager = {name: CONFIGS[name] for name in RNN_TYPES}
    yield "gru_against_lstm_alternating", in_tree(f"alternating({batch}, {s['alternating']}, {eager!r})")
    if s["compile"]:
        compiled = {}
        for rnn_type in RNN_TYPES:
            pair = {name: CONFIGS[name] for name in (rnn_type, f"{rnn_type}_compiled")}
            compiled[rnn_type] = in_tree(f"compile_difference({batch}, 3, {rnn_type!r})")
            compiled[rnn_type] |= in_tree(f"alternating({batch}, {s['alternating']}, {pair!r})")
        yield "compiled_against_eager", compiled
    yield "profile", {rnn_type: in_tree(f"profile_update({batch}, {rnn_type!r})") for rnn_type in RNN_TYPES}


def plot(report: dict[str, Any], path: Path) -> None:
    """ms per update of every configuration per batch size (CPU time on one thread, wall time on more, where
    CPU time adds the threads up), the main ratios under each batch and the alternating ratios in a corner."""
    result = report["result"]
    threads = report["settings"]["threads"]
    measure = "cpu" if threads == 1 else "wall"
    batches = list(result["summary"])
    names = list(result["runs"])
    shown = ["gru_vs_lstm", *(f"{r}_compiled_vs_eager" for r in RNN_TYPES)]
    shown += [f"lstm_vs_{peer}" for peer in result["commits"]]
    alternating = [report["gru_against_lstm_alternating"], *report.get("compiled_against_eager", {}).values()]
    corner = f"alternating in one process ({batches[0]} episodes):\n" + "\n".join(
        f"{key}: {value:.2f}x" for entry in alternating for key, value in entry.items() if "_vs_" in key
    )
    summary = result["summary"]
    panel = Panel(
        f"{measure.upper()} ms per update (median over rounds)",
        "ms",
        [f"{b} episodes, {threads} thread(s)" for b in batches],
        {name: [summary[b][f"{name}_{measure}_ms"] for b in batches] for name in names},
        labels={name: [f"{summary[b][f'{name}_{measure}_ms']:.0f}" for b in batches] for name in names},
        notes=[
            "\n".join(
                f"{key}: {summary[b][f'{measure}_{key}']:.2f}x"
                for key in shown
                if f"{measure}_{key}" in summary[b]
            )
            for b in batches
        ],
        corner=corner,
    )
    bar_panels(
        [panel],
        path,
        f"R-MADDPG update, arrival, 2 agents: GRU/LSTM, compiled/eager ({machine_title(report)})",
    )
