"""Write the saved-model fixtures that ``tests/test_policies.py`` loads: models saved by an older sb3-rmaddpg.

The fixtures were written with the code of commit c8f862f (before the policy contract of issue 14), so the
test proves that zips saved before that change still load and act as they did::

    mkdir /tmp/old && git archive c8f862f | tar -x -C /tmp/old
    PYTHONPATH=/tmp/old python tests/data/make_legacy_models.py

For each of ``LstmPolicy`` and ``MlpPolicy`` a tiny model learns 40 steps of the arrival env and is saved
twice, whole (``model.save``) and as its policy alone (``model.policy.save``); ``legacy_actions.npz`` holds
the observations of a short trajectory with resets, and the deterministic actions and final actor state
that the saved model's ``predict`` gave along it (state carried, ``episode_start`` passed), at save time.
"""

import pathlib

import numpy as np
import torch as th

import sb3_rmaddpg
from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env

HERE = pathlib.Path(__file__).parent
POLICIES = ("LstmPolicy", "MlpPolicy")
STEPS = 12


def trajectory(n_envs: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Observations ``(STEPS, n_envs, n_agents, obs_dim)`` and episode starts ``(STEPS, n_envs)`` of
    seeded random actions, with episodes of 5 steps so that states are reset along the way."""
    env = make_arrival_vec_env(n_envs, seed=3, max_steps=5)
    rng = np.random.default_rng(0)
    obs, starts = env.reset(), np.ones(n_envs, dtype=bool)
    observations, episode_starts = [], []
    for _ in range(STEPS):
        observations.append(obs)
        episode_starts.append(starts)
        actions = rng.integers(0, env.action_space.nvec, size=(n_envs, *env.action_space.shape))
        obs, _, starts, _ = env.step(actions)
    return np.stack(observations), np.stack(episode_starts)


def main() -> None:
    th.manual_seed(0)
    observations, episode_starts = trajectory()
    expected = {"observations": observations, "episode_starts": episode_starts}
    for name in POLICIES:
        model = RecurrentMADDPG(
            name,
            make_arrival_vec_env(2, seed=0, max_steps=10),
            policy_kwargs={"net_arch": [16], "lstm_hidden_size": 8},
            learning_starts=8,
            batch_size=4,
            train_freq=4,
            buffer_size=1_000,
            seed=0,
        )
        model.learn(40)
        model.save(HERE / f"legacy_{name}.zip")
        model.policy.save(HERE / f"legacy_{name}_policy.zip")
        state, actions = None, []
        for obs, starts in zip(observations, episode_starts):
            action, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
            actions.append(action)
        expected[f"{name}_actions"] = np.stack(actions)
        expected[f"{name}_state_h"], expected[f"{name}_state_c"] = state
    np.savez_compressed(HERE / "legacy_actions.npz", **expected)
    print(f"written with sb3_rmaddpg from {sb3_rmaddpg.__file__}")


if __name__ == "__main__":
    main()
