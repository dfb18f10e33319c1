"""
EPyMARL's MADDPG (Papoudakis et al. 2021, ``uoe-agents/epymarl``: GRU actors, its ``maddpg.yaml``) on mpe2's
cooperative tasks, evaluated as :mod:`benchmarks.studies.field` evaluates our learners: the field study's
peer row.

It runs in EPyMARL's own virtual environment, never in this package's, from the repository root::

    EPYMARL_PATH=/work/peers/epymarl $EPYMARL_PYTHON -m benchmarks.speed.epymarl_maddpg \\
        --task simple_speaker_listener --steps 2000000 --seed 0 \\
        --out benchmarks/results/field/raw/simple_speaker_listener/epymarl-maddpg/seed0

So this module imports only EPyMARL (from ``$EPYMARL_PATH/src``, after :func:`import_epymarl`), mpe2,
NumPy, torch and the standard library; the field study's constants it needs are copied below, and
``tests/test_epymarl_peer.py`` checks the copies against ours. Its top level imports neither EPyMARL nor
torch, so that our tests can import :func:`evaluate` and play it against ours.

Training is EPyMARL's ``run.run_sequential`` loop with EPyMARL's own parts (``EpisodeRunner``,
``ReplayBuffer`` of episodes, ``MADDPGMAC``, ``MADDPGLearner``): one episode, then one update on 32 sampled
episodes. Every ``--curve-every`` env steps the greedy team return on the first ``--curve-episodes`` fixed
episodes is added to the curve, which is rewritten to ``curve.partial.json`` in ``--out`` as it grows (a run
that is cut off keeps its curve; it is not resumable: its replay buffer of 50,000 episodes is not saved); at
the end ``result.json`` (the field's shape: ``run``, ``code``, ``steps_requested``, ``steps``, ``train_s``,
``greedy_return``, ``curve``, with ``peer`` for ``algorithm``) and ``returns.npy`` (the greedy returns on the
``--eval-episodes`` fixed episodes, float32; ``sampled_returns.npy`` beside it). ``train_s`` counts the
training loop only, not the evaluations, which leave the training's random streams alone (a run's result does
not depend on ``--curve-every``). A progress line is printed every ``--log-every`` env steps and at each curve
point; warnings that EPyMARL's code raises at every step with today's libraries (:data:`QUIET`) are hidden.

Settings: EPyMARL's ``default.yaml``, then ``envs/gymma.yaml``, then ``algs/maddpg.yaml``, merged as its
``main.py`` merges them (lr 0.0005 Adam, 32 episodes a batch, buffer 50,000 episodes, hard target copies
every 200 episodes, GRU of 128, ``reg`` 0.001, rewards standardised, gamma 0.99, agent id in the
observations, the team reward as the sum over agents), with only these changed (:func:`changes`, recorded
in ``result.json``'s ``peer``):

- ``env_args.key``: EPyMARL's README key for the task (``pz-mpe-simple-speaker-listener-v4``; spread's is
  ``-v3`` there, mpe2 ships only ``simple_spread_v4``, so ``pz-mpe-simple-spread-v4``; reference
  ``pz-mpe-simple-reference-v3``), and ``env_args.time_limit`` 25, as its README runs MPE;
  ``env_args.max_cycles`` 25 names mpe2's default, as our ``TASKS`` do.
- ``seed`` and ``env_args.seed``: ``--seed`` (its ``main.py`` seeds NumPy, torch and the env with it).
- ``t_max``: ``--steps``; the loop stops at exactly ``--steps`` env steps (EPyMARL's runs one episode past
  ``t_max``).
- ``use_cuda``: false (a CPU run; its ``args_sanity_check`` turns it off anyway without a GPU).
- EPyMARL's own test episodes (``test_interval``, ``test_nepisode``) are not played: :func:`evaluate`'s
  fixed episodes replace them. Its logs go to memory only (no sacred, TensorBoard or W&B).

Runtime patches, made by :func:`import_epymarl` (none of EPyMARL's files is edited):

- ``pettingzoo.mpe`` only raises ImportError since MPE moved to mpe2, and EPyMARL's PettingZoo wrapper
  imports ``pettingzoo.mpe.<task>``: ``sys.modules`` names mpe2 and its task modules as those, and the
  ``pz-mpe-...`` gymnasium keys (which EPyMARL registers by globbing pettingzoo's files, now gone) are
  registered with EPyMARL's own entry point ``envs.pz_wrapper:PettingZooWrapper``.
- ``envs/__init__.py`` imports ``smaclite`` (installed from git, not PyPI) at its top: an empty module
  stands in for it; SMAClite is never used here.

Evaluation (:func:`evaluate`): episode k is mpe2's parallel env reset with seed ``EVAL_SEED_OFFSET + k``, as
:func:`benchmarks.studies.mpe.returns_of` plays it, with the return summed the same way (per step the mean
over agents of their rewards, in our adapter's sorted agent order, rounded to float32 as our VecEnv does,
summed in float64), all 25 steps. The peer's observations are built as EPyMARL's wrappers build them
(padded to the longest, agent id added by the MAC), checked against its own ``GymmaWrapper`` at start.
*Greedy* is the argmax of the actor's masked logits: EPyMARL's ``MADDPGMAC.select_actions`` ignores
``test_mode`` and always samples a Gumbel-softmax, so its own test episodes are sampled; that return is
recorded too, as ``sampled_return`` (torch seeded ``EVAL_SEED_OFFSET`` for it, its RNG restored after).

Known quirk of EPyMARL's wrapper as shipped, left as it is: after an episode's last step PettingZoo empties
``env.agents``, and ``PettingZooWrapper.step`` then reports zero rewards, so its training never sees the
25th step's reward (and treats the time limit as a terminal state). Our evaluation counts all 25 steps.
"""

