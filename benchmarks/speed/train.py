"""Training speed of RecurrentMADDPG in env steps per second, and side by side against AgileRL's MADDPG.

* ``arrival``: the arrival task at the paper's settings (the package's defaults: batches of 256 whole
  episodes, one update per 100 env steps), ``MlpPolicy`` and ``LstmPolicy``, 1 and 16 batched envs (with 16,
  ``gradient_steps=16`` keeps one update per 100 env steps). Each model first fills its buffer with one
  rollout, then windows of ``learn()`` with updates are timed in rounds, each split into env steps, updates
  (replay sampling included) and the rest (acting, storing, bookkeeping) by timing the env's ``step`` and
  the update: no profiler overhead.
* ``arrival_acting``: the batched arrival env acting only at 16 and 1024 envs, beside the env alone with
  random actions.
* ``simple_spread``: mpe2 ``simple_spread_v4`` (3 agents, 64-64 nets, batch 1024 transitions, one update per
  100 env steps) against AgileRL's MADDPG and the raw env, at 1 and 8 envs, acting only and with updates.
  AgileRL runs in its own venv (``AGILERL_PYTHON``, :mod:`benchmarks.speed.agilerl_maddpg`) with as many
  torch threads as ours, or its rows say ``skipped: AgileRL not installed``. Ours at 8 envs runs with SB3's
  ``SubprocVecEnv`` and with the in-process default; the faster one is compared.
* ``returns``: the returns after training of ``python -m benchmarks.speed spread``, collected from
  ``benchmarks/results/speed/spread``.

``--set parts=[...]`` runs some of them; the others keep their entries from the previous report.
"""

import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch as th

from benchmarks.speed.agilerl_maddpg import SPREAD_ENV
from benchmarks.speed.harness import (
    RESULTS,
    Panel,
    Run,
    Stopwatch,
    bar_panels,
    machine_title,
    median_of,
    ratio,
    rounds,
)
from benchmarks.speed.workloads import (
    acting_window,
    agilerl_missing,
    arrival_model,
    collect_returns,
    spread_window,
    summarise_spread,
    time_shares,
    training_window,
)
from sb3_rmaddpg.rmaddpg.paper import PAPER_HYPERPARAMS

PARTS = ("arrival", "arrival_acting", "simple_spread", "returns")
SETTINGS = {
    "parts": list(PARTS),
    "torch_threads": 1,  # steadier on shared CPUs
    "rounds": 3,
    "arrival_configs": [[policy, n_envs] for policy in ("MlpPolicy", "LstmPolicy") for n_envs in (1, 16)],
    "arrival_batch_episodes": PAPER_HYPERPARAMS["batch_size"],
    "arrival_updates_per_window": 16,
    "arrival_acting_envs": [16, 1024],
    "arrival_acting_vector_steps": 200,
    # timed steps per window and number of envs; the untimed steps before each (past 1024 stored)
    "spread_steps": {1: 5000, 8: 10000},
    "spread_warmup": 1100,
    "spread_subprocess": True,
    "spread_env": {"id": "simple_spread_v4", **SPREAD_ENV},
}
QUICK = {
    "rounds": 1,
    "arrival_batch_episodes": 16,
    "arrival_acting_vector_steps": 20,
    "spread_steps": {1: 400, 8: 800},
    "spread_warmup": 200,
}
MODES = ("acting", "updates")


def arrival(s: dict[str, Any]) -> list[dict[str, Any]]:
    watch = Stopwatch()
    models = {
        (p, n): arrival_model(p, n, s["arrival_batch_episodes"], watch) for p, n in s["arrival_configs"]
    }
    steps = PAPER_HYPERPARAMS["train_freq"] * s["arrival_updates_per_window"]
    runs = rounds(
        {config: lambda m=model: training_window(m, steps, watch) for config, model in models.items()},
        s["rounds"],
    )
    return [{"policy": p, "n_envs": n, "windows": w, **time_shares(w)} for (p, n), w in runs.items()]


def arrival_acting(s: dict[str, Any]) -> list[dict[str, Any]]:
    steps = s["arrival_acting_vector_steps"]
    configs = {
        (policy, n): lambda p=policy, n=n: acting_window(p, n, steps)
        for n in s["arrival_acting_envs"]
        for policy in (None, "MlpPolicy", "LstmPolicy")
    }
    runs = rounds(configs, s["rounds"])
    return [
        {
            "policy": policy or "random",
            "n_envs": n,
            "steps_per_s": median_of(records, "steps_per_s"),
            "fraction_of_raw_env": ratio(runs, (policy, n), (None, n), "steps_per_s"),
            "rounds": [r["steps_per_s"] for r in records],
        }
        for (policy, n), records in runs.items()
    ]


