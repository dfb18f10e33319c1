"""Watch a trained model, as rl-zoo's ``enjoy.py``::

    rmaddpg-zoo-enjoy --algo rmaddpg --env sb3_rmaddpg/SimultaneousArrival-v0 [--exp-id 0] [-n 5]
        [--gif episode.gif]

(``python -m sb3_rmaddpg.zoo.enjoy``, or ``python -m zoo.enjoy`` from the repository, run the same.)
It loads the model of a run of :mod:`sb3_rmaddpg.zoo.train` (``<folder>/<algo>/<env>_<exp-id>/<env>.zip``;
``--exp-id 0``, the default, is the latest run; ``--load-best`` its ``best_model.zip``; ``--model`` any zip),
plays ``-n`` episodes greedily (``--stochastic`` samples) on the env the run trained on (its ``args.yml``'s
env kwargs, ``--env-kwargs`` over them, inside the wrappers of its ``config.yml``'s ``env_wrapper``), and
prints each episode's return and length, each agent's own return where the env reports one, and the mean.
``--gif`` saves the episodes' frames (the env must render ``rgb_array``; needs imageio, in the ``extra``
extra).
"""

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from stable_baselines3.common.utils import get_latest_run_id

from sb3_rmaddpg.experiment import EVAL_SEED_OFFSET
from sb3_rmaddpg.zoo.cli import MAX_SEED, StoreDict, folder, integer, make_parser, non_empty
from sb3_rmaddpg.zoo.utils import ALGOS, env_name, resolve_env

DESCRIPTION = """\
Play a trained (R-)MADDPG model, as rl-baselines3-zoo's enjoy.py does.

Loads the model of run <folder>/<algo>/<env>_<exp-id>/ (0: the latest run), plays -n episodes on the
env the run trained on and prints their returns; --gif saves the frames."""

EPILOG = """\
examples:
  %(prog)s --env sb3_rmaddpg/SimultaneousArrival-v0 -n 5
  %(prog)s --env mpe2.simple_spread_v4 --exp-id 2 --load-best --gif spread.gif
  %(prog)s --env mpe2.simple_spread_v4 --model my_model.zip --env-kwargs N:3 max_cycles:25"""

#: Milliseconds per frame of a GIF.
FRAME_MS = 50


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = make_parser("sb3_rmaddpg.zoo.enjoy", "rmaddpg-zoo-enjoy", DESCRIPTION, EPILOG, usage=None)
    add = parser.add_argument
    add("--algo", choices=sorted(ALGOS), default="rmaddpg", help="the algorithm")
    add("--env", type=non_empty, default="sb3_rmaddpg/SimultaneousArrival-v0", help="the env, as for train")
    add("--env-kwargs", nargs="*", action=StoreDict, default={}, metavar="KEY:VALUE", help="over the run's")
    add("-f", "--folder", type=folder, default=Path("logs"), help="where train put its runs")
    add("--exp-id", type=integer(0), default=0, help="run number of <env>_<k> (0: the latest)")
    add("--load-best", action="store_true", help="the run's best_model.zip, not its final model")
    add("--model", type=Path, default=None, help="a model zip to load instead of a run's")
    add("-n", "--n-episodes", type=integer(1), default=5, help="episodes to play")
    add("--stochastic", action="store_true", help="sample actions instead of taking the greedy ones")
    add("--seed", type=integer(0, MAX_SEED), default=EVAL_SEED_OFFSET, help="seed of the env's episodes")
    add("--gif", type=Path, default=None, help="save the frames of every episode to this GIF")
    args = parser.parse_args(argv)
    try:
        args.env = resolve_env(args.env)
    except ValueError as error:
        parser.error(f"argument --env: {error}")
    args.model, run_dir = find_model(parser, args)
    args.env_kwargs = {**(recorded(run_dir, "args.yml", "env_kwargs") or {}), **args.env_kwargs}
    try:  # the run's env as it trained: inside the wrappers its hyperparameters name
        args.env = args.env.with_wrappers(
            recorded(run_dir, "config.yml", "env_wrapper"), f"{run_dir}/config.yml"
        )
    except ValueError as error:
        parser.error(str(error))
    return args


