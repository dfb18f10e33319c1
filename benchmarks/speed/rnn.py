"""GRU against LSTM and compiled against eager: one R-MADDPG update, measured side by side in one run.

The update of :mod:`benchmarks.update_speed` (arrival task, 2 agents, the paper's networks and settings,
whole-episode batches) in five configurations, each in its own subprocess: ``main`` (a commit of the
repository, LSTM, eager: today's code), and this tree's ``lstm``, ``gru``, ``lstm_compiled`` and
``gru_compiled`` (``compile_update=True``). Each round runs every configuration once, the order rotating
from round to round so that load drifts hit all alike. Reported per batch size: the medians over rounds,
and the median over rounds of each round's ratios (GRU over LSTM, compiled over eager, each over main), so
a ratio compares runs of the same round; a compiled configuration's compile time is its first update's wall
time less the eager one's. Then, within one process each, GRU against LSTM and compiled against eager
timed by alternating updates (the ratios least hit by a shared machine's load drifts, which move the
subprocess rounds' ratios by tens of percent), the numerical difference of compiled against eager (losses
and weights after 3 updates from the same model and batches), and a profile of one eager update of each cell
(top operators by self CPU time, and the native kernels' share), which says what compiling can reach: the
native LSTM/GRU kernels stay eager.

Run from the repository root: ``python -m benchmarks.speed rnn [--quick]``. Writes
``benchmarks/results/speed_rnn.json`` and ``.png`` (``speed_rnn_quick`` with ``--quick``).
"""

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from benchmarks.update_speed import RESULTS, ROOT, call_in_tree, export_tree, run_worker

#: Today's main, the baseline of every ratio.
MAIN = "a690a39"
#: name -> (whether it runs in this tree, policy_kwargs, model_kwargs); ``main`` predates ``rnn_type``.
CONFIGS: dict[str, tuple[bool, dict[str, Any] | None, dict[str, Any]]] = {
    "main": (False, None, {}),
    "lstm": (True, {"rnn_type": "lstm"}, {}),
    "gru": (True, {"rnn_type": "gru"}, {}),
    "lstm_compiled": (True, {"rnn_type": "lstm"}, {"compile_update": True}),
    "gru_compiled": (True, {"rnn_type": "gru"}, {"compile_update": True}),
}
#: ratio name -> (slower or baseline configuration, configuration it is the speed-up of)
RATIOS = {
    "gru_vs_lstm": ("lstm", "gru"),
    "lstm_compiled_vs_eager": ("lstm", "lstm_compiled"),
    "gru_compiled_vs_eager": ("gru", "gru_compiled"),
    "lstm_vs_main": ("main", "lstm"),
    "gru_vs_main": ("main", "gru"),
    "lstm_compiled_vs_main": ("main", "lstm_compiled"),
    "gru_compiled_vs_main": ("main", "gru_compiled"),
}


def alternate(models: dict[str, Any], batch: int, timed: int) -> dict[str, Any]:
    """CPU ms of ``timed`` updates of each of ``models`` (already warm), taking turns so that the load hits
    all alike, and for the first model the median over turns of its time over each other's."""
    times: dict[str, list[float]] = {name: [] for name in models}
    for _ in range(timed):
        for name, model in models.items():
            begin = time.process_time()
            model.train(1, batch)
            times[name].append(1000 * (time.process_time() - begin))
    first, *others = times
    speedups = {
        f"{other}_vs_{first}": statistics.median(b / o for b, o in zip(times[first], times[other]))
        for other in others
    }
    return {"cpu_ms": times, **speedups}


def gru_against_lstm(batch: int, timed: int = 6) -> dict[str, Any]:
    """Eager LSTM and GRU updates timed alternately in one process (run in a subprocess of this tree)."""
    import numpy as np
    import torch as th

    from benchmarks.update_speed import filled_model

    th.set_num_threads(1)
    models = {rnn_type: filled_model(batch, {"rnn_type": rnn_type}) for rnn_type in ("lstm", "gru")}
    np.random.seed(0)
    for model in models.values():
        model.train(1, batch)  # warm-up
    return alternate(models, batch, timed)


