"""The episode-metrics accumulator (``sb3_rmaddpg.common.metrics``) on hand-made infos, and the three places
that use it (the training log, ``evaluate_metrics``, the zoo's ``MetricEvalCallback``) agreeing on the same
episodes."""

import numpy as np
import pytest
from gymnasium import Env, spaces
from stable_baselines3.common.logger import configure
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env
from sb3_rmaddpg.common.evaluation import evaluate_metrics
from sb3_rmaddpg.common.metrics import EpisodeMetrics
from sb3_rmaddpg.zoo.callbacks import MetricEvalCallback


def test_means_and_last_values_of_episodes_ending_at_different_steps() -> None:
    metrics = EpisodeMetrics(3)
    # env 0: episodes of 2 steps; env 1: one of 3 steps; env 2: never ends here
    steps = [
        ([{"d": 1.0, "n": 1}, {"d": 10.0, "n": 0}, {"d": 5.0, "n": 7}], [False, False, False]),
        ([{"d": 3.0, "n": 2}, {"d": 20.0, "n": 1}, {"d": 5.0, "n": 7}], [True, False, False]),
        ([{"d": 4.0, "n": 0}, {"d": 60.0, "n": 4}, {"d": 5.0, "n": 7}], [False, True, False]),
        ([{"d": 8.0, "n": 3}, {"d": 1.0, "n": 0}, {"d": 5.0, "n": 7}], [True, False, False]),
    ]
    ended = [metrics.add(infos, dones) for infos, dones in steps]
    assert [[episode.env for episode in step] for step in ended] == [[], [0], [1], [0]]
    first, second = ended[1][0], ended[3][0]
    assert first.means == {"d": 2.0, "n": 1.5} and first.last == {"d": 3.0, "n": 2}
    assert second.means == {"d": 6.0, "n": 1.5} and second.last == {"d": 8.0, "n": 3}
    assert ended[2][0].means == {"d": 30.0, "n": 5 / 3} and ended[2][0].last == {"d": 60.0, "n": 4}
    # env 1's sums restarted at its episode's end: one step of its next episode so far
    after, still = metrics.add(
        [{"d": 0.0, "n": 0}, {"d": 3.0, "n": 0}, {"d": 5.0, "n": 7}], [False, True, True]
    )
    assert after.env == 1 and after.means == {"d": 2.0, "n": 0.0}
    assert still.env == 2 and still.means == {"d": 5.0, "n": 7.0} and still.last == {"d": 5.0, "n": 7}


def test_one_env_at_a_time_gives_what_the_whole_batch_gives() -> None:
    rng = np.random.default_rng(0)
    batched, single = EpisodeMetrics(4), EpisodeMetrics(4)
    for _ in range(40):
        infos = [{"a": float(rng.normal()), "b": int(rng.integers(9)), "flag": True} for _ in range(4)]
        dones = rng.random(4) < 0.2
        whole = batched.add(infos, dones)
        parts = [
            episode for env in range(4) for episode in single.add([infos[env]], [dones[env]], envs=[env])
        ]
        assert whole == parts
        assert all(set(episode.means) == {"a", "b"} for episode in whole)  # flags are not metrics


def test_missing_values_are_nan_and_new_keys_restart_the_sums() -> None:
    metrics = EpisodeMetrics(2)
    (episode,) = metrics.add([{"d": 1.0}, {}], [False, True])
    assert episode.env == 1 and np.isnan(episode.means["d"]) and np.isnan(episode.last["d"])
    metrics.add([{"d": 1.0}, {"d": 1.0}], [False, False])
    (episode,) = metrics.add([{"e": 4.0}, {"e": 2.0}], [True, False])  # another metric: counting restarts
    assert episode.means == {"e": 4.0}
    assert EpisodeMetrics(2).add([{"success": True}, {}], [True, True]) == []  # no metrics at all


class Ramp(Env):
    """Two agents whose info does not depend on their actions: ``t`` and ``t**2`` at step ``t`` of an
    episode of ``length`` steps, so every policy sees the same per-episode means."""

    observation_space = spaces.Box(-1.0, 1.0, shape=(2, 2), dtype=np.float32)
    action_space = spaces.MultiDiscrete([2, 2])

    def __init__(self, length: int) -> None:
        self.length, self.t = length, 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros((2, 2), np.float32), {}

    def step(self, action):
        self.t += 1
        info = {"t": float(self.t), "square": self.t**2}
        return np.zeros((2, 2), np.float32), 0.0, False, self.t == self.length, info


LENGTHS = (2, 3, 5)


def ramp_env() -> DummyVecEnv:
    return DummyVecEnv([lambda length=length: Ramp(length) for length in LENGTHS])


def test_training_log_and_evaluation_give_the_same_means_on_the_same_episodes() -> None:
    model = RecurrentMADDPG(
        "MlpPolicy", ramp_env(), learning_starts=10**6, train_freq=1, batch_size=4, seed=0
    )
    model.learn(30 * len(LENGTHS))  # 30 steps of each env: 15, 10 and 6 episodes
    counts = {length: 30 // length for length in LENGTHS}
    trained = {key: sorted(model.ep_metric_buffer[key]) for key in ("t", "square", "t_last", "square_last")}
    expected = {
        "t": sorted(m for n in LENGTHS for m in [(n + 1) / 2] * counts[n]),
        "square": sorted(m for n in LENGTHS for m in [(n + 1) * (2 * n + 1) / 6] * counts[n]),
        "t_last": sorted(float(n) for n in LENGTHS for _ in range(counts[n])),
        "square_last": sorted(float(n * n) for n in LENGTHS for _ in range(counts[n])),
    }
    assert trained == expected
    evaluated = evaluate_metrics(model, ramp_env(), n_eval_episodes=6)  # two episodes of each env
    by_length = dict(zip(evaluated["length"].astype(int), zip(evaluated["t"], evaluated["square"])))
    for length in LENGTHS:
        assert by_length[length] == ((length + 1) / 2, (length + 1) * (2 * length + 1) / 6)
        assert by_length[length][0] in model.ep_metric_buffer["t"]
    assert sorted(evaluated["t_last"]) == sorted(2 * [float(n) for n in LENGTHS])


@pytest.mark.parametrize("n_eval_envs", [1, 3])
def test_zoo_callback_logs_the_means_evaluate_metrics_returns(n_eval_envs: int) -> None:
    env_kwargs = {"observability": "partial", "comm_budget": 5, "max_steps": 10}
    model = RecurrentMADDPG("LstmPolicy", make_arrival_vec_env(2, seed=0, **env_kwargs), seed=0)
    callback = MetricEvalCallback(
        make_arrival_vec_env(n_eval_envs, seed=7, **env_kwargs), n_eval_episodes=4, eval_freq=1, verbose=0
    )
    model.set_logger(configure(None, []))
    callback.init_callback(model)
    callback.on_step()  # one evaluation, as EvalCallback runs it every eval_freq steps of learn
    metrics = evaluate_metrics(
        model, make_arrival_vec_env(n_eval_envs, seed=7, **env_kwargs), n_eval_episodes=4
    )
    assert set(callback.last_metrics) == {"team_dist", "team_diff", "budget_left", "messages_sent"}
    for key, value in callback.last_metrics.items():
        assert value == float(metrics[key].mean())
    assert callback.last_mean_reward == pytest.approx(float(metrics["reward"].mean()), rel=1e-6)
