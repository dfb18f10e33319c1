"""Measure the tuned hyperparameters against the paper's defaults: team distance reached and wall-clock
time to reach it, for the same timesteps and seeds.

    python -m sb3_rmaddpg.zoo.compare_defaults --seeds 0 1 \\
        --output zoo/reports/arrival-po20/compare_defaults.json

Arms (``--arms``), all on the same ``n_envs`` batched envs, env kwargs and timesteps:

* ``tuned``: the arrival task's entry of ``hyperparams/rmaddpg.yml``;
* ``paper``: ``RecurrentMADDPG``'s defaults, the paper's (Section 5.1): learning rate 0.01, tau 0.01,
  batches of 256 whole episodes, 25600 steps before learning, an update every 100 steps of each env;
* ``paper_values``: the tuned entry with only the paper's learning rate, tau, batch size and
  learning starts, which separates what the study tuned from what the entry fixes by hand
  (``sequence_length``, ``train_freq``).

SB3 collects whole ``train_freq`` rounds, so runs stop at the first multiple of ``train_freq * n_envs``
(800 for the paper arm) at or past ``--n-timesteps``: choose a multiple for equal budgets.

Every ``--eval-freq`` timesteps each run is evaluated on ``--eval-episodes`` deterministic episodes
(the same ones for every arm and seed), recording the per-step ``team_dist`` and ``team_diff``, the
episode reward and the wall-clock and CPU seconds since training began (evaluations included, the same
number for every arm). On a shared machine the CPU seconds are the steadier measure of cost: wall-clock
also counts the time other processes held the cores. Two fixed policies give the scale: standing
still, and stepping greedily towards the goal (which the observation holds), the latter a near-floor
for ``team_dist`` that ignores arriving together. The time to reach a team distance is measured to
the first evaluation that beats standing still: ``seconds_to_target``.
"""

import argparse
import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_rmaddpg.common.evaluation import evaluate_metrics
from sb3_rmaddpg.envs import ENV_ID
from sb3_rmaddpg.envs.scripted import StandStill, StraightToGoal
from sb3_rmaddpg.experiment import EVAL_SEED_OFFSET
from sb3_rmaddpg.rmaddpg.paper import PAPER_HYPERPARAMS
from sb3_rmaddpg.zoo.callbacks import MetricEvalCallback
from sb3_rmaddpg.zoo.cli import StoreDict, integer, make_parser
from sb3_rmaddpg.zoo.utils import (
    ZooEnv,
    make_model,
    read_hyperparams,
    set_num_threads,
)

#: The task compared: the reference policies below read its observations.
ARRIVAL = ZooEnv(ENV_ID, ENV_ID)

#: The ``paper`` arm: the paper's values (its replay capacity aside) and whole-episode sequences.
PAPER = {
    **{key: value for key, value in PAPER_HYPERPARAMS.items() if key != "buffer_size"},
    "sequence_length": None,
}
PAPER_VALUES = ("learning_rate", "tau", "batch_size", "learning_starts")


