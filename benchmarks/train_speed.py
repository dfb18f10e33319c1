"""
Training speed of RecurrentMADDPG in env steps per second, and a side-by-side run against AgileRL's MADDPG.

1. **Arrival task at the paper's settings** (lr 0.01, batch 256 episodes, one update per 100 env steps,
   gamma 0.95, tau 0.01), ``MlpPolicy`` and ``LstmPolicy``, 1 and 16 batched envs. With 16 envs
   ``gradient_steps=16`` keeps one update per 100 env steps. Each model first fills its buffer with one
   rollout (no update), then windows of ``learn()`` that include updates are timed, round-robin over the
   configurations so that load drifts hit them all alike.
2. **mpe2 simple_spread_v4** (``SPREAD_ENV``: 3 agents, 25 steps, v4's defaults, discrete actions, 64-64
   nets, batch 1024 transitions, one update per 100 env steps, lr 0.01 for actors and critics, buffer 1e6,
   updates from 1024 stored steps): ours against AgileRL's MADDPG, stepped as the inner loop of
   ``agilerl.training.train_multi_agent_off_policy``
   (their own trainer), one env each, in this process. AgileRL shares one actor and one critic among agents
   named ``<group>_<i>``, so ours runs both with independent agents and with ``share_parameters=True``.
   Reported: env steps per second over the whole run, the mean per-agent return of the last 100 training
   episodes, and an evaluation (sampled actions, as AgileRL's own ``test``) on fixed seeds, beside a random
   policy's.

3. **The full R-MADDPG update** (arrival, 2 agents, batches of 64 and 256 whole 100-step episodes), this
   tree against the commits before and after issue 11's first stage, side by side in one run:
   :mod:`benchmarks.update_speed` (also runnable alone, with 1 and 2 threads; it writes
   ``update_speed.json``/``.png``).

Every run's wall time is split into env steps, updates (replay sampling included) and the rest (acting,
storing, bookkeeping) by timing the env's ``step`` and the algorithm's update: no profiler overhead.

Run from the repository root: ``python -m benchmarks.train_speed [--quick]``. AgileRL is optional: without it
part 2 runs ours alone. See ``--help`` for the sizes.
"""

import argparse
import json
import os
import random
import statistics
import time
from collections import defaultdict
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
import torch as th
from mpe2 import simple_spread_v4

from benchmarks.env_speed import machine_info
from benchmarks.update_speed import PREVIOUS, bench_update
from sb3_rmaddpg.envs import make_arrival_vec_env
from sb3_rmaddpg.rmaddpg import RecurrentMADDPG

matplotlib.use("Agg")
import matplotlib.pyplot as plt

RESULTS = Path(__file__).parent / "results"
TRAIN_FREQ = 100
PAPER = {"learning_rate": 0.01, "gamma": 0.95, "tau": 0.01, "train_freq": TRAIN_FREQ}
ARRIVAL_ENV = {"observability": "partial", "comm_budget": 20, "max_steps": 100}
ARRIVAL_CONFIGS = [(policy, n_envs) for policy in ("MlpPolicy", "LstmPolicy") for n_envs in (1, 16)]
# mpe2 1.2's v4 defaults named explicitly: ``dynamic_rescaling`` only changes rendering, and with
# ``terminate_on_success=False`` episodes end by the time limit as v3's did, so speeds compare across both.
SPREAD_ENV = {
    "N": 3,
    "max_cycles": 25,
    "continuous_actions": False,
    "local_ratio": 0.5,
    "dynamic_rescaling": True,
    "terminate_on_success": False,
}
SPREAD_BATCH, SPREAD_BUFFER, SPREAD_STARTS, RETURN_WINDOW = 1024, 1_000_000, 1024, 100
SPREAD_RUNNERS = ("ours", "ours_shared", "agilerl")

Actor = Callable[[dict[str, np.ndarray]], dict[str, Any]]


class Stopwatch:
    """Wall time spent inside wrapped callables, to split a run into env, update and the rest."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - start

        return timed

    def record(self, steps: int, elapsed: float) -> dict[str, float]:
        """Steps per second and the split of ``elapsed`` since the last record."""
        env, update = self.seconds["env"], self.seconds["update"]
        self.seconds.clear()
        return {
            "steps": steps,
            "seconds": elapsed,
            "steps_per_s": steps / elapsed,
            "env_s": env,
            "update_s": update,
            "other_s": elapsed - env - update,
        }


def instrument(model: RecurrentMADDPG, watch: Stopwatch) -> None:
    """Time the VecEnv's ``step`` and the update (``train``) of ``model``."""
    model.train = watch.wrap("update", model.train)  # type: ignore[method-assign]
    model.env.step = watch.wrap("env", model.env.step)  # type: ignore[method-assign, union-attr]


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    th.manual_seed(seed)


