"""The field's partially observable grid worlds (LBF, RWARE) at EPyMARL's budget: MADDPG and R-MADDPG.

Level-Based Foraging and the warehouse beside reference teams, our rows also in EPyMARL's units.

EPyMARL's benchmark (Papoudakis et al. 2021, arXiv 2006.07869) ran these two of its own tasks
(:mod:`sb3_rmaddpg.envs.field`): lbforaging's ``Foraging-2s-8x8-2p-2f-coop-v3`` (2 agents, sight 2, 50
steps) and rware's ``rware-tiny-2ag-v2`` (2 robots, 500 steps). This study trains MADDPG (``MlpPolicy``) and
R-MADDPG (``LstmPolicy``) of :mod:`benchmarks.studies.field` on :data:`N_ENVS` envs at field's
``FIELD_KWARGS`` with the grid worlds' own changes (:data:`TASK_KWARGS`, :func:`settings`) for :data:`STEPS`
steps: a greedy curve point on :data:`CURVE_EPISODES` fixed episodes at step 0 and every
:data:`CURVE_EVERY` steps (EPyMARL's 41 evaluations), and the final greedy return on :data:`EVAL_EPISODES`
fixed episodes; beside the random team on both tasks and lbforaging's greedy forager
(:class:`~sb3_rmaddpg.envs.field.GreedyForager`) on LBF::

    python -m benchmarks.studies.gridworlds run --seeds 4 --jobs 2
    python -m benchmarks.studies.gridworlds report

Budget: EPyMARL's protocol for off-policy learners, 2M steps with an evaluation of 100 episodes every 50,000
(sec. 4.1 of the paper as quoted in uoe-agents/epymarl issue #15; EPyMARL's ``gymma.yaml``: ``t_max``
2,050,000, ``test_interval`` 50,000, ``test_nepisode`` 100). A maintainer wrote 4M off-policy steps in issue
#9 (about SMAC); the paper's text says 2M, kept here.

Time per run on this project's 2-core machine, measured for this study (``learn`` on 3,200 steps once
training had started, at :func:`settings`, 16 envs, one torch thread, ``nice -n 10`` beside two other
training runs; CPU time was within 7% of wall time, so these are about one core's speed): LBF MADDPG 3,900
steps/s, R-MADDPG 1,500; RWARE MADDPG 1,700, R-MADDPG 770. A curve point costs about 0.5 s (LBF MADDPG) to
2 s (LBF R-MADDPG) and, on RWARE (100 episodes of 500 steps), about 11 s. Per run that is about 0.15 h
(LBF MADDPG), 0.4 h (LBF R-MADDPG), 0.5 h (RWARE MADDPG) and 0.85 h (RWARE R-MADDPG): 1.9 h of one core
per seed of the grid, about 4 h for 4 seeds on ``--jobs 2`` with nothing else running (a guess from 3,200
steps; the first 2M-step runs, beside one other training run, took 654 s (LBF MADDPG), 1,392 s (LBF
R-MADDPG) and 1,699 s (RWARE MADDPG, 2,433 s with its curve points) of training). An R-MADDPG run on
RWARE holds about 3.5 GB (its 1M-step replay with the LSTM states stored for its sequences).

Tables give every seed's value, the mean ± standard error over seeds, and (LBF) the share of the way from
the random team to the greedy forager and the steps and training seconds to their midpoint (the first curve
point at or above it); RWARE has one reference, so no midpoint. Results go to
``benchmarks/results/gridworlds/``. The return here is the team's: the sum over steps of the mean over
agents of their rewards (what the learners optimise, and what ``rollout/ep_rew_mean`` logs). EPyMARL's is
the sum over agents (:func:`to_epymarl`), so each task's second table converts: EPyMARL's return is
:func:`n_agents` times the team return (2 on both tasks). lbforaging normalises its rewards so that an
episode that collects every food sums to 1 over the agents (0.5 here); RWARE pays the robot that delivers
a shelf 1 (EPyMARL's return counts the team's deliveries).
"""

from functools import cache, partial
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from scipy import stats
from stable_baselines3.common.vec_env import VecEnv

