"""Draw the pictures of a trained team: the demo's learning curves, one episode with its messages, and the
rendered frames of that episode.

    python docs/_scripts/example_figures.py [--work /tmp/docs_demo]

Trains first with the README's demo (``python -m sb3_rmaddpg.demo --out WORK``: R-MADDPG, partial
observation, 20 messages, 200,000 steps; about 6 minutes on two busy cores) unless ``WORK/model.zip`` and
``WORK/progress.csv`` exist, then writes ``learning_curves.png``, ``example_episode.png`` and
``arrival_frames.png`` to ``docs/_static/img``.
"""

import argparse
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from sb3_rmaddpg import RecurrentMADDPG, demo, make_arrival_vec_env
from sb3_rmaddpg.common.evaluation import evaluate_metrics
from sb3_rmaddpg.envs import SimultaneousArrivalEnv

OUT = Path(__file__).resolve().parents[1] / "_static" / "img"
ENV_KWARGS = {"observability": "partial", "comm_budget": 20}
EPISODE_SEED = 0  # the demo's own example episode
FRAME_STEPS = (0, 20, 50, 100)


def learning_curves(work: Path) -> Path:
    """The demo's ``rollout/`` means over training, against a random team on the same task."""
    progress = pd.read_csv(work / "progress.csv")
    random_env = make_arrival_vec_env(20, seed=10_000, **ENV_KWARGS)
    random = evaluate_metrics(demo.RandomTeam(random_env.action_space, seed=0), random_env, 200)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.4))
    for ax, key, title in zip(
        axes,
        ("team_dist", "team_diff", "messages_sent_last"),
        ("team distance per step", "difference of distances per step", "messages per episode (of 20)"),
    ):
        rows = progress.dropna(subset=[f"rollout/{key}"])
        ax.plot(rows["time/episodes"], rows[f"rollout/{key}"], label="R-MADDPG (training episodes)")
        ax.axhline(random[key].mean(), color="grey", ls="--", label="random team")
        ax.set(title=title, xlabel="episodes")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    path = OUT / "learning_curves.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def record(model: RecurrentMADDPG) -> dict[str, np.ndarray]:
    """One deterministic episode: positions, distances, delivered messages, budget and rendered frames."""
    env = SimultaneousArrivalEnv(render_mode="rgb_array", **ENV_KWARGS)
    obs, _ = env.reset(seed=EPISODE_SEED)
    core = env.core
    positions, sent, budget, frames = [core.positions[0].copy()], [], [1.0], {0: env.render()}
    state, done = None, False
    while not done:
        start = np.array([len(sent) == 0])
        action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        positions.append(core.positions[0].copy())
        sent.append(core.sent[0].copy())
        budget.append(info["budget_left"])
        if len(sent) in FRAME_STEPS:
            frames[len(sent)] = env.render()
        done = terminated or truncated
    positions = np.array(positions)
    distances = np.linalg.norm(positions - core.goal[0], axis=-1)
    return {
        "positions": positions,
        "goal": core.goal[0].copy(),
        "distances": distances,
        "sent": np.array(sent),
        "budget": np.array(budget),
        "frames": frames,
    }


def example_episode(episode: dict[str, np.ndarray]) -> Path:
    """Trajectories with the steps each agent's message was delivered, distances over time, messages."""
    positions, sent, distances = episode["positions"], episode["sent"], episode["distances"]
    colours = ("tab:blue", "tab:red")
    fig = plt.figure(figsize=(12, 4.6))
    grid = fig.add_gridspec(2, 2, width_ratios=(1, 1.6), height_ratios=(1.6, 1))
    path_ax, dist_ax, msg_ax = (
        fig.add_subplot(grid[:, 0]),
        fig.add_subplot(grid[0, 1]),
        fig.add_subplot(grid[1, 1]),
    )
    steps = np.arange(len(distances))
    for agent, colour in enumerate(colours):
        talked = np.flatnonzero(sent[:, agent]) + 1
        path_ax.plot(*positions[:, agent].T, color=colour, label=f"agent {agent}")
        path_ax.scatter(*positions[0, agent], color=colour, marker="o")
        path_ax.scatter(*positions[talked, agent].T, color=colour, marker="*", s=70)
        dist_ax.plot(steps, distances[:, agent], color=colour, label=f"agent {agent}")
        msg_ax.eventplot(talked, lineoffsets=agent, linelengths=0.7, colors=colour)
    path_ax.scatter(*episode["goal"], color="black", marker="X", s=120, label="goal")
    path_ax.set(title="trajectories (stars: message delivered)", aspect="equal")
    path_ax.legend(loc="best", fontsize=8)
    dist_ax.set(ylabel="distance to goal", title="distances: arriving together")
    dist_ax.grid(alpha=0.3)
    msg_ax.set(xlabel="step", yticks=[0, 1], yticklabels=["agent 0", "agent 1"], ylim=(-0.5, 1.5))
    msg_ax.set_title("messages delivered, and the team's budget (grey)", fontsize=10)
    budget_ax = msg_ax.twinx()
    budget_ax.plot(steps, episode["budget"], color="grey")
    budget_ax.set(ylabel="budget left", ylim=(-0.05, 1.05))
    for ax in (dist_ax, msg_ax):
        ax.set_xlim(0, len(distances) - 1)
    fig.tight_layout()
    path = OUT / "example_episode.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def arrival_frames(episode: dict[str, np.ndarray]) -> Path:
    frames = episode["frames"]
    fig, axes = plt.subplots(1, len(frames), figsize=(12, 3.2))
    for ax, (step, frame) in zip(axes, sorted(frames.items())):
        ax.imshow(frame)
        ax.set(title=f"step {step}", xticks=[], yticks=[])
    fig.tight_layout()
    path = OUT / "arrival_frames.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("/tmp/docs_demo"), help="the demo's --out folder")
    args = parser.parse_args()
    if not ((args.work / "model.zip").is_file() and (args.work / "progress.csv").is_file()):
        demo.main(["--out", str(args.work)])
    OUT.mkdir(parents=True, exist_ok=True)
    episode = record(RecurrentMADDPG.load(args.work / "model.zip"))
    for path in (learning_curves(args.work), example_episode(episode), arrival_frames(episode)):
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
