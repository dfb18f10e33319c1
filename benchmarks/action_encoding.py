"""
What the buffer should store of a discrete action: ``stored_actions="one_hot"`` (the action executed) or
``"soft"`` (the Gumbel-softmax sample whose argmax was executed, as the authors' code).

1. **mpe2 simple_spread_v4** (``agilerl_maddpg.SPREAD_ENV``: 3 agents, 25 steps), R-MADDPG (``LstmPolicy``,
   whole episodes, the paper's lr 0.01 / tau 0.01 / gamma 0.95, batches of 64 episodes, one update per
   100 env steps), both encodings on the same seeds: the mean agent return of the last 100 training
   episodes and a deterministic evaluation on fixed seeds.
2. **Arrival, partial observation, 20 messages**: read from the reruns at the committed reproduction's
   settings under ``benchmarks/results/paper-critic-fix`` (one-hot: the ``rmaddpg``/``critic`` learners;
   soft: ``rmaddpg-soft``/``critic-soft``), return first.

Run from the repository root: ``python -m benchmarks.action_encoding [--steps N] [--seeds N]``.
"""

import argparse
import json
import statistics
from pathlib import Path

import numpy as np
import torch as th
from mpe2 import simple_spread_v4

from benchmarks.speed.agilerl_maddpg import SPREAD_ENV
from sb3_rmaddpg import RecurrentMADDPG

RESULTS = Path(__file__).parent / "results"
ARRIVAL = RESULTS / "paper-critic-fix" / "raw" / "ep1600-bs16-n16-upe0.5-ls64"
ENCODINGS = ("one_hot", "soft")


def spread_run(stored_actions: str, steps: int, seed: int) -> dict[str, float]:
    model = RecurrentMADDPG(
        "LstmPolicy",
        simple_spread_v4.parallel_env,
        env_kwargs=SPREAD_ENV,
        batch_size=64,
        learning_starts=64 * 25,
        buffer_size=steps,
        learning_rate=0.01,
        gamma=0.95,
        tau=0.01,
        train_freq=100,
        policy_kwargs={"stored_actions": stored_actions},
        seed=seed,
        device="cpu",
    )
    model.learn(steps)
    return {
        "seed": seed,
        "train_return": float(np.mean([info["r"] for info in model.ep_info_buffer])),
        "eval_return": evaluate(model, 20, 10_000),
    }


def evaluate(model: RecurrentMADDPG, episodes: int, seed: int) -> float:
    """Mean over episodes (envs seeded ``seed, seed + 1, ...``) of the agents' mean return, greedy actions,
    the actors' state carried through each episode."""
    env = simple_spread_v4.parallel_env(**SPREAD_ENV)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        state, total = None, 0.0
        while env.agents:
            actions, state = model.predict(
                obs, state, episode_start=np.array([state is None]), deterministic=True
            )
            obs, rewards, _, _, _ = env.step(actions)
            total += float(np.mean(list(rewards.values())))
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def arrival_runs() -> dict[str, dict[str, list[dict[str, float]]]]:
    """Finished arrival reruns per learner and encoding."""
    found: dict[str, dict[str, list[dict[str, float]]]] = {}
    for learner in ("rmaddpg", "critic"):
        for encoding, suffix in zip(ENCODINGS, ("", "-soft")):
            results = sorted((ARRIVAL / f"partial-b20-{learner}{suffix}").glob("seed*/result.json"))
            found.setdefault(learner, {})[encoding] = [
                {k: json.loads(p.read_text())[k] for k in ("reward", "team_dist", "team_diff")}
                | {"run": p.parent.name}
                for p in results
            ]
    return found


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=25_000, help="simple_spread training steps per run")
    parser.add_argument("--seeds", type=int, default=2, help="simple_spread seeds per encoding")
    parser.add_argument("--output", type=Path, default=RESULTS / "action_encoding.json")
    args = parser.parse_args()
    th.set_num_threads(1)
    previous = json.loads(args.output.read_text()) if args.output.exists() else {}
    spread: dict[str, list[dict[str, float]]] = previous.get("simple_spread", {})
    for seed in range(args.seeds):
        for encoding in ENCODINGS:
            if any(r["seed"] == seed for r in spread.get(encoding, [])):
                continue  # resumable: finished runs are kept
            spread.setdefault(encoding, []).append(spread_run(encoding, args.steps, seed))
            print(f"simple_spread {encoding:7s} seed {seed}: {spread[encoding][-1]}", flush=True)
            args.output.write_text(
                json.dumps({"steps": args.steps, "simple_spread": spread}, indent=2) + "\n"
            )
    summary = {
        encoding: {key: statistics.mean(r[key] for r in runs) for key in ("train_return", "eval_return")}
        for encoding, runs in spread.items()
    }
    report = {
        "steps": args.steps,
        "simple_spread": spread,
        "simple_spread_mean": summary,
        "arrival": arrival_runs(),
    }
    args.output.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