def compile_difference(batch: int, updates: int, rnn_type: str, timed: int = 6) -> dict[str, Any]:
    """Compiled against eager in one process (run in a subprocess of this tree): the losses of ``updates``
    updates from the same filled model on the same batches, how far the weights' changes differ, then
    ``timed`` more updates of each, taking turns (:func:`alternate`)."""
    import numpy as np
    import torch as th

    from benchmarks.update_speed import filled_model

    th.set_num_threads(1)
    models = {c: filled_model(batch, {"rnn_type": rnn_type}, {"compile_update": c}) for c in (False, True)}
    start = {k: v.clone() for k, v in models[False].policy.state_dict().items()}
    losses: dict[bool, list[list[float]]] = {}
    for compiled, model in models.items():
        np.random.seed(0)
        losses[compiled] = []
        for _ in range(updates):
            model.train(1, batch)
            logged = model.logger.name_to_value
            losses[compiled].append([logged["train/critic_loss"], logged["train/actor_loss"]])
    moved = {
        c: th.cat([(m.policy.state_dict()[k] - v).flatten() for k, v in start.items()])
        for c, m in models.items()
    }
    difference = (moved[True] - moved[False]).abs()
    eager, compiled_losses = np.array(losses[False]), np.array(losses[True])
    return {
        "losses_eager": losses[False],
        "losses_compiled": losses[True],
        "max_loss_relative_difference": float(np.max(np.abs(compiled_losses - eager) / np.abs(eager))),
        # Adam's first steps are about lr whatever a gradient's size, so a near-zero gradient component whose
        # sign float32 rounding decides moves a weight by up to 2 lr per update: the norm says more
        "max_weight_difference": float(difference.max()),
        "weight_change_relative_difference": float((moved[True] - moved[False]).norm() / moved[False].norm()),
        "weights_differing_over_1e-3": float((difference > 1e-3).float().mean()),
        "alternating": alternate({"eager": models[False], "compiled": models[True]}, batch, timed),
    }


def profile_update(batch: int, rnn_type: str, top: int = 12) -> dict[str, Any]:
    """One eager update under ``torch.profiler``: its wall milliseconds, the native kernels' share (their
    forward calls' total time; their backward is the autograd of the kernel's ops) and the ``top``
    operators by self CPU time."""
    import numpy as np
    import torch as th
    from torch.profiler import ProfilerActivity, profile

    from benchmarks.update_speed import filled_model

    th.set_num_threads(1)
    model = filled_model(batch, {"rnn_type": rnn_type})
    np.random.seed(0)
    model.train(1, batch)  # warm-up
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        model.train(1, batch)
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    kernel = sum(e.cpu_time_total for e in events if e.key in ("aten::lstm", "aten::gru"))
    rows = sorted(events, key=lambda e: e.self_cpu_time_total, reverse=True)[:top]
    return {
        "profiled_ms": total / 1000,
        "native_kernel_forward_share": kernel / total,
        "top_self_cpu": [
            {
                "op": e.key,
                "self_ms": e.self_cpu_time_total / 1000,
                "calls": e.count,
                "share": e.self_cpu_time_total / total,
            }
            for e in rows
        ],
    }


def bench(
    names: list[str], batch_sizes: list[int], updates: int, rounds: int, threads: int, main_commit: str
) -> dict[str, Any]:
    """Every configuration of ``names`` once per round; medians and the median per-round ratios."""
    with tempfile.TemporaryDirectory() as tmp:
        main_tree = Path(tmp) / "main"
        commit = export_tree(ROOT, main_commit, main_tree)
        runs: dict[str, list[dict[str, float]]] = {name: [] for name in names}
        for i in range(rounds):
            for name in names[i % len(names) :] + names[: i % len(names)]:
                here, policy_kwargs, model_kwargs = CONFIGS[name]
                tree = ROOT if here else main_tree
                result = run_worker(tree, batch_sizes, updates, threads, policy_kwargs, model_kwargs)
                runs[name].append({**result, "load_average_1min": os.getloadavg()[0]})
                print(f"round {i} {name:14s} {runs[name][-1]}", flush=True)
    summary: dict[str, Any] = {}
    for batch in map(str, batch_sizes):
        entry: dict[str, Any] = {}
        for suffix, measure in (("", "cpu"), ("_wall", "wall")):
            for name in names:
                entry[f"{name}_{measure}_ms"] = statistics.median(r[batch + suffix] for r in runs[name])
            for ratio, (base, fast) in RATIOS.items():
                if base in names and fast in names:
                    per_round = [
                        b[batch + suffix] / f[batch + suffix] for b, f in zip(runs[base], runs[fast])
                    ]
                    entry[f"{measure}_{ratio}"] = statistics.median(per_round)
        for name in names:
            if name.endswith("_compiled"):
                eager = name.removesuffix("_compiled")
                first = [
                    c[f"{batch}_first_s"] - e[f"{batch}_first_s"] for c, e in zip(runs[name], runs[eager])
                ]
                entry[f"{name}_compile_s"] = statistics.median(first)
        summary[batch] = entry
    return {"main_commit": commit, "threads": threads, "runs": runs, "summary": summary}