from benchmarks.harness.cli import Study
from benchmarks.harness.curves import Curves, learn_until, save_curves
from benchmarks.harness.evaluation import EVAL_SEED_OFFSET, mean_and_error
from benchmarks.harness.runner import Run, save_run, write_json
from benchmarks.studies.field import FIELD_KWARGS, resident_mb, return_at, seconds_to, steps_to
from benchmarks.studies.field import LEARNERS as FIELD_LEARNERS
from benchmarks.studies.mpe import task_results
from sb3_rmaddpg import make_multiagent_vec_env
from sb3_rmaddpg.common.evaluation import first_episode_returns
from sb3_rmaddpg.envs.field import GreedyForager, make_field_env
from sb3_rmaddpg.envs.scripted import RandomTeam

STUDY = "gridworlds"
FORAGING = "Foraging-2s-8x8-2p-2f-coop-v3"
WAREHOUSE = "rware-tiny-2ag-v2"
TASKS = (FORAGING, WAREHOUSE)
STEPS = 2_000_000
EVAL_EPISODES = 500
CURVE_EPISODES = 100
CURVE_EVERY = 50_000
N_ENVS = 16
#: task -> the learners' settings over field's ``FIELD_KWARGS`` (16 envs, batches of 32 sequences, 16 updates
#: per 1,600 steps, lr 0.001, hard target copies every 50 updates).
#:
#: * both: EPyMARL's discount (0.99, its ``default.yaml``), at which its published rows were learned; the
#:   package's 0.95 was set for MPE's 25-step episodes, and a delivery in the warehouse comes tens of steps
#:   after the robot sets off.
#: * LBF: whole episodes, as field's (``sequence_length=None``): at most 50 steps, so a batch of 32 holds at
#:   most 1,600 steps (MPE's 800) and the 3,200 steps before training are 64 episodes.
#: * RWARE: sequences of 100 steps from the state stored with their first step (``hidden_state="stored"``),
#:   not whole episodes: 32 whole episodes of 500 steps would put 16,000 steps, 500 of them in sequence,
#:   through every LSTM of every update (a third of the speed measured with sequences of 100, and slower as
#:   episodes filled up) and wait for 32 finished episodes. 100 steps keep 3,200 steps a batch. Training
#:   starts after 16,000 steps (32 episodes, one per batch entry, EPyMARL's start) rather than 3,200: fewer
#:   than one episode per env, almost never a delivery to learn from.
TASK_KWARGS: dict[str, dict[str, Any]] = {
    FORAGING: {"gamma": 0.99},
    WAREHOUSE: {"gamma": 0.99, "sequence_length": 100, "learning_starts": 16_000},
}
#: learner -> (label, colour, algorithm, policy, policy_kwargs): field's MADDPG and R-MADDPG.
LEARNERS = {name: FIELD_LEARNERS[name] for name in ("maddpg", "rmaddpg")}
#: The budgets at which the tables read every curve.
MILESTONES = (500_000, 1_000_000)
#: task -> (informed, uninformed) reference teams, whose midpoint the tables time; None: only one reference.
MIDPOINT_TEAMS: dict[str, tuple[str, str] | None] = {
    FORAGING: ("greedy forager", "random team"),
    WAREHOUSE: None,
}

#: How EPyMARL defines the two numbers it publishes per task (sec. 4.1 of Papoudakis, Christianos, Schäfer &
#: Albrecht 2021, arXiv 2006.07869, as EPyMARL's issue #15 quotes it), which :func:`epymarl_metrics` computes
#: from our curves. The paper's MADDPG cells for these two tasks could not be read from this machine (the
#: stored copies of the paper hold only its opening text), so no published value is written here: a reader
#: of the paper's tables compares them with the study's rows in EPyMARL's units.
EPYMARL_DEFINITION = (
    "an evaluation of 100 episodes every 50,000 steps; maximum return: the best evaluation of the mean over "
    "seeds, ± its 95% confidence interval over seeds; average return: the mean over all evaluations and seeds"
)


def settings(task: str) -> dict[str, Any]:
    """The learners' keyword arguments on ``task``: field's, with :data:`TASK_KWARGS` over them."""
    return {**FIELD_KWARGS, **TASK_KWARGS[task]}


