"""Evaluation that reports the env's own metrics, not only the return.

SB3's ``evaluate_policy`` returns episode rewards; the paper's measures are per-step ``info`` values
(team distance, difference, messages) averaged over each episode, so this walks a VecEnv with the
recurrent state carried exactly as ``evaluate_policy`` does and averages every numeric ``info`` key.
"""

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv

from sb3_rmaddpg.common.vec_env import metric_keys


def evaluate_metrics(
    model: Any, env: VecEnv, n_eval_episodes: int = 100, deterministic: bool = True
) -> dict[str, np.ndarray]:
    """Run ``n_eval_episodes`` episodes spread over the envs (as SB3 does) and return, per episode,
    ``"reward"`` (the summed reward), ``"length"``, the episode mean of every numeric info key and,
    as ``"<key>_last"``, its value at the episode's end (as the algorithm logs them).

    :param model: anything with SB3's recurrent ``predict(obs, state, episode_start, deterministic)``
    """
    n_envs = env.num_envs
    targets = np.array([(n_eval_episodes + i) // n_envs for i in range(n_envs)])
    counts = np.zeros(n_envs, dtype=int)
    results: dict[str, list[float]] = {"reward": [], "length": []}
    sums: dict[str, np.ndarray] = {}
    returns, lengths = np.zeros(n_envs), np.zeros(n_envs)
    obs, state = env.reset(), None
    episode_start = np.ones(n_envs, dtype=bool)
    while (counts < targets).any():
        actions, state = model.predict(obs, state, episode_start, deterministic)
        obs, rewards, dones, infos = env.step(actions)
        returns += rewards
        lengths += 1
        for key in metric_keys(infos[0]):
            sums.setdefault(key, np.zeros(n_envs))
            sums[key] += [info.get(key, np.nan) for info in infos]
        for idx in np.flatnonzero(dones):
            if counts[idx] < targets[idx]:
                results["reward"].append(returns[idx])
                results["length"].append(lengths[idx])
                for key, total in sums.items():
                    results.setdefault(key, []).append(total[idx] / lengths[idx])
                    results.setdefault(f"{key}_last", []).append(infos[idx].get(key, np.nan))
                counts[idx] += 1
            returns[idx] = lengths[idx] = 0
            for total in sums.values():
                total[idx] = 0.0
        episode_start = dones
    return {key: np.asarray(values) for key, values in results.items()}
