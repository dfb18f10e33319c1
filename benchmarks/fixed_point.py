"""Is walking straight a fixed point of the update? MADDPG against each new learner setting.

The probe of the critic study: on the arrival task (authors' reward, partial observation, 20 messages, 16
envs, batches of 64 whole episodes, lr 0.01, tau 0.01, gamma 0.95) the actors are behaviour-cloned to the
straight-to-goal team (silent), the critic is warmed for ``--warm`` updates with the actors frozen (their
learning rate 0), then everything trains as usual to ``--episodes``. Walking straight is in reach of a
memoryless actor; a learner whose update keeps it ends level with the straight team, one whose critic cannot
tell its actions apart drifts below it (MADDPG: 1.5-13 per episode, by setting).

Every run plays the same ``--eval`` fixed episodes greedy (and sampled) as the straight team does, so each
setting is compared with straight and with MADDPG of the same seed episode by episode (paired differences).
Per setting: the mean over seeds of the greedy return, of its paired difference to straight and to MADDPG,
each with its standard error over seeds (and, per seed, over episodes).

Run from the repository root, one torch thread per process::

    python -m benchmarks.fixed_point                      # every setting, 4 seeds (hours on a CPU)
    python -m benchmarks.fixed_point --settings maddpg td3 --seeds 0
    python -m benchmarks.fixed_point --n-envs 4 --episodes 24 --warm 4 --batch 8 --eval 20 --seeds 0 \\
        --out /tmp/fixed_point.json                     # a smoke test, under a minute

Writes ``--out`` (JSON, rewritten after every run, so that a stopped benchmark keeps what it finished, and
``--resume`` skips the runs it holds) and prints one line per run and a table at the end.
"""

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from benchmarks.harness.evaluation import evaluate_paired, play
from sb3_rmaddpg import RecurrentMADDPG, RecurrentMATD3, make_arrival_vec_env
from sb3_rmaddpg.envs.scripted import StraightToGoal, toward_goal
from sb3_rmaddpg.experiment import EVAL_SEED_OFFSET

RESULT = Path(__file__).parent / "results" / "fixed_point.json"
#: MADDPG's update with the TD3 tricks off: the base every single-change setting starts from.
NO_TRICKS = {"policy_delay": 1, "target_policy_noise": 0.0, "policy_kwargs": {"n_critics": 1}}
#: name -> (algorithm, its keyword arguments): today's MADDPG and one change at a time, then TD3 whole.
SETTINGS: dict[str, tuple[type[RecurrentMATD3], dict[str, Any]]] = {
    "maddpg": (RecurrentMADDPG, {}),
    "twin_critics": (RecurrentMATD3, {**NO_TRICKS, "policy_kwargs": {"n_critics": 2}}),
    "policy_delay2": (RecurrentMATD3, {**NO_TRICKS, "policy_delay": 2}),
    "smoothing0.2": (RecurrentMATD3, {**NO_TRICKS, "target_policy_noise": 0.2, "target_noise_clip": 0.5}),
    "td3": (RecurrentMATD3, {}),
    "n_steps3": (RecurrentMATD3, {**NO_TRICKS, "n_steps": 3}),
    "lambda0.8": (RecurrentMATD3, {**NO_TRICKS, "td_lambda": 0.8}),
    "popart": (RecurrentMATD3, {**NO_TRICKS, "policy_kwargs": {"n_critics": 1, "normalize_returns": True}}),
    "critic_lr0.001": (RecurrentMATD3, {**NO_TRICKS, "critic_learning_rate": 1e-3}),
}
#: The arrival task of the probe.
ENV_KWARGS = {"observability": "partial", "comm_budget": 20, "reward": "original"}


def make_env(n_envs: int, seed: int):
    return make_arrival_vec_env(n_envs, seed=seed, **ENV_KWARGS)


class FrozenActorsFirst:
    """Mixin: the actors' learning rate is 0 for the first ``warm_updates`` updates (the critic warms up)."""

    warm_updates = 0

    def _update_learning_rate(self, optimizers):
        super()._update_learning_rate(optimizers)  # type: ignore[misc]
        if self._n_updates < self.warm_updates:  # type: ignore[attr-defined]
            for group in self.policy.actor_optimizer.param_groups:  # type: ignore[attr-defined]
                group["lr"] = 0.0