def make_env(task: str, n_envs: int, seed: int) -> VecEnv:
    """``n_envs`` adapted copies of the task (:func:`~sb3_rmaddpg.envs.field.make_field_env`), copy k
    seeded ``seed + k``."""
    return make_multiagent_vec_env(make_field_env, n_envs=n_envs, seed=seed, env_kwargs={"env_id": task})


@cache
def n_agents(task: str) -> int:
    """The task's agents: what EPyMARL's return (their sum) is of the team return (their mean)."""
    return make_field_env(task).n_agents


def to_epymarl(team_return: Any, task: str) -> Any:
    """A team return (the sum over steps of the agents' mean reward) in EPyMARL's units (of their sum)."""
    return team_return * n_agents(task)


def from_epymarl(value: Any, task: str) -> Any:
    """A return in EPyMARL's units (the sum over agents) as a team return (their mean)."""
    return value / n_agents(task)


def returns_of(policy: Any, task: str, episodes: int) -> np.ndarray:
    """Greedy team returns of ``policy`` on the first ``episodes`` fixed episodes of ``task``, in episode
    order: episode k is env k's first, seeded ``EVAL_SEED_OFFSET + k``, played to its end.

    Not :func:`~benchmarks.harness.evaluation.paired_returns`, which needs episodes of one length: an LBF
    episode ends when the last food is collected, and SB3's evaluation lists episodes as they end.
    """
    env = make_env(task, episodes, EVAL_SEED_OFFSET)
    returns = first_episode_returns(policy, env)
    env.close()
    return returns


def reference_teams(task: str) -> dict[str, Any]:
    """The teams that need no learning: the random team and, on LBF, the greedy forager."""
    space = make_env(task, 1, 0).action_space
    teams: dict[str, Any] = {"random team": RandomTeam(space, seed=0)}
    inner = make_field_env(task).unwrapped
    if hasattr(inner, "max_num_food"):
        teams = {"greedy forager": GreedyForager(n_food=inner.max_num_food, seed=0), **teams}
    return teams


def reference_returns(task: str, root: Path) -> dict[str, np.ndarray]:
    """The reference teams' team returns on the :data:`EVAL_EPISODES` fixed episodes, cached as
    ``references/<task>.npz`` (made again if it holds other teams or another count of episodes)."""
    path = root / STUDY / "references" / f"{task}.npz"
    names = list(reference_teams(task))
    if path.is_file():
        # float64, as the learners' returns: a float32 mean can round the other way in the tables
        cached = {name: values.astype(float) for name, values in np.load(path).items()}
        if list(cached) == names and all(len(v) == EVAL_EPISODES for v in cached.values()):
            return cached
    out = {name: returns_of(team, task, EVAL_EPISODES) for name, team in reference_teams(task).items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **{name: values.astype(np.float32) for name, values in out.items()})
    return out


def make_model(learner: str, task: str, seed: int) -> Any:
    _, _, algorithm, policy, policy_kwargs = LEARNERS[learner]
    env = make_env(task, N_ENVS, seed)
    return algorithm(policy, env, seed=seed, policy_kwargs=policy_kwargs, **settings(task))


def curve_point(model: Any, task: str) -> dict[str, float]:
    """A greedy score on the first :data:`CURVE_EPISODES` fixed episodes and the process's resident
    memory."""
    return {"greedy_return": float(returns_of(model, task, CURVE_EPISODES).mean()), "rss_mb": resident_mb()}


def train(run: Run, directory: Path) -> dict[str, Any]:
    """One learner on one task with one seed: its curve (step 0 included, as EPyMARL's), final greedy
    returns and model."""
    th.set_num_threads(1)
    model = make_model(run.learner, run.task, run.seed)
    point = partial(curve_point, task=run.task)
    label = f"{run.task} {run.learner} seed {run.seed}"
    curve = [{"steps": 0, **point(model), "train_s": 0.0}]
    curve += learn_until(model, STEPS, CURVE_EVERY, point, label)
    returns = returns_of(model, run.task, EVAL_EPISODES)
    _, _, algorithm, policy, policy_kwargs = LEARNERS[run.learner]
    return save_run(
        directory,
        model,
        returns,
        curve,
        steps_requested=STEPS,
        epymarl_greedy_return=float(to_epymarl(returns.mean(), run.task)),
        algorithm={
            "class": algorithm.__name__,
            "policy": policy,
            "policy_kwargs": policy_kwargs,
            **settings(run.task),
        },
    )


