"""The hyperparameter zoo end to end, on tiny budgets: studies on the embedded journal storage and on a
PostgreSQL server started here, several workers on one study, failing trials, workers killed mid-trial
and their trials retried, and training from the hyperparameter file or from a trial."""

import argparse
import contextlib
import glob
import io
import json
import os
import pwd
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import optuna
import pytest
import yaml
from optuna.trial import TrialState
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_rmaddpg.zoo import compare_defaults, enjoy, train, tune
from sb3_rmaddpg.zoo import worker as zoo_worker
from sb3_rmaddpg.zoo.cli import StoreDict
from sb3_rmaddpg.zoo.study import StudyFull, check_room
from sb3_rmaddpg.zoo.utils import (
    ALGOS,
    RUN_KEYS,
    ZooEnv,
    fail_orphaned_trials,
    journal_heartbeat,
    make_model,
    make_storage,
    read_hyperparams,
    resolve_env,
    retry_trial,
)

ROOT = Path(__file__).resolve().parents[1]

ENV_ID = "sb3_rmaddpg/SimultaneousArrival-v0"
#: Trials of a few seconds: 20-step episodes, 300 steps of 2 envs, an update every 20 steps.
TINY = [
    "--env-kwargs",
    "max_steps:20",
    "--hyperparams",
    "n_envs:2",
    "learning_starts:100",
    "train_freq:20",
    "--batch-sizes",
    "4",
    "8",
    "--n-timesteps",
    "600",
    "--n-evaluations",
    "2",
    "--eval-episodes",
    "4",
    "--n-startup-trials",
    "1",
    "--num-threads",
    "1",
]
FINISHED = (TrialState.COMPLETE, TrialState.PRUNED)


