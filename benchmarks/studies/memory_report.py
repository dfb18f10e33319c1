"""Tables and figures of the memory study (:mod:`benchmarks.studies.memory`), from its finished runs, and
the study's command line (:data:`MEMORY`), which needs both the study's training and this report: it lives
here, so that this module imports the study's and never the other way round.

Every number is a greedy return on the same fixed episodes (higher is better): learners as the mean over
seeds ± the standard error over seeds; "vs MADDPG" is the difference of seed means ± its standard error;
"gap closed" is the share of MADDPG's gap to the remembering team that a learner closes.
"""

import argparse
import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from benchmarks.harness.archive import finished_runs
from benchmarks.harness.cli import Study
from benchmarks.harness.curves import REFERENCE_STYLES, Curves, save_curves
from benchmarks.harness.evaluation import mean_and_error, over_seeds, versus
from benchmarks.harness.runner import write_json
from benchmarks.studies.memory import (
    COMPARED,
    DESCRIPTION,
    EXPERIMENTS,
    LEARNERS,
    MADDPG_KWARGS,
    N_ENVS,
    PPO_KWARGS,
    STUDY,
    TASKS,
    diagnose,
    reference_returns,
    train,
)

#: A remembering team less than this much above MADDPG leaves no gap for memory to close.
MIN_GAP = 1.0
#: The share of MADDPG's gap that a learner that passes must close on every seed, not only on average, to
#: count as remembering reliably (issue 34's goal for first-step).
EVERY_SEED_BAR = 0.8


def memory_can_pay(remember: float, memoryless_team: float) -> bool:
    """Whether the remembering team beats the best memoryless team by more than :data:`MIN_GAP`."""
    return remember - memoryless_team > MIN_GAP


def task_rows(task: str, out: Path) -> dict[str, Any]:
    """Per learner: the finished seeds' greedy returns, curves and commits (packed or not)."""
    rows = {}
    for name in LEARNERS:
        results = [
            json.loads((run / "result.json").read_text())
            for run in finished_runs(out, f"raw/{task}/{name}/seed*")
        ]
        if results:
            rows[name] = {
                "returns": np.array([result["greedy_return"] for result in results]),
                "curves": [result["curve"] for result in results],
                "train_s": float(np.median([result["train_s"] for result in results])),
                "commits": [result.get("code") for result in results],
            }
    return rows


def _fmt(mean: float, error: float) -> str:
    return f"{mean:.1f} ± {error:.1f}"


def task_table(
    task: str, rows: dict[str, Any], references: dict[str, np.ndarray], root: Path
) -> tuple[list[str], dict]:
    remember = float(references["remembering team"].mean())
    memoryless = max(float(r.mean()) for name, r in references.items() if name.startswith("memoryless"))
    maddpg = rows.get("maddpg")
    lines = [
        f"## {TASKS[task].label} (`{task}`, {TASKS[task].steps:,} steps)",
        "",
        "| learner | greedy return | seeds | vs MADDPG (seeds) | gap to remembering team closed (per seed) "
        "| train s |",
        "|---|---|---|---|---|---|",
    ]
    summary: dict[str, Any] = {"references": {}, "learners": {}}
    for name, row in rows.items():
        mean, error = mean_and_error(row["returns"])
        entry: dict[str, Any] = {"mean": mean, "se": error, "seeds": len(row["returns"])}
        vs, closed = "", ""
        if maddpg is not None and name != "maddpg":
            diff, diff_error = versus(row["returns"], maddpg["returns"])
            gap = remember - maddpg["returns"].mean()
            share = diff / gap if gap > MIN_GAP and memory_can_pay(remember, memoryless) else None
            per_seed = None if share is None else ((row["returns"] - maddpg["returns"].mean()) / gap).tolist()
            entry.update(
                vs_maddpg=diff, vs_maddpg_se=diff_error, gap_closed=share, gap_closed_per_seed=per_seed
            )
            # one seed has no spread of its own: its difference carries no error bar
            vs = f"{diff:+.1f} ± {diff_error:.1f}" if len(row["returns"]) > 1 else f"{diff:+.1f}"
            closed = (
                "no gap" if per_seed is None else f"{share:.0%} ({', '.join(f'{v:.0%}' for v in per_seed)})"
            )
        summary["learners"][name] = entry
        seeds = len(row["returns"])
        lines.append(
            f"| {LEARNERS[name].label} | {over_seeds(mean, error, seeds)} | {seeds} | {vs} | {closed} "
            f"| {row['train_s']:.0f} |"
        )
    for name, returns in references.items():
        summary["references"][name] = float(returns.mean())
        error = returns.std(ddof=1) / np.sqrt(len(returns))
        lines.append(f"| *{name}* | {_fmt(float(returns.mean()), float(error))} (episodes) | | | | |")
    summary["verdict"] = memory_verdict(rows, remember, memoryless)
    lines += ppo_lines(task, root)
    commits = sorted({commit for row in rows.values() for commit in row["commits"] if commit})
    unrecorded = sum(commit is None for row in rows.values() for commit in row["commits"])
    provenance = f"Trained on commit(s) {', '.join(commits) or '-'}"
    if unrecorded:
        provenance += f"; {unrecorded} run(s) from before results recorded their commit"
    if rows:
        lines += [line for verdict in summary["verdict"]["lines"] for line in ("", verdict)]
        lines += ["", provenance + "."]
    else:
        lines += ["", "No runs yet."]
    return [*lines, ""], summary


