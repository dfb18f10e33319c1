"""The zoo beyond the arrival task and the repository: tuning a PettingZoo (mpe2) task end to end, the
installed command run from another folder, a worker whose trials all fail, and a worker killed with
SIGKILL the moment Optuna's ask has created its trial."""

import contextlib
import io
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import optuna
import pandas as pd
import pytest
import yaml
from optuna.trial import TrialState

from sb3_rmaddpg.zoo import enjoy, train, tune, utils, worker
from sb3_rmaddpg.zoo.utils import fail_orphaned_trials, make_storage

pytest.importorskip("mpe2", reason="the mpe2 tasks come with the extra: pip install -e '.[extra]'")

ROOT = Path(__file__).resolve().parents[1]
SPREAD = "mpe2.simple_spread_v4"
#: Trials of a few seconds on simple_spread: 2 agents, 10-step episodes, 200 steps of 2 envs.
TINY_SPREAD = [
    *("--env", SPREAD, "--env-kwargs", "N:2", "max_cycles:10"),
    *("--hyperparams", "n_envs:2", "learning_starts:40", "train_freq:10"),
    *("--batch-sizes", "4", "--n-timesteps", "200", "--n-evaluations", "2", "--eval-episodes", "2"),
    *("--n-startup-trials", "1", "--num-threads", "1", "--pruner", "none"),
]


