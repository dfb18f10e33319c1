"""Training runs that survive being killed: chunks of episodes, each ending in a checkpoint.

A run trains ``settings.checkpoint_episodes`` episodes at a time (``learn(..., reset_num_timesteps=False)``),
always stopping where every env has just ended an episode. After each chunk it writes
``checkpoint/<episodes>/``: the model (``model.save``), its replay buffer (``save_replay_buffer``), the
envs' state and generators, the global random states, and last ``state.json`` (chunks done, time spent),
which marks the checkpoint complete. A restarted run loads the newest complete checkpoint and goes on;
the chunk it lost is trained again from the same state, so a killed and resumed run ends as an
uninterrupted one does (tests/test_paper.py checks it). Each chunk logs to its own ``log/<chunk>.csv``;
``progress.csv`` is their concatenation, written when the run finishes, with ``result.json`` last.

Each session of a run starts by checking the checkout (:func:`~benchmarks.harness.runner.provenance`):
uncommitted changes stop it unless allowed, and the result names the code of every session.
"""

import copy
import json
import pickle
import random
import shutil
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch as th
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import VecEnv, VecFrameStack

from benchmarks.harness.archive import finished_run
from benchmarks.harness.evaluation import evaluate_paired, save_returns, summary
from benchmarks.harness.runner import provenance, train_all, write_json
from benchmarks.paper.authors_bug import inject_observation_shift
from benchmarks.paper.experiments import (
    MAX_STEPS,
    RunSpec,
    Settings,
    algorithm_of,
    make_env,
    make_model,
    run_config,
)
from sb3_rmaddpg import RecurrentMATD3
from sb3_rmaddpg.common.utils import write_atomically

#: Bumped when result.json changes meaning; runs without it are trained again.
RESULT_FORMAT = 2


def core_arrays(core: Any) -> dict[str, np.ndarray | None]:
    """The batched core's arrays that change during a run (``positions`` and ``goal`` are views of
    ``_state``; the budget's counts live in its ``TeamBudget``; ``remaining`` is None when unlimited)."""
    return {
        "_state": core._state,
        "sent": core.sent,
        "steps": core.steps,
        "needs_reset": core.needs_reset,
        "remaining": core.budget.remaining,
        "messages_sent": core.budget.messages_sent,
    }


def frame_stack_of(env: VecEnv) -> VecFrameStack | None:
    while not isinstance(env, VecFrameStack) and hasattr(env, "venv"):
        env = env.venv  # type: ignore[assignment]
    return env if isinstance(env, VecFrameStack) else None


def env_state(env: VecEnv) -> dict[str, Any]:
    """What the run's envs hold between episodes: the batched core's arrays and generators (copied, not
    the core itself: a pickled core would lose the views that tie ``positions`` to its state) and, when
    frames are stacked, the stack."""
    core = env.unwrapped.core  # type: ignore[attr-defined]
    state: dict[str, Any] = {name: copy.deepcopy(value) for name, value in core_arrays(core).items()}
    state["rngs"] = [rng.bit_generator.state for rng in core.rngs]
    stack = frame_stack_of(env)
    if stack is not None:
        state["stacked_obs"] = copy.deepcopy(stack.stacked_obs)
    return state


def restore_env_state(env: VecEnv, state: dict[str, Any]) -> None:
    """Put ``state`` back into ``env``'s own arrays, in place."""
    core = env.unwrapped.core  # type: ignore[attr-defined]
    for name, value in core_arrays(core).items():
        if isinstance(value, np.ndarray):
            value[...] = state[name]
    for rng, rng_state in zip(core.rngs, state["rngs"]):
        rng.bit_generator.state = rng_state
    stack = frame_stack_of(env)
    if stack is not None:
        stack.stacked_obs = state["stacked_obs"]


