"""
Training speed of RecurrentMADDPG in env steps per second, and a side-by-side run against AgileRL's MADDPG.

1. **Arrival task at the paper's settings** (lr 0.01, batch 256 episodes, one update per 100 env steps,
   gamma 0.95, tau 0.01), ``MlpPolicy`` and ``LstmPolicy``, 1 and 16 batched envs. With 16 envs
   ``gradient_steps=16`` keeps one update per 100 env steps. Each model first fills its buffer with one
   rollout (no update), then windows of ``learn()`` that include updates are timed, round-robin over the
   configurations so that load drifts hit them all alike.
2. **The batched arrival env acting only** at 16 and 1024 envs, beside the env alone with random actions.
3. **mpe2 simple_spread_v4 against AgileRL's MADDPG and the raw env** (:mod:`benchmarks.spread_speed`):
   3 agents, 64-64 nets, batch 1024 transitions, one update per 100 env steps, at 1 and 8 envs, acting only
   and with updates, in alternating rounds; AgileRL runs in its own venv (``AGILERL_PYTHON``) or is
   reported as ``skipped: AgileRL not installed``. The returns after 300k steps (3 seeds each) are the
   resumable ``python -m benchmarks.spread_speed RUNNER SEED...`` run; this report collects them.
4. **Where one step's time goes**, before issue 12 and now (:mod:`benchmarks.step_profile`).
5. **The full R-MADDPG update** (arrival, 2 agents, batches of 64 and 256 whole 100-step episodes), this
   tree against the commits before and after issue 11's first stage, side by side in one run:
   :mod:`benchmarks.update_speed` (also runnable alone, with 1 and 2 threads; it writes
   ``update_speed.json``/``.png``).

Every run's wall time is split into env steps, updates (replay sampling included) and the rest (acting,
storing, bookkeeping) by timing the env's ``step`` and the algorithm's update: no profiler overhead.

Run from the repository root: ``python -m benchmarks.train_speed [--quick] [--parts ...]``; parts not run keep
their last results in the JSON (each part records its own date and load). See ``--help`` for the sizes.
"""

import argparse
import json
import os
import statistics
import time
import warnings
from collections import defaultdict
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import torch as th

from benchmarks.agilerl_maddpg import SPREAD_ENV
from benchmarks.env_speed import machine_info
from benchmarks.spread_speed import RETURNS_DIR, agilerl_missing, bench_speed
from benchmarks.step_profile import before_after, format_profile
from benchmarks.update_speed import PREVIOUS, ROOT, bench_update
from sb3_rmaddpg.envs import make_arrival_vec_env
from sb3_rmaddpg.rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.rmaddpg.paper import PAPER_HYPERPARAMS

matplotlib.use("Agg")
import matplotlib.pyplot as plt

RESULTS = Path(__file__).parent / "results"
#: main before issue 12's loop work, for the step profile's "before".
BEFORE_ISSUE_12 = "ba22048"
PARTS = ("arrival", "arrival_acting", "simple_spread", "returns", "step_profile", "update")
TRAIN_FREQ = PAPER_HYPERPARAMS["train_freq"]
PAPER = {key: PAPER_HYPERPARAMS[key] for key in ("learning_rate", "gamma", "tau", "train_freq")}
ARRIVAL_ENV = {"observability": "partial", "comm_budget": 20, "max_steps": 100}
ARRIVAL_CONFIGS = [(policy, n_envs) for policy in ("MlpPolicy", "LstmPolicy") for n_envs in (1, 16)]


class Stopwatch:
    """Wall time spent inside wrapped callables, to split a run into env, update and the rest."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - start

        return timed

    def record(self, steps: int, elapsed: float) -> dict[str, float]:
        """Steps per second and the split of ``elapsed`` since the last record."""
        env, update = self.seconds["env"], self.seconds["update"]
        self.seconds.clear()
        return {
            "steps": steps,
            "seconds": elapsed,
            "steps_per_s": steps / elapsed,
            "env_s": env,
            "update_s": update,
            "other_s": elapsed - env - update,
        }


def instrument(model: RecurrentMADDPG, watch: Stopwatch) -> None:
    """Time the VecEnv's ``step`` and the update (``train``) of ``model``."""
    model.train = watch.wrap("update", model.train)  # type: ignore[method-assign]
    model.env.step = watch.wrap("env", model.env.step)  # type: ignore[method-assign, union-attr]