def ppo_lines(task: str, root: Path) -> list[str]:
    """RecurrentPPO's diagnosis (``python -m benchmarks.studies.memory diagnose``), where it was run."""
    path = root / STUDY / "ppo_diagnosis.json"
    runs = json.loads(path.read_text()) if path.is_file() else {}
    runs = {key.split("/")[1]: value for key, value in runs.items() if key.split("/")[0] == task}
    if not runs:
        return []
    parts = [
        f"{seed}: greedy {run['greedy_return']:.1f}, sampled {run['sampled_return']:.1f}, entropy "
        f"{run['entropy'] / run['uniform_entropy']:.1%} of the uniform policy's"
        for seed, run in sorted(runs.items())
    ]
    return ["", f"RecurrentPPO on 200 of the episodes ({'; '.join(parts)})."]


def memory_verdict(rows: dict[str, Any], remember: float, memoryless_team: float = -np.inf) -> dict[str, Any]:
    """Whether memory pays: which learners with memory beat both memoryless learners (MADDPG, and MADDPG on
    stacked frames) by more than two standard errors over seeds and close at least half of MADDPG's gap to
    the remembering team. Nobody can where the best memoryless team is as good as the remembering one (then
    MADDPG's gap is a gap in learning, not in memory), or where MADDPG is."""
    memoryless = [name for name in ("maddpg", "maddpg-fs4") if name in rows]
    passed, lines = [], []
    if "maddpg" not in rows:
        return {"passed": passed, "every_seed": [], "lines": lines}
    gap = remember - rows["maddpg"]["returns"].mean()
    if not memory_can_pay(remember, memoryless_team):
        return {
            "passed": passed,
            "every_seed": [],
            "lines": [
                f"Memory cannot pay here: the best memoryless team ({memoryless_team:.1f}) is as good as the "
                f"remembering team ({remember:.1f})."
            ],
        }
    if gap <= MIN_GAP:
        return {
            "passed": passed,
            "every_seed": [],
            "lines": ["Memory cannot pay here: MADDPG is as good as the remembering team."],
        }
    for name, row in rows.items():
        if name in memoryless or len(row["returns"]) < 2:
            continue
        margins = [versus(row["returns"], rows[other]["returns"]) for other in memoryless]
        beats = all(diff > 2 * error for diff, error in margins)
        closes = (row["returns"].mean() - rows["maddpg"]["returns"].mean()) / gap >= 0.5
        if beats and closes:
            passed.append(name)
    labels = ", ".join(LEARNERS[name].label for name in passed) or "none"
    lines.append(
        f"Beat MADDPG and MADDPG on stacked frames by more than 2 standard errors and closed at least half "
        f"of the gap to the remembering team: **{labels}**."
    )
    maddpg = rows["maddpg"]["returns"].mean()
    every_seed = [name for name in passed if ((rows[name]["returns"] - maddpg) / gap >= EVERY_SEED_BAR).all()]
    labels = ", ".join(LEARNERS[name].label for name in every_seed) or "none"
    lines.append(f"Of those, closed at least {EVERY_SEED_BAR:.0%} of the gap on every seed: **{labels}**.")
    return {"passed": passed, "every_seed": every_seed, "lines": lines}