def save_checkpoint(model: RecurrentMATD3, directory: Path, progress: dict[str, Any]) -> None:
    """Write a complete checkpoint, then delete older ones (one counts once its state.json exists)."""
    checkpoint = directory / "checkpoint" / f"{model._episode_num:07d}"
    if checkpoint.exists():
        shutil.rmtree(checkpoint)
    checkpoint.mkdir(parents=True)
    model.save(checkpoint / "model.zip")
    model.save_replay_buffer(checkpoint / "replay_buffer.pkl")
    randomness = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": th.get_rng_state()}
    # chunks end between episodes, so of the per-run state only the env's states (a state critic's current
    # ones, read at the episodes' resets) must outlive the model's zip
    payload = {"env": env_state(model.get_env()), "env_states": model._env_states, "random": randomness}
    write_atomically(checkpoint / "state.pkl", pickle.dumps(payload))
    write_json(checkpoint / "state.json", progress)
    for older in (directory / "checkpoint").iterdir():
        if older != checkpoint:
            shutil.rmtree(older)


def latest_checkpoint(directory: Path) -> Path | None:
    complete = sorted((directory / "checkpoint").glob("*/state.json"))
    return complete[-1].parent if complete else None


def load_checkpoint(
    checkpoint: Path, spec: RunSpec, settings: Settings, device: str = "auto"
) -> tuple[RecurrentMATD3, dict[str, Any]]:
    """The model as it was when ``checkpoint`` was written, on envs in the same state, on ``device``."""
    env = make_env(spec, settings, settings.n_envs, seed=spec.seed)
    model = algorithm_of(spec).load(checkpoint / "model.zip", env=env, device=device, force_reset=False)
    model.load_replay_buffer(checkpoint / "replay_buffer.pkl")
    if spec.authors_bug:
        inject_observation_shift(model)
    payload = pickle.loads((checkpoint / "state.pkl").read_bytes())
    restore_env_state(model.get_env(), payload["env"])
    if payload.get("env_states") is not None:
        model._env_states = payload["env_states"]
    # After load, which reseeds: these are the generators the uninterrupted run would be using now.
    random.setstate(payload["random"]["python"])
    np.random.set_state(payload["random"]["numpy"])
    th.set_rng_state(payload["random"]["torch"])
    return model, json.loads((checkpoint / "state.json").read_text())


