"""
AgileRL's MADDPG on mpe2 ``simple_spread_v4``, stepped as the inner loop of their own trainer
(``agilerl.training.train_multi_agent_off_policy``): the peer of ``python -m benchmarks.speed train`` and
``spread``.

It runs in AgileRL's own virtual environment, never in this package's (AgileRL pins versions of its own):
:func:`benchmarks.speed.workloads.run_agilerl` starts ``AGILERL_PYTHON -m benchmarks.speed.agilerl_maddpg
...`` from the repository root and reads one JSON line from its output. So this module imports only AgileRL
(inside the functions that need it), mpe2, NumPy and torch (the paper's rates come as arguments); it also
holds the settings and the evaluation both sides share, so that one piece of code plays both sides' fixed
episodes.

``... -m benchmarks.speed.agilerl_maddpg --steps 5000 --warmup 2000 --seed 0 --learning-rate 0.01 --gamma 0.95
--tau 0.01`` times ``--steps`` env steps after ``--warmup`` at the ``shared`` settings (one update per 100
env steps once 1024 transitions are stored; ``--acting-only`` never updates) and prints ``{"steps_per_s":
..., "train_return": ..., "hyperparameters": ...}``; ``--settings own`` trains at AgileRL's own defaults
(:data:`AGILERL_OWN`) instead, and ``--eval-episodes 100`` adds the greedy and sampled returns on the fixed
episodes (:func:`evaluate_modes`).
"""

import argparse
import inspect
import json
import random
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from importlib.metadata import version
from typing import Any

import numpy as np
import torch as th
from mpe2 import simple_spread_v4

from benchmarks.speed.peer_episodes import EVAL_SEED_OFFSET, Policy, team_returns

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
#: The evaluation modes, each side's policy played on the same fixed episodes in both: ``greedy`` (each
#: agent's most likely action) and ``sampled`` (a sample of the policy's categorical distribution).
MODES = ("greedy", "sampled")

#: AgileRL's own settings: ``MADDPG(...)`` at its constructor's defaults (agilerl 2.58.0,
#: ``agilerl/algorithms/maddpg.py``: batch 64, lr_actor 1e-3, lr_critic 1e-2, learn_step 5, gamma 0.95,
#: tau 0.01, Ornstein-Uhlenbeck noise 0.1, theta 0.15, dt 0.01, the default nets of ``net_config=None``) in
#: the training loop of their MADDPG page (docs/api/algorithms/maddpg.rst, "Example Training Loop": 8 envs
#: of ``AsyncPettingZooVecEnv``, ``ReplayBuffer(max_size=1_000_000)``, ``vect_noise_dim=num_envs``, updates
#: once ``len(memory) >= batch_size``) and their trainer's ``learning_delay=0``.
AGILERL_OWN: dict[str, Any] = {"n_envs": 8, "buffer_size": 1_000_000, "learning_delay": 0, "maddpg": {}}
#: Their smallest actor is an encoder (one hidden layer and a latent layer) then a head (one hidden layer):
#: 64-64-64, one layer more than ours. Layer norm (their default) is off, as in ours and the MADDPG paper.
SHARED_LAYER = {"hidden_size": [64], "layer_norm": False}
SHARED_NET = {"encoder_config": SHARED_LAYER, "head_config": SHARED_LAYER, "latent_dim": 64}


def agilerl_settings(
    name: str, rates: dict[str, float] | None = None, n_envs: int | None = None
) -> dict[str, Any]:
    """AgileRL's side of settings ``name``: ``own`` (:data:`AGILERL_OWN`) or ``shared`` (the comparison's
    settings with ``rates``, ``learning_rate`` for actors and critics, ``gamma`` and ``tau``: ours, which
    this interpreter cannot import). ``n_envs`` replaces the settings' envs (the speed comparison's windows).

    :raises ValueError: for another name, or ``shared`` without all three rates
    """
    if name == "own":
        settings = {**AGILERL_OWN, "maddpg": dict(AGILERL_OWN["maddpg"])}
    elif name == "shared":
        missing = {"learning_rate", "gamma", "tau"} - set(rates or {})
        if missing:
            raise ValueError(f"the shared settings need the rates {sorted(missing)}")
        assert rates is not None
        settings = {
            "n_envs": 1,
            "buffer_size": SPREAD_BUFFER,
            # updates once len(memory) >= batch_size: from SPREAD_STARTS (= SPREAD_BATCH) stored steps
            "learning_delay": 0,
            "maddpg": {
                "net_config": SHARED_NET,
                "batch_size": SPREAD_BATCH,
                "lr_actor": float(rates["learning_rate"]),
                "lr_critic": float(rates["learning_rate"]),
                "learn_step": TRAIN_FREQ,
                "gamma": float(rates["gamma"]),
                "tau": float(rates["tau"]),
            },
        }
    else:
        raise ValueError(f"settings {name!r}: expected 'own' or 'shared'")
    if n_envs is not None:
        settings["n_envs"] = n_envs
    return settings


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    th.manual_seed(seed)