def run_tune(*args: str) -> tuple[optuna.Study, str]:
    """``zoo.tune`` in this process, with its printed output."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        study = tune.main([*TINY, *args])
    return study, out.getvalue()


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory: pytest.TempPathFactory) -> tuple[optuna.Study, str, Path]:
    """Two trials in two threads on the default storage, minimising the per-step team distance (no
    pruning, so that both complete)."""
    logs = tmp_path_factory.mktemp("logs")
    study, out = run_tune(
        *("--n-trials", "2", "--n-jobs", "2", "--metric", "team_dist", "--pruner", "none"),
        *("--log-folder", str(logs)),
    )
    return study, out, logs


def test_env_kwargs_are_python_literals_or_words() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--env-kwargs", nargs="*", action=StoreDict, default={})
    pairs = ["observability:partial", "comm_budget:20", "max_steps:1e2", "reward:None", "x:[1, 2]"]
    assert parser.parse_args(["--env-kwargs", *pairs]).env_kwargs == {
        "observability": "partial",
        "comm_budget": 20,
        "max_steps": 100.0,
        "reward": None,
        "x": [1, 2],
    }
    with pytest.raises(SystemExit):
        parser.parse_args(["--env-kwargs", "no_colon"])


def test_tiny_study_on_the_embedded_storage(tiny_study: tuple[optuna.Study, str, Path]) -> None:
    study, out, logs = tiny_study
    study_dir = logs / "rmaddpg" / "studies" / f"rmaddpg-{ENV_ID.replace('/', '-')}"
    assert (study_dir / "journal.log").is_file()
    trials = study.get_trials(states=(TrialState.COMPLETE,))
    assert [t.number for t in trials] == [0, 1]
    for trial in trials:
        assert trial.value == pytest.approx(-trial.user_attrs["eval_team_dist"])
        assert {"learning_rate", "tau", "batch_size"} == set(trial.params)
        assert trial.user_attrs["hyperparams"]["batch_size"] == trial.params["batch_size"]
        assert list(trial.intermediate_values) == [1, 2]  # both evaluations were reported
    best = study.best_trial
    assert f"Best trial: {best.number}" in out and f"Value: {best.value}" in out
    assert f"learning_rate: {best.params['learning_rate']}" in out
    csv = (study_dir / "trials.csv").read_text().splitlines()
    assert len(csv) == 3 and "user_attrs_eval_team_dist" in csv[0]
    for png in ("optimization_history.png", "param_importances.png"):
        assert (study_dir / png).read_bytes().startswith(b"\x89PNG")


def test_only_workers_with_the_same_settings_join(tiny_study: tuple[optuna.Study, str, Path]) -> None:
    _, _, logs = tiny_study
    with pytest.raises(SystemExit, match="n_timesteps"):
        run_tune("--metric", "team_dist", "--log-folder", str(logs), "--n-timesteps", "900")
    with pytest.raises(SystemExit, match="learning_starts"):
        run_tune("--metric", "team_dist", "--log-folder", str(logs), "--hyperparams", "n_envs:2")
    # A sampled value in the file (as after committing tuned values) changes no trial: it may join (and,
    # the study being full, has nothing to do).
    hyperparams = ["--hyperparams", "n_envs:2", "learning_starts:100", "train_freq:20", "learning_rate:0.5"]
    _, out = run_tune(
        "--metric", "team_dist", "--log-folder", str(logs), "--max-total-trials", "2", *hyperparams
    )
    assert "already has 2 trials done or running: nothing to do" in out


def test_diverging_and_crashing_trials_do_not_stop_the_study(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    storage = str(tmp_path / "journal.log")
    study = optuna.create_study(study_name="faults", storage=make_storage(storage), direction="maximize")
    study.enqueue_trial({"learning_rate": 1e30})  # Adam's first step makes the weights overflow

    def crash_trial_1(algo: str, hyperparams: dict, env: object, seed: int, **kwargs: object) -> object:
        if seed == 1:  # trial 1 (seeds are --seed 0 + trial number)
            raise RuntimeError("simulated crash")
        return make_model(algo, hyperparams, env, seed, **kwargs)

    monkeypatch.setattr(zoo_worker, "make_model", crash_trial_1)
    with pytest.warns(UserWarning, match="out of range"):
        study, out = run_tune(
            "--storage", storage, "--study-name", "faults", "--n-trials", "3", "--log-folder", str(tmp_path)
        )
    pruned, failed, complete = study.trials
    assert pruned.state == TrialState.PRUNED
    assert pruned.user_attrs["fail_reason"].startswith("diverged: Update 0 would have made the")
    assert failed.state == TrialState.FAIL
    assert failed.user_attrs["fail_reason"] == "RuntimeError: simulated crash"
    assert complete.state == TrialState.COMPLETE and study.best_trial.number == 2
    assert complete.value == pytest.approx(complete.user_attrs["eval_reward"])
    assert "Parameter importances skipped: 1 complete trial(s), 2 needed" in out


def test_a_new_study_is_announced_once_and_reported_beside_its_journal(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """Optuna says "A new study created" when the study is made; opening it a second time in the same run
    added "Using an existing study". The report lands beside the journal file the command was given, in a
    folder of its name, and the command says where."""
    journal = tmp_path / "studies" / "tiny.log"
    with caplog.at_level(
        "INFO", logger="optuna"
    ):  # pytest's handler joins Optuna's (which does not propagate)
        _, out = run_tune("--storage", str(journal), "--study-name", "tiny", "--n-trials", "1")
    said = [record.getMessage() for record in caplog.records if "study" in record.getMessage()]
    assert len(said) == 1 and said[0].startswith("A new study created"), said
    report = tmp_path / "studies" / "tiny"
    assert f"Report of study 'tiny' in {report}/: trials.csv, optimization_history.png" in out
    assert (report / "trials.csv").is_file() and not (tmp_path / "logs").exists()


def test_an_entrys_env_kwargs_are_the_base_of_the_command_lines(tmp_path: Path) -> None:
    """As in rl-zoo's files, an entry may hold env_kwargs; --env-kwargs is laid over them."""
    conf = tmp_path / "conf.yml"
    entry = {"n_timesteps": 160, "n_envs": 2, "learning_starts": 40, "batch_size": 4, "train_freq": 20}
    conf.write_text(yaml.safe_dump({ENV_ID: {**entry, "env_kwargs": {"max_steps": 20, "comm_budget": 3}}}))
    args = train.parse_args(["--conf-file", str(conf), "--env-kwargs", "comm_budget:5"])
    assert args.env_kwargs == {"max_steps": 20, "comm_budget": 5} and "env_kwargs" not in args.base
    conf.write_text(yaml.safe_dump({ENV_ID: {**entry, "env_kwargs": [20]}}))
    with pytest.raises(SystemExit):
        train.parse_args(["--conf-file", str(conf)])


def run_workers(storage: str, tmp_path: Path, max_total: int, *args: str) -> optuna.Study:
    """Two ``python -m zoo.tune`` processes on one study at once, each with its own log folder (as on
    two machines), each allowed all the trials, the study capped at ``max_total``."""
    workers = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "zoo.tune",
                *TINY,
                *args,
                "--storage",
                storage,
                "--study-name",
                "shared",
                "--n-trials",
                str(max_total),
                "--max-total-trials",
                str(max_total),
                "--log-folder",
                str(tmp_path / f"worker{k}"),
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for k in range(2)
    ]
    for worker in workers:
        out = worker.communicate(timeout=240)[0]
        assert worker.returncode == 0, out
    return optuna.load_study(study_name="shared", storage=make_storage(storage))


