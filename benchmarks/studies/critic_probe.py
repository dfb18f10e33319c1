"""Does a trained critic of the memory study know where the goal it saw at step 0 is?

On the ``first-step`` task (the goal seen in the first observation only) the remembering team plays the
fixed evaluation episodes; for every step of their histories each trained critic values agent 0's five moves
(the other agent's replayed action fixed), and we count how often the critic's best move brings agent 0
closer to the goal, on steps where it is still more than 0.1 away. An MLP critic cannot know the goal, yet
scores above the 2-in-5 of a random ranking, because from an agent's position alone the goal lies more
often toward the centre; a critic that remembers the goal should score near 1.

``python -m benchmarks.studies.critic_probe --seed N`` reads the models of the finished runs of seed N (0 by
default) and adds their shares, per seed and learner, to ``benchmarks/results/memory/critic_probe.json``.
"""

import argparse
import json
from pathlib import Path

import numpy as np
import torch as th

from benchmarks.harness.cli import ROOT
from benchmarks.harness.runner import Run, write_json
from benchmarks.studies.memory import STUDY, TASKS
from sb3_rmaddpg import RecurrentMATD3, make_arrival_vec_env
from sb3_rmaddpg.envs.arrival import STEP_SIZE
from sb3_rmaddpg.envs.scripted import GoalSeekers
from sb3_rmaddpg.experiment import EVAL_SEED_OFFSET

MOVES = STEP_SIZE * np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]])


def remembering_histories(episodes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint observations ``(episodes, steps, obs)``, actions ``(episodes, steps, agents, 2)``, agent 0's
    distance to the goal ``(episodes, steps)`` and how much closer each of its moves would bring it
    ``(episodes, steps, 5)``."""
    env = make_arrival_vec_env(
        episodes, seed=EVAL_SEED_OFFSET, monitor=False, **TASKS["first-step"].env_kwargs
    )
    team, obs, state = GoalSeekers(memory=True), env.reset(), None
    goal = env.core.goal[:, None].copy()  # the env starts new episodes at the last step
    starts = np.ones(episodes, dtype=bool)
    observations, actions, positions = [], [], []
    for _ in range(env.core.max_steps):
        action, state = team.predict(obs, state, starts)
        starts[:] = False
        observations.append(obs.reshape(episodes, -1))
        actions.append(action)
        positions.append(env.core.positions[:, 0].copy())
        obs, *_ = env.step(action)
    position = np.stack(positions, 1)
    distance = np.linalg.norm(position - goal, axis=-1)
    gain = distance[..., None] - np.linalg.norm(position[:, :, None] + MOVES - goal[:, None], axis=-1)
    return np.stack(observations, 1), np.stack(actions, 1), distance, gain


def encode(actions: np.ndarray) -> th.Tensor:
    """The critics' one-hot encoding of arrival actions ``[physical, verbal]``, agents side by side."""
    parts = np.concatenate([np.eye(5)[actions[..., 0]], np.eye(2)[actions[..., 1]]], axis=-1)
    return th.tensor(parts.reshape(*actions.shape[:2], -1), dtype=th.float32)


def probe(path: Path, obs: np.ndarray, actions: np.ndarray, distance: np.ndarray, gain: np.ndarray) -> float:
    """Share of steps (2-59, agent 0 more than 0.1 from the goal) whose best-valued move goes toward it."""
    policy = RecurrentMATD3.load(path, device="cpu").policy
    observations = th.tensor(obs)
    with th.no_grad():
        zero = policy.initial_state(len(obs)).critic
        states = policy.critic_history(observations, encode(actions), zero)
        values = []
        for move in range(len(MOVES)):
            alternative = actions.copy()
            alternative[:, :, 0, 0] = move
            values.append(policy.q_step(observations, encode(alternative), states)[0].numpy())
    best = np.stack(values, -1)[:, 2:60].argmax(-1)
    towards = np.take_along_axis(gain[:, 2:60], best[..., None], -1)[..., 0] > 0
    return float(towards[distance[:, 2:60] > 0.1].mean())


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.studies.critic_probe", description=__doc__)
    parser.add_argument(
        "--learners", nargs="+", default=["maddpg", "actor", "critic", "rmaddpg", "rmaddpg-gru"]
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--out", type=Path, default=ROOT)
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    obs, actions, distance, gain = remembering_histories(args.episodes)
    # models are not committed: the shares of seeds probed elsewhere stay beside this seed's
    path = args.out / STUDY / "critic_probe.json"
    shares = json.loads(path.read_text())["share_toward_goal"] if path.is_file() else {}
    results = {}
    for learner in args.learners:
        model = Run(STUDY, "first-step", learner, args.seed).directory(args.out) / "model.zip"
        if model.is_file():
            results[learner] = probe(model, obs, actions, distance, gain)
            print(
                f"{learner}: the critic's best move of agent 0 goes toward the goal in {results[learner]:.0%}"
            )
    shares[f"seed{args.seed}"] = {**shares.get(f"seed{args.seed}", {}), **results}
    write_json(path, {"episodes": args.episodes, "share_toward_goal": dict(sorted(shares.items()))})


if __name__ == "__main__":
    main()
