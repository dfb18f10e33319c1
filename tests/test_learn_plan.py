"""What a newcomer's first runs do: one log row per interval, a warning for runs that never train, the
real step count, torch threads on CPU, and clear errors for set_env and EvalCallback."""

import warnings

import numpy as np
import pandas as pd
import pytest
import torch as th
from conftest import TINY, TINY_NET, arrival
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.logger import configure

from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env
from sb3_rmaddpg.common import learn_plan
from sb3_rmaddpg.common.learn_plan import plan_learn, resolve_torch_threads


def tiny_model(n_envs: int, **kwargs) -> RecurrentMADDPG:
    settings = {**TINY, **kwargs}
    return RecurrentMADDPG("MlpPolicy", arrival(n_envs), policy_kwargs=TINY_NET, seed=0, **settings)


@pytest.mark.parametrize(("log_interval", "rows"), [(1, 4), (4, 4), (16, 4), (32, 2), (64, 1)])
def test_one_dump_per_log_interval_whatever_the_number_of_envs(tmp_path, log_interval, rows):
    """16 envs end their 10-step episodes together every 160 steps: 4 such ends in 640 steps. SB3 dumps once
    per interval crossed (16 rows for log_interval=4); one row per step where an interval ends is what the
    table and TensorBoard should get."""
    model = tiny_model(16)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(640, log_interval=log_interval)
    progress = pd.read_csv(tmp_path / "progress.csv")
    assert len(progress) == rows
    assert progress["time/total_timesteps"].is_unique
    expected_episodes = [
        16 * k for k in range(1, 5) if (16 * k) // log_interval > (16 * (k - 1)) // log_interval
    ]
    assert progress["time/episodes"].tolist() == expected_episodes


def test_dump_logs_again_at_the_same_step_writes_nothing(tmp_path):
    model = tiny_model(16, train_freq=10)  # rollouts of 160 steps, as long as the envs' episodes
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(160, log_interval=1)  # dumps at step 160, when the 16 episodes end
    model.dump_logs()
    assert len(pd.read_csv(tmp_path / "progress.csv")) == 1
    model.learn(160, reset_num_timesteps=False, log_interval=1000)
    model.dump_logs()  # a new step: a new row
    assert pd.read_csv(tmp_path / "progress.csv")["time/total_timesteps"].tolist() == [160, 320]


def test_a_run_that_ends_before_learning_starts_warns_once_and_says_what_to_pass():
    """The issue's case: 16 envs, rollouts of 100 steps each, learning_starts=3,200: learn(2000) runs 3,200
    steps and makes no update; 3,201 is the smallest total that trains."""
    kwargs = dict(learning_starts=3_200, batch_size=4, train_freq=100, gradient_steps=2, buffer_size=5_000)
    model = RecurrentMADDPG("MlpPolicy", make_arrival_vec_env(16, seed=0), policy_kwargs=TINY_NET, **kwargs)
    with pytest.warns(UserWarning, match="no updates") as record:
        model.learn(2000)
    assert len([w for w in record if "no updates" in str(w.message)]) == 1
    message = str(record[0].message)
    assert "runs 3,200 steps" in message and "total_timesteps >= 3,201" in message
    assert model.num_timesteps == 3_200 and model._n_updates == 0

    model = RecurrentMADDPG("MlpPolicy", make_arrival_vec_env(16, seed=0), policy_kwargs=TINY_NET, **kwargs)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*no updates.*")
        model.learn(3_201)
    assert model.num_timesteps == 4_800 and model._n_updates == 2