def evaluate(policy: Policy, episodes: int) -> list[float]:
    """:func:`~benchmarks.speed.peer_episodes.team_returns` of ``policy`` on spread's fixed episodes."""
    return team_returns(policy, lambda: simple_spread_v4.parallel_env(**SPREAD_ENV), episodes).tolist()


def evaluate_modes(policy_of: Callable[[bool], Policy], episodes: int, seed: int) -> dict[str, Any]:
    """``{mode}_returns`` (per episode) and ``{mode}_return`` (their mean) for both :data:`MODES`, with
    ``policy_of(greedy)``; every generator is seeded ``seed`` before each mode, so a sampled evaluation is
    repeatable."""
    record: dict[str, Any] = {"eval_episodes": episodes, "eval_seed_offset": EVAL_SEED_OFFSET}
    for mode in MODES:
        seed_everything(seed)
        returns = evaluate(policy_of(mode == "greedy"), episodes)
        record |= {f"{mode}_returns": returns, f"{mode}_return": float(np.mean(returns))}
    return record


def jsonable(value: Any) -> Any:
    """A hyperparameter as JSON can hold it: mappings and sequences element by element, classes and other
    objects by name."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return getattr(value, "__qualname__", None) or repr(value)


def make_vec_env(n_envs: int) -> Any:
    """Their one-env wrapper for 1 env, their subprocess vector env for more (as their trainer's examples)."""
    from agilerl.vector import AsyncPettingZooVecEnv, PzDummyVecEnv

    if n_envs == 1:
        return PzDummyVecEnv(simple_spread_v4.parallel_env(**SPREAD_ENV))
    return AsyncPettingZooVecEnv([lambda: simple_spread_v4.parallel_env(**SPREAD_ENV)] * n_envs)


def hyperparameters(agent: Any, settings: dict[str, Any]) -> dict[str, Any]:
    """Every value the run used: ``MADDPG``'s constructor defaults with the settings' arguments over them,
    the loop's (envs, buffer, learning delay), and the networks as built (their defaults are not
    arguments)."""
    from agilerl.algorithms import MADDPG

    skip = {"self", "observation_spaces", "action_spaces", "agent_ids", "actor_networks", "critic_networks"}
    defaults = {
        name: p.default
        for name, p in inspect.signature(MADDPG.__init__).parameters.items()
        if name not in skip and p.default is not inspect.Parameter.empty
    }
    maddpg = defaults | settings["maddpg"] | {"vect_noise_dim": settings["n_envs"], "device": "cpu"}
    return {
        "maddpg": jsonable(maddpg),
        **{key: settings[key] for key in ("n_envs", "buffer_size", "learning_delay")},
        # homogeneous agents (agent_0, agent_1, ...) share one actor and one critic, AgileRL's grouping
        "network_groups": sorted(agent.actors.keys()),
        "actor_network": repr(next(iter(agent.actors.values()))),
        "critic_network": repr(next(iter(agent.critics.values()))),
        "actor_parameters": sum(p.numel() for p in agent.actors.parameters()),
        "critic_parameters": sum(p.numel() for p in agent.critics.parameters()),
    }


def train(
    steps: int,
    seed: int,
    settings: dict[str, Any],
    warmup: int = 0,
    acting_only: bool = False,
) -> tuple[dict[str, Any], Any]:
    """``warmup`` then ``steps`` env steps (``settings["n_envs"]`` per vector step) of their trainer's inner
    loop at ``settings`` (:func:`agilerl_settings`); the timed part is the second. The record and the agent.
    """
    from agilerl.algorithms import MADDPG
    from agilerl.components.data import MultiAgentTransition, transition_to_tensordict
    from agilerl.components.replay_buffer import ReplayBuffer
    from agilerl.components.sampler import Sampler

    seed_everything(seed)
    n_envs = settings["n_envs"]
    env = make_vec_env(n_envs)
    agent_ids = list(env.possible_agents)
    agent = MADDPG(
        observation_spaces=[env.single_observation_space(a) for a in agent_ids],
        action_spaces=[env.single_action_space(a) for a in agent_ids],
        agent_ids=agent_ids,
        vect_noise_dim=n_envs,
        device="cpu",
        **settings["maddpg"],
    )
    memory = ReplayBuffer(max_size=settings["buffer_size"], device="cpu")
    sample = Sampler(memory=memory).sample
    agent.set_training_mode(True)
    obs, info = env.reset(seed=seed)
    scores, finished = np.zeros(n_envs), []
    # their trainer's cadence: one update every learn_step // num_envs vector steps, or num_envs // learn_step
    # updates every vector step where learn_step <= num_envs
    learn_every = max(agent.learn_step // n_envs, 1) if agent.learn_step > n_envs else 1
    updates_per_learn = 1 if agent.learn_step > n_envs else n_envs // agent.learn_step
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
        ready = len(memory) >= agent.batch_size and memory.counter > settings["learning_delay"]
        if not acting_only and idx_step % learn_every == 0 and ready:
            for _ in range(updates_per_learn):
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
        "hyperparameters": hyperparameters(agent, settings),
    }
    agent.set_training_mode(False)
    return record, agent


@contextmanager
def greedy_actors(agent: Any) -> Iterator[None]:
    """AgileRL's discrete actors end in a ``GumbelSoftmax`` that adds Gumbel noise in every mode (its
    ``forward`` has no eval branch), so ``get_action``'s argmax in evaluation mode is a categorical sample;
    for the block it is a plain softmax, whose argmax is the logits' (the greedy action).

    :raises RuntimeError: if the actors have no ``GumbelSoftmax`` (an AgileRL that changed this)
    """
    from agilerl.modules.custom_components import GumbelSoftmax

    layers = [m for actor in agent.actors.values() for m in actor.modules() if isinstance(m, GumbelSoftmax)]
    if not layers:
        raise RuntimeError("AgileRL's actors have no GumbelSoftmax output: greedy_actors needs updating")
    for layer in layers:
        layer.forward = lambda logits: th.softmax(logits, dim=-1)
    try:
        yield
    finally:
        for layer in layers:
            del layer.forward


def policy_of(agent: Any) -> Callable[[bool], Policy]:
    """The agent's policies for :func:`evaluate_modes`: ``get_action`` in their evaluation mode
    (``set_training_mode(False)``: no exploration noise), the sampled one as AgileRL ships it, the greedy one
    within :func:`greedy_actors`. Their actors are memoryless: one actor serves every episode."""
    agent.set_training_mode(False)

    def of(greedy: bool) -> Policy:
        def act(obs: dict[str, np.ndarray]) -> dict[str, Any]:
            if greedy:
                with greedy_actors(agent):
                    actions, _ = agent.get_action({a: o[None] for a, o in obs.items()})
            else:
                actions, _ = agent.get_action({a: o[None] for a, o in obs.items()})
            return {a: int(v[0]) for a, v in actions.items()}

        return lambda: act

    return of


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--steps", type=int, required=True, help="timed env steps")
    parser.add_argument("--warmup", type=int, default=0, help="untimed env steps first")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--settings", choices=("own", "shared"), default="shared")
    parser.add_argument("--n-envs", type=int, default=None, help="default: the settings' (own 8, shared 1)")
    parser.add_argument("--acting-only", action="store_true", help="never update")
    parser.add_argument("--eval-episodes", type=int, default=0, help="evaluation episodes after training")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    for rate in ("--learning-rate", "--gamma", "--tau"):
        parser.add_argument(rate, type=float, help="as RecurrentMADDPG's (the paper's); shared settings only")
    args = parser.parse_args()
    rates = {
        key: value
        for key, value in (("learning_rate", args.learning_rate), ("gamma", args.gamma), ("tau", args.tau))
        if value is not None
    }
    if args.settings == "own" and rates:
        parser.error("the rates are the shared settings'; --settings own takes AgileRL's defaults")
    try:
        settings = agilerl_settings(args.settings, rates, args.n_envs)
    except ValueError as error:
        parser.error(str(error))
    th.set_num_threads(args.threads)
    record, agent = train(args.steps, args.seed, settings, args.warmup, args.acting_only)
    if args.eval_episodes:
        record |= evaluate_modes(policy_of(agent), args.eval_episodes, args.seed)
    record |= {
        "settings": args.settings,
        "torch_threads": args.threads,
        **{f"{name}_version": version(name) for name in ("agilerl", "mpe2", "pettingzoo", "torch")},
    }
    print(json.dumps(record))


if __name__ == "__main__":
    main()