def plot_curves(task: str, rows: dict[str, Any], references: dict[str, np.ndarray], path: Path) -> None:
    learners = {
        name: Curves(LEARNERS[name].label, LEARNERS[name].colour, row["curves"]) for name, row in rows.items()
    }
    means = {name: float(returns.mean()) for name, returns in references.items()}
    save_curves([(TASKS[task].label, learners, means)], "greedy return (100 fixed episodes)", path)


def plot_budgets(summaries: dict[str, Any], path: Path) -> bool:
    """Experiment b: final greedy return against the message budget, learners and references (drawn
    where two budgets have runs; returns whether it was)."""
    budgets = sorted(
        (int(task.removeprefix("agent0-b")), task)
        for task in EXPERIMENTS["b"]
        if summaries.get(task, {}).get("learners")
    )
    if len(budgets) < 2:
        return False
    fig, ax = plt.subplots(figsize=(7, 4.5))
    x = np.arange(len(budgets))
    for name, learner in LEARNERS.items():
        points = [(i, summaries[task]["learners"].get(name)) for i, (_, task) in enumerate(budgets)]
        points = [(i, entry) for i, entry in points if entry]
        if points:
            ax.errorbar(
                [i for i, _ in points],
                [entry["mean"] for _, entry in points],
                [entry["se"] for _, entry in points],
                color=learner.colour,
                marker="o",
                capsize=3,
                label=learner.label,
            )
    for name in summaries[budgets[0][1]]["references"]:
        values = [summaries[task]["references"][name] for _, task in budgets]
        ax.plot(x, values, color="grey", ls=REFERENCE_STYLES.get(name, "--"), lw=1, label=name)
    ax.set_xticks(x, [str(budget) for budget, _ in budgets])
    ax.set(xlabel="message budget", ylabel="greedy return", title="goal seen by agent 0 only")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return True


def report(out: Path) -> None:
    """Write ``results.md``, ``summary.json`` and one figure per task (plus the budget sweep) of every
    experiment into the study's folder ``out``, from the finished runs there."""
    root = out.parent
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# Memory study",
        "",
        "Written by `python -m benchmarks.studies.memory report` (`benchmarks/studies/memory.py`). Greedy",
        "returns on 500 fixed episodes (higher is better), mean ± standard error over seeds.",
        "",
        "A row is trained by `python -m benchmarks.studies.memory run --tasks TASK --learners LEARNER"
        " --seeds 4 --jobs 2`, LEARNER one of "
        + ", ".join(f"`{name}` ({learner.label})" for name, learner in LEARNERS.items())
        + f"; the multi-agent learners with `{MADDPG_KWARGS}` on {N_ENVS} envs, RecurrentPPO (sb3-contrib's"
        f" `MlpLstmPolicy`, one policy for every agent) with `{PPO_KWARGS}` on the {N_ENVS} copies' agents.",
        "",
    ]
    summaries = {}
    for task in (task for tasks in EXPERIMENTS.values() for task in tasks):
        rows = task_rows(task, out)
        references = reference_returns(task, root)
        table, summaries[task] = task_table(task, rows, references, root)
        lines += [*table, f"![{task}]({task}.png)", ""]
        plot_curves(task, rows, references, out / f"{task}.png")
    if plot_budgets(summaries, out / "budgets.png"):
        lines += ["![budget sweep](budgets.png)", ""]
    (out / "results.md").write_text("\n".join(lines))
    write_json(out / "summary.json", summaries)
    print("\n".join(lines))


def diagnose_command(args: argparse.Namespace) -> None:
    diagnose(args.tasks, args.seeds, args.out)


MEMORY = Study(
    STUDY,
    DESCRIPTION,
    list(TASKS),
    list(LEARNERS),
    train,
    report,
    default_tasks=[task for name in "abc" for task in EXPERIMENTS[name]],
    default_learners=COMPARED,
    commands={"diagnose": diagnose_command},
)
