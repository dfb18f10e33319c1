"""The results tables: return first, its paired difference to walking straight, then what makes it up.

Every learner and every reference team is evaluated on the same paired episodes
(:mod:`benchmarks.harness.evaluation`), so *vs straight* is the mean per-episode difference of the learner's
greedy return (averaged over its seeds) and the straight team's, with its standard error over episodes;
*return* is the mean ± std over seeds. *vs MADDPG* asks whether recurrence pays: the difference of a
recurrent learner's seed-mean greedy return and MADDPG's under the same condition, ± its standard error
over seeds (sqrt(s²/n + s'²/n')), the spread that decides it, several times the paired errors. Measures
are per step: ``Σd²`` the sum of squared distances to the goal, ``2|Δd|`` twice the difference (their
sum is the authors' reward's cost), ``d_i`` each agent's distance. The radial model's bounds
(:mod:`benchmarks.paper.bounds`) are in its own units (its steps close distance faster than the env's),
as ``-100 x`` per-step cost.
"""

import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.harness.archive import RunDir
from benchmarks.harness.evaluation import evaluate_paired, summary
from benchmarks.paper.bounds import LEVELS, RadialModel
from benchmarks.paper.experiments import Config, RunSpec, Settings, make_env
from sb3_rmaddpg.common.evaluation import paired_difference
from sb3_rmaddpg.envs.scripted import RandomTeam, StraightToGoal, WaitForTeammate

COLUMNS = (
    "| configuration | seeds | greedy return | vs straight (paired) | vs MADDPG (seeds) | sampled return "
    "| Σd² | 2\\|Δd\\| | d_0 | d_1 | messages | train / run |"
)


def reference_runs(settings: Settings, root: Path, n_agents: int = 2) -> dict[str, dict[str, np.ndarray]]:
    """Greedy paired evaluation of the scripted and random teams (cached in ``root``)."""
    path = root / f"references-{settings.reward}-n{n_agents}-e{settings.eval_episodes}.npz"
    if path.is_file():
        arrays = np.load(path)
        labels = sorted({key.split("|")[0] for key in arrays})
        return {
            label: {k.split("|")[1]: arrays[k] for k in arrays if k.startswith(label + "|")}
            for label in labels
        }
    teams = {
        "straight to the goal (scripted, partial)": (StraightToGoal(), "partial"),
        "wait for teammate (scripted, full information)": (WaitForTeammate(), "full"),
    }
    spec = RunSpec("maddpg", "partial", 20, seed=0, n_agents=n_agents)
    teams["random team"] = (RandomTeam(make_env(spec, settings, 1, 0).action_space, seed=0), "partial")
    out = {}
    for label, (team, observability) in teams.items():
        spec = RunSpec("maddpg", observability, 20, seed=0, n_agents=n_agents)
        paired = evaluate_paired(
            team, lambda n, seed, spec=spec: make_env(spec, settings, n, seed), settings.eval_episodes
        )
        out[label] = paired["greedy"]
    np.savez_compressed(
        path, **{f"{label}|{key}": v for label, arrays in out.items() for key, v in arrays.items()}
    )
    return out


def radial_bounds(reward: str, root: Path, cells_per_step: int) -> dict[str, float]:
    """The four levels' per-step costs in the radial model (cached in ``root/bounds.json``)."""
    path = root / "bounds.json"
    cache = json.loads(path.read_text()) if path.is_file() else {}
    key = f"{reward}-cells{cells_per_step}"
    if key not in cache:
        cache[key] = RadialModel(reward, cells_per_step=cells_per_step).bounds()
        path.write_text(json.dumps(cache, indent=2) + "\n")
    return cache[key]


def mean_std(
    values: pd.Series | None,
    scale: float = 1.0,
    digits: int = 3,
    standard_error: bool = False,
    signed: bool = False,
) -> str:
    """Mean ± std of ``values`` (± std / sqrt(n), the standard error of the mean, if ``standard_error``)."""
    if values is None or values.count() == 0:
        return "-"
    mean = f"{values.mean() * scale:{'+' if signed else ''}.{digits}f}"
    if values.count() == 1:
        return mean
    spread = values.std() / (np.sqrt(values.count()) if standard_error else 1.0)
    return f"{mean} ± {spread * scale:.{digits}f}"