import argparse
import json
import os
import subprocess
import sys
import time
import types
import warnings
from collections import deque
from importlib.metadata import version
from pathlib import Path
from typing import Any

import numpy as np
from mpe2 import simple_reference_v3, simple_speaker_listener_v4, simple_spread_v4

from benchmarks.speed.peer_episodes import EVAL_SEED_OFFSET, Actor, Policy, team_returns

LEARNER = "epymarl-maddpg"
STUDY = "field"
#: Copies of ours (``tests/test_epymarl_peer.py`` checks them): benchmarks.studies.field's STEPS,
#: CURVE_EVERY, CURVE_EPISODES and EVAL_EPISODES.
STEPS, CURVE_EVERY, CURVE_EPISODES, EVAL_EPISODES = 2_000_000, 100_000, 100, 500
#: benchmarks.studies.mpe.TASKS's ``max_cycles`` (mpe2's tasks as shipped: 25 steps, discrete actions).
MAX_CYCLES = 25
#: task -> (mpe2's module, EPyMARL's gymnasium key for it)
TASKS: dict[str, tuple[types.ModuleType, str]] = {
    "simple_speaker_listener": (simple_speaker_listener_v4, "pz-mpe-simple-speaker-listener-v4"),
    "simple_spread": (simple_spread_v4, "pz-mpe-simple-spread-v4"),
    "simple_reference": (simple_reference_v3, "pz-mpe-simple-reference-v3"),
}
ROOT = Path(__file__).resolve().parents[2]


def make_env(task: str) -> Any:
    """mpe2's parallel env of ``task`` as :data:`benchmarks.studies.mpe.TASKS` makes it."""
    return TASKS[task][0].parallel_env(max_cycles=MAX_CYCLES)


def evaluate(policy: Policy, task: str, episodes: int) -> np.ndarray:
    """:func:`~benchmarks.speed.peer_episodes.team_returns` of ``policy`` on ``task``'s fixed episodes."""
    return team_returns(policy, lambda: make_env(task), episodes)


def action_zero() -> Actor:
    """Every agent takes action 0 (mpe2's no-op; the speaker's first word), as our ``ActionZero`` team."""
    return lambda obs: dict.fromkeys(obs, 0)


# ---- EPyMARL --------------------------------------------------------------------------------------------


def epymarl_path() -> Path:
    """EPyMARL's checkout (``$EPYMARL_PATH``)."""
    path = Path(os.environ["EPYMARL_PATH"]).resolve()
    if not (path / "src" / "run.py").is_file():
        raise FileNotFoundError(f"EPYMARL_PATH={path} is not an EPyMARL checkout (no src/run.py)")
    return path


def import_epymarl() -> None:
    """Put EPyMARL's ``src`` on the path, with the runtime patches of the module's docstring."""
    src = str(epymarl_path() / "src")
    if src not in sys.path:
        sys.path.insert(0, src)
    import gymnasium as gym
    import mpe2

    sys.modules.setdefault("smaclite", types.ModuleType("smaclite"))
    sys.modules["pettingzoo.mpe"] = mpe2
    for module, _ in TASKS.values():
        sys.modules[f"pettingzoo.mpe.{module.__name__.rsplit('.', 1)[1]}"] = module
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "VMAS is not installed": not used here
        import envs  # noqa: F401  (registers EPyMARL's envs)
    for module, key in TASKS.values():
        if key not in gym.registry:
            gym.register(
                key,
                entry_point="envs.pz_wrapper:PettingZooWrapper",
                kwargs={"lib_name": "mpe", "env_name": module.__name__.rsplit(".", 1)[1]},
            )


def merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """EPyMARL's ``main.recursive_dict_update`` (its module imports sacred and starts an experiment)."""
    for key, value in update.items():
        base[key] = merge(base.get(key, {}), value) if isinstance(value, dict) else value
    return base


def changes(task: str, seed: int, steps: int) -> dict[str, Any]:
    """The settings changed from EPyMARL's (see the module's docstring)."""
    return {
        "env_args": {"key": TASKS[task][1], "time_limit": MAX_CYCLES, "max_cycles": MAX_CYCLES, "seed": seed},
        "seed": seed,
        "t_max": steps,
        "use_cuda": False,
    }


def epymarl_config(task: str, seed: int, steps: int) -> dict[str, Any]:
    """``default.yaml``, ``envs/gymma.yaml`` and ``algs/maddpg.yaml`` merged as EPyMARL's ``main.py`` does,
    then :func:`changes`."""
    import yaml

    folder = epymarl_path() / "src" / "config"
    config: dict[str, Any] = {}
    for name in ("default.yaml", "envs/gymma.yaml", "algs/maddpg.yaml"):
        config = merge(config, yaml.load((folder / name).read_text(), Loader=yaml.FullLoader))
    return merge(config, changes(task, seed, steps))


class Peer:
    """EPyMARL's parts wired as its ``run.run_sequential`` wires them, seeded as its ``main.py`` seeds."""

    def __init__(self, task: str, seed: int, steps: int) -> None:
        import_epymarl()
        from types import SimpleNamespace

        import torch as th
        from components.episode_buffer import ReplayBuffer
        from components.transforms import OneHot
        from controllers import REGISTRY as mac_registry
        from learners import REGISTRY as learner_registry
        from run import args_sanity_check
        from runners import REGISTRY as runner_registry
        from utils.logging import Logger, get_logger

        self.th = th
        self.task = task
        np.random.seed(seed)
        th.manual_seed(seed)
        log = get_logger()
        self.config = args_sanity_check(epymarl_config(task, seed, steps), log)
        args = SimpleNamespace(**self.config)
        args.device = "cpu"
        self.args, self.logger = args, Logger(log)
        self.runner = runner_registry[args.runner](args=args, logger=self.logger)
        info = self.runner.get_env_info()
        args.n_agents, args.n_actions = info["n_agents"], info["n_actions"]
        args.state_shape = info["state_shape"]
        scheme = {
            "state": {"vshape": info["state_shape"]},
            "obs": {"vshape": info["obs_shape"], "group": "agents"},
            "actions": {"vshape": (1,), "group": "agents", "dtype": th.long},
            "avail_actions": {"vshape": (info["n_actions"],), "group": "agents", "dtype": th.int},
            "terminated": {"vshape": (1,), "dtype": th.uint8},
            "reward": {"vshape": (1,)},  # common_reward
        }
        groups = {"agents": args.n_agents}
        preprocess = {"actions": ("actions_onehot", [OneHot(out_dim=args.n_actions)])}
        self.buffer = ReplayBuffer(
            scheme, groups, args.buffer_size, info["episode_limit"] + 1, preprocess=preprocess, device="cpu"
        )
        self.mac = mac_registry[args.mac](self.buffer.scheme, groups, args)
        self.runner.setup(scheme=scheme, groups=groups, preprocess=preprocess, mac=self.mac)
        self.learner = learner_registry[args.learner](self.mac, self.buffer.scheme, self.logger, args)
        self.episode = 0
        self.recent: deque[float] = deque(maxlen=100)
        env = self.runner.env
        self.agents = list(env._env.unwrapped._env.possible_agents)  # the wrapper's order: its obs tuple's
        self.width = env.longest_observation_space.shape[0]
        self.avail = env.get_avail_actions()

    @property
    def steps(self) -> int:
        return int(self.runner.t_env)

    def train_episode(self) -> None:
        """One training episode and one update, as one pass of ``run_sequential``'s loop."""
        batch = self.runner.run(test_mode=False)
        self.recent.append(float(batch["reward"].sum()))
        self.buffer.insert_episode_batch(batch)
        if self.buffer.can_sample(self.args.batch_size):
            sample = self.buffer.sample(self.args.batch_size)
            sample = sample[:, : sample.max_t_filled()]
            self.learner.train(sample, self.runner.t_env, self.episode)
        self.episode += self.args.batch_size_run

    def train_return(self) -> float:
        """The mean return of the last 100 training episodes as EPyMARL's runner sums it (the team reward
        summed over agents, the last step's dropped by its wrapper): progress, not comparable with ours."""
        return float(np.mean(self.recent)) if self.recent else float("nan")

    def observation(self, obs: dict[str, np.ndarray]) -> list[np.ndarray]:
        """mpe2's observations as EPyMARL's ``GymmaWrapper`` gives them: in its agent order, float32, padded
        with zeros to the longest."""
        return [
            np.pad(np.asarray(obs[a], dtype=np.float32).ravel(), (0, self.width - np.size(obs[a])))
            for a in self.agents
        ]

    def policy(self, greedy: bool = True) -> Policy:
        """The actor as a :data:`Policy`: argmax of its masked logits (``greedy``) or EPyMARL's
        ``select_actions(test_mode=True)``, a Gumbel-softmax sample."""

        def episode() -> Actor:
            batch, t = self.runner.new_batch(), 0
            self.mac.init_hidden(batch_size=1)

            def act(obs: dict[str, np.ndarray]) -> dict[str, int]:
                nonlocal t
                padded = self.observation(obs)
                batch.update(
                    {"state": [np.concatenate(padded)], "avail_actions": [self.avail], "obs": [padded]}, ts=t
                )
                with self.th.no_grad():
                    if greedy:
                        actions = self.mac.forward(batch, t).argmax(dim=-1)
                    else:
                        actions = self.mac.select_actions(batch, t_ep=t, t_env=self.steps, test_mode=True)
                t += 1
                return {agent: int(actions[0, i]) for i, agent in enumerate(self.agents)}

            return act

        return episode

    def returns(self, episodes: int) -> dict[str, np.ndarray]:
        """Greedy and sampled returns on the first ``episodes`` fixed episodes; torch's RNG is left as it
        was, so evaluating does not change the training that follows."""
        greedy = evaluate(self.policy(greedy=True), self.task, episodes)
        with self.th.random.fork_rng():
            self.th.manual_seed(EVAL_SEED_OFFSET)
            sampled = evaluate(self.policy(greedy=False), self.task, episodes)
        return {"greedy": greedy, "sampled": sampled}

    def check_observations(self) -> None:
        """EPyMARL's own wrapper and :meth:`observation` see the same first evaluation episode (action 0).

        :raises RuntimeError: where they differ
        """
        from envs import REGISTRY as env_registry

        args = self.args
        wrapper = env_registry[args.env](
            **args.env_args, common_reward=args.common_reward, reward_scalarisation=args.reward_scalarisation
        )
        env = make_env(self.task)
        theirs, _ = wrapper.reset(seed=EVAL_SEED_OFFSET)
        ours, _ = env.reset(seed=EVAL_SEED_OFFSET)
        for step in range(MAX_CYCLES - 1):  # at the last step their wrapper repeats the previous obs
            mine = self.observation(ours)
            same = all(np.array_equal(a, b) for a, b in zip(theirs, mine)) and np.array_equal(
                wrapper.get_state(), np.concatenate(mine)
            )
            if not same or wrapper.get_avail_actions() != self.avail:
                raise RuntimeError(f"{self.task}: EPyMARL's observations differ from ours at step {step}")
            theirs, *_ = wrapper.step([0] * len(self.agents))
            ours, *_ = env.step(dict.fromkeys(env.agents, 0))
        wrapper.close()
        env.close()

    def save(self, directory: Path) -> None:
        directory.mkdir(parents=True, exist_ok=True)
        self.learner.save_models(str(directory))


