"""Figures and the Markdown table of the paper reproduction, drawn from whatever runs have finished.

Curves are SB3's ``progress.csv`` of each run; a configuration's line is the mean over its finished seeds
with a band of one standard deviation, as the paper's figures. Values are costs (lower is better), where
the paper plots their negatives as rewards.
"""

import io
import json
import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.axes import Axes

from benchmarks.paper.experiments import (
    ARCHITECTURES,
    EXAMPLES_CONFIG,
    EXPERIMENT_REWARDS,
    EXPERIMENT_SETTINGS,
    EXPERIMENTS,
    PAPER_SETTINGS,
    Config,
    Settings,
)
from benchmarks.paper.tables import return_table, training_table
from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.envs.rendering import AGENT_COLOURS, render_frame
from sb3_rmaddpg.experiment import draw_episode, record_episode

#: progress.csv columns that the figures plot, and their names in the loaded frame.
CURVE_COLUMNS = {
    "time/episodes": "episodes",
    "rollout/team_dist": "team_dist",
    "rollout/team_diff": "team_diff",
    "rollout/sq_dist": "sq_dist",
    "rollout/ep_rew_mean": "return",
}
#: Experiments drawn in the authors' units beside ours, with the return-first table.
UNIT_EXPERIMENTS = ("authors-bug", "decisive", "decisive-delay2", "decisive-state", "n-agents")
MEASURE_TITLES = {"team_dist": "team distance per step", "team_diff": "difference per step"}
#: Seeds of the example episodes: three starts of the evaluation range, fixed so the figure is reproducible.
EXAMPLE_SEEDS = (1_000_001, 1_000_002, 1_000_003)


def config_label(config: Config, experiment: str) -> str:
    """The legend entry: the architecture where it varies, the budget or buffer option where they do."""
    label = ARCHITECTURES[config.arch].label
    if experiment in ("maddpg-budget", "rmaddpg-budget"):
        return f"{label}, {config.comm_budget} messages"
    if experiment == "buffer":
        return f"{label}, buffer: {config.buffer}"
    return label if config.n_agents == 2 else f"{label}, {config.n_agents} agents"


def line_style(config: Config, experiment: str) -> str:
    """Dashed for the second variant of a pair of curves in one colour: without the authors' bug, or with
    the larger team."""
    second = not config.authors_bug if experiment == "authors-bug" else config.n_agents > 3
    return "--" if second else "-"


def load_results(root: Path, settings: Settings) -> pd.DataFrame:
    """One row per finished run of any experiment: its ``result.json``, flattened (``run.seed``, ...)."""
    configs = dict.fromkeys(config for configs in EXPERIMENTS.values() for config in configs)
    runs = [directory for config in configs for directory in config.finished(root, settings)]
    return pd.json_normalize([json.loads((directory / "result.json").read_text()) for directory in runs])


def load_curves(root: Path, settings: Settings, configs: Sequence[Config]) -> pd.DataFrame:
    """The curves of the finished runs of ``configs``, in long format with ``config_key`` and ``seed``."""
    frames = [
        pd.read_csv(
            io.StringIO((directory / "progress.csv").read_text()),
            usecols=lambda column: column in CURVE_COLUMNS,
        )
        .rename(columns=CURVE_COLUMNS)
        .assign(config_key=config.key, seed=directory.name)
        for config in configs
        for directory in config.finished(root, settings)
    ]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=["config_key"])


def draw_band(ax: Axes, curves: pd.DataFrame, measure: str, label: str, colour: str) -> None:
    """Mean over seeds and a one-std band; every seed logs at the same episode counts."""
    stats = curves.groupby("episodes")[measure].agg(["mean", "std", "count"]).fillna({"std": 0.0})
    ax.plot(stats.index, stats["mean"], color=colour, label=f"{label} ({stats['count'].max()} seeds)")
    ax.fill_between(
        stats.index, stats["mean"] - stats["std"], stats["mean"] + stats["std"], color=colour, alpha=0.2
    )


def colour_of(config: Config, experiment: str, index: int, count: int) -> str:
    """Architecture colours where architectures are compared; along a sweep, a ramp (of reds for MADDPG,
    whose reference R-MADDPG keeps its green)."""
    if experiment == "observability" or (config.arch == "rmaddpg" and experiment == "maddpg-budget"):
        return ARCHITECTURES[config.arch].colour
    ramp = "Reds" if experiment == "maddpg-budget" else "viridis"
    return matplotlib.colormaps[ramp](0.35 + 0.65 * index / max(count - 1, 1))