def summarise(records: list[dict[str, float]]) -> dict[str, float]:
    """Medians over repeats; the split as fractions of the run's time."""
    summary = {key: statistics.median(r[key] for r in records) for key in ("steps_per_s", "seconds")}
    for part in ("env", "update", "other"):
        summary[f"{part}_fraction"] = statistics.median(r[f"{part}_s"] / r["seconds"] for r in records)
    for key in ("train_return", "eval_return"):
        if key in records[0]:
            summary[key] = statistics.median(r[key] for r in records)
    return summary


# -- 1. arrival task ------------------------------------------------------------------------------------


def arrival_model(policy: str, n_envs: int, batch_size: int, seed: int, watch: Stopwatch) -> RecurrentMADDPG:
    """A model at the paper's settings whose buffer holds one rollout, so the next ``learn`` step updates."""
    model = RecurrentMADDPG(
        policy,
        make_arrival_vec_env(n_envs, seed=seed, **ARRIVAL_ENV),
        batch_size=batch_size,
        learning_starts=TRAIN_FREQ * n_envs,
        gradient_steps=n_envs,
        seed=seed,
        device="cpu",
        **PAPER,
    )
    model.learn(TRAIN_FREQ * n_envs)
    instrument(model, watch)
    return model


def bench_arrival(batch_size: int, updates: int, repeats: int, seed: int) -> list[dict[str, Any]]:
    """Time ``repeats`` windows of ``updates`` updates (``100 * updates`` env steps) per configuration."""
    watch = Stopwatch()
    models = {config: arrival_model(*config, batch_size, seed, watch) for config in ARRIVAL_CONFIGS}
    windows: dict[tuple[str, int], list[dict[str, float]]] = defaultdict(list)
    for repeat in range(repeats):
        for config, model in models.items():
            start_steps, start = model.num_timesteps, time.perf_counter()
            model.learn(TRAIN_FREQ * updates, reset_num_timesteps=False)
            windows[config].append(
                watch.record(model.num_timesteps - start_steps, time.perf_counter() - start)
            )
            rate = windows[config][-1]["steps_per_s"]
            print(f"arrival {config[0]:10s} n_envs={config[1]:2d} repeat {repeat}: {rate:8.1f} steps/s")
    return [
        {
            "policy": policy,
            "n_envs": n_envs,
            "windows": windows[(policy, n_envs)],
            **summarise(windows[(policy, n_envs)]),
        }
        for policy, n_envs in ARRIVAL_CONFIGS
    ]


# -- 2. simple_spread against AgileRL -------------------------------------------------------------------


def evaluate(act: Actor, episodes: int, seed: int) -> float:
    """Mean over episodes of the agents' mean return, on envs seeded ``seed, seed + 1, ...``."""
    env = simple_spread_v4.parallel_env(**SPREAD_ENV)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        total = 0.0
        while env.agents:
            obs, rewards, _, _, _ = env.step(act(obs))
            total += float(np.mean(list(rewards.values())))
        returns.append(total)
    env.close()
    return float(np.mean(returns))


def random_actor(seed: int) -> Actor:
    space = simple_spread_v4.parallel_env(**SPREAD_ENV).action_space("agent_0")
    space.seed(seed)
    return lambda obs: {agent: space.sample() for agent in obs}


def train_ours(steps: int, seed: int, share_parameters: bool) -> tuple[dict[str, float], Actor]:
    """RecurrentMADDPG at AgileRL's settings: sequences of one step make ``batch_size`` count transitions."""
    watch = Stopwatch()
    model = RecurrentMADDPG(
        "MlpPolicy",
        simple_spread_v4.parallel_env,
        env_kwargs=SPREAD_ENV,
        batch_size=SPREAD_BATCH,
        sequence_length=1,
        buffer_size=SPREAD_BUFFER,
        learning_starts=SPREAD_STARTS,
        policy_kwargs={"net_arch": [64], "lstm_hidden_size": 64, "share_parameters": share_parameters},
        stats_window_size=RETURN_WINDOW,
        seed=seed,
        device="cpu",
        **PAPER,
    )
    instrument(model, watch)
    start = time.perf_counter()
    model.learn(steps)
    record = watch.record(model.num_timesteps, time.perf_counter() - start)
    # The Monitor's episode reward: the agents' mean (ParallelEnvToGym's reward) summed over the episode.
    record["train_return"] = float(np.mean([info["r"] for info in model.ep_info_buffer]))
    return record, lambda obs: model.predict(obs)[0]


