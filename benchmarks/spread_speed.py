"""
mpe2 ``simple_spread_v4`` (3 agents, 64-64 nets, batch 1024 transitions, one update per 100 env steps, issue
12's settings): this package against AgileRL's MADDPG and against the env itself, for :mod:`train_speed`.

* **Speed.** Env steps per second acting only and with updates, at 1 and 8 envs, beside the raw env's own
  speed with random actions (one PettingZoo ``parallel_env`` stepped in a loop; at 8 envs, 8 of them), in
  alternating rounds so that load drifts hit every runner alike. Each runner first steps ``--warmup`` steps
  untimed (filling its buffer past 1024 transitions), then ``--steps`` timed ones. AgileRL runs in its own
  virtual environment (``AGILERL_PYTHON``, default ``/tmp/agvenv/bin/python``;
  :mod:`benchmarks.agilerl_maddpg`); without it its rows say ``skipped: AgileRL not installed``. Ours at 8
  envs is measured with SB3's ``SubprocVecEnv`` and with the in-process default; the faster one is compared.
  AgileRL's process runs with as many torch threads as this one (``train_speed --threads``); before
  2026-12-20 it kept its own default of one thread whatever ours had.
* **Returns.** ``--returns``: 300k training steps per seed for ours and AgileRL, the mean per-agent return
  of the last 100 training episodes and of 20 evaluation episodes on fixed seeds. Each (runner, seed)
  is written to ``results/spread_returns/<runner>_seed<seed>.json`` when it ends and skipped when present, so
  the long run resumes where it stopped.
"""

import json
import os
import statistics
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from mpe2 import simple_spread_v4
from stable_baselines3.common.vec_env import SubprocVecEnv

from benchmarks.agilerl_maddpg import (
    GAMMA,
    LEARNING_RATE,
    RETURN_WINDOW,
    SPREAD_BATCH,
    SPREAD_BUFFER,
    SPREAD_ENV,
    SPREAD_STARTS,
    TAU,
    TRAIN_FREQ,
    Actor,
    evaluate,
)
from sb3_rmaddpg.rmaddpg import RecurrentMADDPG

ROOT = Path(__file__).resolve().parent.parent
AGILERL_PYTHON = Path(os.environ.get("AGILERL_PYTHON", "/tmp/agvenv/bin/python"))
SKIPPED = "skipped: AgileRL not installed"
RETURNS_DIR = ROOT / "benchmarks" / "results" / "spread_returns"


def agilerl_missing() -> str | None:
    """Why AgileRL cannot run, or None: it needs its own interpreter with agilerl importable."""
    if not AGILERL_PYTHON.exists():
        return f"{SKIPPED} ({AGILERL_PYTHON} not found; set AGILERL_PYTHON)"
    check = subprocess.run(
        [str(AGILERL_PYTHON), "-c", "import agilerl.algorithms"], capture_output=True, text=True
    )
    return None if check.returncode == 0 else f"{SKIPPED} ({check.stderr.strip().splitlines()[-1]})"