def simple_spread(s: dict[str, Any]) -> dict[str, Any]:
    missing = agilerl_missing()
    if missing:
        print(missing)
    steps = {int(n): k for n, k in s["spread_steps"].items()}
    configs = {}
    for n_envs in steps:
        runners = (
            ["ours"]
            + ["agilerl"] * (not missing)
            + ["ours_subproc"] * (n_envs > 1 and s["spread_subprocess"])
        )
        configs[f"raw_env/{n_envs}/random"] = ("raw_env", n_envs, "random")
        configs |= {f"{r}/{n_envs}/{mode}": (r, n_envs, mode) for mode in MODES for r in runners}
    seeds = itertools.count()  # each window its own seed
    runs = rounds(
        {
            key: lambda c=c: spread_window(*c, steps[c[1]], s["spread_warmup"], next(seeds))
            for key, c in configs.items()
        },
        s["rounds"],
    )
    versions = [r.get("agilerl_version") for r in runs.get("agilerl/1/updates", [])]
    return {
        "agilerl_version": versions[0] if versions else None,
        "steps": steps,
        "warmup": s["spread_warmup"],
        "rounds": s["rounds"],
        "agilerl": missing or "run",
        "runs": runs,
        "summary": summarise_spread(runs, list(steps), MODES, with_agilerl=not missing),
    }


def measure(run: Run) -> Iterator[tuple[str, Any]]:
    s = run.settings
    unknown = set(s["parts"]) - set(PARTS)
    if unknown:
        raise ValueError(f"parts {sorted(unknown)}: not parts of train ({', '.join(PARTS)})")
    th.set_num_threads(s["torch_threads"])
    parts = {
        "arrival": lambda: arrival(s),
        "arrival_acting": lambda: arrival_acting(s),
        "simple_spread": lambda: simple_spread(s),
        "returns": lambda: collect_returns(RESULTS / "spread"),
    }
    for name in s["parts"]:
        yield name, parts[name]()


def plot(report: dict[str, Any], path: Path) -> None:
    """Arrival steps per second with their time shares; the simple_spread runners side by side."""
    panels = []
    if report.get("arrival"):
        rows = report["arrival"]
        panels.append(
            Panel(
                "Arrival task, with updates",
                "env steps / s (median)",
                [f"{r['policy'][:-6]}\nn_envs={r['n_envs']}" for r in rows],
                {"env steps / s": [r["steps_per_s"] for r in rows]},
                labels={"env steps / s": [f"{r['steps_per_s']:.0f}" for r in rows]},
                notes=[
                    "\n".join(f"{p} {r[f'{p}_fraction']:.0%}" for p in ("env", "update", "other"))
                    for r in rows
                ],
            )
        )
    spread = report.get("simple_spread")
    for n_envs in map(str, spread["steps"] if spread else []):
        summary = spread["summary"]
        threads = next(iter(spread["runs"].values()))[0]["torch_threads"]  # as the part ran, not the last run
        ours = {m: summary[f"{n_envs}/{m}"]["ours"] for m in MODES}
        keys = {
            "raw env": [f"raw_env/{n_envs}/random"] * len(MODES),
            "ours": [f"{ours[m]}/{n_envs}/{m}" for m in MODES],
            "AgileRL": [f"agilerl/{n_envs}/{m}" for m in MODES],
        }
        series = {
            label: [summary[key]["steps_per_s"] for key in row]
            for label, row in keys.items()
            if row[0] in summary
        }
        entries = [summary[f"{n_envs}/{m}"] for m in MODES]
        panels.append(
            Panel(
                f"simple_spread_v4, {n_envs} env(s), {threads} torch thread(s)",
                "env steps / s (median)",
                ["acting only", "with updates"],
                series,
                labels={label: [f"{v:.0f}" for v in values] for label, values in series.items()},
                notes=[
                    f"ours / raw env {e['fraction_of_raw_env']:.0%}"
                    + (f"\nours / AgileRL {e['over_agilerl']:.2f}x" if "over_agilerl" in e else "")
                    for e in entries
                ],
            )
        )
    bar_panels(panels, path, f"RecurrentMADDPG training speed ({machine_title(report)})")