def plot(result: dict[str, Any], names: list[str], path: Path, title: str, notes: list[str]) -> None:
    """CPU milliseconds per update of every configuration, per batch size, with the ratios as labels and
    ``notes`` (the alternating ratios) in a corner."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    batches = list(result["summary"])
    fig, ax = plt.subplots(figsize=(8, 4.5))
    width = 0.8 / len(names)
    colours = dict(zip(CONFIGS, ["tab:gray", "tab:blue", "tab:green", "tab:cyan", "tab:olive"]))
    for x, batch in enumerate(batches):
        s = result["summary"][batch]
        for j, name in enumerate(names):
            ms = s[f"{name}_cpu_ms"]
            bar_x = x + (j - (len(names) - 1) / 2) * width
            ax.bar(bar_x, ms, width, color=colours[name], label=name if x == 0 else None)
            ax.text(bar_x, ms, f"{ms:.0f}", ha="center", va="bottom", fontsize=7)
        ratios = [k.removeprefix("cpu_") for k in s if k.startswith("cpu_")]
        text = "\n".join(f"{k}: {s['cpu_' + k]:.2f}x" for k in ratios)
        ax.text(x, -0.12, text, transform=ax.get_xaxis_transform(), ha="center", va="top", fontsize=7)
    ax.set_xticks(range(len(batches)), [f"{b} episodes, {result['threads']} thread(s)" for b in batches])
    ax.text(0.99, 0.98, "\n".join(notes), transform=ax.transAxes, ha="right", va="top", fontsize=8)
    ax.set_ylabel("CPU ms per update (median over rounds)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper left")
    ax.margins(y=0.15)
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.speed rnn",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: batch 16, 2 updates, 1 round")
    parser.add_argument("--batches", type=int, nargs="+", help="episodes per batch (default 64)")
    parser.add_argument("--rounds", type=int, help="rounds of every configuration (default 3)")
    parser.add_argument("--updates", type=int, help="timed updates per run (default 3)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--main", default=MAIN, help=f"the baseline commit (default {MAIN})")
    parser.add_argument("--no-compile", action="store_true", help="leave out the compiled configurations")
    parser.add_argument("--output", type=Path, help="JSON path; the PNG goes beside it")
    args = parser.parse_args(argv)
    batch_sizes = args.batches or ([16] if args.quick else [64])
    rounds, updates = args.rounds or (1 if args.quick else 3), args.updates or (2 if args.quick else 3)
    names = [n for n in CONFIGS if not (args.no_compile and n.endswith("_compiled"))]
    from benchmarks.env_speed import machine_info

    machine = machine_info()
    result = bench(names, batch_sizes, updates, rounds, args.threads, args.main)
    output = args.output or RESULTS / ("speed_rnn_quick.json" if args.quick else "speed_rnn.json")
    report = {
        "machine": machine,
        "settings": {
            "batch_episodes": batch_sizes,
            "updates": updates,
            "rounds": rounds,
            "threads": args.threads,
        },
        "result": result,
        "compiled_against_eager": {},
        "profile": {},
    }
    output.parent.mkdir(parents=True, exist_ok=True)
    numerics, profiles = report["compiled_against_eager"], report["profile"]
    output.write_text(json.dumps(report, indent=2) + "\n")  # the timings are kept if what follows fails
    report["gru_against_lstm_alternating"] = call_in_tree(
        ROOT, __file__, f"gru_against_lstm({batch_sizes[0]})", 1
    )
    for rnn_type in ("lstm", "gru"):
        output.write_text(json.dumps(report, indent=2) + "\n")  # the timings are kept if what follows fails
        if not args.no_compile:
            call = f"compile_difference({batch_sizes[0]}, 3, {rnn_type!r})"
            numerics[rnn_type] = call_in_tree(ROOT, __file__, call, 1)
        profiles[rnn_type] = call_in_tree(
            ROOT, __file__, f"profile_update({batch_sizes[0]}, {rnn_type!r})", 1
        )
    machine["load_average_1min_end"] = os.getloadavg()[0]
    output.write_text(json.dumps(report, indent=2) + "\n")
    load = f"{machine['load_average_1min']:.0f}-{machine['load_average_1min_end']:.0f}"
    title = (
        f"R-MADDPG update, arrival, 2 agents: GRU/LSTM, compiled/eager, vs main {result['main_commit'][:7]} "
        f"({machine['date'][:16]} UTC, load {load})"
    )
    alternating = {"gru_against_lstm": report["gru_against_lstm_alternating"]}
    alternating.update(
        {f"{rnn_type}_compiled_against_eager": n["alternating"] for rnn_type, n in numerics.items()}
    )
    notes = ["alternating in one process:"] + [
        f"{key}: {value:.2f}x"
        for entry in alternating.values()
        for key, value in entry.items()
        if key.endswith(("_vs_lstm", "_vs_eager"))
    ]
    plot(result, names, output.with_suffix(".png"), title, notes)
    print(json.dumps({"summary": result["summary"], "alternating": alternating}, indent=2))
    for rnn_type, prof in profiles.items():
        print(f"{rnn_type}: native kernel forward {prof['native_kernel_forward_share']:.0%} of the update")
    print(f"wrote {output} and {output.with_suffix('.png')}")
