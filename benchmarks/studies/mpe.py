"""Reference scores on mpe2's standard tasks: MADDPG, R-MADDPG and R-MADDPG with TD3's tricks.

The scores users compare a MARL library by, as rl-baselines3-zoo's benchmark page, EPyMARL and BenchMARL
publish them: mpe2's ``simple_spread_v4`` (3 agents), ``simple_speaker_listener_v4`` and
``simple_reference_v3``, as shipped (25 steps, discrete actions), each learner at the memory study's settings
(``MADDPG_KWARGS``) on 16 envs for 300,000 env steps, 4 seeds; a learning curve of greedy returns on 100 fixed
episodes after every tenth of the run, and the final greedy return on 500 fixed episodes, beside a
random team and a team that always takes action 0 (mpe2's no-op; the speaker's first word)::

    python -m benchmarks.studies.mpe run --seeds 4 --jobs 2
    python -m benchmarks.studies.mpe report
    python -m benchmarks.studies.mpe early --seeds 4

``early`` repeats a new user's run, the docs' fast settings (docs/guide/pettingzoo.rst: 8 envs, batch 32,
learning_starts 3,200, gradient_steps 4) stopped after 25,600 steps, MADDPG and R-MADDPG on speaker-listener
and spread, and adds how committed each greedy policy is (the share of its most played action) to tell a
young deterministic policy from a broken learner (``early.json``, a section of ``results.md``).

Results go to ``benchmarks/results/mpe/`` (``results.md``, ``summary.json``, ``curves.png``). The return is
the team's: the sum over steps of the mean over agents of their rewards (what the learners optimise).
"""

import argparse
import json
from collections import Counter, defaultdict
from collections.abc import Iterable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from mpe2 import simple_reference_v3, simple_speaker_listener_v4, simple_spread_v4
from stable_baselines3.common.vec_env import VecEnv

from benchmarks.harness.archive import finished_runs
from benchmarks.harness.cli import Study
from benchmarks.harness.curves import Curves, learn_with_curve, save_curves
from benchmarks.harness.evaluation import EVAL_SEED_OFFSET, mean_and_error, paired_returns, versus
from benchmarks.harness.runner import Run, save_run, write_json
from benchmarks.speed.agilerl_maddpg import SPREAD_BATCH, TRAIN_FREQ
from benchmarks.speed.workloads import collect_returns
from benchmarks.studies.memory import MADDPG_KWARGS, N_ENVS
from sb3_rmaddpg import RecurrentMADDPG, RecurrentMATD3
from sb3_rmaddpg.common.env_adapter import make_multiagent_vec_env
from sb3_rmaddpg.envs.mpe_scripted import REFERENCE_TEAMS
from sb3_rmaddpg.envs.scripted import RandomTeam

STUDY = "mpe"
STEPS = 300_000
EVAL_EPISODES = 500
CURVE_EPISODES = 100
CURVE_POINTS = 10
#: task -> mpe2's parallel env as shipped (episodes of 25 steps, discrete actions)
TASKS = {
    "simple_spread": partial(simple_spread_v4.parallel_env, max_cycles=25),
    "simple_speaker_listener": partial(simple_speaker_listener_v4.parallel_env, max_cycles=25),
    "simple_reference": partial(simple_reference_v3.parallel_env, max_cycles=25),
}
#: learner -> (label, colour, algorithm, policy, its keyword arguments beside :data:`MADDPG_KWARGS`)
LEARNERS: dict[str, tuple[str, str, type[RecurrentMATD3], str, dict[str, Any]]] = {
    "maddpg": ("MADDPG", "tab:red", RecurrentMADDPG, "MlpPolicy", {}),
    "rmaddpg": ("R-MADDPG", "tab:green", RecurrentMADDPG, "LstmPolicy", {}),
    # TD3 whole (twin critics, policy delay 2, target smoothing 0.2 on the target actors' logits)
    "rmatd3": ("R-MADDPG, TD3's tricks", "tab:blue", RecurrentMATD3, "LstmPolicy", {}),
}
#: :func:`early`'s run: the docs' fast settings on 8 envs, stopped where a user's evaluation found R-MADDPG
#: far below a random team on speaker-listener.
EARLY_STEPS = 25_600
EARLY_ENVS = 8
EARLY_KWARGS = {"batch_size": 32, "learning_starts": 3_200, "gradient_steps": 4}
EARLY_TASKS = ["simple_speaker_listener", "simple_spread"]
EARLY_LEARNERS = ["maddpg", "rmaddpg"]