def arms(tuned: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Hyperparameters of each arm; all keep the tuned entry's policy and ``n_envs``."""
    return {
        "tuned": tuned,
        "paper": {**tuned, **PAPER},
        "paper_values": {**tuned, **{key: PAPER[key] for key in PAPER_VALUES}},
    }


class EvalHistory(BaseCallback):
    """Run after each evaluation of its parent ``MetricEvalCallback``: keeps that evaluation with the
    wall-clock time since training began."""

    def __init__(self) -> None:
        super().__init__()
        self.history: list[dict[str, float]] = []
        self._start, self._cpu_start = time.perf_counter(), time.process_time()

    def _on_training_start(self) -> None:
        self._start, self._cpu_start = time.perf_counter(), time.process_time()

    def _on_step(self) -> bool:
        parent = self.parent
        assert isinstance(parent, MetricEvalCallback)
        self.history.append(
            {
                "timesteps": self.num_timesteps,
                "seconds": round(time.perf_counter() - self._start, 2),
                "cpu_seconds": round(time.process_time() - self._cpu_start, 2),
                "reward": parent.last_mean_reward,
                **parent.last_metrics,
            }
        )
        return True


def run(
    hyperparams: dict[str, Any], n_timesteps: int, seed: int, args: argparse.Namespace
) -> list[dict[str, float]]:
    """Train one arm with one seed; its evaluations."""
    n_envs = hyperparams["n_envs"]
    env = args.env.make(n_envs, seed, args.env_kwargs)
    eval_env = args.env.make(args.eval_episodes, EVAL_SEED_OFFSET, args.env_kwargs)
    history = EvalHistory()
    callback = MetricEvalCallback(
        eval_env,
        callback_after_eval=history,
        n_eval_episodes=args.eval_episodes,
        eval_freq=max(args.eval_freq // n_envs, 1),
        deterministic=True,
        verbose=0,
    )
    model = make_model("rmaddpg", hyperparams, env, seed)
    model.learn(n_timesteps, callback=callback)
    env.close()
    eval_env.close()
    return history.history


def fixed_policy_metrics(args: argparse.Namespace, greedy: bool) -> dict[str, float]:
    """Per-step ``team_dist``/``team_diff`` of standing still or of stepping towards the goal (and stopping
    there), on the evaluation episodes."""
    env = args.env.make(args.eval_episodes, EVAL_SEED_OFFSET, args.env_kwargs)
    team = StraightToGoal(stop_at_goal=True) if greedy else StandStill()
    metrics = evaluate_metrics(team, env, n_eval_episodes=args.eval_episodes)
    env.close()
    return {key: float(metrics[key].mean()) for key in ("team_dist", "team_diff")}


def summarise(runs: dict[str, list[list[dict[str, float]]]], target: float) -> dict[str, Any]:
    """Per arm, over seeds: final and best team distance, and the wall-clock and CPU seconds to first
    reach the best and ``target``.

    Times to the target are listed per seed, ``None`` where a run never got there.
    """

    def mean_std(values: list[float]) -> dict[str, float]:
        return {"mean": float(np.mean(values)), "std": float(np.std(values))}

    def first_below(history: list[dict[str, float]], key: str) -> float | None:
        return next((e[key] for e in history if e["team_dist"] <= target), None)

    summary: dict[str, Any] = {"target_team_dist": target}
    for arm, seeds in runs.items():
        best = [min(history, key=lambda e: e["team_dist"]) for history in seeds]
        summary[arm] = {
            "final_team_dist": mean_std([history[-1]["team_dist"] for history in seeds]),
            "final_team_diff": mean_std([history[-1]["team_diff"] for history in seeds]),
            "final_reward": mean_std([history[-1]["reward"] for history in seeds]),
            "best_team_dist": mean_std([e["team_dist"] for e in best]),
            "seconds_to_best": mean_std([e["seconds"] for e in best]),
            "cpu_seconds_to_best": mean_std([e["cpu_seconds"] for e in best]),
            "seconds_to_target": [first_below(history, "seconds") for history in seeds],
            "cpu_seconds_to_target": [first_below(history, "cpu_seconds") for history in seeds],
            "total_seconds": mean_std([history[-1]["seconds"] for history in seeds]),
            "total_cpu_seconds": mean_std([history[-1]["cpu_seconds"] for history in seeds]),
        }
    return summary


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = make_parser(
        "sb3_rmaddpg.zoo.compare_defaults",
        "rmaddpg-zoo-compare-defaults",
        "Train the arrival task's tuned entry and the paper's defaults for the same timesteps and seeds,\n"
        "and write their evaluations as JSON (see the module's documentation for the arms).",
        usage=None,
    )
    parser.add_argument("--env-kwargs", nargs="*", action=StoreDict, default={}, help="key:value ...")
    parser.add_argument(
        "--arms",
        nargs="+",
        choices=["tuned", "paper", "paper_values"],
        default=["tuned", "paper"],
        help="hyperparameter sets to train",
    )
    parser.add_argument("--seeds", type=integer(0), nargs="+", default=[0, 1], help="a run per arm and seed")
    parser.add_argument("--n-timesteps", type=integer(1), default=None, help="default: the tuned entry's")
    parser.add_argument("--eval-freq", type=integer(1), default=8_000, help="timesteps between evaluations")
    parser.add_argument("--eval-episodes", type=integer(1), default=20, help="episodes per evaluation")
    parser.add_argument("--num-threads", type=integer(1), default=1, help="torch threads")
    parser.add_argument("--output", type=Path, required=True, help="the JSON file to write")
    args = parser.parse_args(argv)
    set_num_threads(args.num_threads)

    tuned, entry = read_hyperparams("rmaddpg", ENV_ID)
    try:  # the batched arrival env takes none: refused here rather than left out of every arm
        args.env = ARRIVAL.with_wrappers(tuned.get("env_wrapper"), f"entry {entry!r}")
    except ValueError as error:
        parser.error(str(error))
    n_timesteps = args.n_timesteps or tuned["n_timesteps"]
    configs = {arm: config for arm, config in arms(tuned).items() if arm in args.arms}
    runs: dict[str, list[list[dict[str, float]]]] = {arm: [] for arm in configs}
    for seed in args.seeds:  # seeds outermost, so an interrupted run still compares the arms
        for arm, hyperparams in configs.items():
            runs[arm].append(run(hyperparams, n_timesteps, seed, args))
            print(f"{arm} seed {seed}: {runs[arm][-1][-1]}", flush=True)
    references = {
        "stand_still": fixed_policy_metrics(args, greedy=False),
        "greedy_to_goal": fixed_policy_metrics(args, greedy=True),
    }
    result = {
        "command": " ".join(
            ["python -m sb3_rmaddpg.zoo.compare_defaults", *(sys.argv[1:] if argv is None else argv)]
        ),
        "env": ENV_ID,
        "env_kwargs": args.env_kwargs,
        "n_timesteps": n_timesteps,
        "seeds": args.seeds,
        "eval_episodes": args.eval_episodes,
        "machine": f"{platform.processor() or platform.machine()}, torch {th.__version__}, "
        f"{th.get_num_threads()} torch thread(s)",
        "arms": {
            arm: {key: v for key, v in config.items() if key != "n_timesteps"}
            for arm, config in configs.items()
        },
        "references": references,
        "summary": summarise(runs, target=references["stand_still"]["team_dist"]),
        "evaluations": runs,
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=2))
    print(json.dumps(result["summary"], indent=2))
    return result


if __name__ == "__main__":
    main()