def config_name(config: Config) -> str:
    parts = [config.observability, config.arch, f"{config.comm_budget} messages"]
    if config.buffer != "episodes":
        parts.append(f"replay {config.buffer}")
    if config.authors_bug:
        parts.append("authors' bug")
    if config.n_agents != 2:
        parts.append(f"{config.n_agents} agents")
    return ", ".join(parts)


def finished_runs(results: pd.DataFrame, config: Config) -> pd.DataFrame:
    """``config``'s rows of ``results`` that were evaluated on the paired episodes (result format 2)."""
    runs = results[results["config_key"] == config.key] if len(results) else results
    return runs[runs["result_format"] == 2] if "result_format" in runs else runs


def seed_difference(runs: pd.DataFrame, peer: pd.DataFrame) -> str:
    """Difference of the seed-mean greedy returns ± its standard error over seeds (2 seeds each at least)."""
    if len(runs) < 2 or len(peer) < 2:
        return "-"
    ours, theirs = runs["greedy_return"], peer["greedy_return"]
    error = np.sqrt(ours.var() / len(ours) + theirs.var() / len(theirs))
    return f"{ours.mean() - theirs.mean():+.1f} ± {error:.1f}"


def learner_row(
    config: Config, runs: pd.DataFrame, peer: pd.DataFrame, directories: list[RunDir], straight: np.ndarray
) -> str:
    """One configuration's row; ``peer`` holds the MADDPG runs it is compared with (itself for MADDPG)."""
    if not len(runs):
        return f"| {config_name(config)} | 0 | not run ||||||||||"
    returns = [
        np.load(io.BytesIO((d / "eval-returns.npz").read_bytes()))["greedy"]
        for d in directories
        if (d / "eval-returns.npz").is_file()
    ]
    paired = "-"
    if returns and len(returns[0]) == len(straight):
        mean, error = paired_difference(np.stack(returns), straight)
        paired = f"{mean:+.1f} ± {error:.1f}"
    column = runs.get
    cells = [
        config_name(config),
        f"{len(runs)} ({', '.join(str(seed) for seed in sorted(runs['run.seed']))})",
        mean_std(column("greedy_return"), digits=1),
        paired,
        "-" if config.arch == "maddpg" else seed_difference(runs, peer),
        mean_std(column("sampled_return"), digits=1),
        *(mean_std(column(f"greedy_{key}")) for key in ("sq_dist", "diff2", "agent0_dist", "agent1_dist")),
        mean_std(column("greedy_messages_sent"), digits=1),
        f"{runs['train_wall_clock_s'].mean() / 60:.1f} min" if "train_wall_clock_s" in runs else "-",
    ]
    return "| " + " | ".join(cells) + " |"


def reference_rows(
    references: dict[str, dict[str, np.ndarray]], straight: np.ndarray, n_agents: int = 2
) -> list[str]:
    lines, suffix = [], "" if n_agents == 2 else f", {n_agents} agents"
    for label, arrays in references.items():
        means = summary({"greedy": arrays})
        mean, error = paired_difference(arrays["return"], straight)
        lines.append(
            f"| *{label}{suffix}* | - | {means['greedy_return']:.1f} | {mean:+.1f} ± {error:.1f} | - | - "
            f"| {means['greedy_sq_dist']:.3f} | {means['greedy_diff2']:.3f} "
            f"| {means['greedy_agent0_dist']:.3f} | {means['greedy_agent1_dist']:.3f} "
            f"| {means['greedy_messages_sent']:.1f} | - |"
        )
    return lines


def bound_rows(bounds: dict[str, float], cells_per_step: int) -> list[str]:
    return [
        f"| *radial model ({cells_per_step} cells per step): {level}* | - | {-100 * bounds[level]:.1f} "
        f"| {100 * (bounds['straight'] - bounds[level]):+.1f} (model) ||||||||| "
        for level in LEVELS
    ]