def make_env(task: str, n_envs: int, seed: int) -> VecEnv:
    """``n_envs`` copies of the task, copy k seeded ``seed + k``."""
    return make_multiagent_vec_env(TASKS[task], n_envs=n_envs, seed=seed)


class ActionZero(RandomTeam):
    """Every agent takes action 0 in every step: mpe2's no-op move (and the speaker's first word)."""

    def __init__(self, action_space: Any) -> None:
        super().__init__(action_space, seed=0)
        sample = action_space.sample()
        self.zero = (
            {agent: np.zeros_like(value) for agent, value in sample.items()}
            if isinstance(sample, dict)
            else np.zeros_like(sample)
        )

    def joint_action(self) -> Any:
        return dict(self.zero) if isinstance(self.zero, dict) else self.zero


def returns_of(policy: Any, task: str, episodes: int) -> np.ndarray:
    """Greedy returns of ``policy`` on the first ``episodes`` fixed episodes of ``task``."""
    return paired_returns(policy, partial(make_env, task), episodes)


def greedy_action_shares(policy: Any, task: str, episodes: int) -> dict[str, float]:
    """Per agent, the share of its greedy actions on the fixed episodes that are its most played action: 1
    for a policy that always does the same, 1/n for one that plays its n actions equally often."""
    env = make_env(task, episodes, EVAL_SEED_OFFSET)
    obs, state, starts = env.reset(), None, np.ones(episodes, dtype=bool)
    counts: dict[str, Counter[int]] = defaultdict(Counter)
    while True:
        actions, state = policy.predict(obs, state=state, episode_start=starts, deterministic=True)
        for joint in actions:
            for agent, action in joint.items():
                counts[agent][int(action)] += 1
        obs, _, starts, _ = env.step(actions)
        if starts.all():  # the tasks' episodes all end at their last cycle
            return {agent: max(c.values()) / c.total() for agent, c in sorted(counts.items())}


def early(seeds: int, root: Path) -> None:
    """Train and evaluate the :data:`EARLY_STEPS` runs missing from ``early.json`` (greedy and sampled
    returns on :data:`CURVE_EPISODES` fixed episodes, the greedy action shares), saving after each."""
    th.set_num_threads(1)
    path = root / STUDY / "early.json"
    out = json.loads(path.read_text()) if path.is_file() else {}
    for task in EARLY_TASKS:
        for name in EARLY_LEARNERS:
            for seed in range(seeds):
                key = f"{task}/{name}/seed{seed}"
                if key in out:
                    continue
                _, _, algorithm, policy, kwargs = LEARNERS[name]
                env = make_env(task, EARLY_ENVS, seed)
                model = algorithm(policy, env, seed=seed, **EARLY_KWARGS, **kwargs).learn(EARLY_STEPS)
                out[key] = {
                    "greedy_return": float(returns_of(model, task, CURVE_EPISODES).mean()),
                    "sampled_return": float(
                        paired_returns(model, partial(make_env, task), CURVE_EPISODES, False).mean()
                    ),
                    "greedy_action_share": greedy_action_shares(model, task, CURVE_EPISODES),
                }
                print(key, out[key], flush=True)
                write_json(path, dict(sorted(out.items())))


def early_lines(root: Path, references: dict[str, dict[str, float]]) -> list[str]:
    """The section of ``results.md`` on :func:`early`'s runs, if any."""
    path = root / "early.json"
    if not path.is_file():
        return []
    runs = json.loads(path.read_text())
    lines = [
        f"## After {EARLY_STEPS:,} steps at the docs' fast settings",
        "",
        f"`python -m benchmarks.studies.mpe early --seeds 4`: {EARLY_ENVS} envs with `{EARLY_KWARGS}`, "
        f"greedy and sampled returns on {CURVE_EPISODES} fixed episodes, mean ± standard error over seeds; "
        "*most played* is, per agent, the share of the greedy policy's actions that are its most played "
        "action (mean over seeds; 1 = always the same action).",
        "",
        "| task | learner | seeds | greedy return | sampled return | most played | random team |",
        "|---|---|---|---|---|---|---|",
    ]
    for task in EARLY_TASKS:
        for name in EARLY_LEARNERS:
            found = [run for key, run in runs.items() if key.startswith(f"{task}/{name}/")]
            if not found:
                continue
            greedy = mean_and_error([run["greedy_return"] for run in found])
            sampled = mean_and_error([run["sampled_return"] for run in found])
            shares = ", ".join(
                f"{agent} {np.mean([run['greedy_action_share'][agent] for run in found]):.2f}"
                for agent in found[0]["greedy_action_share"]
            )
            lines.append(
                f"| {task} | {LEARNERS[name][0]} | {len(found)} | {greedy[0]:.1f} ± {greedy[1]:.1f} | "
                f"{sampled[0]:.1f} ± {sampled[1]:.1f} | {shares} | {references[task]['random team']:.1f} |"
            )
    return [*lines, ""]