# ---- the run --------------------------------------------------------------------------------------------


def git(folder: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(folder), *args], capture_output=True, text=True).stdout.strip()


def code_commit() -> str:
    """This repository's short commit, ``-dirty`` when tracked files outside the results have changed."""
    changed = git(ROOT, "diff", "--name-only", "HEAD").splitlines()
    dirty = any(not name.startswith("benchmarks/results/") for name in changed)
    return git(ROOT, "rev-parse", "--short", "HEAD") + ("-dirty" if dirty else "")


def resident_mb() -> float:
    """This process's resident memory (MiB), as :func:`benchmarks.studies.field.resident_mb` reads it."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write beside and rename, so that a reader never sees half a file."""
    partial = path.with_name(path.name + ".tmp")
    partial.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(partial, path)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Train, with a curve point every ``args.curve_every`` steps; write the result files to ``args.out``."""
    import torch as th

    th.set_num_threads(args.threads)
    start = time.perf_counter()
    peer = Peer(args.task, args.seed, args.steps)
    peer.check_observations()
    path = epymarl_path()
    head: dict[str, Any] = {
        "run": {"study": STUDY, "task": args.task, "learner": LEARNER, "seed": args.seed},
        "code": code_commit(),
        "peer": {
            "name": "EPyMARL MADDPG",
            "repository": "uoe-agents/epymarl",
            "commit": git(path, "rev-parse", "HEAD"),
            "dirty": bool(git(path, "status", "--porcelain", "--untracked-files=no")),
            "changed": changes(args.task, args.seed, args.steps),
            "config": peer.config,
            "greedy": "argmax of the actor's masked logits (its select_actions samples even in test_mode)",
            "versions": {
                name: version(name) for name in ("torch", "mpe2", "pettingzoo", "gymnasium", "numpy")
            },
        },
        "steps_requested": args.steps,
    }
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    curve: list[dict[str, float]] = []
    train_s, next_point, next_log = 0.0, args.curve_every, args.log_every
    label = f"{args.task} {LEARNER} seed {args.seed}"
    print(f"{label}: {args.steps:,} steps, EPyMARL {head['peer']['commit'][:7]}", flush=True)
    while peer.steps < args.steps:
        tick = time.perf_counter()
        peer.train_episode()
        train_s += time.perf_counter() - tick
        if peer.steps >= next_log:
            next_log += args.log_every
            print(
                f"{label}: {peer.steps:,} steps, {peer.episode:,} episodes, "
                f"train return (EPyMARL's sum, last 100) "
                f"{peer.train_return():.2f}, {train_s:.0f} s training ({peer.steps / train_s:.0f} steps/s)",
                flush=True,
            )
        if peer.steps >= next_point or peer.steps >= args.steps:
            next_point += args.curve_every
            returns = peer.returns(args.curve_episodes)
            point = {
                "steps": peer.steps,
                "greedy_return": float(returns["greedy"].mean()),
                "sampled_return": float(returns["sampled"].mean()),
                "train_s": train_s,
                "rss_mb": resident_mb(),
            }
            curve.append(point)
            print(f"{label}: {point}", flush=True)
            write_json(out / "curve.partial.json", {**head, "steps": peer.steps, "curve": curve})
    returns = peer.returns(args.eval_episodes)
    np.save(out / "returns.npy", returns["greedy"].astype(np.float32))
    np.save(out / "sampled_returns.npy", returns["sampled"].astype(np.float32))
    if args.save_model:
        peer.save(out / "model")
    result = {
        **head,
        "steps": peer.steps,
        "train_s": train_s,
        "greedy_return": float(returns["greedy"].mean()),
        "sampled_return": float(returns["sampled"].mean()),
        "eval_episodes": args.eval_episodes,
        "curve": curve,
        "wall_clock_s": time.perf_counter() - start,
    }
    write_json(out / "result.json", result)
    (out / "curve.partial.json").unlink(missing_ok=True)
    print(
        f"{label}: greedy return {result['greedy_return']:.2f} on {args.eval_episodes} episodes", flush=True
    )
    return result


#: Warnings EPyMARL's code raises at every step with today's torch, PettingZoo and gymnasium (its episode
#: buffer's list indexing, its wrapper's spaces dictionaries and list rewards): they change nothing here.
QUIET = (
    "Using a non-tuple sequence for multidimensional indexing",
    "The `observation_spaces` dictionary is deprecated",
    "The `action_spaces` dictionary is deprecated",
    ".*The reward returned by `step\\(\\)` must be a float",
)


def main(argv: list[str] | None = None) -> None:
    for message in QUIET:
        warnings.filterwarnings("ignore", message=message)
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", choices=list(TASKS), required=True)
    parser.add_argument("--steps", type=int, default=STEPS, help="env steps (whole episodes of 25)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, required=True, help="the run's directory")
    parser.add_argument("--curve-every", type=int, default=CURVE_EVERY, help="env steps between curve points")
    parser.add_argument("--curve-episodes", type=int, default=CURVE_EPISODES)
    parser.add_argument("--eval-episodes", type=int, default=EVAL_EPISODES, help="the final evaluation's")
    parser.add_argument("--log-every", type=int, default=10_000, help="env steps between progress lines")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (EPyMARL's main.py: 1)")
    parser.add_argument("--save-model", action="store_true", help="EPyMARL's model files into OUT/model")
    run(parser.parse_args(argv))


if __name__ == "__main__":
    main()
