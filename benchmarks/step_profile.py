"""
Where one training step's time goes: each layer of the rollout loop timed on its own, without a profiler.

Every layer a step passes through (the PettingZoo env, the PettingZoo -> Gymnasium adapter, SB3's
``Monitor``, ``DummyVecEnv`` and ``VecMonitor``, the observation flattening and checks, the actors' forward
pass, the buffer's ``add``, the info bookkeeping, SB3's callbacks, the update) is wrapped in a timer that
keeps *exclusive* time (its own, less the layers inside it), so the parts add up to the step. What no timer
covers is the rollout loop's own code. The timers cost about 1 us each, counted in ``loop``.

The setting is issue 12's: mpe2 ``simple_spread_v4`` (3 agents, 1 env), 64-64 MLPs, batch 1024 transitions,
one update per 100 env steps. Run from the repository root: ``python -m benchmarks.step_profile``;
``--tree DIR`` profiles the sb3_rmaddpg found in DIR instead (``train_speed`` passes a ``git archive`` of the
commit before issue 12 to show the step before and after).
"""

import argparse
import json
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import stable_baselines3.common.callbacks as sb3_callbacks

#: (label, owner path from the model, attribute) of every timed layer; owners that do not exist are skipped.
LAYERS = [
    ("env (PettingZoo parallel_env)", "env.envs[0].env.env", "step"),
    ("env reset (PettingZoo)", "env.envs[0].env.env", "reset"),
    ("PettingZoo -> Gymnasium adapter", "env.envs[0].env", "step"),
    ("adapter reset", "env.envs[0].env", "reset"),
    ("Monitor", "env.envs[0]", "step"),
    ("Monitor reset", "env.envs[0]", "reset"),
    ("actions to env format", "policy.joint", "to_env_actions"),
    ("observation flattening", "policy.joint", "flatten_obs"),
    ("observation checks", "policy.joint", "check_finite"),
    ("observation checks", "policy.joint", "warn_out_of_bounds"),
    ("observation checks", "policy.joint", "check_step"),
    ("next observation / rewards", "policy.joint", "next_observations"),
    ("next observation / rewards", "policy.joint", "agent_rewards"),
    ("policy forward (3 actors)", "policy", "act"),
    ("replay buffer add", "replay_buffer", "add"),
    ("info: Monitor stats", "", "_update_info_buffer"),
    ("info: metric means", "", "_update_info_metrics"),
    ("progress bookkeeping", "", "_update_current_progress_remaining"),
    ("progress bookkeeping", "", "_on_step"),
    ("update (train)", "", "train"),
]
ENV_LABEL = LAYERS[0][0]
#: SB3's callback entry points, timed on the class since ``learn`` builds the callback itself.
CALLBACK_METHODS = ("on_step", "update_locals")
SPREAD_ENV = {
    "N": 3,
    "max_cycles": 25,
    "continuous_actions": False,
    "local_ratio": 0.5,
    "dynamic_rescaling": True,
    "terminate_on_success": False,
}