def quietly(main, argv: list[str]) -> tuple[object, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        result = main(argv)
    return result, out.getvalue()


def test_tune_and_train_an_mpe2_task(tmp_path: Path) -> None:
    study, out = quietly(tune.main, [*TINY_SPREAD, "--n-trials", "2", "--log-folder", str(tmp_path)])
    assert study.study_name == f"rmaddpg-{SPREAD}"
    trials = study.get_trials(states=(TrialState.COMPLETE,))
    assert [t.number for t in trials] == [0, 1]
    for trial in trials:
        assert trial.value == pytest.approx(trial.user_attrs["eval_reward"])
        assert list(trial.intermediate_values) == [1, 2]
        # the file's entry for the task, with --hyperparams over it
        assert trial.user_attrs["hyperparams"]["policy"] == "LstmPolicy"
        assert trial.user_attrs["hyperparams"]["n_envs"] == 2
    assert study.user_attrs["config"]["env"] == SPREAD
    assert f"with entry '{SPREAD}', up to 2 trial(s) here of 200 timesteps" in out
    entry = yaml.safe_load(out[out.index(f"{SPREAD}:") :].split("\n\n")[0])[SPREAD]
    assert entry["batch_size"] == 4 and entry["env_kwargs"] == {"N": 2, "max_cycles": 10}
    # the file's entry says 2,000,000 steps; the trials ran --n-timesteps 200 (whole rollouts of 20 steps)
    study_dir = tmp_path / "rmaddpg" / "studies" / study.study_name
    assert f"Report of study {study.study_name!r} in {study_dir}/: trials.csv" in out
    csv = pd.read_csv(study_dir / "trials.csv")
    assert list(csv["user_attrs_timesteps_run"]) == [200, 200]
    assert all(yaml.safe_load(h)["n_timesteps"] == 200 for h in csv["user_attrs_hyperparams"])

    journal = study_dir / "journal.log"
    run, out = quietly(
        train.main,
        [
            *("--env", SPREAD, "--env-kwargs", "N:2", "max_cycles:10", "--n-timesteps", "80"),
            *("--trial-id", "best", "--storage", str(journal), "--study-name", study.study_name),
            *("--eval-freq", "40", "--eval-episodes", "2", "--log-folder", str(tmp_path), "-v", "0"),
        ],
    )
    best = study.best_trial
    assert f"Best trial of study {study.study_name!r}: {best.number}" in out and "Note:" not in out
    config = yaml.safe_load((run / "config.yml").read_text())
    assert config["learning_rate"] == best.params["learning_rate"] and config["n_timesteps"] == 80
    model = utils.ALGOS["rmaddpg"].load(run / f"{SPREAD}.zip")
    assert model.policy.joint.agents == ["agent_0", "agent_1"]

    # enjoy finds the latest run and its env kwargs, plays it greedily and saves the frames
    gif = tmp_path / "spread.gif"
    episodes, out = quietly(enjoy.main, ["--env", SPREAD, "-f", str(tmp_path), "-n", "2", "--gif", str(gif)])
    assert f"{run / SPREAD}.zip: 2 episode(s) of {SPREAD} with env_kwargs {{'N': 2, 'max_cycles': 10}}" in out
    assert [episode["length"] for episode in episodes] == [10, 10]
    for k, episode in enumerate(episodes):
        assert set(episode["agent_returns"]) == {"agent_0", "agent_1"}
        assert f"episode {k}: return {episode['return']:.3f}, 10 steps; agent_0 " in out
    assert gif.read_bytes().startswith(b"GIF8")
    again, _ = quietly(enjoy.main, ["--env", SPREAD, "-f", str(tmp_path), "-n", "2", "--exp-id", "1"])
    assert again == episodes  # greedy play on the same seeded episodes


def test_the_installed_command_runs_from_another_folder(tmp_path: Path) -> None:
    command = shutil.which("rmaddpg-zoo-tune", path=str(Path(sys.executable).parent))
    if command is None:
        pytest.skip("rmaddpg-zoo-tune is not installed next to this Python: pip install -e . creates it")
    env = {key: value for key, value in os.environ.items() if key != "PYTHONPATH"}  # not the checkout
    help_text = subprocess.run([command, "--help"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert help_text.returncode == 0, help_text.stderr
    assert help_text.stdout.startswith("usage: rmaddpg-zoo-tune ")
    assert "trials of this process at most (default: 50)" in " ".join(help_text.stdout.split())
    assert "``" not in help_text.stdout and ":mod:" not in help_text.stdout  # no reStructuredText

    result = subprocess.run(
        [command, *TINY_SPREAD, "--n-trials", "1", "--study-name", "installed"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    journal = tmp_path / "logs" / "rmaddpg" / "studies" / "installed" / "journal.log"
    study = optuna.load_study(study_name="installed", storage=make_storage(str(journal)))
    assert [t.state for t in study.trials] == [TrialState.COMPLETE]


def test_the_repository_shim_keeps_python_m_zoo(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "zoo.train", "--help"], cwd=ROOT, capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("usage: python -m zoo.train ")


def test_a_worker_whose_trials_all_fail_exits_non_zero_and_records_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*args: object, **kwargs: object) -> object:
        raise ValueError("tau must be in (0, 1], got 5")  # as a bad value the algorithm refuses

    storage = ["--storage", str(tmp_path / "journal.log"), "--study-name", "s", "--log-folder", str(tmp_path)]
    with monkeypatch.context() as patch:
        patch.setattr(worker, "make_model", broken)
        with pytest.raises(SystemExit) as raised:
            quietly(tune.main, [*TINY_SPREAD, *storage, "--n-trials", "2"])
    assert raised.value.code == (
        "All 2 trial(s) of this worker failed: "
        "{0: 'ValueError: tau must be in (0, 1], got 5', 1: 'ValueError: tau must be in (0, 1], got 5'}"
    )
    study = optuna.load_study(study_name="s", storage=make_storage(storage[1]))
    assert "config" not in study.user_attrs  # no trial started cleanly: nothing to refuse a rerun on

    # the corrected rerun, with other settings, is accepted and records its own
    study, _ = quietly(tune.main, [*TINY_SPREAD, *storage, "--n-trials", "1", "--n-evaluations", "1"])
    assert [t.state for t in study.trials] == [TrialState.FAIL, TrialState.FAIL, TrialState.COMPLETE]
    assert study.user_attrs["config"]["n_evaluations"] == 1


#: A zoo worker killed by SIGKILL the instant Optuna's ask() has created its trial, before its objective
#: starts.
KILLED_AFTER_ASK = textwrap.dedent(
    """
    import os, signal, sys
    import optuna
    from sb3_rmaddpg.zoo import tune

    ask = optuna.Study.ask

    def ask_then_die(self, *args, **kwargs):
        trial = ask(self, *args, **kwargs)
        os.kill(os.getpid(), signal.SIGKILL)

    optuna.Study.ask = ask_then_die
    tune.main(sys.argv[1:])
    """
)


def storage_url(kind: str, tmp_path: Path) -> str:
    return str(tmp_path / "journal.log") if kind == "journal" else f"sqlite:///{tmp_path / 'study.db'}"


@pytest.mark.parametrize("kind", ["journal", "sqlite"])
def test_a_worker_killed_right_after_ask_is_known_dead_at_once(kind: str, tmp_path: Path) -> None:
    """The worker is recorded in the write that creates the trial: killed before its objective ran, it
    leaves a trial the next worker fails and retries at once, without a grace period to wait out."""
    url = storage_url(kind, tmp_path)
    common = [*TINY_SPREAD, "--storage", url, "--study-name", "s", "--max-total-trials", "2"]
    killed = subprocess.Popen(
        [sys.executable, "-c", KILLED_AFTER_ASK, *common, "--log-folder", str(tmp_path / "killed")],
        stderr=subprocess.PIPE,
        text=True,
    )
    _, stderr = killed.communicate(timeout=300)
    assert killed.returncode == -signal.SIGKILL, stderr[-3000:]
    study = optuna.load_study(study_name="s", storage=make_storage(url))
    (orphan,) = study.trials
    assert orphan.state == TrialState.RUNNING and orphan.params == {}  # killed before it sampled
    assert orphan.user_attrs["pid"] == killed.pid
    if kind == "sqlite":  # Optuna's first heartbeat, so that another host's worker finds it stale too
        from optuna.storages._rdb import models

        rdb = study._storage._backend  # type: ignore[attr-defined]
        with rdb.scoped_session() as session:
            assert models.TrialHeartbeatModel.where_trial_id(orphan._trial_id, session) is not None

    study, out = quietly(tune.main, [*common, "--n-trials", "5", "--log-folder", str(tmp_path / "next")])
    assert "Marked FAIL the trials of exited workers: [0]" in out
    assert [t.state for t in study.trials] == [TrialState.FAIL, TrialState.COMPLETE, TrialState.COMPLETE]
    assert study.trials[0].user_attrs["fail_reason"].startswith(f"orphaned: its worker (pid {killed.pid} on ")
    assert study.trials[1].system_attrs["failed_trial"] == 0  # the retry, run first


@pytest.mark.filterwarnings("ignore:Heartbeat of storage is supposed to be used with Study.optimize")
@pytest.mark.parametrize("kind", ["journal", "sqlite"])
def test_a_trial_without_a_recorded_worker_is_orphaned_after_the_grace(
    kind: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A RUNNING trial that ``ask`` did not make (added whole, so no worker recorded) may be a live
    worker's until :data:`~sb3_rmaddpg.zoo.utils.ORPHAN_GRACE_SECONDS` have passed, then is failed and
    retried."""
    study = optuna.create_study(study_name="s", storage=make_storage(storage_url(kind, tmp_path)))
    study.add_trial(optuna.trial.create_trial(state=TrialState.RUNNING))
    assert "pid" not in study.trials[0].user_attrs
    assert fail_orphaned_trials(study) == []

    monkeypatch.setattr(utils, "ORPHAN_GRACE_SECONDS", 0.5)
    time.sleep(0.6)
    assert fail_orphaned_trials(study) == [0]
    assert [t.state for t in study.trials] == [TrialState.FAIL, TrialState.WAITING]
    reason = study.trials[0].user_attrs["fail_reason"]
    assert reason == "orphaned: no worker recorded within 0.5 s of its start"

    taken = study.ask()  # the retry, taken from the queue: its worker recorded as it is
    assert taken.number == 1 and study.trials[1].user_attrs["pid"] == os.getpid()
