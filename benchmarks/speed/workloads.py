"""What the speed commands time: each function builds one workload and runs or times it once; the commands'
settings size them and :func:`benchmarks.speed.harness.rounds` repeats them. Hyperparameters are the
package's defaults (the paper's, :data:`~sb3_rmaddpg.rmaddpg.paper.PAPER_HYPERPARAMS`) and the arrival env's
defaults, unless a command's settings say otherwise.
"""

import json
import os
import subprocess
import sys
import time
import warnings
from collections import defaultdict
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from benchmarks.speed.agilerl_maddpg import (
    RETURN_WINDOW,
    SPREAD_BATCH,
    SPREAD_BUFFER,
    SPREAD_ENV,
    SPREAD_STARTS,
    TRAIN_FREQ,
    Actor,
    evaluate,
)
from benchmarks.speed.harness import (
    ROOT,
    Record,
    Runs,
    Stopwatch,
    load_average,
    median_of,
    ratio,
    write_report,
)
from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.envs import ArrivalCore, SimultaneousArrivalEnv, make_arrival_vec_env
from sb3_rmaddpg.envs.arrival_v0 import parallel_env
from sb3_rmaddpg.rmaddpg.paper import EPISODE_STEPS, PAPER_HYPERPARAMS

# -- the arrival env's views ----------------------------------------------------------------------------


def env_run(view: str, n_envs: int, steps: int, n_agents: int) -> Callable[[], None]:
    """``steps`` steps of one view of the arrival env with actions drawn beforehand, resetting episodes that
    end (as in training); the view is warmed up by one untimed run.

    :raises ValueError: for a view other than ``gym``, ``pettingzoo`` (one env each), ``vec_env``, ``core``
    """
    actions = np.random.default_rng(0).integers(0, [5, 2], size=(steps, n_envs, n_agents, 2))
    if view == "gym" and n_envs == 1:
        env = SimultaneousArrivalEnv(n_agents=n_agents)
        env.reset(seed=0)

        def run() -> None:
            for action in actions[:, 0]:
                if env.step(action)[3]:
                    env.reset()

    elif view == "pettingzoo" and n_envs == 1:
        pz_env = parallel_env(n_agents=n_agents)
        pz_env.reset(seed=0)
        per_agent = [dict(zip(pz_env.possible_agents, action)) for action in actions[:, 0]]

        def run() -> None:
            for action in per_agent:
                pz_env.step(action)
                if not pz_env.agents:
                    pz_env.reset()

    elif view == "vec_env":
        vec_env = make_arrival_vec_env(n_envs, seed=0, n_agents=n_agents)
        vec_env.reset()

        def run() -> None:
            for batch in actions:
                vec_env.step(batch)

    elif view == "core":
        core = ArrivalCore(n_envs, n_agents=n_agents)
        core.reset(seeds=0)

        def run() -> None:
            for batch in actions:
                truncated = core.step(batch)[2]
                if truncated.any():
                    core.reset(np.flatnonzero(truncated))

    else:
        raise ValueError(
            f"view {view!r} with {n_envs} envs: expected gym or pettingzoo (1 env), vec_env or core"
        )
    run()
    return run


# -- training on the arrival task -----------------------------------------------------------------------


def arrival_model(
    policy: str, n_envs: int, batch_size: int, watch: Stopwatch, seed: int = 0
) -> RecurrentMADDPG:
    """A model at the paper's settings (one update per episode of every env) whose buffer holds one
    rollout, so the next ``learn`` step updates; its env steps and updates timed by ``watch``."""
    train_freq = PAPER_HYPERPARAMS["train_freq"]
    model = RecurrentMADDPG(
        policy,
        make_arrival_vec_env(n_envs, seed=seed),
        batch_size=batch_size,
        learning_starts=train_freq * n_envs,
        gradient_steps=n_envs,
        seed=seed,
        device="cpu",
    )
    model.learn(train_freq * n_envs)
    model.train = watch.wrap("update", model.train)  # type: ignore[method-assign]
    model.env.step = watch.wrap("env", model.env.step)  # type: ignore[method-assign, union-attr]
    return model


def training_window(model: RecurrentMADDPG, steps: int, watch: Stopwatch | None = None) -> Record:
    """``learn`` for ``steps`` more env steps: steps per second and, with ``watch``, the seconds in env steps,
    updates and the rest."""
    start_steps, start = model.num_timesteps, time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - start
    record = {"steps": model.num_timesteps - start_steps, "seconds": elapsed}
    record["steps_per_s"] = record["steps"] / elapsed
    return record | (watch.split(elapsed, ("env", "update")) if watch else {})


