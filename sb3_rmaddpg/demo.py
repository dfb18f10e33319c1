"""The README's main job: train R-MADDPG on the simultaneous-arrival task, print and plot what it learned.

``python -m sb3_rmaddpg.demo`` trains on the batched arrival env (partial observation, 20 messages by
default), evaluates the trained team against a random team on the same seeds, prints the paper's
measures, and writes ``learning_curve.png``, ``episode.png`` and SB3's ``progress.csv`` to ``--out``.
The defaults are sized for a laptop-scale run of minutes, not the paper's 15k-episode budget.
"""

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.logger import configure

from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env
from sb3_rmaddpg.common.evaluation import evaluate_metrics
from sb3_rmaddpg.envs import SimultaneousArrivalEnv
from sb3_rmaddpg.envs.rendering import AGENT_COLOURS

MEASURES = ("team_dist", "team_diff", "messages_sent_last", "reward")


class RandomTeam:
    """Uniformly random actions with the ``predict`` signature, as the baseline to beat."""

    def __init__(self, action_space: Any, seed: int) -> None:
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(
        self, obs: np.ndarray, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray, None]:
        return np.stack([self.action_space.sample() for _ in range(len(obs))]), None


def record_episode(model: RecurrentMADDPG, env_kwargs: dict[str, Any], seed: int) -> dict[str, np.ndarray]:
    """Positions, goal and delivered messages of one deterministic episode of the trained team."""
    env = SimultaneousArrivalEnv(**env_kwargs)
    obs, _ = env.reset(seed=seed)
    positions, sent, state, start, done = [env.core.positions[0].copy()], [], None, True, False
    while not done:
        action, state = model.predict(obs, state=state, episode_start=np.array([start]), deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        positions.append(env.core.positions[0].copy())
        sent.append(env.core.sent[0].copy())
        start, done = False, terminated or truncated
    return {"positions": np.array(positions), "goal": env.core.goal[0].copy(), "sent": np.array(sent)}


def draw_episode(ax: Any, episode: dict[str, np.ndarray]) -> None:
    """Trajectories from :func:`record_episode` on a matplotlib axis, in the renderer's colours:
    o marks each start, * each step where the agent's message went out, X the goal."""
    positions, sent = episode["positions"], episode["sent"]
    for agent in range(positions.shape[1]):
        colour = AGENT_COLOURS[agent % len(AGENT_COLOURS)] / 255
        steps = np.flatnonzero(sent[:, agent]) + 1  # positions[0] is the start, before any step
        ax.plot(positions[:, agent, 0], positions[:, agent, 1], color=colour, label=f"agent {agent}")
        ax.scatter(*positions[0, agent], color=colour, marker="o", s=50)
        ax.scatter(positions[steps, agent, 0], positions[steps, agent, 1], color=colour, marker="*", s=90)
    ax.scatter(*episode["goal"], color="black", marker="X", s=120, label="goal")


def plot_results(out: Path, episode: dict[str, np.ndarray]) -> None:
    """Learning curves from SB3's progress.csv and the example episode's trajectories."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    progress = pd.read_csv(out / "progress.csv")
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, key, title in zip(
        axes,
        ("rollout/team_dist", "rollout/team_diff", "rollout/messages_sent_last"),
        ("team distance per step", "difference per step", "messages per episode"),
    ):
        rows = progress.dropna(subset=[key])
        ax.plot(rows["time/total_timesteps"] / 1000, rows[key])
        ax.set(title=title, xlabel="env steps (thousands)")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "learning_curve.png", dpi=120)

    fig, ax = plt.subplots(figsize=(5, 5))
    draw_episode(ax, episode)
    ax.set(title="example episode (stars: messages sent)", aspect="equal")
    ax.legend(loc="best")
    fig.tight_layout()
    fig.savefig(out / "episode.png", dpi=120)
    plt.close("all")


def main(argv: list[str] | None = None) -> None:
    """Parse the command line (see ``--help``), train, evaluate, print and plot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=200_000)
    parser.add_argument("--policy", default="LstmPolicy", choices=["LstmPolicy", "MlpPolicy"])
    parser.add_argument("--observability", default="partial", choices=["partial", "full"])
    parser.add_argument("--comm-budget", type=int, default=20)
    parser.add_argument("--n-envs", type=int, default=16)
    parser.add_argument("--batch-size", type=int, default=32, help="episodes per update")
    parser.add_argument("--gradient-steps", type=int, default=4, help="updates per 100 steps of each env")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=200)
    parser.add_argument("--out", type=Path, default=Path("demo_results"))
    args = parser.parse_args(argv)

    th.set_num_threads(1)  # small networks: one thread is faster than two that contend
    args.out.mkdir(parents=True, exist_ok=True)
    env_kwargs = dict(observability=args.observability, comm_budget=args.comm_budget)
    model = RecurrentMADDPG(
        args.policy,
        make_arrival_vec_env(args.n_envs, seed=args.seed, **env_kwargs),
        batch_size=args.batch_size,
        learning_starts=args.batch_size * 100,
        gradient_steps=args.gradient_steps,
        seed=args.seed,
    )
    model.set_logger(configure(str(args.out), ["stdout", "csv"]))
    model.learn(args.timesteps, log_interval=args.n_envs * 10, progress_bar=True)
    model.dump_logs()  # the final point of the curves, also for runs shorter than one log interval
    model.save(args.out / "model")

    eval_env = make_arrival_vec_env(20, seed=10_000 + args.seed, **env_kwargs)
    random_env = make_arrival_vec_env(20, seed=10_000 + args.seed, **env_kwargs)
    trained = evaluate_metrics(model, eval_env, args.eval_episodes)
    random = evaluate_metrics(RandomTeam(random_env.action_space, args.seed), random_env, args.eval_episodes)
    print(f"\n{args.policy} after {args.timesteps} steps, {args.eval_episodes} evaluation episodes:")
    print(f"{'measure':<22}{'random team':>14}{'trained team':>14}")
    for key in MEASURES:
        print(f"{key:<22}{random[key].mean():>14.3f}{trained[key].mean():>14.3f}")
    plot_results(args.out, record_episode(model, env_kwargs, seed=args.seed))
    print(f"\nwrote {args.out / 'learning_curve.png'}, {args.out / 'episode.png'}, {args.out / 'model.zip'}")


if __name__ == "__main__":
    main()
