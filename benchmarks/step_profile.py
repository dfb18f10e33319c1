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
import time
from collections import defaultdict
from collections.abc import Callable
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
