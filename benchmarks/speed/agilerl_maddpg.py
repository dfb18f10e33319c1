"""
AgileRL's MADDPG on mpe2 ``simple_spread_v4``, stepped as the inner loop of their own trainer
(``agilerl.training.train_multi_agent_off_policy``): the peer of ``python -m benchmarks.speed train`` and
``spread``.

It runs in AgileRL's own virtual environment, never in this package's (AgileRL pins versions of its own):
:func:`benchmarks.speed.workloads.run_agilerl` starts ``AGILERL_PYTHON -m benchmarks.speed.agilerl_maddpg
...`` from the repository root and reads one JSON line from its output. So this module imports only AgileRL,
mpe2, NumPy and torch (the paper's rates come as arguments); it also holds the settings and the evaluation
both sides share.

``... -m benchmarks.speed.agilerl_maddpg --steps 5000 --warmup 2000 --seed 0 --learning-rate 0.01 --gamma 0.95
--tau 0.01`` times ``--steps`` env steps after ``--warmup`` (with one update per 100 env steps once 1024
transitions are stored; ``--acting-only`` never updates) and prints ``{"steps_per_s": ..., "train_return":
..., "eval_return": ...}``.
"""

import argparse
import json
import random
import time
from collections.abc import Callable
from importlib.metadata import version
from typing import Any

import numpy as np
import torch as th
from mpe2 import simple_spread_v4

#: mpe2 1.2's v4 defaults named explicitly: ``dynamic_rescaling`` only changes rendering, and with
#: ``terminate_on_success=False`` episodes end by the time limit as v3's did.
SPREAD_ENV = {
    "N": 3,
    "max_cycles": 25,
    "continuous_actions": False,
    "local_ratio": 0.5,
    "dynamic_rescaling": True,
    "terminate_on_success": False,
}
#: The comparison's settings: batch 1024 transitions, buffer 1e6, updates from 1024 stored steps, one update
#: per 100 env steps, returns over the last 100 episodes.
SPREAD_BATCH, SPREAD_BUFFER, SPREAD_STARTS, RETURN_WINDOW, TRAIN_FREQ = 1024, 1_000_000, 1024, 100, 100
EVAL_SEED = 10_000

Actor = Callable[[dict[str, np.ndarray]], dict[str, Any]]


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    th.manual_seed(seed)


def evaluate(act: Actor, episodes: int, seed: int = EVAL_SEED) -> float:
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


def make_vec_env(n_envs: int) -> Any:
    """Their one-env wrapper for 1 env, their subprocess vector env for more (as their trainer's examples)."""
    from agilerl.vector import AsyncPettingZooVecEnv, PzDummyVecEnv

    if n_envs == 1:
        return PzDummyVecEnv(simple_spread_v4.parallel_env(**SPREAD_ENV))
    return AsyncPettingZooVecEnv([lambda: simple_spread_v4.parallel_env(**SPREAD_ENV)] * n_envs)


def train(
    steps: int,
    seed: int,
    rates: dict[str, float],
    n_envs: int = 1,
    warmup: int = 0,
    acting_only: bool = False,
) -> tuple[dict[str, Any], Actor]:
    """``warmup`` then ``steps`` env steps (``n_envs`` per vector step) of their trainer's inner loop, with
    ``rates`` (``learning_rate``, ``gamma``, ``tau``); the timed part is the second."""
    from agilerl.algorithms import MADDPG
    from agilerl.components.data import MultiAgentTransition, transition_to_tensordict
    from agilerl.components.replay_buffer import ReplayBuffer
    from agilerl.components.sampler import Sampler

    seed_everything(seed)
    env = make_vec_env(n_envs)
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
        lr_actor=rates["learning_rate"],
        lr_critic=rates["learning_rate"],
        learn_step=TRAIN_FREQ,
        gamma=rates["gamma"],
        tau=rates["tau"],
        vect_noise_dim=n_envs,
        device="cpu",
    )
    memory = ReplayBuffer(max_size=SPREAD_BUFFER, device="cpu")
    sample = Sampler(memory=memory).sample
    agent.set_training_mode(True)
    obs, info = env.reset(seed=seed)
    scores, finished = np.zeros(n_envs), []
    # their trainer's cadence: one update every learn_step // num_envs vector steps
    learn_every = max(TRAIN_FREQ // n_envs, 1)
    vector_steps, warmup_steps = steps // n_envs, warmup // n_envs
    start = 0.0
    for idx_step in range(warmup_steps + vector_steps):
        if idx_step == warmup_steps:
            start = time.perf_counter()
        action, raw_action = agent.get_action(obs=obs, infos=info)
        next_obs, reward, termination, truncation, info = env.step(action)
        scores += np.nansum(np.column_stack([np.ravel(r) for r in reward.values()]), axis=1)
        transition = transition_to_tensordict(
            MultiAgentTransition(
                obs=obs, action=raw_action, reward=reward, next_obs=next_obs, done=termination
            )
        )
        transition.batch_size = th.Size([n_envs])
        memory.add(transition)
        if not acting_only and idx_step % learn_every == 0 and len(memory) >= agent.batch_size:
            agent.learn(sample(agent.batch_size))
        obs = next_obs
        done = np.all([np.asarray(termination[a]) | np.asarray(truncation[a]) for a in agent_ids], axis=0)
        ended = np.flatnonzero(np.ravel(done))
        finished += list(scores[ended] / len(agent_ids))
        scores[ended] = 0.0
        agent.reset_action_noise(list(ended))
    elapsed = time.perf_counter() - start
    env.close()
    record = {
        "steps": vector_steps * n_envs,
        "seconds": elapsed,
        "steps_per_s": vector_steps * n_envs / elapsed,
        "train_return": float(np.mean(finished[-RETURN_WINDOW:])) if finished else float("nan"),
    }
    agent.set_training_mode(False)

    def act(obs: dict[str, np.ndarray]) -> dict[str, Any]:
        actions, _ = agent.get_action({a: o[None] for a, o in obs.items()})
        return {a: int(v[0]) for a, v in actions.items()}

    return record, act


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, required=True, help="timed env steps")
    parser.add_argument("--warmup", type=int, default=0, help="untimed env steps first")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--n-envs", type=int, default=1)
    parser.add_argument("--acting-only", action="store_true", help="never update")
    parser.add_argument("--eval-episodes", type=int, default=0, help="evaluation episodes after training")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    for rate in ("--learning-rate", "--gamma", "--tau"):
        parser.add_argument(rate, type=float, required=True, help="as RecurrentMADDPG's (the paper's)")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    rates = {"learning_rate": args.learning_rate, "gamma": args.gamma, "tau": args.tau}
    record, act = train(args.steps, args.seed, rates, args.n_envs, args.warmup, args.acting_only)
    if args.eval_episodes:
        record["eval_return"] = evaluate(act, args.eval_episodes)
    record |= {"agilerl_version": version("agilerl"), "mpe2_version": version("mpe2")}
    print(json.dumps(record))


if __name__ == "__main__":
    main()