def summarise(records: list[dict[str, float]]) -> dict[str, float]:
    """Medians over repeats; the split as fractions of the run's time."""
    summary = {key: statistics.median(r[key] for r in records) for key in ("steps_per_s", "seconds")}
    for part in ("env", "update", "other"):
        summary[f"{part}_fraction"] = statistics.median(r[f"{part}_s"] / r["seconds"] for r in records)
    return summary


# -- 1. arrival task ------------------------------------------------------------------------------------


def arrival_model(policy: str, n_envs: int, batch_size: int, seed: int, watch: Stopwatch) -> RecurrentMADDPG:
    """A model at the paper's settings whose buffer holds one rollout, so the next ``learn`` step updates."""
    model = RecurrentMADDPG(
        policy,
        make_arrival_vec_env(n_envs, seed=seed, **ARRIVAL_ENV),
        batch_size=batch_size,
        learning_starts=TRAIN_FREQ * n_envs,
        gradient_steps=n_envs,
        seed=seed,
        device="cpu",
        **PAPER,
    )
    model.learn(TRAIN_FREQ * n_envs)
    instrument(model, watch)
    return model


def bench_arrival(batch_size: int, updates: int, repeats: int, seed: int) -> list[dict[str, Any]]:
    """Time ``repeats`` windows of ``updates`` updates (``100 * updates`` env steps) per configuration."""
    watch = Stopwatch()
    models = {config: arrival_model(*config, batch_size, seed, watch) for config in ARRIVAL_CONFIGS}
    windows: dict[tuple[str, int], list[dict[str, float]]] = defaultdict(list)
    for repeat in range(repeats):
        for config, model in models.items():
            start_steps, start = model.num_timesteps, time.perf_counter()
            model.learn(TRAIN_FREQ * updates, reset_num_timesteps=False)
            windows[config].append(
                watch.record(model.num_timesteps - start_steps, time.perf_counter() - start)
            )
            rate = windows[config][-1]["steps_per_s"]
            print(f"arrival {config[0]:10s} n_envs={config[1]:2d} repeat {repeat}: {rate:8.1f} steps/s")
    return [
        {
            "policy": policy,
            "n_envs": n_envs,
            "windows": windows[(policy, n_envs)],
            **summarise(windows[(policy, n_envs)]),
        }
        for policy, n_envs in ARRIVAL_CONFIGS
    ]


# -- 2. the batched arrival env, acting only -------------------------------------------------------------


def bench_arrival_acting(n_envs_list: list[int], vector_steps: int, rounds: int) -> list[dict[str, Any]]:
    """Env steps per second of ``learn`` without updates (``MlpPolicy`` and ``LstmPolicy``) beside the batched
    env alone with random actions, ``vector_steps`` steps of every env per window, alternating."""
    runs: dict[tuple[str, int], list[float]] = defaultdict(list)
    for _ in range(rounds):
        for n_envs in n_envs_list:
            env = make_arrival_vec_env(n_envs, seed=0, **ARRIVAL_ENV)
            env.reset()
            start = time.perf_counter()
            for _ in range(vector_steps):
                env.step(np.stack([env.action_space.sample() for _ in range(n_envs)]))
            runs[("random", n_envs)].append(vector_steps * n_envs / (time.perf_counter() - start))
            for policy in ("MlpPolicy", "LstmPolicy"):
                model = RecurrentMADDPG(
                    policy,
                    make_arrival_vec_env(n_envs, seed=0, **ARRIVAL_ENV),
                    learning_starts=10**12,
                    buffer_size=n_envs * (TRAIN_FREQ + vector_steps),
                    seed=0,
                    device="cpu",
                    **PAPER,
                )
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")  # learn() says that it makes no updates
                    model.learn(TRAIN_FREQ * n_envs)
                    start = time.perf_counter()
                    model.learn(vector_steps * n_envs, reset_num_timesteps=False)
                runs[(policy, n_envs)].append(vector_steps * n_envs / (time.perf_counter() - start))
            print(
                f"arrival acting n_envs={n_envs}: "
                + ", ".join(f"{k[0]} {v[-1]:.0f}" for k, v in runs.items() if k[1] == n_envs)
            )
    results = []
    for (policy, n_envs), rates in runs.items():
        raw = runs[("random", n_envs)]
        results.append(
            {
                "policy": policy,
                "n_envs": n_envs,
                "steps_per_s": statistics.median(rates),
                "fraction_of_raw_env": statistics.median(r / w for r, w in zip(rates, raw)),
                "rounds": rates,
            }
        )
    return results