def run_agilerl(steps: int, seed: int, n_envs: int = 1, warmup: int = 0, **flags: Any) -> dict[str, Any]:
    """:func:`benchmarks.agilerl_maddpg.train` in AgileRL's interpreter; its JSON record."""
    command = [
        str(AGILERL_PYTHON),
        "-m",
        "benchmarks.agilerl_maddpg",
        "--steps",
        str(steps),
        "--seed",
        str(seed),
    ]
    command += ["--n-envs", str(n_envs), "--warmup", str(warmup)]
    for flag, value in flags.items():
        if value is True:
            command.append(f"--{flag.replace('_', '-')}")
        elif value not in (None, False):
            command += [f"--{flag.replace('_', '-')}", str(value)]
    out = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"AgileRL run failed ({' '.join(command)}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def ours_model(
    n_envs: int, seed: int, learning_starts: int, subprocess_envs: bool = False
) -> RecurrentMADDPG:
    """RecurrentMADDPG at AgileRL's settings: sequences of one step make ``batch_size`` count transitions;
    with ``n_envs`` envs ``train_freq`` counts vector steps as AgileRL's ``learn_step // num_envs``."""
    return RecurrentMADDPG(
        "MlpPolicy",
        simple_spread_v4.parallel_env,
        env_kwargs=SPREAD_ENV,
        n_envs=n_envs,
        vec_env_cls=SubprocVecEnv if subprocess_envs else None,
        batch_size=SPREAD_BATCH,
        sequence_length=1,
        buffer_size=SPREAD_BUFFER,
        learning_starts=learning_starts,
        policy_kwargs={"net_arch": [64], "lstm_hidden_size": 64},
        stats_window_size=RETURN_WINDOW,
        train_freq=max(TRAIN_FREQ // n_envs, 1),
        learning_rate=LEARNING_RATE,
        gamma=GAMMA,
        tau=TAU,
        seed=seed,
        device="cpu",
    )


def run_ours(
    steps: int,
    seed: int,
    n_envs: int = 1,
    warmup: int = 0,
    acting_only: bool = False,
    subprocess_envs: bool = False,
) -> tuple[dict[str, Any], Actor]:
    """``warmup`` untimed then ``steps`` timed env steps of ``learn``; the record and a ``predict`` actor."""
    model = ours_model(n_envs, seed, 10**12 if acting_only else SPREAD_STARTS, subprocess_envs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # acting only, learn() warns that it makes no updates
        if warmup:
            model.learn(warmup)
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=not warmup)
        elapsed = time.perf_counter() - start
    model.env.close()
    record = {
        "steps": steps,
        "seconds": elapsed,
        "steps_per_s": steps / elapsed,
        # the Monitor's episode reward: the agents' mean (ParallelEnvToGym's reward) summed over the episode
        "train_return": float(np.mean([info["r"] for info in model.ep_info_buffer])),
    }
    return record, lambda obs: model.predict(obs)[0]


def raw_env_speed(steps: int, n_envs: int = 1, seed: int = 0) -> dict[str, float]:
    """The env alone: ``n_envs`` PettingZoo envs stepped in turn with random actions, reset when they end."""
    envs = [simple_spread_v4.parallel_env(**SPREAD_ENV) for _ in range(n_envs)]
    for k, env in enumerate(envs):
        env.reset(seed=seed + k)
    spaces = {agent: envs[0].action_space(agent) for agent in envs[0].possible_agents}
    for k, space in enumerate(spaces.values()):
        space.seed(seed + k)
    start = time.perf_counter()
    for _ in range(steps // n_envs):
        for env in envs:
            if not env.agents:
                env.reset()
            env.step({agent: spaces[agent].sample() for agent in env.agents})
    elapsed = time.perf_counter() - start
    return {
        "steps": steps // n_envs * n_envs,
        "seconds": elapsed,
        "steps_per_s": steps // n_envs * n_envs / elapsed,
    }


def _window(runner: str, n_envs: int, mode: str, steps: int, warmup: int, seed: int) -> dict[str, Any]:
    """One timed window; AgileRL's process gets as many torch threads as this one has."""
    acting, threads = mode == "acting", th.get_num_threads()
    warmup = min(warmup, 200) if acting else warmup  # acting only needs no stored steps to learn from
    if runner == "raw_env":
        record = raw_env_speed(steps, n_envs, seed)
    elif runner == "agilerl":
        record = run_agilerl(steps, seed, n_envs, warmup, acting_only=acting, threads=threads)
    else:
        record = run_ours(steps, seed, n_envs, warmup, acting, subprocess_envs=runner == "ours_subproc")[0]
    return record | {"torch_threads": threads}


def bench_speed(
    steps: dict[int, int],
    warmup: int,
    rounds: int,
    seed: int = 0,
    modes: tuple[str, ...] = ("acting", "updates"),
    subprocess_envs: bool = True,
) -> dict[str, Any]:
    """Env steps per second of every runner, mode and number of envs (``steps[n_envs]`` timed steps each), in
    ``rounds`` rounds whose order rotates; medians, and per-round ratios' medians."""
    missing = agilerl_missing()
    configs = []
    for n_envs in steps:
        runners = ["ours", "agilerl"] + (["ours_subproc"] if n_envs > 1 and subprocess_envs else [])
        configs += [("raw_env", n_envs, "random")]
        configs += [(runner, n_envs, mode) for mode in modes for runner in runners]
    if missing:
        print(missing)
        configs = [c for c in configs if c[0] != "agilerl"]
    runs: dict[str, list[dict[str, Any]]] = {f"{r}/{n}/{m}": [] for r, n, m in configs}
    for i in range(rounds):
        for runner, n_envs, mode in configs[i % len(configs) :] + configs[: i % len(configs)]:
            record = _window(runner, n_envs, mode, steps[n_envs], warmup, seed + i)
            record["load_average_1min"] = os.getloadavg()[0]
            runs[f"{runner}/{n_envs}/{mode}"].append(record)
            print(
                f"round {i} {runner:12s} n_envs={n_envs} {mode:8s}: {record['steps_per_s']:7.1f} steps/s",
                flush=True,
            )
    summary = summarise_speed(runs, list(steps), modes, with_agilerl=not missing)
    versions = [r.get("agilerl_version") for r in runs.get("agilerl/1/updates", [])]
    return {
        "agilerl_version": versions[0] if versions else None,
        "steps": steps,
        "warmup": warmup,
        "rounds": rounds,
        "agilerl": missing or "run",
        "runs": runs,
        "summary": summary,
    }


def summarise_speed(
    runs: dict[str, list[dict[str, Any]]], n_envs_list: list[int], modes: tuple[str, ...], with_agilerl: bool
) -> dict[str, Any]:
    """Medians of every runner's windows, and per (envs, mode) the medians of per-round ratios of our faster
    runner to the raw env and to AgileRL.

    With both modes measured, the updates' entry also says what an update costs per env step (that
    runner's windows with updates less its windows acting only, round by round) and the *ceiling*: the
    speed of a loop that costs nothing but the raw env's step and that update, as a fraction of the raw env
    and over AgileRL. It says which targets no cut of the loop's own overhead can reach.
    """
    summary: dict[str, Any] = {
        key: {"steps_per_s": statistics.median(r["steps_per_s"] for r in records)}
        for key, records in runs.items()
    }

    def rates(runner: str, n_envs: int, mode: str) -> list[float]:
        return [r["steps_per_s"] for r in runs[f"{runner}/{n_envs}/{mode}"]]

    for n_envs in n_envs_list:
        raw = rates("raw_env", n_envs, "random")
        for mode in modes:
            candidates = [r for r in ("ours", "ours_subproc") if f"{r}/{n_envs}/{mode}" in runs]
            best = max(candidates, key=lambda r: summary[f"{r}/{n_envs}/{mode}"]["steps_per_s"])
            ours = rates(best, n_envs, mode)
            entry = {"ours": best, "fraction_of_raw_env": statistics.median(o / w for o, w in zip(ours, raw))}
            theirs = rates("agilerl", n_envs, mode) if with_agilerl else []
            if with_agilerl:
                entry["over_agilerl"] = statistics.median(o / t for o, t in zip(ours, theirs))
                entry["agilerl_fraction_of_raw_env"] = statistics.median(t / w for t, w in zip(theirs, raw))
            if mode == "updates" and "acting" in modes:
                update_s = [1 / u - 1 / a for u, a in zip(ours, rates(best, n_envs, "acting"))]
                ceiling = [1 / (1 / w + u) for w, u in zip(raw, update_s)]
                entry["update_us_per_step"] = 1e6 * statistics.median(update_s)
                entry["ceiling_fraction_of_raw_env"] = statistics.median(c / w for c, w in zip(ceiling, raw))
                if with_agilerl:
                    entry["ceiling_over_agilerl"] = statistics.median(c / t for c, t in zip(ceiling, theirs))
            summary[f"{n_envs}/{mode}"] = entry
    return summary


def run_returns(steps: int, seeds: list[int], runners: list[str], eval_episodes: int, out: Path) -> None:
    """Train each runner for ``steps`` steps per seed; one JSON per (runner, seed), skipped when present."""
    out.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        for runner in runners:
            path = out / f"{runner}_seed{seed}.json"
            if path.exists():
                continue
            start = time.time()
            if runner == "agilerl":
                record = run_agilerl(steps, seed, eval_episodes=eval_episodes)
            else:
                record, act = run_ours(steps, seed)
                record["eval_return"] = evaluate(act, eval_episodes)
            record |= {
                "runner": runner,
                "seed": seed,
                "wall_s": time.time() - start,
                "load_average_1min": os.getloadavg()[0],
            }
            path.write_text(json.dumps(record, indent=2) + "\n")
            print(
                f"{runner} seed {seed}: train {record['train_return']:.2f}, eval {record['eval_return']:.2f}",
                flush=True,
            )


if __name__ == "__main__":
    # python -m benchmarks.spread_speed RUNNER SEED...: the resumable returns run of one runner
    run_returns(300_000, [int(s) for s in sys.argv[2:]], [sys.argv[1]], 20, RETURNS_DIR)
