"""The README's main job: train R-MADDPG on the simultaneous-arrival task, print and plot what it learned.

``python -m sb3_rmaddpg.demo`` trains on the batched arrival env (partial observation, 20 messages by
default), evaluating the greedy team every ``--eval-every`` steps; then it measures the trained team, a random
team and a scripted one (straight to the goal, silent) on the same fresh episodes and prints, below a progress
bar, one table of the paper's measures and a one-sentence verdict against both baselines (paired differences
over those episodes). It writes to ``--out``: ``learning_curve.png`` (training and greedy curves against both
baselines), ``episode.png`` (one greedy episode: trajectories, distances over time, messages),
``summary.json`` (settings, steps and updates that really ran, wall time, every number printed) and SB3's
``progress.csv`` (the training tables, kept off the screen). The defaults are sized for a run of minutes, not
the paper's 15k-episode budget.
"""

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env
from sb3_rmaddpg.common.evaluation import evaluate_metrics, paired_difference
from sb3_rmaddpg.common.learn_plan import plan_learn, resolve_torch_threads, torch_thread_count
from sb3_rmaddpg.envs.rendering import AGENT_COLOURS
from sb3_rmaddpg.envs.scripted import RandomTeam, StraightToGoal
from sb3_rmaddpg.experiment import draw_episode, record_episode
from sb3_rmaddpg.rmaddpg.paper import PAPER_HYPERPARAMS

#: (key, what it measures); lower is better for the first two
MEASURES = {
    "team_dist": "team distance per step",
    "team_diff": "difference of distances per step",
    "messages_sent_last": "messages per episode",
    "reward": "episode reward",
}
EVAL_SEED, CURVE_SEED = 10_000, 20_000
TRAIN_FREQ = PAPER_HYPERPARAMS["train_freq"]  # steps of each env between updates


def measure(team: Any, env_kwargs: dict[str, Any], episodes: int, seed: int) -> dict[str, np.ndarray]:
    """The paper's measures of ``team`` over ``episodes`` greedy episodes, the same ones for the same seed."""
    env = make_arrival_vec_env(min(episodes, 20), seed=seed, **env_kwargs)
    return evaluate_metrics(team, env, n_eval_episodes=episodes, deterministic=True)


class GreedyCurve(BaseCallback):
    """Every ``every`` steps, the greedy team's means on the same fresh episodes (the curves of training
    episodes follow the exploring policy, whose messages say little about the argmax policy's)."""

    def __init__(self, env_kwargs: dict[str, Any], every: int, episodes: int) -> None:
        super().__init__()
        self.env_kwargs, self.every, self.episodes = env_kwargs, every, episodes
        self.points: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        if self.num_timesteps // self.every > (self.num_timesteps - self.training_env.num_envs) // self.every:
            self.evaluate()
        return True

    def evaluate(self) -> None:
        metrics = measure(self.model, self.env_kwargs, self.episodes, CURVE_SEED)
        self.points.append({"steps": self.num_timesteps, **{k: float(metrics[k].mean()) for k in MEASURES}})