def return_table(
    configs: list[Config], results: pd.DataFrame, root: Path, settings: Settings, cells_per_step: int
) -> str:
    """The Markdown table of ``configs``' finished runs, then reference teams and (2 agents) the bounds.

    Configurations are grouped by their number of agents, each group compared with (and followed by) the
    reference teams of its own number of agents: their returns differ several-fold between 2, 3 and 4.
    """
    lines = [COLUMNS, "|" + "---|" * 12]
    for n_agents in dict.fromkeys(config.n_agents for config in configs) or [2]:
        references = reference_runs(settings, root, n_agents)
        straight = references["straight to the goal (scripted, partial)"]["return"]
        for config in (c for c in configs if c.n_agents == n_agents):
            # MADDPG's runs are the same whatever the replay, so its peer keeps only the condition.
            peer = dataclasses.replace(config, arch="maddpg", buffer="episodes")
            runs, peer_runs = finished_runs(results, config), finished_runs(results, peer)
            lines.append(learner_row(config, runs, peer_runs, config.finished(root, settings), straight))
        lines += reference_rows(references, straight, n_agents)
        if n_agents == 2:
            lines += bound_rows(radial_bounds(settings.reward, root, cells_per_step), cells_per_step)
    return "\n".join(lines)


#: Episodes in each logged training return (the learners' default ``stats_window_size``).
RETURN_WINDOW = 100


def training_blocks(episodes: int, marks: int = 4) -> list[tuple[int, int]]:
    """Blocks ``(start, end]`` of a run of ``episodes``: the second half of its first ``1/marks`` (the
    first half is the start of learning, whose returns are several times worse), then each later
    ``1/marks``."""
    points = [episodes * (k + 1) // marks for k in range(marks)]
    return list(zip([points[0] // 2, *points[:-1]], points))


def training_table(
    configs: list[Config], curves: pd.DataFrame, results: pd.DataFrame, episodes: int, marks: int = 4
) -> str:
    """A caption and the table of each learner's training return (exploring policy) over the blocks of
    :func:`training_blocks`, for the seeds of the return table.

    A seed's block mean averages its logged returns (each the mean of the last :data:`RETURN_WINDOW`
    episodes) whose episodes all lie inside the block, so no episode counts in two blocks; a cell is the
    mean ± standard error (std / sqrt(n)) over seeds of the block means, and *last - first* each seed's
    change from the first block to the last, mean ± standard error over seeds. A single logged return is
    too noisy to rank blocks by: in the decisive runs, episode noise alone gives it an error of about 6.
    """
    blocks = training_blocks(episodes, marks)
    names = [f"{start:,}-{end:,}" for start, end in blocks]
    lines = [
        f"Training return (exploring policy) over blocks of episodes: each seed's mean of its logged "
        f"{RETURN_WINDOW}-episode returns inside the block, then mean ± standard error (std / √n) over "
        "seeds; *last - first* is each seed's change from the first block to the last, mean ± standard "
        "error over seeds.",
        "",
        "| training return over episodes | seeds | " + " | ".join(names) + " | last - first |",
        "|" + "---|" * (marks + 3),
    ]
    for config in configs:
        seeds = [f"seed{seed}" for seed in finished_runs(results, config)["run.seed"]]
        own = curves[(curves["config_key"] == config.key) & curves["seed"].isin(seeds)]
        own = own.dropna(subset=["return"])
        if not len(own):
            continue
        means = pd.DataFrame(
            {
                name: own[own["episodes"].between(start + RETURN_WINDOW, end)]
                .groupby("seed")["return"]
                .mean()
                for name, (start, end) in zip(names, blocks)
            }
        )
        cells = [
            config_name(config),
            str(own["seed"].nunique()),
            *(mean_std(means[name], digits=1, standard_error=True) for name in names),
            mean_std(means[names[-1]] - means[names[0]], digits=1, standard_error=True, signed=True),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def references_report(root: Path, settings: Settings, cells_per_step: int) -> Path:
    """``references.md``: the scripted and random teams with 2, 3 and 4 agents on the paired episodes, and
    the radial model's bounds (2 agents), under the settings' reward."""
    sections = [
        f"# Reference teams, {settings.reward} reward, {settings.eval_episodes} paired episodes (greedy)",
        "",
        "Written by `python -m benchmarks.paper references`; columns as in results.md.",
        "",
    ]
    for n_agents in (2, 3, 4):
        references = reference_runs(settings, root, n_agents)
        straight = references["straight to the goal (scripted, partial)"]["return"]
        sections += [
            f"## {n_agents} agents",
            "",
            COLUMNS,
            "|" + "---|" * 11,
            *reference_rows(references, straight),
        ]
        if n_agents == 2:
            sections += bound_rows(radial_bounds(settings.reward, root, cells_per_step), cells_per_step)
        sections.append("")
    path = root / "references.md"
    path.write_text("\n".join(sections))
    return path
