"""
Throughput of the simultaneous-arrival env in agent-steps per second (one agent acting for one step), for
the Gymnasium and PettingZoo views (one env) and the batched SB3 ``VecEnv`` and raw core (1, 64, 1024 envs).

Actions are drawn before timing; episode resets are part of the timed work, as in training. Target: the
batched view above 5 million agent-steps/s at ``n_envs=1024`` with 2 agents on 2 cores.

Run from the repository root: ``python -m benchmarks.env_speed`` (``--help`` for options).
"""

import argparse
import datetime
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np

from sb3_rmaddpg.envs import ArrivalCore, SimultaneousArrivalEnv, make_arrival_vec_env
from sb3_rmaddpg.envs.arrival_v0 import parallel_env

N_AGENTS = 2
TARGET = {"view": "vec_env", "n_envs": 1024, "agent_steps_per_s": 5e6}
DEFAULT_OUTPUT = Path(__file__).parent / "results" / "env_speed.json"


def gym_run(actions: np.ndarray) -> Callable[[], None]:
    env = SimultaneousArrivalEnv(n_agents=N_AGENTS)
    env.reset(seed=0)
    joint = list(actions[:, 0])

    def run() -> None:
        for action in joint:
            if env.step(action)[3]:
                env.reset()

    return run


def pettingzoo_run(actions: np.ndarray) -> Callable[[], None]:
    env = parallel_env(n_agents=N_AGENTS)
    env.reset(seed=0)
    per_agent = [dict(zip(env.possible_agents, action)) for action in actions[:, 0]]

    def run() -> None:
        for action in per_agent:
            env.step(action)
            if not env.agents:
                env.reset()

    return run


def vec_env_run(actions: np.ndarray) -> Callable[[], None]:
    vec_env = make_arrival_vec_env(actions.shape[1], seed=0, n_agents=N_AGENTS)
    vec_env.reset()

    def run() -> None:
        for batch in actions:
            vec_env.step(batch)

    return run


def core_run(actions: np.ndarray) -> Callable[[], None]:
    core = ArrivalCore(actions.shape[1], n_agents=N_AGENTS)
    core.reset(seeds=0)

    def run() -> None:
        for batch in actions:
            truncated = core.step(batch)[2]
            if truncated.any():
                core.reset(np.flatnonzero(truncated))

    return run


CASES: list[tuple[str, Callable[[np.ndarray], Callable[[], None]], tuple[int, ...]]] = [
    ("gym", gym_run, (1,)),
    ("pettingzoo", pettingzoo_run, (1,)),
    ("vec_env", vec_env_run, (1, 64, 1024)),
    ("core", core_run, (1, 64, 1024)),
]


def measure(steps: int, repeats: int) -> list[dict[str, Any]]:
    """
    Agent-steps per second of every case and repeat, after one untimed warm-up run each. Repeats go round
    all cases in turn, so a change in the load of a shared machine hits every case alike.
    """
    runs = []
    for view, make_run, env_counts in CASES:
        for n_envs in env_counts:
            actions = np.random.default_rng(0).integers(0, [5, 2], size=(steps, n_envs, N_AGENTS, 2))
            run = make_run(actions)
            run()
            runs.append(({"view": view, "n_envs": n_envs, "repeats": []}, run))
    for _ in range(repeats):
        for result, run in runs:
            start = time.perf_counter()
            run()
            result["repeats"].append(steps * result["n_envs"] * N_AGENTS / (time.perf_counter() - start))
    # The best repeat is kept too: on a shared machine it is the figure least disturbed by others' work.
    return [
        {**result, "agent_steps_per_s": statistics.median(result["repeats"]), "best": max(result["repeats"])}
        for result, _ in runs
    ]


def machine_info() -> dict[str, Any]:
    """What the figures depend on, since they are only comparable on the same machine and load."""
    packages = ("numpy", "torch", "gymnasium", "pettingzoo", "stable_baselines3")
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "cpu_count": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)),
        "load_average_1min": os.getloadavg()[0],
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        **{f"{name}_version": version(name) for name in packages},
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=500, help="steps per timed run")
    parser.add_argument("--repeats", type=int, default=7, help="timed runs per case; the median is reported")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="where to write the JSON results")
    args = parser.parse_args()

    results = measure(args.steps, args.repeats)
    print(f"{'view':<12}{'n_envs':>8}{'median agent-steps/s':>22}{'best':>14}")
    for result in results:
        print(
            f"{result['view']:<12}{result['n_envs']:>8}{result['agent_steps_per_s']:>22,.0f}{result['best']:>14,.0f}"
        )

    reached = {
        result["view"]: result["agent_steps_per_s"] >= TARGET["agent_steps_per_s"]
        for result in results
        if result["n_envs"] == TARGET["n_envs"]
    }
    print(f"target {TARGET['agent_steps_per_s']:,.0f} agent-steps/s at n_envs={TARGET['n_envs']}: {reached}")
    report = {
        "machine": machine_info(),
        "n_agents": N_AGENTS,
        "steps": args.steps,
        "target": TARGET,
        "target_reached": reached,
        "results": results,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