def time_shares(records: list[Record]) -> dict[str, float]:
    """Medians over windows of the steps per second and of each part's share of the window's time."""
    summary = {key: median_of(records, key) for key in ("steps_per_s", "seconds")}
    for part in ("env", "update", "other"):
        summary[f"{part}_fraction"] = float(np.median([r[f"{part}_s"] / r["seconds"] for r in records]))
    return summary


def acting_window(policy: str | None, n_envs: int, vector_steps: int) -> Record:
    """Env steps per second of ``vector_steps`` steps of every env acting without updates (``policy`` None:
    the batched env alone with random actions)."""
    env = make_arrival_vec_env(n_envs, seed=0)
    if policy is None:
        env.reset()
        start = time.perf_counter()
        for _ in range(vector_steps):
            env.step(np.stack([env.action_space.sample() for _ in range(n_envs)]))
        return {"steps_per_s": vector_steps * n_envs / (time.perf_counter() - start)}
    model = RecurrentMADDPG(
        policy,
        env,
        learning_starts=10**12,
        buffer_size=n_envs * (EPISODE_STEPS + vector_steps),
        seed=0,
        device="cpu",
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # learn() says that it makes no updates
        model.learn(EPISODE_STEPS * n_envs)  # past the first episode's start-up
        return training_window(model, vector_steps * n_envs)


# -- torch threads --------------------------------------------------------------------------------------


@contextmanager
def cpu_burners(n: int) -> Iterator[list[int]]:
    """``n`` busy-looping processes for the block's duration (a machine whose cores are taken); their pids."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        time.sleep(1.0 if n else 0.0)  # let them reach the scheduler before timing starts
        yield [proc.pid for proc in procs]
    finally:
        for proc in procs:
            proc.kill()
            proc.wait()


def thread_window(model: RecurrentMADDPG, threads: int, steps: int) -> Record:
    """A :func:`training_window` with torch on ``threads`` threads (``torch_threads`` applies as ``learn``
    starts, so one model serves every count)."""
    model.torch_threads = threads
    return training_window(model, steps)


# -- mpe2 simple_spread: ours, AgileRL's MADDPG, the raw env ------------------------------------------------

AGILERL_PYTHON = Path(os.environ.get("AGILERL_PYTHON", "/tmp/agvenv/bin/python"))
SKIPPED = "skipped: AgileRL not installed"


def agilerl_missing() -> str | None:
    """Why AgileRL cannot run, or None: it needs its own interpreter with agilerl importable."""
    if not AGILERL_PYTHON.exists():
        return f"{SKIPPED} ({AGILERL_PYTHON} not found; set AGILERL_PYTHON)"
    check = subprocess.run(
        [str(AGILERL_PYTHON), "-c", "import agilerl.algorithms"], capture_output=True, text=True
    )
    return None if check.returncode == 0 else f"{SKIPPED} ({check.stderr.strip().splitlines()[-1]})"


def run_agilerl(steps: int, seed: int, n_envs: int = 1, warmup: int = 0, **flags: Any) -> Record:
    """:func:`benchmarks.speed.agilerl_maddpg.train` in AgileRL's interpreter; its JSON record."""
    command = [str(AGILERL_PYTHON), "-m", "benchmarks.speed.agilerl_maddpg", "--steps", str(steps)]
    command += ["--seed", str(seed), "--n-envs", str(n_envs), "--warmup", str(warmup)]
    # the paper's rates for both learners; AgileRL's interpreter cannot import this package
    flags |= {key: PAPER_HYPERPARAMS[key] for key in ("learning_rate", "gamma", "tau")}
    for flag, value in flags.items():
        if value is True:
            command.append(f"--{flag.replace('_', '-')}")
        elif value not in (None, False):
            command += [f"--{flag.replace('_', '-')}", str(value)]
    out = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"AgileRL run failed ({' '.join(command)}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def ours_model(
    n_envs: int, seed: int, learning_starts: int, subprocess_envs: bool = False
) -> RecurrentMADDPG:
    """RecurrentMADDPG at AgileRL's settings: sequences of one step make ``batch_size`` count transitions;
    with ``n_envs`` envs ``train_freq`` counts vector steps as AgileRL's ``learn_step // num_envs``."""
    from mpe2 import simple_spread_v4
    from stable_baselines3.common.vec_env import SubprocVecEnv

    return RecurrentMADDPG(
        "MlpPolicy",
        simple_spread_v4.parallel_env,
        env_kwargs=SPREAD_ENV,
        n_envs=n_envs,
        vec_env_cls=SubprocVecEnv if subprocess_envs else None,
        batch_size=SPREAD_BATCH,
        sequence_length=1,
        buffer_size=SPREAD_BUFFER,
        learning_starts=learning_starts,
        policy_kwargs={"net_arch": [64], "lstm_hidden_size": 64},
        stats_window_size=RETURN_WINDOW,
        train_freq=max(TRAIN_FREQ // n_envs, 1),
        seed=seed,
        device="cpu",
    )


def run_ours(
    steps: int,
    seed: int,
    n_envs: int = 1,
    warmup: int = 0,
    acting_only: bool = False,
    subprocess_envs: bool = False,
) -> tuple[Record, Actor]:
    """``warmup`` untimed then ``steps`` timed env steps of ``learn``; the record and a ``predict`` actor."""
    model = ours_model(n_envs, seed, 10**12 if acting_only else SPREAD_STARTS, subprocess_envs)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # acting only, learn() warns that it makes no updates
        if warmup:
            model.learn(warmup)
        start = time.perf_counter()
        model.learn(steps, reset_num_timesteps=not warmup)
        elapsed = time.perf_counter() - start
    model.env.close()
    record = {
        "steps": steps,
        "seconds": elapsed,
        "steps_per_s": steps / elapsed,
        # the Monitor's episode reward: the agents' mean (ParallelEnvToGym's reward) summed over the episode
        "train_return": float(np.mean([info["r"] for info in model.ep_info_buffer])),
    }
    return record, lambda obs: model.predict(obs)[0]


def raw_env_speed(steps: int, n_envs: int = 1, seed: int = 0) -> Record:
    """The env alone: ``n_envs`` PettingZoo envs stepped in turn with random actions, reset when they end."""
    from mpe2 import simple_spread_v4

    envs = [simple_spread_v4.parallel_env(**SPREAD_ENV) for _ in range(n_envs)]
    for k, env in enumerate(envs):
        env.reset(seed=seed + k)
    spaces = {agent: envs[0].action_space(agent) for agent in envs[0].possible_agents}
    for k, space in enumerate(spaces.values()):
        space.seed(seed + k)
    start = time.perf_counter()
    for _ in range(steps // n_envs):
        for env in envs:
            if not env.agents:
                env.reset()
            env.step({agent: spaces[agent].sample() for agent in env.agents})
    elapsed = time.perf_counter() - start
    done = steps // n_envs * n_envs
    return {"steps": done, "seconds": elapsed, "steps_per_s": done / elapsed}


def spread_window(runner: str, n_envs: int, mode: str, steps: int, warmup: int, seed: int) -> Record:
    """One timed window of ``runner`` (``raw_env``, ``ours``, ``ours_subproc``, ``agilerl``) acting only or
    with updates; AgileRL's process gets as many torch threads as this one has."""
    acting, threads = mode == "acting", th.get_num_threads()
    warmup = min(warmup, 200) if acting else warmup  # acting only needs no stored steps to learn from
    if runner == "raw_env":
        record = raw_env_speed(steps, n_envs, seed)
    elif runner == "agilerl":
        record = run_agilerl(steps, seed, n_envs, warmup, acting_only=acting, threads=threads)
    else:
        record = run_ours(steps, seed, n_envs, warmup, acting, subprocess_envs=runner == "ours_subproc")[0]
    return record | {"torch_threads": threads}


def summarise_spread(runs: Runs, n_envs_list: list[int], modes: tuple[str, ...], with_agilerl: bool) -> dict:
    """Medians of every runner's windows (``runner/n_envs/mode``), and per (envs, mode) the medians of
    per-round ratios of our faster runner to the raw env and to AgileRL.

    With both modes measured, the updates' entry also says what an update costs per env step (that
    runner's windows with updates less its windows acting only, round by round) and the *ceiling*: the
    speed of a loop that costs nothing but the raw env's step and that update, as a fraction of the raw env
    and over AgileRL. It says which targets no cut of the loop's own overhead can reach.
    """
    summary: dict[str, Any] = {
        key: {"steps_per_s": median_of(records, "steps_per_s")} for key, records in runs.items()
    }
    for n_envs in n_envs_list:
        raw = f"raw_env/{n_envs}/random"
        for mode in modes:
            candidates = [r for r in ("ours", "ours_subproc") if f"{r}/{n_envs}/{mode}" in runs]
            best = max(candidates, key=lambda r: summary[f"{r}/{n_envs}/{mode}"]["steps_per_s"])
            ours, theirs = f"{best}/{n_envs}/{mode}", f"agilerl/{n_envs}/{mode}"
            entry = {"ours": best, "fraction_of_raw_env": ratio(runs, ours, raw, "steps_per_s")}
            if with_agilerl:
                entry["over_agilerl"] = ratio(runs, ours, theirs, "steps_per_s")
                entry["agilerl_fraction_of_raw_env"] = ratio(runs, theirs, raw, "steps_per_s")
            if mode == "updates" and "acting" in modes:
                acting = f"{best}/{n_envs}/acting"
                update_s = [
                    1 / u["steps_per_s"] - 1 / a["steps_per_s"] for u, a in zip(runs[ours], runs[acting])
                ]
                free = [1 / (1 / w["steps_per_s"] + u) for w, u in zip(runs[raw], update_s)]
                ceiling = {"ceiling": [{"steps_per_s": rate} for rate in free]}
                entry["update_us_per_step"] = 1e6 * float(np.median(update_s))
                entry["ceiling_fraction_of_raw_env"] = ratio(ceiling | runs, "ceiling", raw, "steps_per_s")
                if with_agilerl:
                    entry["ceiling_over_agilerl"] = ratio(ceiling | runs, "ceiling", theirs, "steps_per_s")
            summary[f"{n_envs}/{mode}"] = entry
    return summary


def run_returns(
    directory: Path, runners: list[str], seeds: list[int], steps: int, eval_episodes: int
) -> None:
    """``steps`` training steps of each runner (``ours``, ``agilerl``) per seed: the mean per-agent return of
    the last training episodes and of ``eval_episodes`` evaluation episodes on fixed seeds, written to
    ``directory/<runner>_seed<seed>.json`` as each run ends; runs whose file is there are skipped, so a long
    run resumes where it stopped."""
    directory.mkdir(parents=True, exist_ok=True)
    for seed in seeds:
        for runner in runners:
            path = directory / f"{runner}_seed{seed}.json"
            if path.exists():
                continue
            start = time.time()
            if runner == "agilerl":
                record = run_agilerl(steps, seed, eval_episodes=eval_episodes)
            else:
                record, act = run_ours(steps, seed)
                record["eval_return"] = evaluate(act, eval_episodes)
            record |= {"runner": runner, "seed": seed, "wall_s": time.time() - start}
            write_report(path, record | {"load_average_1min": load_average()})
            print(
                f"{runner} seed {seed}: train {record['train_return']:.2f}, eval {record['eval_return']:.2f}"
            )


def collect_returns(directory: Path) -> dict[str, Any]:
    """The finished ``<runner>_seed<seed>.json`` runs in ``directory``, and per runner their medians over
    seeds."""
    runs: dict[str, list[Record]] = defaultdict(list)
    for path in sorted(directory.glob("*_seed*.json")):
        record = json.loads(path.read_text())
        runs[record["runner"]].append(record)
    summary = {
        runner: {
            "seeds": [r["seed"] for r in records],
            **{key: median_of(records, key) for key in ("train_return", "eval_return")},
        }
        for runner, records in runs.items()
    }
    steps = sorted({r["steps"] for records in runs.values() for r in records})
    return {"steps": steps, "runs": dict(runs), "summary": summary}


# -- GPU: save on the GPU, load on the CPU --------------------------------------------------------------


def greedy_rollout(model: Any, steps: int = 30, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Greedy actions along a seeded arrival trajectory (2 envs of 10-step episodes, state carried, resets
    flagged) and the actors' final state, its parts stacked."""
    venv = make_arrival_vec_env(2, seed=seed, max_steps=10)
    obs, state, starts, actions = venv.reset(), None, np.ones(2, dtype=bool), []
    for _ in range(steps):
        action, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        actions.append(action)
        obs, _, starts, _ = venv.step(action)
    return np.stack(actions), np.stack(state)


def train_and_reload(rnn_type: str, device: str, settings: dict[str, Any], directory: Path) -> Record:
    """Train on ``device`` with ``settings`` (``n_envs``, ``total_timesteps`` and model arguments), save, load
    on the CPU and compare greedy rollouts; what happened, as JSON-ready values."""
    settings = dict(settings)
    n_envs, total = settings.pop("n_envs"), settings.pop("total_timesteps")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        model = RecurrentMADDPG(
            "LstmPolicy",
            make_arrival_vec_env(n_envs, seed=0),
            policy_kwargs={"rnn_type": rnn_type},
            device=device,
            seed=0,
            **settings,
        )
        start = time.perf_counter()
        model.learn(total)
        wall = time.perf_counter() - start
        path = directory / f"{rnn_type}.zip"
        model.save(path)
        loaded = RecurrentMADDPG.load(path, device="cpu")
        actions, state = greedy_rollout(model)
        loaded_actions, loaded_state = greedy_rollout(loaded)
    returns = [info["r"] for info in model.ep_info_buffer]
    return {
        "device": str(model.device),
        "loaded_device": str(loaded.device),
        "wall_s": wall,
        "steps": model.num_timesteps,
        "updates": model._n_updates,
        "last_returns_mean": float(np.mean(returns)) if returns else None,
        "episodes": len(returns),
        "same_greedy_actions_after_cpu_load": bool(np.array_equal(actions, loaded_actions)),
        "greedy_actions_compared": int(actions.size),
        "max_state_difference_after_cpu_load": float(np.abs(state - loaded_state).max()),
        "warnings": sorted({f"{w.category.__name__}: {w.message}" for w in caught}),
    }
