"""Helpers that the demo, the zoo and the benchmarks share, so that each experiment script holds only its own
logic: the seed offset that keeps evaluation episodes apart from training's, and one greedy arrival episode
recorded and drawn (the demo's and the paper reproduction's episode figures).
"""

from typing import Any

import numpy as np

from sb3_rmaddpg.envs import SimultaneousArrivalEnv
from sb3_rmaddpg.envs.rendering import AGENT_COLOURS

#: Seed of evaluation envs past the training seeds (``seed + k``, or this alone for fixed episodes), so no run
#: evaluates on its training episodes, and every run of a study or sweep on the same ones.
EVAL_SEED_OFFSET = 1_000_000


def record_episode(
    model: Any, env_kwargs: dict[str, Any], seed: int, frame_steps: tuple[int, ...] = ()
) -> dict[str, Any]:
    """One greedy episode of one team: positions, goal, delivered messages, distances, budget left, and the
    renderer's frames at ``frame_steps`` (0 is the start)."""
    env = SimultaneousArrivalEnv(render_mode="rgb_array" if frame_steps else None, **env_kwargs)
    obs, _ = env.reset(seed=seed)
    core = env.core
    positions, sent, budget, state, done = [core.positions[0].copy()], [], [1.0], None, False
    frames = {0: env.render()} if 0 in frame_steps else {}
    while not done:
        start = np.array([not sent])
        action, state = model.predict(obs, state=state, episode_start=start, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        positions.append(core.positions[0].copy())
        sent.append(core.sent[0].copy())
        budget.append(info["budget_left"])
        if len(sent) in frame_steps:
            frames[len(sent)] = env.render()
        done = terminated or truncated
    positions_array, goal = np.array(positions), core.goal[0].copy()
    return {
        "positions": positions_array,
        "goal": goal,
        "sent": np.array(sent),
        "distances": np.linalg.norm(positions_array - goal, axis=-1),
        "budget": np.array(budget),
        "frames": frames,
    }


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