def confidence_95(values: np.ndarray) -> float | None:
    """Half the width of a 95% confidence interval of the mean of ``values`` (Student's t; None for one)."""
    values = np.asarray(values, dtype=float)
    if len(values) < 2:
        return None
    return float(stats.t.ppf(0.975, len(values) - 1)) * mean_and_error(values)[1]


def epymarl_metrics(curves: list[list[dict[str, float]]], scale: float = 1.0) -> dict[str, Any]:
    """EPyMARL's two numbers from a learner's curves (one per seed, evaluated alike), times ``scale``: the
    maximum return (the curve point whose mean over seeds is highest, ± 95% CI over seeds there) and the
    average return (the mean over points and seeds, ± 95% CI over the seeds' own means)."""
    values = scale * np.array([[point["greedy_return"] for point in curve] for curve in curves])
    mean = values.mean(0)
    best = int(mean.argmax())
    return {
        "maximum": float(mean[best]),
        "maximum_ci95": confidence_95(values[:, best]),
        "maximum_at_steps": int(curves[0][best]["steps"]),
        "average": float(values.mean()),
        "average_ci95": confidence_95(values.mean(1)),
        "seeds": len(curves),
    }


def _value(found: tuple[float, float | None] | None) -> str:
    """A value ± its error (a 95% CI, or a standard error) as the tables print it, to three decimals."""
    if found is None:
        return "not found"
    value, ci = found
    return f"{value:.3f}" + ("" if ci is None else f" ± {ci:.3f}")


def epymarl_lines(
    task: str, results: dict[str, list[dict[str, Any]]], references: dict[str, np.ndarray]
) -> tuple[list[str], dict[str, Any]]:
    """The table in EPyMARL's units: ours read from the curves as EPyMARL reads its own, and the reference
    teams; beside each, the team return it is here."""
    factor = n_agents(task)
    lines = [
        f"In EPyMARL's units (the sum over the {factor} agents; the team return here is EPyMARL's / "
        f"{factor}), as EPyMARL publishes its rows: {EPYMARL_DEFINITION}. Here from our curves "
        f"({CURVE_EPISODES} fixed greedy episodes at step 0 and every {CURVE_EVERY:,} steps), ± a 95% "
        "confidence interval over our seeds (Student's t).",
        "",
        "| row | maximum return | average return | seeds | team return (maximum, average) | source |",
        "|---|---|---|---|---|---|",
    ]
    entries: dict[str, Any] = {"n_agents": factor, "learners": {}, "references": {}}
    for name, runs in results.items():
        entries["learners"][name] = metrics = epymarl_metrics([r["curve"] for r in runs], factor)
        lines.append(
            f"| {LEARNERS[name][0]} (ours) | {_value((metrics['maximum'], metrics['maximum_ci95']))} "
            f"(at {metrics['maximum_at_steps']:,} steps) | "
            f"{_value((metrics['average'], metrics['average_ci95']))} | {metrics['seeds']} | "
            f"{from_epymarl(metrics['maximum'], task):.3f}, {from_epymarl(metrics['average'], task):.3f} | "
            "curves here |"
        )
    for name, values in references.items():
        mean, error = mean_and_error(values)
        entries["references"][name] = to_epymarl(mean, task)
        lines.append(
            f"| *{name}* | {to_epymarl(mean, task):.3f} ± {to_epymarl(error, task):.3f} (s.e. over episodes) "
            f"| | | {mean:.3f} | {EVAL_EPISODES} fixed episodes |"
        )
    return [*lines, ""], entries