def agilerl_lines(root: Path) -> list[str]:
    """The section of ``results.md`` comparing spread's returns with AgileRL's MADDPG, from the committed
    ``python -m benchmarks.speed spread`` runs (both libraries at one setting chosen here), if there."""
    directory = root / "speed" / "spread"
    if not directory.is_dir():
        return []
    returns = collect_returns(directory)
    lines = [
        "## simple_spread against AgileRL's MADDPG",
        "",
        "`python -m benchmarks.speed spread` (`benchmarks/speed/spread.py`): both libraries' MADDPG at "
        f"one setting chosen here for the speed comparison (one env, batches of {SPREAD_BATCH} transitions, "
        f"one update per {TRAIN_FREQ} env steps, lr 0.01) for "
        f"{', '.join(f'{steps:,}' for steps in returns['steps'])} steps; the team return (as above) on 20 "
        "episodes of seeded envs after training, both sampled (ours: `predict`'s default; AgileRL: its "
        "evaluation mode, whose Gumbel-softmax layer samples in every mode), per seed, and the median over "
        "seeds.",
        "",
        "| runner | eval return per seed | median |",
        "|---|---|---|",
    ]
    for runner, runs in returns["runs"].items():
        per_seed = ", ".join(f"{run['eval_return']:.1f} (seed {run['seed']})" for run in runs)
        lines.append(f"| {runner} | {per_seed} | {returns['summary'][runner]['eval_return']:.1f} |")
    return [*lines, ""]


def train(run: Run, directory: Path) -> dict[str, Any]:
    """Train one learner on one task with one seed, a curve point every tenth of the run; save its model
    and its final greedy returns on the fixed episodes."""
    th.set_num_threads(1)
    _, _, algorithm, policy, kwargs = LEARNERS[run.learner]
    model = algorithm(policy, make_env(run.task, N_ENVS, run.seed), seed=run.seed, **MADDPG_KWARGS, **kwargs)
    curve = learn_with_curve(
        model, STEPS, CURVE_POINTS, lambda: returns_of(model, run.task, CURVE_EPISODES).mean()
    )
    returns = returns_of(model, run.task, EVAL_EPISODES)
    return save_run(
        directory,
        model,
        returns,
        curve,
        steps_requested=STEPS,
        algorithm={"class": algorithm.__name__, "policy": policy, **MADDPG_KWARGS, **kwargs},
    )


def reference_returns(task: str, root: Path) -> dict[str, np.ndarray]:
    """The scripted (:data:`~sb3_rmaddpg.envs.mpe_scripted.REFERENCE_TEAMS`), random and action-0 teams'
    returns on the fixed episodes, cached as ``references/<task>.npz`` (a cache without the scripted teams is
    made again)."""
    path = root / STUDY / "references" / f"{task}.npz"
    if path.is_file():
        cached = dict(np.load(path))
        if set(REFERENCE_TEAMS[task]) <= set(cached):
            return cached
    space = make_env(task, 1, 0).action_space
    teams = {name: team() for name, team in REFERENCE_TEAMS[task].items()}
    out = {
        **{name: returns_of(team, task, EVAL_EPISODES) for name, team in teams.items()},
        "random team": returns_of(RandomTeam(space, 0), task, EVAL_EPISODES),
        "action-0 team": returns_of(ActionZero(space), task, EVAL_EPISODES),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **{name: values.astype(np.float32) for name, values in out.items()})
    return out