def train_agilerl(steps: int, seed: int) -> tuple[dict[str, float], Actor]:
    """AgileRL's MADDPG, stepped as the inner loop of their ``train_multi_agent_off_policy`` with one env."""
    from agilerl.algorithms import MADDPG
    from agilerl.components.data import MultiAgentTransition, transition_to_tensordict
    from agilerl.components.replay_buffer import ReplayBuffer
    from agilerl.components.sampler import Sampler
    from agilerl.vector import PzDummyVecEnv

    seed_everything(seed)
    env = PzDummyVecEnv(simple_spread_v4.parallel_env(**SPREAD_ENV))
    agent_ids = list(env.possible_agents)
    # Their smallest actor is an encoder (one hidden layer and a latent layer) then a head (one hidden layer):
    # 64-64-64, one layer more than ours. Layer norm (their default) is off, as in ours and the MADDPG paper.
    layer = {"hidden_size": [64], "layer_norm": False}
    agent = MADDPG(
        observation_spaces=[env.single_observation_space(a) for a in agent_ids],
        action_spaces=[env.single_action_space(a) for a in agent_ids],
        agent_ids=agent_ids,
        net_config={"encoder_config": layer, "head_config": layer, "latent_dim": 64},
        batch_size=SPREAD_BATCH,
        lr_actor=PAPER["learning_rate"],
        lr_critic=PAPER["learning_rate"],
        learn_step=TRAIN_FREQ,
        gamma=PAPER["gamma"],
        tau=PAPER["tau"],
        vect_noise_dim=1,
        device="cpu",
    )
    memory = ReplayBuffer(max_size=SPREAD_BUFFER, device="cpu")
    watch = Stopwatch()
    sample, learn = Sampler(memory=memory).sample, watch.wrap("update", agent.learn)
    env_step = watch.wrap("env", env.step)
    agent.set_training_mode(True)
    start = time.perf_counter()
    obs, info = env.reset(seed=seed)
    score, scores = 0.0, []
    for idx_step in range(steps):
        action, raw_action = agent.get_action(obs=obs, infos=info)
        next_obs, reward, termination, truncation, info = env_step(action)
        score += float(np.nansum([r[0] for r in reward.values()]))
        transition = transition_to_tensordict(
            MultiAgentTransition(
                obs=obs, action=raw_action, reward=reward, next_obs=next_obs, done=termination
            )
        )
        transition.batch_size = th.Size([1])
        memory.add(transition)
        if idx_step % TRAIN_FREQ == 0 and len(memory) >= agent.batch_size:
            learn(sample(agent.batch_size))
        obs = next_obs
        if all(termination[a][0] or truncation[a][0] for a in agent_ids):
            scores.append(score / len(agent_ids))
            score = 0.0
            agent.reset_action_noise([0])
    record = watch.record(steps, time.perf_counter() - start)
    record["train_return"] = float(np.mean(scores[-RETURN_WINDOW:]))
    agent.set_training_mode(False)

    def act(obs: dict[str, np.ndarray]) -> dict[str, Any]:
        actions, _ = agent.get_action({a: o[None] for a, o in obs.items()})
        return {a: int(v[0]) for a, v in actions.items()}

    return record, act


def agilerl_missing() -> str | None:
    """Why AgileRL cannot run here, or None."""
    try:
        import agilerl.algorithms  # noqa: F401
    except ImportError as error:
        return f"{type(error).__name__}: {error}"
    return None


def bench_spread(steps: int, seeds: list[int], eval_episodes: int) -> dict[str, Any]:
    """Each seed trains every runner back to back, order rotated per seed; ratios per seed, then medians."""
    missing = agilerl_missing()
    runners = {
        "ours": lambda seed: train_ours(steps, seed, share_parameters=False),
        "ours_shared": lambda seed: train_ours(steps, seed, share_parameters=True),
    }
    if missing is None:
        runners["agilerl"] = lambda seed: train_agilerl(steps, seed)
    else:
        print(f"AgileRL not run ({missing})")
    runs: dict[str, list[dict[str, float]]] = defaultdict(list)
    eval_seed = 10_000
    for i, seed in enumerate(seeds):
        names = list(runners)
        for name in names[i % len(names) :] + names[: i % len(names)]:
            record, act = runners[name](seed)
            record["eval_return"] = evaluate(act, eval_episodes, eval_seed)
            runs[name].append({"seed": seed, **record})
            print(
                f"simple_spread {name:11s} seed {seed}: {record['steps_per_s']:7.1f} steps/s, "
                f"train return {record['train_return']:7.2f}, eval return {record['eval_return']:7.2f}"
            )
    result: dict[str, Any] = {
        "steps": steps,
        "seeds": seeds,
        "eval_episodes": eval_episodes,
        "random_eval_return": evaluate(random_actor(eval_seed), eval_episodes, eval_seed),
        "agilerl_missing": missing,
        "runs": dict(runs),
        "summary": {name: summarise(records) for name, records in runs.items()},
    }
    if "agilerl" in runs:
        for name in ("ours", "ours_shared"):
            ratios = [a["steps_per_s"] / b["steps_per_s"] for a, b in zip(runs[name], runs["agilerl"])]
            result[f"{name}_over_agilerl_steps_per_s"] = statistics.median(ratios)
        ours, theirs = result["summary"]["ours"], result["summary"]["agilerl"]
        result["targets"] = {
            "steps_per_s_ratio_at_least_3": result["ours_over_agilerl_steps_per_s"] >= 3.0,
            "eval_return_at_least_agilerl": ours["eval_return"] >= theirs["eval_return"],
        }
    return result