def recorded(run_dir: Path | None, name: str, key: str) -> Any:
    """What the run's file ``name`` (train's ``args.yml``: its arguments, ``config.yml``: its
    hyperparameters) recorded under ``key``, or None (``--model``, or a run without it)."""
    path = None if run_dir is None else run_dir / name
    if path is None or not path.is_file():
        return None
    return (yaml.safe_load(path.read_text()) or {}).get(key)


def find_model(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[Path, Path | None]:
    """The zip to load and the run folder it belongs to (None for ``--model``), or a parser error naming
    the option and what is there."""
    if args.model is not None:
        if not args.model.is_file():
            parser.error(f"argument --model: no file at {args.model}")
        return args.model, None
    name, algo_dir = env_name(args.env.name), args.folder / args.algo
    exp_id = args.exp_id or get_latest_run_id(str(algo_dir), name)
    run_dir = algo_dir / f"{name}_{exp_id}"
    model = run_dir / ("best_model.zip" if args.load_best else f"{name}.zip")
    if not model.is_file():
        runs = sorted(path.name for path in algo_dir.glob(f"{name}_*")) if algo_dir.is_dir() else []
        option = "--exp-id" if runs else "--folder"
        parser.error(f"argument {option}: no model at {model}; runs of {args.env.name} there: {runs}")
    return model, run_dir


def play(model: Any, args: argparse.Namespace) -> list[dict[str, Any]]:
    """``args.n_episodes`` episodes of ``model`` on one env; :return: per episode its return, length and,
    where the env reports them, each agent's return."""
    env_kwargs = {**args.env_kwargs, **({"render_mode": "rgb_array"} if args.gif else {})}
    env = args.env.make(1, args.seed, env_kwargs)
    agents = model.policy.joint.agents
    episodes, frames = [], []
    obs, state, start = env.reset(), None, np.ones(1, dtype=bool)
    total, length, own = 0.0, 0, np.zeros(len(agents))
    try:
        while len(episodes) < args.n_episodes:
            if args.gif:
                frames.append(env.render())
            actions, state = model.predict(
                obs, state=state, episode_start=start, deterministic=not args.stochastic
            )
            obs, rewards, dones, infos = env.step(actions)
            total, length, start = total + float(rewards[0]), length + 1, dones
            if "agent_rewards" in infos[0]:
                own += infos[0]["agent_rewards"]
            if dones[0]:
                episode = {"return": total, "length": length}
                if "agent_rewards" in infos[0]:
                    episode["agent_returns"] = dict(zip(agents, own.tolist()))
                episodes.append(episode)
                total, length, own = 0.0, 0, np.zeros(len(agents))
    finally:
        env.close()
    if args.gif:
        save_gif(args.gif, frames)
    return episodes


def save_gif(path: Path, frames: list[np.ndarray]) -> None:
    try:
        import imageio.v3 as iio
    except ImportError:
        raise SystemExit('--gif needs imageio: pip install imageio (or "sb3_rmaddpg[extra]")') from None
    if not frames or frames[0] is None:
        raise SystemExit("--gif: the env gave no frames (it must render with render_mode='rgb_array')")
    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, np.stack(frames), duration=FRAME_MS, loop=0)


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    """:return: the episodes played (:func:`play`)"""
    args = parse_args(argv)
    model = ALGOS[args.algo].load(args.model)
    wrapped = f" inside env_wrapper {args.env.env_wrapper}" if args.env.wrappers else ""
    print(
        f"{args.model}: {args.n_episodes} episode(s) of {args.env} with env_kwargs {args.env_kwargs}{wrapped}"
    )
    episodes = play(model, args)
    for k, episode in enumerate(episodes):
        own = episode.get("agent_returns")
        each = "" if own is None else "; " + ", ".join(f"{agent} {value:.3f}" for agent, value in own.items())
        print(f"episode {k}: return {episode['return']:.3f}, {episode['length']} steps{each}")
    returns = [episode["return"] for episode in episodes]
    print(f"mean return {np.mean(returns):.3f} +/- {np.std(returns):.3f} over {len(returns)} episode(s)")
    if args.gif:
        print(f"Wrote {args.gif}")
    return episodes


def console() -> None:
    """The ``rmaddpg-zoo-enjoy`` command."""
    main()


if __name__ == "__main__":
    main()