def plot_learning_curve(progress_csv: Path, summary: dict[str, Any], path: Path) -> None:
    """Training episodes' means (exploring) and the greedy curve, against the random and scripted teams."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    progress, curve = pd.read_csv(progress_csv), pd.DataFrame(summary["greedy_curve"])
    budget = summary["settings"]["comm_budget"]
    titles = {
        "team_dist": "team distance per step (lower is better)",
        "team_diff": "difference of distances per step (lower is better)",
        "messages_sent_last": f"messages per episode (budget {budget})",
    }
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    for ax, (key, title) in zip(axes, titles.items()):
        if key != "messages_sent_last":  # the exploring policy's messages are not the greedy team's
            rows = progress.dropna(subset=[f"rollout/{key}"])
            ax.plot(rows["time/total_timesteps"] / 1000, rows[f"rollout/{key}"], color="tab:blue", alpha=0.45,
                    label="trained team: training episodes (exploring)")  # fmt: skip
        greedy = "trained team: greedy evaluation"
        ax.plot(curve["steps"] / 1000, curve[key], "o-", color="tab:blue", markersize=3, label=greedy)
        for team, style in (("random", ("grey", "--")), ("scripted", ("tab:green", ":"))):
            value = summary["evaluation"][team][key]["mean"]
            ax.axhline(value, color=style[0], ls=style[1], label=f"{TEAM_LABELS[team]}: {value:.2f}")
        ax.set(title=title, xlabel="env steps of all envs (thousands)", ylabel=MEASURES[key])
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    run = f"{summary['steps_run']:,} steps, {summary['updates']:,} updates, {summary['train_seconds']:.0f} s"
    fig.suptitle(f"{summary['label']}: {run}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_episode(episode: dict[str, Any], title: str, path: Path) -> None:
    """One greedy episode: trajectories with each delivered message, distances to the goal over time, and
    the message timeline with the team's budget."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sent, distances = episode["sent"], episode["distances"]
    fig = plt.figure(figsize=(12, 4.8))
    grid = fig.add_gridspec(2, 2, width_ratios=(1, 1.6), height_ratios=(1.6, 1))
    path_ax, dist_ax, msg_ax = (
        fig.add_subplot(grid[:, 0]),
        fig.add_subplot(grid[0, 1]),
        fig.add_subplot(grid[1, 1]),
    )
    draw_episode(path_ax, episode)
    steps = np.arange(len(distances))
    for agent in range(sent.shape[1]):
        colour = AGENT_COLOURS[agent % len(AGENT_COLOURS)] / 255
        talked = np.flatnonzero(sent[:, agent]) + 1
        dist_ax.plot(
            steps,
            distances[:, agent],
            color=colour,
            label=f"agent {agent} ({len(talked)} message{'s' * (len(talked) != 1)})",
        )
        msg_ax.eventplot(talked, lineoffsets=agent, linelengths=0.7, colors=[colour])
    path_ax.set(title="trajectories (o start, * message delivered)", xlabel="x", ylabel="y", aspect="equal")
    path_ax.legend(loc="best", fontsize=8)
    dist_ax.set(title="distance to the goal (arriving together: curves close)", ylabel="distance")
    dist_ax.legend(fontsize=8)
    dist_ax.grid(alpha=0.3)
    agents = range(sent.shape[1])
    msg_ax.set(xlabel="step", yticks=list(agents), yticklabels=[f"agent {a}" for a in agents])
    msg_ax.set_ylim(-0.5, sent.shape[1] - 0.5)
    msg_ax.set_title("messages delivered, and the team's budget left (grey)", fontsize=10)
    budget_ax = msg_ax.twinx()
    budget_ax.plot(steps, episode["budget"], color="grey")
    budget_ax.set(ylabel="budget left", ylim=(-0.05, 1.05))
    for ax in (dist_ax, msg_ax):
        ax.set_xlim(0, len(distances) - 1)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: The baselines as the verdict names them.
BASELINES = {"random": "random team", "scripted": "scripted team (straight to the goal, silent)"}
TEAM_LABELS = {
    "random": "random team",
    "scripted": "scripted: straight to goal, silent",
    "trained": "trained",
}


def verdict(paired: dict[str, dict[str, float]], episodes: int) -> str:
    """One sentence: is the trained team better or worse than each baseline, or do they tie (a paired
    difference within two standard errors of zero), and by how much."""

    def against(team: str) -> str:
        mean, error = paired[team]["mean"], paired[team]["error"]
        name = BASELINES[team]
        if abs(mean) <= 2 * error:
            return f"ties with the {name} ({mean:+.3f} ± {error:.3f})"
        return f"is {'worse' if mean > 0 else 'better'} than the {name} by {abs(mean):.3f} ± {error:.3f}"

    # The paper's reward is d_0 + d_1 + |d_0 - d_1| = 2 max(d_0, d_1) per step for two agents, which walking
    # straight to the goal minimises: the scripted team is the bar, not a weak baseline.
    behind = paired["scripted"]["mean"] > 2 * paired["scripted"]["error"]
    why = (
        "; under the paper's reward walking straight is optimal, so the scripted team is the bar"
        if behind
        else ""
    )
    return (
        f"Verdict: in team distance per step the trained team {against('random')} and {against('scripted')} "
        f"(paired differences on the same {episodes} episodes, ± standard error){why}."
    )