# -- report ---------------------------------------------------------------------------------------------


def plot(results: dict[str, Any], path: Path) -> None:
    """Steps per second per configuration, each bar split by where its time went."""
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [4, 3]})
    colours = {"env": "tab:green", "other": "tab:orange", "update": "tab:blue"}
    panels = [
        (
            axes[0],
            [(f"{r['policy'][:-6]}\nn_envs={r['n_envs']}", r) for r in results["arrival"]],
            "Arrival task",
        ),
        (axes[1], list(results["simple_spread"]["summary"].items()), "simple_spread_v4, 1 env"),
    ]
    for ax, bars, title in panels:
        for x, (_, summary) in enumerate(bars):
            bottom = 0.0
            for part, colour in colours.items():
                height = summary["steps_per_s"] * summary[f"{part}_fraction"]
                ax.bar(x, height, bottom=bottom, color=colour, label=part if x == 0 else None)
                bottom += height
            ax.text(x, bottom, f"{summary['steps_per_s']:.0f}", ha="center", va="bottom")
        ax.set_xticks(range(len(bars)), [label for label, _ in bars])
        ax.set_ylabel("env steps / s (median)")
        ax.set_title(title)
        ax.legend(title="time share")
    spread = results["simple_spread"]
    if "ours_over_agilerl_steps_per_s" in spread:
        axes[1].set_xlabel(
            f"ours / AgileRL: {spread['ours_over_agilerl_steps_per_s']:.1f}x steps/s\n"
            f"eval return ours {spread['summary']['ours']['eval_return']:.1f}, "
            f"AgileRL {spread['summary']['agilerl']['eval_return']:.1f}, "
            f"random {spread['random_eval_return']:.1f}"
        )
    machine = results["machine"]
    fig.suptitle(
        f"RecurrentMADDPG training speed ({machine['date']}, {machine['cpu_count']} CPUs, "
        f"load average {machine['load_average_1min']:.1f})"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def package_version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--quick", action="store_true", help="smoke run (under 2 minutes), small batches")
    parser.add_argument(
        "--repeats", type=int, help="timed windows per arrival configuration (default 3, quick 1)"
    )
    parser.add_argument(
        "--spread-steps", type=int, help="training steps per simple_spread run (default 20000)"
    )
    parser.add_argument("--seeds", type=int, help="simple_spread seeds (default 3, quick 1)")
    parser.add_argument(
        "--threads", type=int, default=1, help="torch threads (default 1: steadier on shared CPUs)"
    )
    parser.add_argument("--output", type=Path, help="JSON path; the PNG goes beside it")
    args = parser.parse_args()
    quick = args.quick
    settings = {
        "quick": quick,
        "torch_threads": args.threads,
        "arrival_batch_episodes": 16 if quick else 256,
        "arrival_updates_per_window": 16,
        "arrival_repeats": args.repeats or (1 if quick else 3),
        "spread_steps": args.spread_steps or (1500 if quick else 20_000),
        "spread_seeds": list(range(args.seeds or (1 if quick else 3))),
        "spread_eval_episodes": 3 if quick else 20,
        "spread_env": {"id": "simple_spread_v4", **SPREAD_ENV},
    }
    output = args.output or RESULTS / ("train_speed_quick.json" if quick else "train_speed.json")
    th.set_num_threads(args.threads)
    machine = machine_info() | {
        f"{name}_version": package_version(name) for name in ("sb3_rmaddpg", "mpe2", "agilerl", "tensordict")
    }
    results: dict[str, Any] = {"machine": machine, "settings": settings}
    results["arrival"] = bench_arrival(
        settings["arrival_batch_episodes"],
        settings["arrival_updates_per_window"],
        settings["arrival_repeats"],
        seed=0,
    )
    results["simple_spread"] = bench_spread(
        settings["spread_steps"], settings["spread_seeds"], settings["spread_eval_episodes"]
    )
    update_batches = [16] if quick else [64, 256]
    results["update"] = bench_update(
        PREVIOUS, update_batches, 2 if quick else 5, 1 if quick else 3, args.threads
    )
    results["machine"]["load_average_1min_end"] = os.getloadavg()[0]
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(results, indent=2) + "\n")
    plot(results, output.with_suffix(".png"))
    print(f"wrote {output} and {output.with_suffix('.png')}")


if __name__ == "__main__":
    main()