def task_results(out: Path, task: str, learners: Iterable[str]) -> dict[str, list[dict[str, Any]]]:
    """Each learner's finished runs' results on ``task`` (packed or not), learners without runs left out."""
    found = {
        name: [json.loads((run / "result.json").read_text()) for run in finished_runs(out, pattern)]
        for name in learners
        for pattern in [f"raw/{task}/{name}/seed*"]
    }
    return {name: runs for name, runs in found.items() if runs}


def reference_rows(references: dict[str, np.ndarray], empty_columns: int) -> list[str]:
    """Table rows of the fixed teams: mean ± standard error over the episodes, then empty cells."""
    rows = []
    for name, values in references.items():
        error = values.std(ddof=1) / np.sqrt(len(values))
        rows.append(
            f"| *{name}* | {values.mean():.1f} ± {error:.1f} (episodes) " + "| " * empty_columns + "|"
        )
    return rows


def report(out: Path) -> None:
    """``results.md``, ``summary.json`` and ``curves.png`` (one panel per task) from the finished runs."""
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Reference scores on mpe2's tasks",
        "",
        "Written by `python -m benchmarks.studies.mpe report` (`benchmarks/studies/mpe.py`); runs by "
        "`python -m benchmarks.studies.mpe run --seeds 4 --jobs 2`. Each learner on 16 envs with "
        f"`{MADDPG_KWARGS}` for {STEPS:,} env steps; greedy return on {EVAL_EPISODES} fixed episodes, "
        "mean ± standard error over seeds (references: ± over episodes); *vs MADDPG* is the difference of "
        "seed means ± its standard error; *vs random* the learner's mean less the random team's.",
        "",
    ]
    summary: dict[str, Any] = {}
    panels = []
    for task in TASKS:
        references = reference_returns(task, out.parent)
        results = task_results(out, task, LEARNERS)
        lines += [
            f"## {task}",
            "",
            "| learner | greedy return | seeds | vs MADDPG | vs random | train s (median) |",
            "|---|---|---|---|---|---|",
        ]
        entries: dict[str, Any] = {}
        for name, runs in results.items():
            returns = np.array([r["greedy_return"] for r in runs])
            mean, error = mean_and_error(returns)
            entry: dict[str, Any] = {"mean": mean, "se": error, "seeds": len(runs)}
            # the random team is one fixed reference: the difference keeps the learner's error over seeds
            random = (mean - float(references["random team"].mean()), error)
            entry["vs_random"] = random
            vs = ""
            if name != "maddpg" and "maddpg" in results:
                maddpg = np.array([r["greedy_return"] for r in results["maddpg"]])
                entry["vs_maddpg"] = versus(returns, maddpg)
                vs = "{:+.1f} ± {:.1f}".format(*entry["vs_maddpg"])
            entries[name] = entry
            train_s = np.median([r["train_s"] for r in runs])
            lines.append(
                f"| {LEARNERS[name][0]} | {mean:.1f} ± {error:.1f} | {len(runs)} | {vs} | "
                f"{random[0]:+.1f} ± {random[1]:.1f} | {train_s:.0f} |"
            )
        lines += reference_rows(references, 4)
        lines += [""] if results else ["", "No runs yet.", ""]
        summary[task] = {
            "learners": entries,
            "references": {name: float(values.mean()) for name, values in references.items()},
        }
        curves = {
            name: Curves(LEARNERS[name][0], LEARNERS[name][1], [r["curve"] for r in runs])
            for name, runs in results.items()
        }
        panels.append((task, curves, summary[task]["references"]))
    save_curves(panels, f"greedy return ({CURVE_EPISODES} fixed episodes)", out / "curves.png")
    lines += ["![curves](curves.png)", ""]
    lines += early_lines(out, {task: entry["references"] for task, entry in summary.items()})
    lines += agilerl_lines(out.parent)
    (out / "results.md").write_text("\n".join(lines))
    write_json(out / "summary.json", summary)
    print("\n".join(lines))


def early_command(args: argparse.Namespace) -> None:
    early(args.seeds, args.out)
    report(args.out / STUDY)


COMMANDS = {"early": early_command}


MPE = Study(STUDY, __doc__.split("\n", 1)[0], list(TASKS), list(LEARNERS), train, report, commands=COMMANDS)

if __name__ == "__main__":
    MPE.main()