def clone_straight(policy: Any, iterations: int, seed: int = 123) -> float:
    """Behaviour-clone the silent straight-to-goal rule into the (memoryless) actors and their targets: a
    soft target of 0.9 on the straight move and 0.95 on silence, on observations drawn over the arena with
    half of them near the goal and 30% carrying a message. :return: the last cross-entropy."""
    optimizer = th.optim.Adam(policy.actors.parameters(), lr=3e-3)
    rng = np.random.default_rng(seed)
    n, loss = 512, th.zeros(())
    for _ in range(iterations):
        obs = np.empty((n, 2, 7), dtype=np.float32)
        obs[..., 0:4] = rng.uniform(-1.6, 1.6, size=(n, 2, 4))
        near = rng.random(n) < 0.5
        obs[near, :, 0:2] = obs[near, :, 2:4] + rng.uniform(-0.15, 0.15, size=(near.sum(), 2, 2))
        message = rng.random((n, 2)) < 0.3
        obs[..., 4:6] = np.where(message[..., None], rng.uniform(-1.5, 1.5, size=(n, 2, 2)), -1.0)
        obs[..., 6] = rng.integers(0, 21, size=(n, 1)) / 20.0
        moves = th.as_tensor(toward_goal(obs).T)  # (agents, n)
        empty = th.zeros(2, n, 0)
        logits = policy.actor_logits(th.as_tensor(obs.reshape(n, -1)).unsqueeze(1), (empty, empty))[0][0][
            :, :, 0
        ]
        move_target = th.full((2, n, 5), 0.025).scatter_(-1, moves.unsqueeze(-1), 0.9)
        talk_target = th.tensor([0.95, 0.05]).expand(2, n, 2)
        loss = -(move_target * th.log_softmax(logits[..., :5], -1)).sum(-1).mean()
        loss = loss - (talk_target * th.log_softmax(logits[..., 5:], -1)).sum(-1).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    policy.actors_target.load_state_dict(policy.actors.state_dict())
    return float(loss)


def run(name: str, seed: int, args: argparse.Namespace, straight: np.ndarray) -> dict[str, Any]:
    """Clone, warm, train and evaluate one setting with one seed."""
    algorithm, kwargs = SETTINGS[name]
    learner = type(f"Frozen{algorithm.__name__}", (FrozenActorsFirst, algorithm), {"warm_updates": args.warm})
    kwargs = dict(kwargs)
    policy_kwargs = kwargs.pop("policy_kwargs", {})
    steps = 100  # arrival episodes
    model = learner(
        "MlpPolicy",
        make_env(args.n_envs, seed),
        learning_rate=0.01,
        tau=0.01,
        gamma=0.95,
        batch_size=args.batch,
        learning_starts=args.batch * steps,
        train_freq=steps,
        gradient_steps=args.n_envs,  # one update per episode collected
        buffer_size=args.episodes * steps + args.n_envs * steps,
        seed=seed,
        policy_kwargs=policy_kwargs,
        **kwargs,
    )
    clone_loss = clone_straight(model.policy, args.clone_iterations)

    def eval_env(n: int, eval_seed: int):
        return make_env(n, eval_seed)

    cloned = evaluate_paired(model, eval_env, args.eval)["greedy"]["return"]
    start = time.perf_counter()
    model.learn(args.episodes * steps)
    wall = time.perf_counter() - start
    played = evaluate_paired(model, eval_env, args.eval)
    greedy, sampled = played["greedy"]["return"], played["sampled"]["return"]
    return {
        "setting": name,
        "seed": seed,
        "updates": model._n_updates,
        # as the model holds them, so that the record shows what ran
        "model": {
            "n_critics": model.policy.n_critics,
            "normalize_returns": model.policy.normalize_returns,
            **{
                key: getattr(model, key)
                for key in (
                    "policy_delay",
                    "target_policy_noise",
                    "target_noise_clip",
                    "n_steps",
                    "td_lambda",
                )
            },
            "critic_learning_rate": model.critic_lr_schedule(1.0),
        },
        "wall_s": round(wall, 1),
        "clone_loss": clone_loss,
        "cloned_vs_straight": float((cloned - straight).mean()),
        "greedy": float(greedy.mean()),
        "sampled": float(sampled.mean()),
        "greedy_returns": greedy.tolist(),
    }