# -- report ---------------------------------------------------------------------------------------------


def plot(results: dict[str, Any], path: Path) -> None:
    """Arrival steps per second split by where the time went; simple_spread runners side by side. A
    JSON without arrival results (``--parts simple_spread`` to its own ``--output``) gets no arrival panel."""
    arrival = results.get("arrival", [])
    widths = [4, 3, 3] if arrival else [3, 3]
    fig, axes = plt.subplots(
        1, len(widths), figsize=(1.7 * sum(widths), 4.8), gridspec_kw={"width_ratios": widths}
    )
    colours = {"env": "tab:green", "other": "tab:orange", "update": "tab:blue"}
    for x, r in enumerate(arrival):
        bottom = 0.0
        for part, colour in colours.items():
            height = r["steps_per_s"] * r[f"{part}_fraction"]
            axes[0].bar(x, height, bottom=bottom, color=colour, label=part if x == 0 else None)
            bottom += height
        axes[0].text(x, bottom, f"{r['steps_per_s']:.0f}", ha="center", va="bottom")
    if arrival:
        labels = [f"{r['policy'][:-6]}\nn_envs={r['n_envs']}" for r in arrival]
        axes[0].set_xticks(range(len(labels)), labels)
        axes[0].set(ylabel="env steps / s (median)", title="Arrival task, with updates")
        axes[0].legend(title="time share")
    spread = results.get("simple_spread")
    if spread:
        runners = [("raw_env", "random", "raw env"), ("ours", None, "ours"), ("agilerl", None, "AgileRL")]
        for ax, n_envs in zip(axes[-2:], (1, 8)):
            for x, mode in enumerate(("acting", "updates")):
                for j, (runner, fixed, label) in enumerate(runners):
                    best = spread["summary"].get(f"{n_envs}/{mode}", {}).get("ours", "ours")
                    key = f"{best if runner == 'ours' else runner}/{n_envs}/{fixed or mode}"
                    if key not in spread["summary"]:
                        continue
                    rate = spread["summary"][key]["steps_per_s"]
                    ax.bar(x + 0.27 * (j - 1), rate, 0.27, color=f"C{j}", label=label if x == 0 else None)
                    ax.text(x + 0.27 * (j - 1), rate, f"{rate:.0f}", ha="center", va="bottom", fontsize=8)
            ratios = [spread["summary"].get(f"{n_envs}/{m}", {}) for m in ("acting", "updates")]
            ax.set_xticks([0, 1], ["acting only", "with updates"])
            ax.set_xlabel(
                "ours / AgileRL: "
                + ", ".join(f"{r['over_agilerl']:.2f}x" for r in ratios if "over_agilerl" in r)
                + "\nours / raw env: "
                + ", ".join(f"{r['fraction_of_raw_env']:.0%}" for r in ratios if r)
            )
            ax.set(
                ylabel="env steps / s (median)",
                title=f"simple_spread_v4, {n_envs} env{'s' * (n_envs > 1)}, "
                f"{spread.get('torch_threads', '?')} torch thread(s) each",
            )
            ax.legend()
    machine = results["machine"]
    fig.suptitle(
        f"RecurrentMADDPG training speed ({machine['date']}, {machine['cpu_count']} CPUs, "
        f"load average {machine['load_average_1min']:.1f})"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def collect_returns(directory: Path) -> dict[str, Any]:
    """The finished runs of ``python -m benchmarks.spread_speed``, and per runner the median over seeds."""
    runs: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for path in sorted(directory.glob("*_seed*.json")):
        record = json.loads(path.read_text())
        runs[record["runner"]].append(record)
    summary = {
        runner: {
            "seeds": [r["seed"] for r in records],
            **{key: statistics.median(r[key] for r in records) for key in ("train_return", "eval_return")},
        }
        for runner, records in runs.items()
    }
    return {"steps": 300_000, "runs": dict(runs), "summary": summary}


def package_version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smoke run (a few minutes), small sizes")
    parser.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS), help="what to run")
    parser.add_argument(
        "--repeats", type=int, help="timed windows per arrival configuration (default 3, quick 1)"
    )
    parser.add_argument(
        "--spread-steps",
        type=int,
        help="timed simple_spread steps per window at 1 env (default 5000; 8 envs: 2x)",
    )
    parser.add_argument(
        "--no-subprocess", action="store_true", help="at 8 envs, skip ours with SubprocVecEnv"
    )
    parser.add_argument(
        "--profile-steps", type=int, help="steps per step-profile round (default 5000, quick 1000)"
    )
    parser.add_argument("--rounds", type=int, help="simple_spread and profile rounds (default 3, quick 1)")
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (default 1: steadier on shared CPUs)"
    )
    parser.add_argument("--output", type=Path, help="JSON path; the PNG goes beside it")
    args = parser.parse_args()
    quick = args.quick
    spread_steps = args.spread_steps or (400 if quick else 5000)
    settings = {
        "quick": quick,
        "torch_threads": args.threads,
        "arrival_batch_episodes": 16 if quick else 256,
        "arrival_updates_per_window": 16,
        "arrival_repeats": args.repeats or (1 if quick else 3),
        "arrival_acting_envs": [16, 1024],
        "arrival_acting_vector_steps": 20 if quick else 200,
        "spread_steps": {1: spread_steps, 8: 2 * spread_steps},
        "spread_warmup": 200 if quick else 1100,
        "spread_subprocess": not args.no_subprocess,
        "rounds": args.rounds or (1 if quick else 3),
        "spread_env": {"id": "simple_spread_v4", **SPREAD_ENV},
    }
    output = args.output or RESULTS / ("train_speed_quick.json" if quick else "train_speed.json")
    results: dict[str, Any] = json.loads(output.read_text()) if output.exists() else {}
    th.set_num_threads(args.threads)
    machine = machine_info() | {
        f"{name}_version": package_version(name) for name in ("sb3_rmaddpg", "mpe2", "tensordict")
    }
    machine["agilerl_version"] = agilerl_missing() or "see simple_spread.agilerl_version"
    results |= {"machine": machine, "settings": settings}
    parts: dict[str, Callable[[], Any]] = {
        "arrival": lambda: bench_arrival(
            settings["arrival_batch_episodes"],
            settings["arrival_updates_per_window"],
            settings["arrival_repeats"],
            seed=0,
        ),
        "arrival_acting": lambda: bench_arrival_acting(
            settings["arrival_acting_envs"], settings["arrival_acting_vector_steps"], settings["rounds"]
        ),
        "simple_spread": lambda: bench_speed(
            settings["spread_steps"],
            settings["spread_warmup"],
            settings["rounds"],
            subprocess_envs=settings["spread_subprocess"],
        ),
        "returns": lambda: collect_returns(RETURNS_DIR),
        "step_profile": lambda: before_after(
            BEFORE_ISSUE_12, args.profile_steps or (1000 if quick else 5000), settings["rounds"], ROOT
        ),
        "update": lambda: bench_update(
            PREVIOUS, [16] if quick else [64, 256], 2 if quick else 5, 1 if quick else 3, args.threads
        ),
    }
    for name in args.parts:
        load = os.getloadavg()[0]
        results[name] = parts[name]()
        # Each part says its own threads, date and load: parts not rerun keep theirs in the JSON.
        if isinstance(results[name], dict):
            results[name] |= {
                "date": machine_info()["date"],
                "load_average_1min": [load, os.getloadavg()[0]],
                "torch_threads": args.threads,
            }
        else:
            for row in results[name]:
                row["torch_threads"] = args.threads
        if name == "step_profile":
            print(format_profile(results[name]))
        results["machine"]["load_average_1min_end"] = os.getloadavg()[0]
        output.parent.mkdir(parents=True, exist_ok=True)
        output.write_text(json.dumps(results, indent=2) + "\n")  # after each part: a crash keeps the rest
    plot(results, output.with_suffix(".png"))
    print(f"wrote {output} and {output.with_suffix('.png')}")


if __name__ == "__main__":
    main()
