"""Throughput of the simultaneous-arrival env in agent-steps per second (one agent acting for one step):
the Gymnasium and PettingZoo views (one env), the batched SB3 ``VecEnv`` and its raw NumPy core (1, 64,
1024 envs).

Actions are drawn before timing; episode resets are part of the timed work, as in training. The target: the
batched view above 5 million agent-steps/s at ``n_envs=1024`` with 2 agents on 2 cores.
"""

import inspect
from collections.abc import Iterator
from typing import Any

from benchmarks.speed.harness import Run, median_of, rounds, timed
from benchmarks.speed.workloads import env_run
from sb3_rmaddpg.envs import ArrivalCore

#: view -> numbers of envs; ``rounds`` timed runs of ``steps`` steps each, after one untimed warm-up run.
SETTINGS = {
    "views": {"gym": [1], "pettingzoo": [1], "vec_env": [1, 64, 1024], "core": [1, 64, 1024]},
    "steps": 500,
    "rounds": 7,
    "n_agents": inspect.signature(ArrivalCore).parameters["n_agents"].default,
    "target": {"view": "vec_env", "n_envs": 1024, "agent_steps_per_s": 5e6},
}
QUICK = {"steps": 20, "rounds": 1}


def measure(run: Run) -> Iterator[tuple[str, Any]]:
    s = run.settings
    cases = {f"{view}/{n}": (view, n) for view, counts in s["views"].items() for n in counts}
    runs = {key: env_run(*case, s["steps"], s["n_agents"]) for key, case in cases.items()}
    agent_steps = {key: s["steps"] * n * s["n_agents"] for key, (_, n) in cases.items()}
    timings = rounds(
        {
            key: lambda key=key: {"agent_steps_per_s": agent_steps[key] / timed(runs[key])["wall_s"]}
            for key in runs
        },
        s["rounds"],
    )
    results = []
    for key, (view, n_envs) in cases.items():
        repeats = [r["agent_steps_per_s"] for r in timings[key]]
        # the best repeat too: on a shared machine it is the figure least disturbed by others' work
        results.append({"view": view, "n_envs": n_envs, "repeats": repeats, "best": max(repeats)})
        results[-1]["agent_steps_per_s"] = median_of(timings[key], "agent_steps_per_s")
    yield "results", results
    target = s["target"]
    yield (
        "target_reached",
        {
            r["view"]: r["agent_steps_per_s"] >= target["agent_steps_per_s"]
            for r in results
            if r["n_envs"] == target["n_envs"]
        },
    )