def mean_se(values: np.ndarray) -> tuple[float, float]:
    se = float(values.std(ddof=1) / np.sqrt(len(values))) if len(values) > 1 else float("nan")
    return float(values.mean()), se


def summarise(runs: list[dict[str, Any]], straight: np.ndarray) -> list[dict[str, Any]]:
    """Per setting: greedy return and its paired differences to straight and to MADDPG (same seed), the mean
    over seeds with its standard error over seeds."""
    by_key = {(r["setting"], r["seed"]): np.array(r["greedy_returns"]) for r in runs}
    rows = []
    for name in dict.fromkeys(r["setting"] for r in runs):
        seeds = sorted(seed for setting, seed in by_key if setting == name)
        greedy = np.array([by_key[name, s].mean() for s in seeds])
        vs_straight = np.array([(by_key[name, s] - straight).mean() for s in seeds])
        row = {"setting": name, "seeds": seeds}
        for label, values in (("greedy", greedy), ("vs_straight", vs_straight)):
            row[label], row[f"{label}_se"] = mean_se(values)
        paired = [s for s in seeds if ("maddpg", s) in by_key]
        if name != "maddpg" and paired:
            diffs = np.array([(by_key[name, s] - by_key["maddpg", s]).mean() for s in paired])
            row["vs_maddpg"], row["vs_maddpg_se"] = mean_se(diffs)
        rows.append(row)
    return rows


def write(path: Path, data: dict[str, Any]) -> None:
    """Write whole or not at all: a stopped benchmark never leaves half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(path.suffix + ".partial")
    partial.write_text(json.dumps(data, indent=1) + "\n")
    os.replace(partial, path)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.fixed_point", description=__doc__.split("\n")[0]
    )
    add = parser.add_argument
    add("--settings", nargs="+", choices=list(SETTINGS), default=list(SETTINGS), help="maddpg first")
    add("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    add("--episodes", type=int, default=2400, help="training episodes in all (the probe's 2400)")
    add("--warm", type=int, default=800, help="first updates with the actors frozen")
    add("--n-envs", type=int, default=16)
    add("--batch", type=int, default=64, help="episodes per update; also learning_starts in episodes")
    add("--eval", type=int, default=300, help="paired evaluation episodes")
    add("--clone-iterations", type=int, default=1500)
    add("--out", type=Path, default=RESULT)
    add("--resume", action="store_true", help="keep the runs --out holds and skip them")
    args = parser.parse_args(argv)
    for name in ("episodes", "n_envs", "batch", "eval", "clone_iterations"):
        if getattr(args, name) < 1:
            parser.error(f"argument --{name.replace('_', '-')}: must be >= 1")
    if args.warm < 0:
        parser.error("argument --warm: must be >= 0")
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    args = parse_args(argv)
    th.set_num_threads(1)
    straight = play(StraightToGoal(), make_env(args.eval, EVAL_SEED_OFFSET), True)["return"]
    runs = json.loads(args.out.read_text())["runs"] if args.resume and args.out.exists() else []
    done = {(r["setting"], r["seed"]) for r in runs}
    settings = {k: v for k, v in vars(args).items() if k not in ("out", "resume")}
    for seed in args.seeds:
        for name in args.settings:
            if (name, seed) in done:
                continue
            result = run(name, seed, args, straight)
            runs.append(result)
            print(
                f"{name:16s} seed {seed}: greedy {result['greedy']:7.2f} (straight {straight.mean():.2f}, "
                f"cloned start {result['cloned_vs_straight']:+.2f}), {result['updates']} updates, "
                f"{result['wall_s']:.0f} s",
                flush=True,
            )
            data = {"settings": settings, "straight": float(straight.mean()), "runs": runs}
            write(args.out, {**data, "summary": summarise(runs, straight)})
    summary = summarise(runs, straight)
    header = f"{'setting':16s} {'greedy':>16s} {'vs straight':>16s} {'vs MADDPG':>16s}"
    print(f"\n{header}  (mean +- s.e. over seeds)")
    for row in summary:
        cells = [
            f"{row[k]:7.2f} +- {row[k + '_se']:5.2f}" if k in row else f"{'':16s}"
            for k in ("greedy", "vs_straight", "vs_maddpg")
        ]
        print(f"{row['setting']:16s} " + " ".join(cells))
    return {"runs": runs, "summary": summary}


if __name__ == "__main__":
    main()