def plot_over_budget(ax: Axes, experiment: str, results: pd.DataFrame) -> None:
    """The paper's Figure 4: final measures (last 100 training episodes) against the budget, per
    architecture, mean and std over seeds."""
    keys = [config.key for config in EXPERIMENTS[experiment]]
    runs = results[results["config_key"].isin(keys)]
    for (arch, measure), style in zip(
        [(arch, measure) for arch in runs["run.arch"].unique() for measure in MEASURE_TITLES], "os^v"
    ):
        stats = runs[runs["run.arch"] == arch].groupby("run.comm_budget")[measure].agg(["mean", "std"])
        label = f"{ARCHITECTURES[arch].label}: {MEASURE_TITLES[measure]}"
        ax.errorbar(
            stats.index, stats["mean"], yerr=stats["std"].fillna(0.0), marker=style, capsize=3, label=label
        )
    ax.set_xscale("symlog", linthresh=2)
    budgets = sorted(runs["run.comm_budget"].unique())
    ax.set_xticks(budgets, [str(budget) for budget in budgets])
    ax.set(
        title="last 100 episodes over the budget", xlabel="messages per episode (budget)", ylabel="per step"
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def plot_experiment(experiment: str, curves: pd.DataFrame, results: pd.DataFrame, path: Path) -> None:
    """The paper's layout: team distance left, difference right; for observability one row per setting,
    for the budget sweeps a third panel over the budget."""
    configs = EXPERIMENTS[experiment]
    rows = ("full", "partial") if experiment == "observability" else ("partial",)
    columns = 3 if experiment.endswith("-budget") else 2
    fig, axes = plt.subplots(len(rows), columns, figsize=(6 * columns, 4 * len(rows)), squeeze=False)
    for row, observability in zip(axes, rows):
        shown = [c for c in configs if c.observability == observability]
        for ax, measure in zip(row, MEASURE_TITLES):
            for index, config in enumerate(shown):
                selected = curves[curves["config_key"] == config.key]
                if len(selected):
                    colour = colour_of(config, experiment, index, len(shown))
                    draw_band(ax, selected, measure, config_label(config, experiment), colour)
            ax.set(
                title=f"{MEASURE_TITLES[measure]}, {observability} observation",
                xlabel="training episodes",
                ylabel=f"{MEASURE_TITLES[measure]} (lower is better)",
            )
            ax.grid(alpha=0.3)
        if row[0].lines:
            row[0].legend(fontsize=8)
    if columns == 3:
        plot_over_budget(axes[0, 2], experiment, results)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def mean_std(values: pd.Series) -> str:
    if values.count() == 0:
        return "-"
    if values.count() == 1:
        return f"{values.mean():.3f}"
    return f"{values.mean():.3f} ± {values.std():.3f}"


def results_table(experiment: str, results: pd.DataFrame) -> str:
    """Markdown table of the final measures of each configuration of ``experiment``, mean ± std over seeds."""
    lines = [
        "| configuration | seeds | team distance | difference | messages / episode "
        "| greedy: distance | greedy: difference | greedy: messages | wall-clock / run |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for config in EXPERIMENTS[experiment]:
        runs = results[results["config_key"] == config.key] if len(results) else results
        if not len(runs):
            lines.append(
                f"| {config_label(config, experiment)} ({config.observability}) | 0 | not run |||||||"
            )
            continue
        cells = [
            f"{config_label(config, experiment)} ({config.observability})",
            f"{len(runs)} ({', '.join(str(seed) for seed in sorted(runs['run.seed']))})",
            *(
                mean_std(runs[key])
                for key in (
                    "team_dist",
                    "team_diff",
                    "messages_sent_last",
                    "eval_team_dist",
                    "eval_team_diff",
                    "eval_messages_sent_last",
                )
            ),
            f"{runs['wall_clock_s'].mean() / 60:.1f} min",
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def settings_table(settings: Settings) -> str:
    """Ours next to the paper's, so the table says how far the reproduction is scaled down."""
    ours = {
        "episodes": settings.episodes,
        "batch_size": settings.batch_size,
        "n_envs": settings.n_envs,
        "updates_per_episode": settings.updates_per_episode,
        "learning_starts_episodes": settings.learning_starts_episodes,
        **{
            key: value
            for key, value in settings.algorithm_kwargs().items()
            if key in ("learning_rate", "tau", "gamma")
        },
        "buffer_size": settings.algorithm_kwargs()["buffer_size"],
        "reward": settings.reward,
    }
    lines = ["| setting | paper | this reproduction |", "|---|---|---|"]
    lines += [
        f"| {key} | {PAPER_SETTINGS[key]} | {ours.get(key, 'per row below')} |" for key in PAPER_SETTINGS
    ]
    return "\n".join(lines)


#: Curve colours of the authors-bug figure, by architecture and replay.
REPLAY_COLOURS = {
    ("critic", "single-stored"): "tab:cyan",
    ("rmaddpg", "single-stored"): "tab:olive",
}
#: The authors' units (rewards, their plots) and ours (costs): column, curve key and sign.
UNIT_PANELS = (
    ("authors' units: team distance -Σd²", "sq_dist", -1.0),
    ("authors' units: difference -2|Δd|", "team_diff", -2.0),
    ("ours: team distance Σd (lower is better)", "team_dist", 1.0),
    ("ours: difference |Δd| (lower is better)", "team_diff", 1.0),
)


def plot_units(experiment: str, curves: pd.DataFrame, path: Path) -> None:
    """The paper's layout (a row per observation setting, distance then difference) in the authors' units
    (-Σd², -2|Δd| per step, as their figures) beside ours; the authors' bug solid, without it dashed (and
    3 agents solid, 4 dashed)."""
    configs = EXPERIMENTS[experiment]
    rows = [o for o in ("partial", "full") if any(c.observability == o for c in configs)]
    fig, axes = plt.subplots(len(rows), 4, figsize=(22, 4.5 * len(rows)), squeeze=False)
    for row, observability in zip(axes, rows):
        for ax, (title, key, sign) in zip(row, UNIT_PANELS):
            for config in (c for c in configs if c.observability == observability):
                selected = curves[curves["config_key"] == config.key]
                if not len(selected) or key not in selected or selected[key].isna().all():
                    continue
                colour = REPLAY_COLOURS.get((config.arch, config.buffer), ARCHITECTURES[config.arch].colour)
                stats = (sign * selected[key]).groupby(selected["episodes"]).agg(["mean", "std", "count"])
                label = config_label(config, "buffer" if config.buffer != "episodes" else experiment)
                label += ", authors' bug" if config.authors_bug else ""
                ax.plot(
                    stats.index,
                    stats["mean"],
                    line_style(config, experiment),
                    color=colour,
                    label=f"{label} ({stats['count'].max()} seeds)",
                )
                ax.fill_between(
                    stats.index,
                    stats["mean"] - stats["std"].fillna(0),
                    stats["mean"] + stats["std"].fillna(0),
                    color=colour,
                    alpha=0.12,
                )
            ax.set(title=f"{title}, {observability}", xlabel="training episodes", ylabel="per step")
            ax.grid(alpha=0.3)
        if row[1].lines:  # the difference panel has every run (the oldest runs logged no sq_dist)
            row[1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def report_directory(root: Path, settings: Settings, home: Settings) -> Path:
    """Where the report of ``settings`` goes: ``root`` for the root's own settings (``home``, with the
    root's reward), else ``root/reports/<tag>``, so that a sweep under other settings (the decisive run's)
    never overwrites the figures and table of another."""
    if settings.tag == Settings(**{**home.__dict__, "reward": settings.reward}).tag:
        return root
    return root / "reports" / settings.tag


def write_report(
    root: Path,
    settings: Settings,
    cells_per_step: int = 4,
    requested: tuple[str, ...] = (),
    out: Path | None = None,
) -> Path:
    """Draw the figure of every experiment with a finished run and write ``results.md`` for all of them
    (so a partial sweep reports what it has, and rows not run yet say so) to ``out`` (default ``root``);
    return its path. A report outside ``root`` is of other settings than the root's: it holds only the
    experiments requested or trained under those settings."""
    out = root if out is None else out
    out.mkdir(parents=True, exist_ok=True)
    results = load_results(root, settings)
    sections = [
        "# R-MADDPG paper reproduction",
        "",
        "Written by `python -m benchmarks.paper`; runs under "
        f"`{os.path.relpath(root / 'raw' / settings.tag, out)}/`. "
        "Tables that start with *greedy return* (runs evaluated on paired episodes) give each learner's "
        f"return on the same {settings.eval_episodes} fixed episodes as every other learner and the "
        "reference teams, greedy and sampled, mean ± std over seeds; *vs straight* is its paired "
        "difference to walking straight to the goal ± the standard error over episodes, *vs MADDPG* the "
        "difference to MADDPG under the same condition ± the standard error over seeds; then the greedy "
        "policy's per-step Σd², 2|Δd| and distances (legend: `benchmarks/paper/tables.py`). The other "
        "tables give costs (lower is better): *team distance* is the per-step sum of the agents' distances "
        "to the goal and *difference* the per-step |d_0 - d_1|, each averaged over an episode; their first "
        "three measure columns average the last 100 training episodes (the paper's measure, exploring "
        "policy), the *greedy* columns 100 fresh evaluation episodes of the argmax policy; mean ± std over "
        "seeds.",
        "",
        *(
            ["What these numbers do and do not show: FINDINGS.md, beside this file.", ""]
            if (out / "FINDINGS.md").is_file()
            else []
        ),
        "## Settings",
        "",
        settings_table(settings),
        "",
    ]
    if len(results):
        sections += [
            f"{len(results)} runs finished, {results['wall_clock_s'].sum() / 3600:.2f} h of wall-clock "
            f"in all (training ran with one torch thread per run, sharing 2 cores with other jobs).",
            "",
        ]
    for experiment, configs in EXPERIMENTS.items():
        if EXPERIMENT_REWARDS.get(experiment, settings.reward) != settings.reward:
            continue
        own = EXPERIMENT_SETTINGS.get(experiment)
        ours = own is not None and own.tag == settings.tag
        if out != root and not ours and experiment not in requested:
            continue
        sections += [f"## {experiment}", ""]
        if own is not None and not ours and experiment not in requested:
            # Its configurations are also other experiments'; under these settings they are not its runs.
            link = (root / "reports" / own.tag / "results.md").relative_to(root)
            sections += [
                f"Trained under its own settings: `python -m benchmarks.paper {experiment}`; "
                f"its report is [{link}]({link}).",
                "",
            ]
            continue
        curves = load_curves(root, settings, configs)
        if not len(curves):
            sections += ["No run finished under these settings.", ""]
            continue
        if experiment in UNIT_EXPERIMENTS:
            plot_units(experiment, curves, out / f"{experiment}.png")
        else:
            plot_experiment(experiment, curves, results, out / f"{experiment}.png")
        sections += [f"![{experiment}]({experiment}.png)", ""]
        ours = results[results["config_key"].isin([c.key for c in configs])]
        if "result_format" in ours and (ours["result_format"] == 2).any():
            sections += [return_table(configs, results, root, settings, cells_per_step), ""]
            sections += [training_table(configs, curves, results, settings.episodes), ""]
        else:
            sections += [results_table(experiment, results), ""]
    if out == root and (root / "examples.png").is_file():
        sections += ["## examples", "", "![examples](examples.png)", ""]
        if (root / "examples.gif").is_file():
            sections += ["The same episodes as an animation:", "", "![examples animation](examples.gif)", ""]
    path = out / "results.md"
    path.write_text("\n".join(sections))
    return path


def example_model(root: Path, settings: Settings) -> RecurrentMADDPG:
    """The trained R-MADDPG at 50 messages (seed 0) of the budget sweep."""
    return RecurrentMADDPG.load(EXAMPLES_CONFIG.run(0).directory(root, settings) / "model.zip")


def plot_examples(model: RecurrentMADDPG, path: Path) -> None:
    """The paper's Figure 5: trajectories of three greedy episodes with each agent's messages marked
    (top), and each agent's distance to the goal over time with its messages as ticks (bottom); plus a GIF
    of the same episodes from the env's renderer, when imageio is installed."""
    env_kwargs = {"observability": EXAMPLES_CONFIG.observability, "comm_budget": EXAMPLES_CONFIG.comm_budget}
    episodes = [record_episode(model, env_kwargs, seed) for seed in EXAMPLE_SEEDS]
    fig, axes = plt.subplots(2, len(episodes), figsize=(5 * len(episodes), 9), squeeze=False)
    for column, (episode, seed) in enumerate(zip(episodes, EXAMPLE_SEEDS)):
        top, bottom = axes[:, column]
        positions, sent, goal = episode["positions"], episode["sent"], episode["goal"]
        distances = np.linalg.norm(positions - goal, axis=-1)
        draw_episode(top, episode)
        for agent in range(positions.shape[1]):
            colour = AGENT_COLOURS[agent] / 255
            steps = np.flatnonzero(sent[:, agent]) + 1
            bottom.plot(distances[:, agent], color=colour, label=f"agent {agent} ({len(steps)} messages)")
            bottom.plot(steps, distances[steps, agent], "|", color=colour, markersize=12)
        top.set(title=f"scenario {column + 1} (seed {seed}); o start, * message")
        top.set_aspect("equal", adjustable="datalim")
        bottom.set(title="distance to goal; | message sent", xlabel="step", ylabel="distance")
        top.legend(fontsize=8)
        bottom.legend(fontsize=8)
        bottom.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    try:
        import imageio.v3 as iio
    except ImportError:
        print("imageio is not installed: no GIF of the example episodes")
        return
    frames = [
        np.concatenate(
            [
                render_frame(e["positions"][t], e["goal"], e["sent"][t - 1] if t else np.zeros(2, bool), 240)
                for e in episodes
            ],
            axis=1,
        )
        for t in range(len(episodes[0]["positions"]))
    ]
    iio.imwrite(path.with_suffix(".gif"), frames, duration=100, loop=0)