def assert_exactly(study: optuna.Study, n: int) -> None:
    """``n`` trials finished, numbered 0..n-1; anything else is a surplus trial closed untrained."""
    finished = [t for t in study.trials if t.state in FINISHED]
    assert sorted(t.number for t in finished) == list(range(n))
    numbers = [t.number for t in study.trials]
    assert len(set(numbers)) == len(numbers)
    for trial in study.trials:
        if trial.state not in FINISHED:
            assert trial.state == TrialState.FAIL, trial
            assert trial.user_attrs["fail_reason"].startswith("surplus"), trial.user_attrs
    for trial in finished:  # the last report is the last evaluation's reward (PRUNED trials have no value)
        last = trial.intermediate_values[max(trial.intermediate_values)]
        assert last == pytest.approx(trial.user_attrs["eval_reward"])


def test_two_workers_share_a_journal_file(tmp_path: Path) -> None:
    journal = str(tmp_path / "shared.log")
    study = run_workers(journal, tmp_path, 3, "--sampler", "random", "--pruner", "halving")
    assert_exactly(study, 3)


def _server_binaries() -> Path | None:
    found = sorted(glob.glob("/usr/lib/postgresql/*/bin/pg_ctl"))
    path = found[-1] if found else shutil.which("pg_ctl")
    return Path(path).parent if path and (Path(path).parent / "initdb").exists() else None


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.fixture(scope="module")
def postgres_url() -> Iterator[str]:
    """A PostgreSQL server of its own, on a free loopback port, stopped and deleted afterwards."""
    pytest.importorskip("psycopg", reason="psycopg (v3) is needed to reach PostgreSQL")
    bindir = _server_binaries()
    if bindir is None:
        pytest.skip("no PostgreSQL server binaries (initdb, pg_ctl) on this machine")
    root = Path(tempfile.mkdtemp(prefix="zoo-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:  # the server refuses to run as root
        try:
            account = pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and there is no 'postgres' user to run the server as")
        os.chown(root, account.pw_uid, account.pw_gid)
        as_user = ["runuser", "-u", "postgres", "--"]
    data, port = root / "data", _free_port()
    pg_ctl = [*as_user, str(bindir / "pg_ctl"), "-D", str(data), "-w"]
    subprocess.run(
        [*as_user, str(bindir / "initdb"), "-D", str(data), "-A", "trust", "-U", "zoo", "--no-sync"],
        check=True,
        capture_output=True,
    )
    options = f"-p {port} -k {root} -c listen_addresses=127.0.0.1 -c fsync=off"
    start = [*pg_ctl, "-l", str(root / "log"), "-o", options, "start"]
    subprocess.run(start, check=True, capture_output=True)
    try:
        url = f"postgresql+psycopg://zoo@127.0.0.1:{port}/postgres"
        # Optuna creates its tables on first use; two workers doing so at the same moment collide.
        optuna.storages.RDBStorage(url).remove_session()
        yield url
    finally:
        subprocess.run([*pg_ctl, "-m", "fast", "stop"], capture_output=True)
        shutil.rmtree(root, ignore_errors=True)


def test_two_workers_share_a_postgres_server(postgres_url: str, tmp_path: Path) -> None:
    study = run_workers(postgres_url, tmp_path, 3)
    assert_exactly(study, 3)
    assert study.user_attrs["config"]["env_kwargs"] == {"max_steps": 20}


def test_a_surplus_trial_is_closed_untrained() -> None:
    study = optuna.create_study()
    study.ask(), study.ask()  # two trials under way in other workers
    trained = []

    def objective(trial: optuna.Trial) -> float:
        check_room(trial, 3)
        trained.append(trial.number)
        return 0.0

    study.optimize(objective, n_trials=5, catch=(StudyFull,))
    assert trained == [2]
    assert len(study.trials) == 4  # the worker stopped at its surplus trial
    surplus = study.trials[3]
    assert surplus.state == TrialState.FAIL
    assert surplus.user_attrs["fail_reason"] == "surplus: 3 trials before it fill --max-total-trials 3"


def test_trials_of_exited_workers_fail(tmp_path: Path) -> None:
    study = optuna.create_study(storage=make_storage(str(tmp_path / "journal.log")))
    exited = subprocess.Popen(["true"])
    exited.wait()
    orphan, alive = study.ask(), study.ask()
    for trial, pid in ((orphan, exited.pid), (alive, os.getpid())):
        trial.set_user_attr("host", socket.gethostname())
        trial.set_user_attr("pid", pid)
    assert fail_orphaned_trials(study) == [orphan.number]
    assert [t.state for t in study.trials] == [TrialState.FAIL, TrialState.RUNNING, TrialState.WAITING]
    assert study.trials[2].system_attrs == {"failed_trial": orphan.number, "retry_history": [orphan.number]}


def test_a_silent_journal_heartbeat_fails_the_trial_from_any_host(tmp_path: Path) -> None:
    study = optuna.create_study(storage=make_storage(str(tmp_path / "journal.log")))
    silent, beating = study.ask(), study.ask()
    for trial in (silent, beating):
        trial.suggest_float("x", 0.0, 1.0)
        trial.set_user_attr("host", "another-host")  # no pid this host can look up
        trial.set_user_attr("pid", 1)
    with journal_heartbeat(silent, 1):
        pass  # one beat, then silence: its worker died
    with journal_heartbeat(beating, 1):
        assert fail_orphaned_trials(study) == []  # within three beats both may be alive
        time.sleep(3.5)
        assert fail_orphaned_trials(study) == [silent.number]
    assert [t.state for t in study.trials] == [TrialState.FAIL, TrialState.RUNNING, TrialState.WAITING]
    failed, _, retry = study.trials
    reason = "orphaned: no heartbeat from its worker (pid 1 on another-host) for "
    assert failed.user_attrs["fail_reason"].startswith(reason)
    assert retry.params == failed.params and retry.user_attrs == {}  # not the dead worker's pid


@pytest.mark.filterwarnings("ignore::optuna.exceptions.ExperimentalWarning")
def test_retries_stop_at_max_retry() -> None:
    study = optuna.create_study()
    study.enqueue_trial({"x": 0.5})
    study.optimize(lambda trial: trial.suggest_float("x", 0.0, 1.0), n_trials=1)
    trial = study.trials[0]
    for number in (1, 2):  # the first try and its retry are killed
        retry_trial(study, trial, max_retry=2)
        trial = study.trials[number]
        assert trial.params == {"x": 0.5} and trial.system_attrs["retry_history"] == list(range(number))
    retry_trial(study, trial, max_retry=2)  # a third kill: two retries were enough
    assert len(study.trials) == 3
    assert optuna.storages.RetryFailedTrialCallback.retried_trial_number(trial) == 0  # Optuna reads it


#: A study of two trials that every worker may run all of, without pruning: finished means COMPLETE.
KILL_STUDY = [
    *("--study-name", "killed", "--max-total-trials", "2", "--n-trials", "2"),
    *("--sampler", "random", "--pruner", "none"),
]


def kill_mid_trial(storage: str, log_folder: Path) -> tuple[int, int]:
    """Start ``python -m sb3_rmaddpg.zoo.tune`` on ``storage`` and SIGKILL it once its trial is RUNNING
    with its params sampled (polling the storage); :return: the trial's number and the worker's pid."""
    command = [sys.executable, "-m", "sb3_rmaddpg.zoo.tune", *TINY, *KILL_STUDY, "--storage", storage]
    worker = subprocess.Popen(
        [*command, "--log-folder", str(log_folder)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    opened, deadline = make_storage(storage), time.monotonic() + 240
    try:
        while True:
            assert worker.poll() is None, f"it ended before it could be killed:\n{worker.stdout.read()}"
            assert time.monotonic() < deadline, "no trial started within 240 s"
            try:
                trials = optuna.load_study(study_name="killed", storage=opened).trials
            except KeyError:  # not created yet
                trials = []
            running = [t for t in trials if t.state == TrialState.RUNNING and "hyperparams" in t.user_attrs]
            if running:
                worker.send_signal(signal.SIGKILL)
                break
            time.sleep(0.05)
    finally:
        worker.kill()
        worker.communicate()
    assert worker.returncode == -signal.SIGKILL
    return running[0].number, worker.pid


@pytest.mark.parametrize("kind", ["journal", "postgres"])
def test_a_killed_workers_trial_is_retried_and_the_restart_loses_nothing(
    kind: str, tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    storage = str(tmp_path / "journal.log") if kind == "journal" else request.getfixturevalue("postgres_url")
    number, pid = kill_mid_trial(storage, tmp_path / "killed")
    study, out = run_tune(*KILL_STUDY, "--storage", storage, "--log-folder", str(tmp_path / "restart"))
    assert f"Marked FAIL the trials of exited workers: [{number}]" in out
    killed = study.trials[number]
    assert killed.state == TrialState.FAIL
    reason = f"orphaned: its worker (pid {pid} on {socket.gethostname()}) exited"
    assert killed.user_attrs["fail_reason"] == reason
    (retry,) = [t for t in study.trials if t.system_attrs.get("failed_trial") == number]
    assert retry.state == TrialState.COMPLETE and retry.params == killed.params
    assert retry.user_attrs["pid"] == os.getpid()
    complete = study.get_trials(states=(TrialState.COMPLETE,))
    assert len(complete) == 2 and len(study.trials) == 3  # the killed one, its retry and one more
    assert len({json.dumps(t.params, sort_keys=True) for t in complete}) == 2  # no trial ran twice


def _train(tmp_path: Path, *args: str) -> Path:
    with contextlib.redirect_stdout(io.StringIO()):
        return train.main(
            [
                "--env-kwargs",
                "max_steps:20",
                "--n-timesteps",
                "160",
                "--eval-freq",
                "80",
                "--eval-episodes",
                "2",
                "--log-folder",
                str(tmp_path),
                "-v",
                "0",
                *args,
            ]
        )


def test_train_reads_the_hyperparameter_file(tmp_path: Path) -> None:
    run = _train(tmp_path, "--hyperparams", "batch_size:4")
    expected = {**read_hyperparams("rmaddpg", ENV_ID)[0], "batch_size": 4, "n_timesteps": 160}
    assert run == tmp_path / "rmaddpg" / f"{ENV_ID.replace('/', '-')}_1"
    assert yaml.safe_load((run / "config.yml").read_text()) == expected
    assert yaml.safe_load((run / "args.yml").read_text())["env_kwargs"] == {"max_steps": 20}
    model = ALGOS["rmaddpg"].load(run / f"{ENV_ID.replace('/', '-')}.zip")
    assert model.learning_rate == expected["learning_rate"] and model.batch_size == 4
    assert list((run / "tensorboard_1").glob("events.out.tfevents.*"))
    assert (run / "best_model.zip").is_file()
    assert _train(tmp_path).name.endswith("_2")  # the next run gets the next folder


def test_train_maddpg_from_its_file(tmp_path: Path) -> None:
    run = _train(tmp_path, "--algo", "maddpg")
    assert yaml.safe_load((run / "config.yml").read_text()) == {
        **read_hyperparams("maddpg", ENV_ID)[0],
        "n_timesteps": 160,
    }
    model = ALGOS["maddpg"].load(run / f"{ENV_ID.replace('/', '-')}.zip")
    assert type(model).__name__ == "MADDPG" and not model.policy.recurrent_actor


def test_train_retrains_a_trial(tiny_study: tuple[optuna.Study, str, Path], tmp_path: Path) -> None:
    study, _, logs = tiny_study
    journal = next(logs.glob("rmaddpg/studies/*/journal.log"))
    run = _train(tmp_path, "--trial-id", "1", "--storage", str(journal), "--study-name", study.study_name)
    config = yaml.safe_load((run / "config.yml").read_text())
    trial = study.trials[1]
    assert config["learning_rate"] == trial.params["learning_rate"]
    assert config["n_envs"] == 2 and config["n_timesteps"] == 160


#: The heading over the entry that ``zoo.tune`` prints for the best trial.
ENTRY_HEADING = "Entry for the hyperparameter file (n_timesteps: the trial's budget):\n"
#: A short run's options, without --env-kwargs (unlike :func:`_train`'s).
SHORT_RUN = ["--eval-freq", "300", "--eval-episodes", "2", "-v", "0"]


def test_the_printed_best_entry_is_whole_and_trains_as_pasted(
    tiny_study: tuple[optuna.Study, str, Path], tmp_path: Path
) -> None:
    """Pasted into a file as printed, the entry trains: its n_timesteps (the trial's budget) and the
    study's env kwargs are in it."""
    study, out, _ = tiny_study
    printed = out.split(ENTRY_HEADING, 1)[1].split("\n\n", 1)[0]
    entry = yaml.safe_load(printed)[ENV_ID]
    assert entry["n_timesteps"] == 600 and entry["env_kwargs"] == {"max_steps": 20}
    assert entry["learning_rate"] == study.best_trial.params["learning_rate"]
    pasted = tmp_path / "pasted.yml"
    pasted.write_text(printed)
    with contextlib.redirect_stdout(io.StringIO()):
        run = train.main(["--conf-file", str(pasted), "--log-folder", str(tmp_path), *SHORT_RUN])
    assert yaml.safe_load((run / "config.yml").read_text())["n_timesteps"] == 600
    assert yaml.safe_load((run / "args.yml").read_text())["env_kwargs"] == {"max_steps": 20}


def test_train_best_takes_the_studys_env_kwargs(
    tiny_study: tuple[optuna.Study, str, Path], tmp_path: Path
) -> None:
    """The study tuned on 20-step episodes: ``--trial-id best`` trains on them as it takes the trial's
    values, and --env-kwargs still goes over them."""
    study, _, logs = tiny_study
    journal = next(logs.glob("rmaddpg/studies/*/journal.log"))
    trial = ["--trial-id", "best", "--storage", str(journal), "--study-name", study.study_name]
    run_args = [*trial, "--n-timesteps", "160", "--log-folder", str(tmp_path), *SHORT_RUN]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        run = train.main(run_args)
        overridden = train.main([*run_args, "--env-kwargs", "max_steps:10", "comm_budget:5"])
    assert yaml.safe_load((run / "args.yml").read_text())["env_kwargs"] == {"max_steps": 20}
    assert f"Env kwargs of study {study.study_name!r}: {{'max_steps': 20}}" in out.getvalue()
    recorded = yaml.safe_load((overridden / "args.yml").read_text())["env_kwargs"]
    assert recorded == {"max_steps": 10, "comm_budget": 5}
    assert "(--env-kwargs {'max_steps': 10} over the study's)" in out.getvalue()


def test_compare_defaults_measures_every_arm(tmp_path: Path) -> None:
    output = tmp_path / "compare.json"
    with contextlib.redirect_stdout(io.StringIO()):
        compare_defaults.main(
            [
                # 800 timesteps: a whole number of the paper arm's rounds (100 steps of 8 envs)
                *("--env-kwargs", "max_steps:20", "--n-timesteps", "800", "--eval-freq", "400"),
                *("--eval-episodes", "2", "--seeds", "0", "--output", str(output)),
                *("--arms", "tuned", "paper", "paper_values"),
            ]
        )
    result = json.loads(output.read_text())
    assert result["arms"]["paper"]["batch_size"] == 256 and result["arms"]["paper"]["sequence_length"] is None
    for arm in ("tuned", "paper", "paper_values"):
        (history,) = result["evaluations"][arm]
        assert [e["timesteps"] for e in history] == [400, 800]
        assert all("team_dist" in e for e in history)  # this evaluation's metrics, not the previous one's
        assert result["summary"][arm]["final_team_dist"]["mean"] == history[-1]["team_dist"]
    references = result["references"]
    assert references["greedy_to_goal"]["team_dist"] < references["stand_still"]["team_dist"]


def test_the_mpe2_entries_load_and_run_a_few_steps(tmp_path: Path) -> None:
    """Every mpe2 entry of the installed files builds its model on its env and trains a few rollouts."""
    found = []
    for algo in ALGOS:
        for env_id in (
            "mpe2.simple_speaker_listener_v4",
            "mpe2.simple_spread_v4",
            "mpe2.simple_reference_v3",
        ):
            hyperparams, entry = read_hyperparams(algo, env_id)
            if entry != env_id:
                continue
            env = resolve_env(env_id).with_wrappers(hyperparams.get("env_wrapper"), entry).make(2, 0, {})
            settings = {k: v for k, v in hyperparams.items() if k not in RUN_KEYS}
            model = ALGOS[algo](env=env, **{**settings, "learning_starts": 50, "batch_size": 2, "seed": 0})
            model.learn(400)
            assert model.num_timesteps >= 400 and model._n_updates > 0
            found.append((algo, env_id))
    assert {
        ("rmaddpg", "mpe2.simple_speaker_listener_v4"),
        ("rmaddpg", "mpe2.simple_spread_v4"),
        ("rmaddpg", "mpe2.simple_reference_v3"),
        ("rmatd3", "mpe2.simple_speaker_listener_v4"),
        ("rmatd3", "mpe2.simple_reference_v3"),
    } <= set(found)


@pytest.mark.parametrize(
    ("algo", "env_id", "learner"),
    [
        ("rmaddpg", "mpe2.simple_speaker_listener_v4", "rmaddpg-utd4"),
        ("rmaddpg", "mpe2.simple_spread_v4", "rmaddpg"),
        ("rmaddpg", "mpe2.simple_reference_v3", "rmaddpg-team"),
        ("rmatd3", "mpe2.simple_reference_v3", "rmaddpg-team-nstep3"),
    ],
)
def test_the_zoos_mpe2_entries_are_the_field_studys_settings(algo: str, env_id: str, learner: str) -> None:
    """``python -m zoo.train --algo ALGO --env ENV`` trains what the field study measured: its learner
    (on the team's reward where the study's learner is), envs and settings, for no more than its steps."""
    from benchmarks.studies import field

    hyperparams, entry = read_hyperparams(algo, env_id)
    assert entry == env_id
    _, _, algorithm, policy, policy_kwargs = field.LEARNERS[learner]
    assert ALGOS[algo] is algorithm and hyperparams.pop("policy") == policy
    assert hyperparams.pop("policy_kwargs", {}) == policy_kwargs
    assert hyperparams.pop("n_envs") == field.N_ENVS and hyperparams.pop("n_timesteps") <= field.STEPS
    wrapper = hyperparams.pop("env_wrapper", None)
    assert (wrapper == "sb3_rmaddpg.envs.rewards.TeamReward") == (learner in field.TEAM_REWARD)
    assert hyperparams == field.learner_kwargs(learner)


REFERENCE = "mpe2.simple_reference_v3"
TEAM_REWARD = "sb3_rmaddpg.envs.rewards.TeamReward"
#: A few seconds on simple_reference: 10-step episodes, 240 steps of 2 envs, updates from step 120.
REFERENCE_ENTRY = {
    "policy": "LstmPolicy",
    "n_timesteps": 240,
    "n_envs": 2,
    "learning_starts": 120,
    "batch_size": 4,
    "train_freq": 10,
    "env_kwargs": {"max_cycles": 10},
}


class InfoLog(VecEnvWrapper):
    """A VecEnv that keeps the infos of its steps."""

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self.infos: list[dict] = []

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        self.infos.extend(infos)
        return obs, rewards, dones, infos


@contextlib.contextmanager
def logged_envs() -> Iterator[list[InfoLog]]:
    """Every VecEnv the zoo makes meanwhile (:meth:`ZooEnv.make`), in order, logging its infos."""
    made: list[InfoLog] = []
    make = ZooEnv.make

    def logged(self: ZooEnv, *args) -> InfoLog:
        made.append(InfoLog(make(self, *args)))
        return made[-1]

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(ZooEnv, "make", logged)
        yield made


def agent_rewards(env: InfoLog) -> np.ndarray:
    """Each step's reward of each agent, as the env reported them: (steps x envs, agents)."""
    return np.stack([info["agent_rewards"] for info in env.infos])


Runs = dict[str, tuple[Path, InfoLog, InfoLog]]


@pytest.fixture(scope="module")
def wrapped_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Runs]:
    """``zoo.train`` on simple_reference from an entry without ``env_wrapper``, with TeamReward and with
    TeamReward summing (runs 1, 2, 3): per run, its folder and its training and evaluation envs."""
    logs = tmp_path_factory.mktemp("wrapped")
    wrappers = {"none": None, "mean": TEAM_REWARD, "sum": {TEAM_REWARD: {"aggregate": "sum"}}}
    runs = {}
    for name, env_wrapper in wrappers.items():
        conf = logs / f"{name}.yml"
        entry = REFERENCE_ENTRY if env_wrapper is None else {**REFERENCE_ENTRY, "env_wrapper": env_wrapper}
        conf.write_text(yaml.safe_dump({REFERENCE: entry}))
        argv = ["--env", REFERENCE, "--conf-file", str(conf), "--log-folder", str(logs), "-v", "0"]
        with logged_envs() as made, contextlib.redirect_stdout(io.StringIO()):
            run = train.main([*argv, "--eval-freq", "120", "--eval-episodes", "2", "--num-threads", "1"])
        _, env, eval_env = made  # the check of the env at parse time, then the run's two
        runs[name] = (run, env, eval_env)
    return logs, runs


def test_an_entrys_env_wrapper_wraps_the_training_and_evaluation_envs(
    wrapped_runs: tuple[Path, Runs],
) -> None:
    """``env_wrapper: sb3_rmaddpg.envs.rewards.TeamReward`` gives every agent of the training and the
    evaluation env the team's reward; without it the agents' rewards differ (simple_reference's local
    term is another agent's distance). The run records it in its config.yml, and the model trained."""
    _, runs = wrapped_runs
    for env in runs["none"][1:]:
        plain = agent_rewards(env)
        assert not np.allclose(plain[:, 0], plain[:, 1])
    # 240 timesteps; 2 evaluations of 2 episodes of 10 steps
    for env, steps in zip(runs["mean"][1:], (240, 40)):
        rewards = agent_rewards(env)
        assert len(rewards) == steps and np.array_equal(rewards[:, 0], rewards[:, 1])
    run = runs["mean"][0]
    assert yaml.safe_load((run / "config.yml").read_text())["env_wrapper"] == TEAM_REWARD
    assert "env_wrapper" not in yaml.safe_load((runs["none"][0] / "config.yml").read_text())
    model = ALGOS["rmaddpg"].load(run / f"{REFERENCE}.zip")
    assert model.num_timesteps == 240 and model._n_updates > 0


def test_an_env_wrappers_kwargs_reach_it(wrapped_runs: tuple[Path, Runs]) -> None:
    """``{TeamReward: {aggregate: sum}}``: every agent gets the sum of the agents' rewards. Before learning
    starts (120 steps) the runs take the same random actions on the same seeded episodes, so the steps
    compare one to one with the unwrapped run's."""
    _, runs = wrapped_runs
    before = 120  # timesteps of 2 envs before the first update: the first 120 infos of each run
    plain, mean, summed = (agent_rewards(runs[name][1])[:before] for name in ("none", "mean", "sum"))
    np.testing.assert_allclose(mean, np.repeat(plain.mean(axis=1, keepdims=True), 2, axis=1), rtol=1e-5)
    np.testing.assert_allclose(summed, np.repeat(plain.sum(axis=1, keepdims=True), 2, axis=1), rtol=1e-5)
    config = yaml.safe_load((runs["sum"][0] / "config.yml").read_text())
    assert config["env_wrapper"] == {TEAM_REWARD: {"aggregate": "sum"}}


def test_enjoy_replays_a_run_inside_its_env_wrapper(wrapped_runs: tuple[Path, Runs]) -> None:
    """enjoy rebuilds the env of the run it plays from the run's config.yml: the summing TeamReward's run
    (the latest) and the unwrapped one (run 1)."""
    logs, runs = wrapped_runs
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        summed = enjoy.main(["--env", REFERENCE, "-f", str(logs), "-n", "2"])
        plain = enjoy.main(["--env", REFERENCE, "-f", str(logs), "-n", "2", "--exp-id", "1"])
    played = (
        f"{runs['sum'][0] / REFERENCE}.zip: 2 episode(s) of {REFERENCE} with env_kwargs {{'max_cycles': 10}}"
    )
    assert f"{played} inside env_wrapper {{'{TEAM_REWARD}': {{'aggregate': 'sum'}}}}" in out.getvalue()
    for episode in summed:
        first, second = episode["agent_returns"].values()
        assert episode["length"] == 10 and first == pytest.approx(second)
        assert episode["return"] == pytest.approx(first, rel=1e-5)  # the team reward: the agents' sum
    assert all(len(set(episode["agent_returns"].values())) == 2 for episode in plain)


def test_a_study_records_its_env_wrapper_and_a_trials_rerun_takes_it(tmp_path: Path) -> None:
    """Trials train inside the wrapper of the study's entry (here --hyperparams), which the trial's and the
    study's records keep; ``train --trial-id`` wraps the env as the trial did, whatever its entry says."""
    conf = tmp_path / "conf.yml"
    entry = {key: value for key, value in REFERENCE_ENTRY.items() if key != "n_timesteps"}
    conf.write_text(yaml.safe_dump({REFERENCE: entry}))
    common = ["--env", REFERENCE, "--conf-file", str(conf), "--n-timesteps", "160", "--eval-episodes", "2"]
    out = io.StringIO()
    with logged_envs() as made, contextlib.redirect_stdout(out):
        study = tune.main(
            [
                *(*common, "--hyperparams", f"env_wrapper:{TEAM_REWARD}", "--batch-sizes", "4"),
                *("--n-evaluations", "1", "--n-trials", "1", "--num-threads", "1", "--pruner", "none"),
                *("--log-folder", str(tmp_path)),
            ]
        )
    (trial,) = study.get_trials(states=(TrialState.COMPLETE,))
    assert trial.user_attrs["hyperparams"]["env_wrapper"] == TEAM_REWARD
    assert study.user_attrs["config"]["hyperparams"]["env_wrapper"] == TEAM_REWARD
    assert f"env_wrapper: {TEAM_REWARD}" in out.getvalue().split(ENTRY_HEADING, 1)[1]  # the printed entry
    for env in made[-2:]:  # the trial's training and evaluation envs
        rewards = agent_rewards(env)
        assert len(rewards) and np.array_equal(rewards[:, 0], rewards[:, 1])

    journal = next(tmp_path.glob("rmaddpg/studies/*/journal.log"))
    trial_id = ["--trial-id", "0", "--storage", str(journal), "--study-name", study.study_name]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        run = train.main([*common, *trial_id, "--log-folder", str(tmp_path), "-v", "0"])
    printed = f"Env wrapper of the trial (--trial-id 0) of study {study.study_name!r}: {TEAM_REWARD}"
    assert printed in out.getvalue()
    assert yaml.safe_load((run / "config.yml").read_text())["env_wrapper"] == TEAM_REWARD