@pytest.mark.parametrize(
    ("n_envs", "train_freq", "learning_starts", "gradient_steps", "total", "resume"),
    [
        (16, 4, 8, 1, 100, 0),
        (3, 5, 40, 2, 61, 0),
        (2, 4, 0, 3, 9, 0),
        (4, 4, 30, 1, 33, 32),
        (1, 7, 20, -1, 50, 0),
    ],
)
def test_the_plan_matches_what_learn_does(n_envs, train_freq, learning_starts, gradient_steps, total, resume):
    model = tiny_model(
        n_envs, train_freq=train_freq, learning_starts=learning_starts, gradient_steps=gradient_steps
    )
    if resume:
        model.learn(resume)
    start, updates = model.num_timesteps, model._n_updates
    plan = plan_learn(start, start + total, n_envs, train_freq, learning_starts, gradient_steps)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.learn(total, reset_num_timesteps=not resume)
    assert (plan.start, plan.end, plan.updates) == (start, model.num_timesteps, model._n_updates - updates)
    first = plan_learn(start, start + plan.first_training_total, n_envs, train_freq, learning_starts, 1)
    before = plan_learn(start, start + plan.first_training_total - 1, n_envs, train_freq, learning_starts, 1)
    assert first.updates > 0 and before.updates == 0


def test_verbose_learn_says_how_many_steps_it_really_runs(capsys):
    model = tiny_model(16, verbose=1)
    model.learn(100)
    assert "learn(total_timesteps=100) runs 128 steps" in capsys.readouterr().out
    assert model.num_timesteps == 128


class RecordThreads(BaseCallback):
    def _on_step(self) -> bool:
        self.threads = th.get_num_threads()
        return True


@pytest.fixture
def two_threads(monkeypatch):
    """torch at 2 threads, as torch's own default would be on a 2-core machine (no one set it)."""
    previous = th.get_num_threads()
    th.set_num_threads(2)
    monkeypatch.setattr(learn_plan, "_THREADS_AT_IMPORT", 2)
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    yield
    th.set_num_threads(previous)


@pytest.mark.parametrize(("torch_threads", "inside"), [("auto", 1), (3, 3), (None, 2)])
def test_learn_runs_on_the_chosen_threads_and_restores_them(two_threads, torch_threads, inside):
    model = tiny_model(2, torch_threads=torch_threads)
    callback = RecordThreads()
    model.learn(16, callback=callback)
    assert callback.threads == inside
    assert th.get_num_threads() == 2


def test_auto_threads_leave_a_count_the_user_chose(two_threads, monkeypatch):
    cpu = th.device("cpu")
    assert resolve_torch_threads("auto", cpu) == 1
    th.set_num_threads(3)  # set by the user after importing sb3_rmaddpg
    assert resolve_torch_threads("auto", cpu) is None
    th.set_num_threads(2)
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert resolve_torch_threads("auto", cpu) is None
    assert resolve_torch_threads("auto", th.device("cuda")) is None  # GPUs: torch's own behaviour
    assert resolve_torch_threads(4, th.device("cuda")) is None


@pytest.mark.parametrize("bad", [0, -1, 1.5, "one", True])
def test_bad_torch_threads_are_refused(bad):
    with pytest.raises(ValueError, match="torch_threads must be 'auto', None or an int >= 1"):
        tiny_model(2, torch_threads=bad)


def test_set_env_with_another_number_of_envs_says_to_load_instead():
    model = tiny_model(2)
    with pytest.raises(ValueError, match=r"as many envs as the model has \(2\), got 4.*RecurrentMADDPG.load"):
        model.set_env(arrival(4))
    model.set_env(arrival(2))  # the same number is fine
    assert model.n_envs == 2


def test_eval_callback_on_the_batched_env_gives_no_warning(tmp_path):
    model = tiny_model(2, batch_size=2)  # as many episodes as are stored when training starts
    eval_env = make_arrival_vec_env(2, seed=5, max_steps=10)
    callback = EvalCallback(eval_env, eval_freq=20, n_eval_episodes=2, log_path=str(tmp_path), verbose=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.learn(80, callback=callback)
    results = np.load(tmp_path / "evaluations.npz")["results"]
    assert results.shape == (2, 2) and np.isfinite(results).all()