def parse_args(argv: list[str] | None) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    parser = argparse.ArgumentParser(
        prog="python -m sb3_rmaddpg.demo",
        description=__doc__.splitlines()[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--timesteps", type=int, default=200_000, help="env steps of all envs together")
    parser.add_argument("--policy", default="LstmPolicy", choices=["LstmPolicy", "MlpPolicy"])
    parser.add_argument("--observability", default="partial", choices=["partial", "full"])
    parser.add_argument("--comm-budget", type=int, default=20)
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--batch-size", type=int, default=32, help="episodes per update")
    parser.add_argument("--gradient-steps", type=int, default=4, help="updates per 100 steps of each env")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-every", type=int, default=10_000, help="steps between greedy evaluations")
    parser.add_argument("--curve-episodes", type=int, default=20, help="episodes per greedy evaluation")
    parser.add_argument("--eval-episodes", type=int, default=200, help="episodes of the final evaluation")
    parser.add_argument("--out", type=Path, default=Path("demo_results"))
    return parser, parser.parse_args(argv)


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Parse the command line (see ``--help``), train, evaluate, print, plot; return the summary."""
    parser, args = parse_args(argv)
    learning_starts = args.batch_size * 100  # as many stored episodes as one batch
    plan = plan_learn(0, args.timesteps, args.n_envs, TRAIN_FREQ, learning_starts, args.gradient_steps)
    if plan.updates == 0:
        parser.error(
            f"--timesteps {args.timesteps} would end before training starts (after more than "
            f"{learning_starts:,} stored steps, one batch of --batch-size {args.batch_size} episodes): "
            f"pass --timesteps {plan.first_training_total} or more"
        )
    env_kwargs = dict(observability=args.observability, comm_budget=args.comm_budget)
    model = RecurrentMADDPG(
        args.policy,
        make_arrival_vec_env(args.n_envs, seed=args.seed, **env_kwargs),
        batch_size=args.batch_size,
        learning_starts=learning_starts,
        train_freq=TRAIN_FREQ,
        gradient_steps=args.gradient_steps,
        seed=args.seed,
    )
    args.out.mkdir(parents=True, exist_ok=True)
    model.set_logger(configure(str(args.out), ["csv"]))  # the progress bar is the screen's; tables go to CSV
    curve = GreedyCurve(env_kwargs, args.eval_every, args.curve_episodes)
    started = time.perf_counter()
    model.learn(args.timesteps, callback=curve, log_interval=args.n_envs, progress_bar=True)
    train_seconds = time.perf_counter() - started
    if not curve.points or curve.points[-1]["steps"] != model.num_timesteps:
        curve.evaluate()  # the curve always ends where training did
    model.dump_logs()  # the last point of the training curves (a no-op if learn just logged it)
    model.save(args.out / "model")

    with torch_thread_count(resolve_torch_threads(model.torch_threads, model.device)):
        teams = {
            "random": RandomTeam(make_arrival_vec_env(1, **env_kwargs).action_space, args.seed),
            "scripted": StraightToGoal(),
            "trained": model,
        }
        seed = EVAL_SEED + args.seed
        results = {name: measure(team, env_kwargs, args.eval_episodes, seed) for name, team in teams.items()}
        episode = record_episode(model, env_kwargs, seed=args.seed)
    label = "R-MADDPG" if args.policy == "LstmPolicy" else "MADDPG"
    summary = {
        "label": f"{label}, {args.observability} observation, {args.comm_budget} messages, seed {args.seed}",
        "settings": {**vars(args), "out": str(args.out), "learning_starts": model.learning_starts},
        "steps_requested": args.timesteps,
        "steps_run": model.num_timesteps,
        "updates": model._n_updates,
        "episodes": model._episode_num,
        "train_seconds": round(train_seconds, 1),
        "torch_threads": resolve_torch_threads(model.torch_threads, model.device) or th.get_num_threads(),
        "machine": {"usable_cpus": len(os.sched_getaffinity(0)), "load_average_1min": os.getloadavg()[0]},
        "evaluation": {
            name: {k: {"mean": float(v[k].mean()), "std": float(v[k].std())} for k in MEASURES}
            for name, v in results.items()
        },
        "greedy_curve": curve.points,
        "paired_team_dist": {
            team: dict(zip(("mean", "error"), paired_difference(results["trained"]["team_dist"], reference)))
            for team, reference in ((t, results[t]["team_dist"]) for t in ("random", "scripted"))
        },
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"\n{summary['label']}: {summary['steps_run']:,} steps run ({args.timesteps:,} requested; whole "
        f"rollouts of {TRAIN_FREQ} steps of each of {args.n_envs} envs), {summary['updates']:,} updates, "
        f"{train_seconds:.0f} s. Greedy teams, {args.eval_episodes} fresh episodes (costs: lower is better):"
    )
    print(f"{'measure':<22}" + "".join(f"{TEAM_LABELS[name].split(':')[0]:>16}" for name in teams))
    for key in MEASURES:
        print(f"{key:<22}" + "".join(f"{summary['evaluation'][name][key]['mean']:>16.3f}" for name in teams))
    plot_learning_curve(args.out / "progress.csv", summary, args.out / "learning_curve.png")
    plot_episode(
        episode, f"{summary['label']}: one greedy episode (seed {args.seed})", args.out / "episode.png"
    )
    written = ("learning_curve.png", "episode.png", "summary.json", "progress.csv", "model.zip")
    print(f"\nwrote {', '.join(str(args.out / name) for name in written)}")
    print(verdict(summary["paired_team_dist"], args.eval_episodes))
    return summary


if __name__ == "__main__":
    main()