class LayerTimer:
    """Exclusive wall time per label: a nested call's time is taken from its caller's."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self._children = [0.0]

    def wrap(self, label: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        children = self._children

        def timed(*args: Any, **kwargs: Any) -> Any:
            children.append(0.0)
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = time.perf_counter() - start
                inner = children.pop()
                self.seconds[label] += elapsed - inner
                children[-1] += elapsed

        return timed


def resolve(model: Any, path: str) -> Any:
    """``"env.envs[0].env"`` -> that object of ``model``, or None where a link is missing."""
    obj = model
    for part in filter(None, path.replace("[0]", ".0").split(".")):
        obj = obj[int(part)] if part.isdigit() else getattr(obj, part, None)
        if obj is None:
            return None
    return obj


def instrument(model: Any, timer: LayerTimer) -> list[str]:
    """Wrap every layer of :data:`LAYERS` that ``model`` has; the labels wrapped."""
    wrapped = []
    venv = model.env
    while venv is not None:  # VecMonitor -> DummyVecEnv -> ..., each labelled by its class
        for name in ("step_async", "step_wait"):
            setattr(venv, name, timer.wrap(type(venv).__name__, getattr(venv, name)))
        wrapped.append(type(venv).__name__)
        venv = getattr(venv, "venv", None)
    for label, path, name in LAYERS:
        owner = resolve(model, path)
        if owner is not None and callable(getattr(owner, name, None)):
            setattr(owner, name, timer.wrap(label, getattr(owner, name)))
            wrapped.append(label)
    for name in CALLBACK_METHODS:
        setattr(
            sb3_callbacks.BaseCallback,
            name,
            timer.wrap("SB3 callbacks", getattr(sb3_callbacks.BaseCallback, name)),
        )
    return [*sorted(set(wrapped)), "SB3 callbacks"]


def spread_model(learning_starts: int, seed: int = 0) -> Any:
    from mpe2 import simple_spread_v4

    from sb3_rmaddpg.rmaddpg import RecurrentMADDPG

    return RecurrentMADDPG(
        "MlpPolicy",
        simple_spread_v4.parallel_env,
        env_kwargs=SPREAD_ENV,
        batch_size=1024,
        sequence_length=1,
        buffer_size=1_000_000,
        learning_starts=learning_starts,
        policy_kwargs={"net_arch": [64], "lstm_hidden_size": 64},
        seed=seed,
        device="cpu",
        learning_rate=0.01,
        gamma=0.95,
        tau=0.01,
        train_freq=100,
    )


def profile(steps: int, updates: bool, threads: int = 1) -> dict[str, Any]:
    """Microseconds per env step in each layer, over ``steps`` steps of ``learn`` (after a warm-up that fills
    the buffer past ``learning_starts`` when ``updates``)."""
    import warnings

    import torch as th

    th.set_num_threads(threads)
    model = spread_model(1024 if updates else 10**9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # learn() warns that it makes no updates when acting only
        model.learn(2000)
        timer = LayerTimer()
        layers = instrument(model, timer)
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=False)
        total = time.perf_counter() - start
    us = {label: 1e6 * timer.seconds[label] / steps for label in layers}
    us["rollout loop (the rest)"] = 1e6 * total / steps - sum(us.values())
    return {"steps": steps, "updates": updates, "us_per_step": us, "total_us_per_step": 1e6 * total / steps}


def profile_tree(tree: Path, steps: int, updates: bool) -> dict[str, Any]:
    """:func:`profile` in a subprocess that imports sb3_rmaddpg from ``tree``, one thread."""
    # Imported here: this file also runs inside old trees, whose update_speed may predate call_in_tree.
    from benchmarks.update_speed import call_in_tree

    return call_in_tree(tree, __file__, f"profile({steps}, {updates})", 1)


def before_after(previous: str, steps: int, rounds: int, root: Path) -> dict[str, Any]:
    """The step profile (acting only) of commit ``previous`` and of ``root``'s tree, alternating ``rounds``
    times; per layer the median microseconds per step."""
    with tempfile.TemporaryDirectory() as tmp:
        from benchmarks.update_speed import export_tree  # as in profile_tree

        export_tree(root, previous, Path(tmp))
        trees = {"before": Path(tmp), "after": root}
        runs: dict[str, list[dict[str, Any]]] = {"before": [], "after": []}
        for i in range(rounds):
            for name in ("before", "after") if i % 2 == 0 else ("after", "before"):
                runs[name].append(profile_tree(trees[name], steps, updates=False))
                print(
                    f"step profile round {i} {name:6s}: {runs[name][-1]['total_us_per_step']:.0f} us/step",
                    flush=True,
                )
    result: dict[str, Any] = {"previous_commit": previous, "steps": steps, "rounds": rounds}
    for name, records in runs.items():
        labels = sorted({label for record in records for label in record["us_per_step"]})
        env = [r["us_per_step"][ENV_LABEL] for r in records]

        def median(value: Callable[[dict[str, Any], float], float], records=records, env=env) -> float:
            return statistics.median(value(r, e) for r, e in zip(records, env))

        result[name] = {
            "us_per_step": {
                label: median(lambda r, e, k=label: r["us_per_step"].get(k, 0.0)) for label in labels
            },
            # load scales every layer alike: a layer in env steps of the same run compares across runs
            "env_steps": {
                label: median(lambda r, e, k=label: r["us_per_step"].get(k, 0.0) / e) for label in labels
            },
            "total_us_per_step": median(lambda r, e: r["total_us_per_step"]),
            "total_env_steps": median(lambda r, e: r["total_us_per_step"] / e),
        }
    return result


def format_profile(result: dict[str, Any]) -> str:
    """The before/after table, largest layers first: microseconds, and the same as a fraction of the env's own
    step in that run (steadier under load)."""
    b, a = result["before"], result["after"]
    lines = [
        f"{'layer (median per env step)':36s} {'before us':>10s} {'after us':>10s} {'/env':>7s} {'/env':>7s}"
    ]
    for label in sorted(
        set(b["us_per_step"]) | set(a["us_per_step"]), key=lambda k: -b["env_steps"].get(k, 0.0)
    ):
        us = [run["us_per_step"].get(label, 0.0) for run in (b, a)]
        env = [run["env_steps"].get(label, 0.0) for run in (b, a)]
        lines.append(f"{label:36s} {us[0]:10.1f} {us[1]:10.1f} {env[0]:6.2f}x {env[1]:6.2f}x")
    lines.append(
        f"{'total':36s} {b['total_us_per_step']:10.1f} {a['total_us_per_step']:10.1f} "
        f"{b['total_env_steps']:6.2f}x {a['total_env_steps']:6.2f}x"
    )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--updates", action="store_true", help="profile with one update per 100 steps")
    parser.add_argument("--json", action="store_true", help="print the result as JSON only")
    args = parser.parse_args()
    result = profile(args.steps, args.updates)
    if args.json:
        print(json.dumps(result))
        return
    for label, value in sorted(result["us_per_step"].items(), key=lambda kv: -kv[1]):
        print(f"{label:36s} {value:8.1f} us/step")
    print(f"{'total':36s} {result['total_us_per_step']:8.1f} us/step")


if __name__ == "__main__":
    main()