def chunk_episodes(settings: Settings) -> int:
    """Episodes per chunk: a multiple of ``n_envs``, so that every chunk ends between episodes."""
    return max(settings.checkpoint_episodes // settings.n_envs, 1) * settings.n_envs


def train_run(
    spec: RunSpec, settings: Settings, root: Path, device: str = "auto", allow_dirty: bool = False
) -> dict[str, Any]:
    """Train ``spec`` on ``device`` from its newest checkpoint (or from scratch), evaluate it on the paired
    episodes and write its curve, model and result; return the result. A checkout with uncommitted
    changes outside ``root`` is refused before training unless ``allow_dirty`` (:func:`provenance`).

    Workers use one torch thread: the small networks gain nothing from more, and intra-op threads spin
    badly on a shared machine.
    """
    code = provenance(allow_dirty, [root])
    th.set_num_threads(1)
    directory = spec.directory(root, settings)
    directory.mkdir(parents=True, exist_ok=True)
    config = run_config(spec, settings)
    write_json(directory / "config.json", config)
    checkpoint = latest_checkpoint(directory)
    if checkpoint is None:
        model, progress = (
            make_model(spec, settings, device),
            {"chunks": 0, "wall_s": 0.0, "cpu_s": 0.0, "sessions": 0},
        )
    else:
        model, progress = load_checkpoint(checkpoint, spec, settings, device)
    progress["sessions"] += 1
    # checkpoints written before sessions recorded their code hold none
    progress.setdefault("provenance", []).append(code)
    logs = directory / "log"
    for stale in logs.glob("*.csv"):  # chunks after the checkpoint, cut short by the kill
        if int(stale.stem) >= progress["chunks"]:
            stale.unlink()
    while model._episode_num < settings.episodes:
        wall, cpu = time.perf_counter(), time.process_time()
        chunk = min(chunk_episodes(settings), settings.episodes - model._episode_num)
        model.set_logger(configure(str(logs / f"{progress['chunks']:04d}"), ["csv"]))
        # One log row per batch of episodes: every env ends an episode in the same step.
        model.learn(
            chunk * MAX_STEPS, log_interval=settings.n_envs, reset_num_timesteps=model.num_timesteps == 0
        )
        model.logger.close()
        (logs / f"{progress['chunks']:04d}" / "progress.csv").rename(logs / f"{progress['chunks']:04d}.csv")
        shutil.rmtree(logs / f"{progress['chunks']:04d}")
        progress["chunks"] += 1
        progress["wall_s"] += time.perf_counter() - wall
        progress["cpu_s"] += time.process_time() - cpu
        save_checkpoint(model, directory, progress)
    return finish_run(model, spec, settings, directory, config, progress)


def finish_run(
    model: RecurrentMATD3,
    spec: RunSpec,
    settings: Settings,
    directory: Path,
    config: dict[str, Any],
    progress: dict[str, Any],
) -> dict[str, Any]:
    """Join the chunks' logs, evaluate, save the model, write ``result.json``, drop the checkpoint."""
    curves = [pd.read_csv(path) for path in sorted((directory / "log").glob("*.csv"))]
    pd.concat(curves, ignore_index=True).to_csv(directory / "progress.csv", index=False)
    wall = time.perf_counter()
    paired = evaluate_paired(model, lambda n, seed: make_env(spec, settings, n, seed), settings.eval_episodes)
    save_returns(directory / "eval-returns.npz", paired)
    model.save(directory / "model.zip")
    buffers = model.ep_metric_buffer
    result = {
        **config,
        "result_format": RESULT_FORMAT,
        # the code of the session that finished; "provenance" holds every session's
        **progress["provenance"][-1],
        "provenance": progress["provenance"],
        "episodes_trained": model._episode_num,
        "steps_requested": settings.episodes * MAX_STEPS,
        "steps": model.num_timesteps,
        "timesteps": model.num_timesteps,  # the name results had before "steps", which readers still use
        "n_updates": model._n_updates,
        # The paper's measure: per-step means of each of the last 100 training episodes, averaged.
        **{key: float(np.mean(buffers[key])) for key in ("team_dist", "team_diff", "messages_sent_last")},
        "reward": float(np.mean([info["r"] for info in model.ep_info_buffer])),
        **summary(paired),
        "train_wall_clock_s": progress["wall_s"],
        "train_cpu_s": progress["cpu_s"],
        "sessions": progress["sessions"],
        "eval_wall_clock_s": time.perf_counter() - wall,
        "wall_clock_s": progress["wall_s"] + time.perf_counter() - wall,
    }
    write_json(directory / "result.json", result)
    shutil.rmtree(directory / "checkpoint", ignore_errors=True)
    return result


def is_finished(spec: RunSpec, settings: Settings, root: Path) -> bool:
    """A run is finished once its ``result.json`` of the current format, written last, exists."""
    run = finished_run(root, spec.directory(root, settings).relative_to(root))
    return (
        run is not None
        and json.loads((run / "result.json").read_text()).get("result_format") == RESULT_FORMAT
    )


def describe(spec: RunSpec, result: dict[str, Any]) -> str:
    """The line a sweep prints for a finished run."""
    return (
        f"{spec.config_key} seed {spec.seed}: greedy return {result['greedy_return']:.1f} "
        f"sampled {result['sampled_return']:.1f} (train {result['train_wall_clock_s']:.0f} s, "
        f"{result['sessions']} session(s))"
    )


def sweep(
    runs: list[RunSpec],
    settings: Settings,
    root: Path,
    jobs: int | None = None,
    ray_address: str | None = None,
    gpus_per_run: float = 0.0,
    allow_dirty: bool = False,
) -> None:
    """Train every unfinished run of ``runs`` on the harness's loop, in this process, in spawned processes
    or as Ray tasks (:func:`~benchmarks.harness.runner.train_all`), from a checkout without uncommitted
    changes unless ``allow_dirty`` (checked before any run starts, and again as each run starts).

    A run trains on the GPU when its Ray task has one (``gpus_per_run > 0``), on the CPU as any other Ray
    task, and on SB3's ``"auto"`` device without Ray. A run that Ray retries after a node died resumes from
    its last checkpoint.
    """
    device = "auto" if ray_address is None else "cuda" if gpus_per_run > 0 else "cpu"
    root = root.resolve()
    train_all(
        runs,
        partial(is_finished, settings=settings, root=root),
        partial(train_run, settings=settings, root=root, device=device, allow_dirty=allow_dirty),
        describe,
        jobs,
        ray_address,
        gpus_per_run,
        partial(provenance, allow_dirty, [root]),
    )