def report(out: Path) -> None:
    """``results.md``, ``summary.json`` and ``curves.png`` (one panel per task) from the finished runs."""
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# The field's grid worlds: MADDPG and R-MADDPG on LBF and RWARE",
        "",
        "Written by `python -m benchmarks.studies.gridworlds report` (`benchmarks/studies/gridworlds.py`); "
        "runs by `python -m benchmarks.studies.gridworlds run --seeds 4 --jobs 2`. Each learner on "
        f"{N_ENVS} envs for {STEPS:,} env steps with `FIELD_KWARGS` of `benchmarks/studies/field.py` and "
        "each task's changes (below); greedy team return (the sum over steps of the agents' mean reward) on "
        f"{EVAL_EPISODES} fixed episodes, per seed and mean ± standard error over seeds (reference teams: ± "
        "over episodes). *Share* is the way from the random team to the greedy forager (LBF); *to midpoint* "
        f"the first curve point ({CURVE_EPISODES} fixed episodes) at or above their midpoint.",
        "",
    ]
    summary: dict[str, Any] = {}
    panels = []
    for task in TASKS:
        references = reference_returns(task, out.parent)
        results = task_results(out, task, LEARNERS)
        pair = MIDPOINT_TEAMS[task]
        informed, uninformed = (None, None) if pair is None else (float(references[n].mean()) for n in pair)
        midpoint = None if pair is None else (informed + uninformed) / 2
        lines += [
            f"## {task}",
            "",
            f"Settings: `{settings(task)}`.",
            "",
            "| learner | greedy return | per seed | EPyMARL's units | share | "
            f"at {' / '.join(f'{m:,}' for m in MILESTONES)} (curve, mean) | "
            "to midpoint (steps) | to midpoint (train s) | train s (median) | code |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        entries = {}
        for name, runs in results.items():
            values = np.array([r["greedy_return"] for r in runs])
            mean, error = mean_and_error(values)
            share = None if pair is None else ((values - uninformed) / (informed - uninformed)).tolist()
            reach = [None if midpoint is None else steps_to(r["curve"], midpoint) for r in runs]
            seconds = [None if midpoint is None else seconds_to(r["curve"], midpoint) for r in runs]
            at = {m: [return_at(r["curve"], m) for r in runs] for m in MILESTONES}
            entries[name] = {
                "mean": mean,
                "se": error,
                "per_seed": values.tolist(),
                "epymarl_mean": to_epymarl(mean, task),
                "share": share,
                "steps_to_midpoint": reach,
                "train_s_to_midpoint": seconds,
                "curve_at": {str(m): values_at for m, values_at in at.items()},
                "train_s": [r["train_s"] for r in runs],
            }
            milestones = " / ".join(
                "-" if None in values_at else f"{np.mean(values_at):.3f}" for values_at in at.values()
            )
            lines.append(
                f"| {LEARNERS[name][0]} | {_value((mean, error if len(runs) > 1 else None))}"
                f"{'' if len(runs) > 1 else ' (one seed)'} | "
                f"{', '.join(f'{v:.3f}' for v in values)} | {to_epymarl(mean, task):.3f} | "
                f"{'-' if share is None else ', '.join(f'{s:.0%}' for s in share)} | {milestones} | "
                f"{', '.join('-' if s is None else f'{s:,}' for s in reach)} | "
                f"{', '.join('-' if s is None else f'{s:.0f}' for s in seconds)} | "
                f"{np.median(entries[name]['train_s']):.0f} | "
                f"{', '.join(sorted({str(r.get('code')) for r in runs}))} |"
            )
        for name, values in references.items():  # three decimals: LBF's team returns are at most 0.5
            team = mean_and_error(values)
            lines.append(f"| *{name}* | {_value(team)} (episodes) " + "| " * 8 + "|")
        lines += [""] if results else ["", "No runs yet.", ""]
        epymarl, epymarl_entries = epymarl_lines(task, results, references)
        lines += epymarl
        summary[task] = {
            "learners": entries,
            "references": {name: float(values.mean()) for name, values in references.items()},
            "midpoint": midpoint,
            "epymarl": epymarl_entries,
        }
        curves = {
            name: Curves(*LEARNERS[name][:2], [r["curve"] for r in runs]) for name, runs in results.items()
        }
        panels.append((task, curves, summary[task]["references"]))
    save_curves(panels, f"greedy team return ({CURVE_EPISODES} fixed episodes)", out / "curves.png")
    lines += ["![curves](curves.png)", ""]
    (out / "results.md").write_text("\n".join(lines))
    write_json(out / "summary.json", summary)
    print("\n".join(lines))


GRIDWORLDS = Study(STUDY, __doc__.split("\n", 1)[0], list(TASKS), list(LEARNERS), train, report)

if __name__ == "__main__":
    GRIDWORLDS.main()
