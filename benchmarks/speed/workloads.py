"""What the speed commands time: each function builds one workload and runs or times it once; the commands'
settings size them and :func:`benchmarks.speed.harness.rounds` repeats them. Hyperparameters are the
package's defaults (the paper's, :data:`~sb3_rmaddpg.rmaddpg.paper.PAPER_HYPERPARAMS`) and the arrival env's
defaults, unless a command's settings say otherwise.
"""

import inspect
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

from benchmarks.harness.evaluation import mean_and_error, over_seeds, versus
from benchmarks.harness.runner import provenance
from benchmarks.speed.agilerl_maddpg import (
    MODES,
    RETURN_WINDOW,
    SPREAD_BATCH,
    SPREAD_BUFFER,
    SPREAD_ENV,
    SPREAD_STARTS,
    TRAIN_FREQ,
    evaluate_modes,
    jsonable,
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
from benchmarks.speed.peer_episodes import Actor, Policy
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
#: The rates both learners take at the shared settings: the paper's (RecurrentMADDPG's defaults).
RATES = ("learning_rate", "gamma", "tau")
#: The env id our zoo reads its hyperparameters for: it has no entry of its own, so the file's ``default``.
SPREAD_ZOO_ENV = "mpe2.simple_spread_v4"


def agilerl_missing() -> str | None:
    """Why AgileRL cannot run, or None: it needs its own interpreter with agilerl importable."""
    if not AGILERL_PYTHON.exists():
        return f"{SKIPPED} ({AGILERL_PYTHON} not found; set AGILERL_PYTHON)"
    check = subprocess.run(
        [str(AGILERL_PYTHON), "-c", "import agilerl.algorithms"], capture_output=True, text=True
    )
    return None if check.returncode == 0 else f"{SKIPPED} ({check.stderr.strip().splitlines()[-1]})"


def run_agilerl(
    steps: int,
    seed: int,
    n_envs: int | None = 1,
    warmup: int = 0,
    settings: str = "shared",
    **flags: Any,
) -> Record:
    """:func:`benchmarks.speed.agilerl_maddpg.train` in AgileRL's interpreter at ``settings`` (``shared``:
    with our rates, ``n_envs`` envs; ``own``: AgileRL's defaults, ``n_envs`` None for theirs); its JSON
    record."""
    command = [str(AGILERL_PYTHON), "-m", "benchmarks.speed.agilerl_maddpg", "--steps", str(steps)]
    command += ["--seed", str(seed), "--warmup", str(warmup), "--settings", settings]
    if n_envs is not None:
        command += ["--n-envs", str(n_envs)]
    if settings == "shared":  # the paper's rates for both learners; AgileRL's interpreter cannot import them
        flags |= {key: PAPER_HYPERPARAMS[key] for key in RATES}
    for flag, value in flags.items():
        if value is True:
            command.append(f"--{flag.replace('_', '-')}")
        elif value not in (None, False):
            command += [f"--{flag.replace('_', '-')}", str(value)]
    out = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"AgileRL run failed ({' '.join(command)}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def ours_hyperparams(settings: str, n_envs: int = 1) -> dict[str, Any]:
    """RecurrentMADDPG's arguments (``policy`` and ``n_envs`` among them) at ``settings``.

    ``own``: our zoo's entry for simple_spread (``sb3_rmaddpg/zoo/hyperparams/rmaddpg.yml``, the field
    study's settings: what ``python -m sb3_rmaddpg.zoo.train --env mpe2.simple_spread_v4`` trains with) less
    its budget; the rest are the package's defaults. ``shared``: AgileRL's shared settings
    (:func:`benchmarks.speed.agilerl_maddpg.agilerl_settings`): sequences of one step make ``batch_size``
    count transitions, and with ``n_envs`` envs ``train_freq`` counts vector steps as AgileRL's
    ``learn_step // num_envs``.

    :raises ValueError: for settings other than ``own`` and ``shared``
    """
    if settings == "own":
        from sb3_rmaddpg.zoo.utils import RUN_KEYS, read_hyperparams

        entry, _ = read_hyperparams("rmaddpg", SPREAD_ZOO_ENV)
        return {key: value for key, value in entry.items() if key not in RUN_KEYS - {"n_envs"}}
    if settings == "shared":
        return {
            "policy": "MlpPolicy",
            "n_envs": n_envs,
            "batch_size": SPREAD_BATCH,
            "sequence_length": 1,
            "buffer_size": SPREAD_BUFFER,
            "learning_starts": SPREAD_STARTS,
            "policy_kwargs": {"net_arch": [64], "lstm_hidden_size": 64},
            "stats_window_size": RETURN_WINDOW,
            "train_freq": max(TRAIN_FREQ // n_envs, 1),
            **{key: PAPER_HYPERPARAMS[key] for key in RATES},
        }
    raise ValueError(f"settings {settings!r}: expected 'own' or 'shared'")


def build_ours(hyperparams: dict[str, Any], seed: int, subprocess_envs: bool = False) -> RecurrentMADDPG:
    """RecurrentMADDPG on simple_spread (``SPREAD_ENV``, both sides' env) at ``hyperparams``
    (:func:`ours_hyperparams`)."""
    from mpe2 import simple_spread_v4
    from stable_baselines3.common.vec_env import SubprocVecEnv

    kwargs = dict(hyperparams)
    return RecurrentMADDPG(
        kwargs.pop("policy"),
        simple_spread_v4.parallel_env,
        env_kwargs=SPREAD_ENV,
        vec_env_cls=SubprocVecEnv if subprocess_envs else None,
        seed=seed,
        device="cpu",
        **kwargs,
    )


def ours_model(
    n_envs: int, seed: int, learning_starts: int, subprocess_envs: bool = False
) -> RecurrentMADDPG:
    """RecurrentMADDPG at the shared settings (AgileRL's, the speed comparison's), training from
    ``learning_starts`` steps."""
    hyperparams = ours_hyperparams("shared", n_envs) | {"learning_starts": learning_starts}
    return build_ours(hyperparams, seed, subprocess_envs)


def ours_hyperparameters(hyperparams: dict[str, Any], model: RecurrentMADDPG, seed: int) -> dict[str, Any]:
    """Every value a run used: RecurrentMADDPG's constructor defaults with ``hyperparams`` over them, and the
    policy's arguments as built (its networks' defaults are not the algorithm's arguments) with its
    parameter counts."""
    skip = {"self", "env", "_init_setup_model", "tensorboard_log", "verbose", "vec_env_cls"}
    defaults = {
        name: p.default
        for name, p in inspect.signature(RecurrentMADDPG.__init__).parameters.items()
        if name not in skip and p.default is not inspect.Parameter.empty
    }
    given = defaults | hyperparams | {"env_kwargs": SPREAD_ENV, "device": "cpu", "seed": seed}
    policy = model.policy
    built = policy._get_constructor_parameters()
    built = {k: v for k, v in built.items() if k not in ("observation_space", "action_space", "lr_schedule")}
    return {
        "recurrent_maddpg": jsonable(given),
        "policy_arguments": jsonable(built),
        "actor_parameters": sum(p.numel() for p in policy.actors.parameters()),
        "critic_parameters": sum(p.numel() for p in policy.critic.parameters()),
    }


def ours_policy_of(model: RecurrentMADDPG) -> Callable[[bool], Policy]:
    """The model's policies for :func:`~benchmarks.speed.agilerl_maddpg.evaluate_modes`: ``predict`` with
    ``deterministic=greedy`` (greedy: each agent's argmax; sampled: a draw of its categorical distribution,
    the Gumbel-max sample that ``predict`` takes by default), a fresh recurrent state each episode."""

    def of(greedy: bool) -> Policy:
        def policy() -> Actor:
            state: tuple[np.ndarray, ...] | None = None
            start = True

            def act(obs: dict[str, np.ndarray]) -> dict[str, Any]:
                nonlocal state, start
                actions, state = model.predict(
                    obs, state=state, episode_start=np.array([start]), deterministic=greedy
                )
                start = False
                return actions

            return act

        return policy

    return of


def train_ours(settings: str, steps: int, seed: int) -> tuple[Record, RecurrentMADDPG]:
    """``steps`` env steps of ``learn`` at ``settings`` (:func:`ours_hyperparams`); the record (with every
    hyperparameter) and the model."""
    hyperparams = ours_hyperparams(settings)
    model = build_ours(hyperparams, seed)
    start = time.perf_counter()
    model.learn(steps)
    elapsed = time.perf_counter() - start
    model.env.close()
    returns = [info["r"] for info in model.ep_info_buffer]
    record = {
        "steps": model.num_timesteps,
        "seconds": elapsed,
        "steps_per_s": model.num_timesteps / elapsed,
        # the Monitor's episode reward: the agents' mean (ParallelEnvToGym's reward) summed over the episode
        "train_return": float(np.mean(returns)) if returns else float("nan"),
        "hyperparameters": ours_hyperparameters(hyperparams, model, seed),
    }
    return record, model


def run_ours(
    steps: int,
    seed: int,
    n_envs: int = 1,
    warmup: int = 0,
    acting_only: bool = False,
    subprocess_envs: bool = False,
) -> tuple[Record, RecurrentMADDPG]:
    """``warmup`` untimed then ``steps`` timed env steps of ``learn`` at the shared settings; the record and
    the model."""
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
    return record, model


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
        record.pop("hyperparameters", None)  # the shared settings, the same in every window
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


#: The spread comparison's axes: the two sides, and the settings each trains at (:func:`ours_hyperparams`,
#: :func:`benchmarks.speed.agilerl_maddpg.agilerl_settings`).
RUNNERS, SETTINGS_NAMES = ("ours", "agilerl"), ("own", "shared")
#: The hyperparameters the comparison's table names, per side (each run's file has them all).
TABLE_KEYS = {
    "ours": (
        "policy", "n_envs", "batch_size", "sequence_length", "learning_starts", "train_freq",
        "gradient_steps", "learning_rate", "tau", "gamma", "buffer_size", "policy_kwargs",
    ),
    "agilerl": (
        "n_envs", "batch_size", "learn_step", "lr_actor", "lr_critic", "tau", "gamma", "O_U_noise",
        "expl_noise", "buffer_size", "learning_delay", "net_config",
    ),
}  # fmt: skip


def comparison_path(directory: Path, runner: str, settings: str, seed: int) -> Path:
    """Where one like-for-like run goes (the old comparison's were ``<runner>_seed<seed>.json``)."""
    return directory / f"{runner}_{settings}_seed{seed}.json"


def run_returns(
    directory: Path,
    runners: list[str],
    settings: list[str],
    seeds: list[int],
    steps: int,
    eval_episodes: int,
) -> None:
    """``steps`` training steps of each runner (``ours``, ``agilerl``) at each of ``settings`` (``own``,
    ``shared``) per seed, then its greedy and sampled team returns on the same ``eval_episodes`` fixed
    episodes (:func:`~benchmarks.speed.agilerl_maddpg.evaluate_modes`), written with every hyperparameter
    to :func:`comparison_path` as each run ends; runs whose file is there are skipped, so a long run resumes
    where it stopped. Seed by seed, so that every cell has a seed early.

    :raises ValueError: for a runner or settings not of the comparison, before anything runs
    """
    for kind, given, known in (("runners", runners, RUNNERS), ("settings", settings, SETTINGS_NAMES)):
        if unknown := sorted(set(given) - set(known)):
            raise ValueError(f"{kind} {unknown}: expected some of {list(known)}")
    directory.mkdir(parents=True, exist_ok=True)
    # the commit each run trained on (with the diff's hash from a checkout with changes), as the studies'
    code = provenance(allow_dirty=True, outputs=[directory])
    for seed in seeds:
        for name in settings:
            for runner in runners:
                path = comparison_path(directory, runner, name, seed)
                if path.exists():
                    continue
                start = time.time()
                if runner == "agilerl":
                    record = run_agilerl(steps, seed, None, settings=name, eval_episodes=eval_episodes)
                else:
                    record, model = train_ours(name, steps, seed)
                    record |= evaluate_modes(ours_policy_of(model), eval_episodes, seed)
                record |= {"runner": runner, "settings": name, "seed": seed, "wall_s": time.time() - start}
                record |= code | {"steps_requested": steps}
                write_report(path, record | {"load_average_1min": load_average()})
                print(
                    f"{runner} {name} seed {seed}: train {record['train_return']:.2f}, greedy "
                    f"{record['greedy_return']:.2f}, sampled {record['sampled_return']:.2f} "
                    f"({record['wall_s']:.0f} s)",
                    flush=True,
                )


def seed_statistics(values: list[float]) -> dict[str, float]:
    """Mean, its standard error (0 for one seed), and median of per-seed values."""
    mean, error = mean_and_error(np.asarray(values))
    return {"mean": mean, "se": error, "median": float(np.median(values))}


def collect_comparison(directory: Path, references: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """The like-for-like runs in ``directory`` (files with ``settings``; the old comparison's are left to
    :func:`collect_returns`): per settings, eval mode and runner the per-seed mean returns and their mean ±
    standard error and median over seeds, with ours - AgileRL (± the standard error of the difference of
    independent seeds); per runner and settings the steps, the hours a run took and the hyperparameters.

    ``references`` (team -> its returns on the fixed episodes, in episode order: the MPE study's scripted,
    random and action-0 teams) gives their mean ± standard error on the runs' episodes, and per runner and
    settings the seeds whose greedy policy scores exactly a reference team's return on every episode (a
    policy that has collapsed to that team, e.g. one that never moves), which a mean over seeds hides."""
    runs: dict[tuple[str, str], list[Record]] = defaultdict(list)
    for path in sorted(directory.glob("*_seed*.json")):
        record = json.loads(path.read_text())
        if "settings" in record:
            runs[record["runner"], record["settings"]].append(record)
    cells: dict[str, Any] = {}
    for name in SETTINGS_NAMES:
        for mode in MODES:
            cell: dict[str, Any] = {}
            for runner in RUNNERS:
                records = sorted(runs.get((runner, name), []), key=lambda r: r["seed"])
                if records:
                    values = [r[f"{mode}_return"] for r in records]
                    cell[runner] = {
                        "seeds": [r["seed"] for r in records],
                        "per_seed": values,
                        **seed_statistics(values),
                    }
            if "ours" in cell and "agilerl" in cell:
                difference, error = versus(
                    np.asarray(cell["ours"]["per_seed"]), np.asarray(cell["agilerl"]["per_seed"])
                )
                seeds = min(len(cell["ours"]["seeds"]), len(cell["agilerl"]["seeds"]))
                cell["ours_minus_agilerl"] = {"mean": difference, "se": error, "seeds": seeds}
            if cell:
                cells[f"{name}/{mode}"] = cell
    sides = {
        f"{runner}/{name}": {
            "seeds": [r["seed"] for r in records],
            "steps": sorted({r["steps"] for r in records}),
            "eval_episodes": sorted({r["eval_episodes"] for r in records}),
            "train_return": seed_statistics([r["train_return"] for r in records]),
            "wall_h": float(np.mean([r["wall_s"] for r in records])) / 3600,
            "hyperparameters": records[0]["hyperparameters"],
            "at_reference": {
                team: seeds
                for team, returns in (references or {}).items()
                if (seeds := [r["seed"] for r in records if plays_exactly(r.get("greedy_returns"), returns)])
            },
        }
        for (runner, name), records in sorted(runs.items())
    }
    episodes = {len(r.get("greedy_returns", ())) for records in runs.values() for r in records}
    teams = {
        team: dict(zip(("mean", "se"), mean_and_error(returns[: max(episodes)]), strict=True))
        for team, returns in (references or {}).items()
        if len(episodes) == 1 and min(episodes) > 0
    }
    return {"cells": cells, "sides": sides, "references": teams}


def plays_exactly(returns: list[float] | None, reference: np.ndarray) -> bool:
    """Whether a run's per-episode greedy returns are ``reference``'s on the same episodes (to the float32
    precision the references are cached in)."""
    if not returns:
        return False
    returns = np.asarray(returns, dtype=float)
    matched = reference[: len(returns)]
    return len(matched) == len(returns) and np.allclose(returns, matched, rtol=0, atol=1e-4)


def comparison_table(comparison: dict[str, Any]) -> str:
    """The comparison as markdown: the returns' table (mean ± s.e. over seeds, median) per settings and eval
    mode, and what each side trained with."""

    def cell(entry: dict[str, Any] | None) -> str:
        if entry is None:
            return "-"
        seeds = len(entry["seeds"])
        median = f" (median {entry['median']:.1f})" if seeds > 1 else ""
        return f"{over_seeds(entry['mean'], entry['se'], seeds)}{median}"

    lines = [
        "| settings | evaluation | ours | AgileRL | ours - AgileRL |",
        "|---|---|---|---|---|",
    ]
    for key, entry in comparison["cells"].items():
        name, mode = key.split("/")
        difference = entry.get("ours_minus_agilerl")
        gap = "-" if difference is None else f"{difference['mean']:+.1f}"
        if difference is not None:
            gap += f" ± {difference['se']:.1f}" if difference["seeds"] > 1 else " (one seed)"
        lines.append(
            f"| {name} | {mode} | {cell(entry.get('ours'))} | {cell(entry.get('agilerl'))} | {gap} |"
        )
    if teams := comparison.get("references"):
        listed = ", ".join(f"{team} {entry['mean']:.1f} ± {entry['se']:.1f}" for team, entry in teams.items())
        lines += ["", f"Reference teams on the same episodes (± over episodes): {listed}."]
    lines += [
        "",
        "| side | settings | seeds | steps | minutes a run | seeds at a reference team | hyperparameters |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, side in comparison["sides"].items():
        runner, name = key.split("/")
        given = side["hyperparameters"]
        values = given | given.get("recurrent_maddpg", {}) | given.get("maddpg", {})
        shown = ", ".join(f"{k}={json.dumps(values[k])}" for k in TABLE_KEYS[runner] if k in values)
        steps = ", ".join(f"{s:,}" for s in side["steps"])
        collapsed = "; ".join(
            f"{', '.join(map(str, seeds))} ({team})" for team, seeds in side.get("at_reference", {}).items()
        )
        lines.append(
            f"| {runner} | {name} | {len(side['seeds'])} | {steps} | {60 * side['wall_h']:.1f} | "
            f"{collapsed or 'none'} | {shown} |"
        )
    return "\n".join(lines) + "\n"


def collect_returns(directory: Path) -> dict[str, Any]:
    """The OLD comparison's runs in ``directory`` (``<runner>_seed<seed>.json``, before the like-for-like
    one: ours sampled against AgileRL in its evaluation mode, 20 episodes, one set of settings), and per
    runner their medians over seeds; the like-for-like runs are :func:`collect_comparison`'s."""
    runs: dict[str, list[Record]] = defaultdict(list)
    for path in sorted(directory.glob("*_seed*.json")):
        record = json.loads(path.read_text())
        if "settings" not in record:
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
