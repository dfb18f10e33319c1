"""Bad input to the zoo's commands: each is refused before any study, trial or run folder exists, with an
error that names the option, the value and what is allowed (argparse's exit status 2), or, for what only
opening it can tell (a database that does not answer), a non-zero exit naming the option."""

from pathlib import Path

import optuna
import pytest

from sb3_rmaddpg.zoo import compare_defaults, enjoy, train, tune, utils
from sb3_rmaddpg.zoo.utils import ZooEnv, make_storage, resolve_env

TEAM_REWARD = "sb3_rmaddpg.envs.rewards.TeamReward"
CLIP = "gymnasium.wrappers.ClipReward"
#: Values of an entry's env_wrapper (as --hyperparams env_wrapper:VALUE) and what their error says.
BAD_ENV_WRAPPERS = {
    "wrong path": (
        f"{TEAM_REWARD}s",
        f"env_wrapper='{TEAM_REWARD}s' cannot be imported (did you mean '{TEAM_REWARD}'?)",
    ),
    "wrong module": (
        "sb3_rmaddpg.envs.reward:TeamReward",
        "env_wrapper='sb3_rmaddpg.envs.reward:TeamReward' cannot be imported (did you mean",
    ),
    "not callable": (
        "sb3_rmaddpg.envs.rewards.AGGREGATES",
        "env_wrapper='sb3_rmaddpg.envs.rewards.AGGREGATES' is a tuple, not callable",
    ),
    "a module": (
        "sb3_rmaddpg.envs.rewards",
        "env_wrapper='sb3_rmaddpg.envs.rewards' is a module, not callable",
    ),
    "no path": ("TeamReward", "env_wrapper='TeamReward' is not an import path; expected 'module.Wrapper'"),
    "a number": (
        "3",
        "env_wrapper=3; expected 'module.Wrapper', {'module.Wrapper': {kwarg: value}} or a list",
    ),
    "two keys": (
        f"[{{'{TEAM_REWARD}': {{}}, 'os.getcwd': {{}}}}]",
        f"env_wrapper={{'{TEAM_REWARD}': {{}}, 'os.getcwd': {{}}}}; expected 'module.Wrapper'",
    ),
    "kwargs not a mapping": (
        f"{{'{TEAM_REWARD}': 'sum'}}",
        f"env_wrapper={{'{TEAM_REWARD}': 'sum'}}: the kwargs of '{TEAM_REWARD}' are 'sum'; expected a",
    ),
    "on the batched arrival task": (
        TEAM_REWARD,
        f"env_wrapper='{TEAM_REWARD}': sb3_rmaddpg/SimultaneousArrival-v0 is made as one batched VecEnv "
        "(every copy in one NumPy call per step), which takes no env_wrapper",
    ),
}
ENV_WRAPPER_CASES = {
    f"hyperparams env_wrapper {name}": (["--hyperparams", f"env_wrapper:{value}"], "--hyperparams", message)
    for name, (value, message) in BAD_ENV_WRAPPERS.items()
}
#: Options that lay --hyperparams over simple_reference's entry.
ON_REFERENCE = ["--env", "mpe2.simple_reference_v3", "--hyperparams"]

TUNE_CASES = {
    "n-trials zero": (["--n-trials", "0"], "--n-trials", "0 is out of range; expected an integer >= 1"),
    "n-trials negative": (["--n-trials", "-3"], "--n-trials", "-3 is out of range"),
    "n-trials word": (["--n-trials", "two"], "--n-trials", "'two' is not an integer"),
    "max-total-trials zero": (["--max-total-trials", "0"], "--max-total-trials", "expected an integer >= 1"),
    "n-jobs zero": (["--n-jobs", "0"], "--n-jobs", "expected an integer >= 1 or -1"),
    "n-jobs -2": (["--n-jobs", "-2"], "--n-jobs", "-2 is out of range"),
    "n-timesteps zero": (["--n-timesteps", "0"], "--n-timesteps", "0 is out of range"),
    "n-timesteps float": (["--n-timesteps", "1.5"], "--n-timesteps", "'1.5' is not an integer"),
    "n-evaluations zero": (["--n-evaluations", "0"], "--n-evaluations", "0 is out of range"),
    "n-evaluations too many": (
        ["--n-timesteps", "600", "--hyperparams", "n_envs:2", "--n-evaluations", "1000"],
        "--n-evaluations",
        "1000 evaluations do not fit in 600 timesteps of 2 envs; at most 300",
    ),
    "eval-episodes zero": (["--eval-episodes", "0"], "--eval-episodes", "0 is out of range"),
    "n-startup-trials negative": (
        ["--n-startup-trials", "-1"],
        "--n-startup-trials",
        "expected an integer >= 0",
    ),
    "batch-sizes zero": (["--batch-sizes", "32", "0"], "--batch-sizes", "0 is out of range"),
    "batch-sizes word": (["--batch-sizes", "32", "big"], "--batch-sizes", "'big' is not an integer"),
    "seed negative": (["--seed", "-1"], "--seed", "expected an integer in [0, 2147483647]"),
    "seed too large": (["--seed", str(2**40)], "--seed", "is out of range"),
    "sampler-seed negative": (["--sampler-seed", "-5"], "--sampler-seed", "-5 is out of range"),
    "num-threads zero": (["--num-threads", "0"], "--num-threads", "0 is out of range"),
    "heartbeat-interval zero": (
        ["--heartbeat-interval", "0"],
        "--heartbeat-interval",
        "expected an integer >= 1",
    ),
    "max-retry negative": (["--max-retry", "-1"], "--max-retry", "expected an integer >= 0"),
    "device unknown": (["--device", "gpu"], "--device", "'gpu' is not a torch device"),
    "sampler unknown": (["--sampler", "cmaes"], "--sampler", "invalid choice: 'cmaes'"),
    "pruner unknown": (["--pruner", "hyperband"], "--pruner", "invalid choice: 'hyperband'"),
    "algo unknown": (["--algo", "ppo"], "--algo", "invalid choice: 'ppo'"),
    "metric unknown": (["--metric", "team_distance"], "--metric", "'team_distance' is neither 'reward' nor"),
    "metric empty": (["--metric", ""], "--metric", "empty; expected a name"),
    "study-name empty": (["--study-name", " "], "--study-name", "empty; expected a name"),
    "storage not a url": (["--storage", "://nothing"], "--storage", "is not an SQLAlchemy URL"),
    "storage unknown database": (
        ["--storage", "postgres://user:secret@host/db"],
        "--storage",
        "'postgres://user:***@host/db': SQLAlchemy has no database 'postgres'",  # password hidden
    ),
    "storage no driver": (
        ["--storage", "mysql+nodriver://h/db"],
        "--storage",
        "no database 'mysql+nodriver'",
    ),
    "storage driver missing": (
        ["--storage", "postgresql+psycopg2://h/db"],
        "--storage",
        "the driver for 'postgresql+psycopg2' is not installed",
    ),
    "env unknown id": (["--env", "CartPole-v2"], "--env", "closest: ['CartPole-v1'"),
    "env unknown module": (["--env", "mpe2.simple_spred_v4"], "--env", "nor a PettingZoo module"),
    "env single agent": (["--env", "CartPole-v1"], "--env", "'CartPole-v1': Not a multi-agent env"),
    "env single agent, with kwargs it does not take": (
        ["--env", "CartPole-v1", "--env-kwargs", "max_steps:50"],
        "--env",
        "'CartPole-v1': Not a multi-agent env",  # the env's own fault first, not the kwargs'
    ),
    "env aec": (["--env", "mpe2.simple_spread_v4:env"], "--env", "PettingZoo AEC envs are not supported"),
    "env not an env": (["--env", "os:getcwd"], "--env", "Unsupported env str"),
    "env empty": (["--env", ""], "--env", "empty; expected a name"),
    "env-kwargs unknown key": (
        ["--env", "mpe2.simple_spread_v4", "--env-kwargs", "Nx:3"],
        "--env-kwargs",
        "{'Nx': 3}: TypeError: raw_env.__init__() got an unexpected keyword argument 'Nx'",
    ),
    "env-kwargs bad value": (
        ["--env-kwargs", "max_steps:-5"],
        "--env-kwargs",
        "max_steps must be an int >= 1",
    ),
    "env-kwargs no colon": (["--env-kwargs", "max_steps"], "--env-kwargs", "expected key:value pairs"),
    "hyperparams unknown key": (
        ["--hyperparams", "taux:0.1"],
        "--hyperparams",
        "unknown key 'taux' (did you",
    ),
    "hyperparams zoo's key": (
        ["--hyperparams", "seed:3"],
        "--hyperparams",
        "'seed' is set by the zoo's --seed",
    ),
    "hyperparams empty key": (["--hyperparams", ":3"], "--hyperparams", "expected key:value pairs, got ':3'"),
    "hyperparams n_envs zero": (
        ["--hyperparams", "n_envs:0"],
        "--hyperparams",
        "n_envs=0; expected an integer",
    ),
    "hyperparams n_timesteps float": (
        ["--hyperparams", "n_timesteps:1e5"],
        "--hyperparams",
        "n_timesteps=100000.0; expected an integer >= 1",
    ),
    "hyperparams policy unknown": (
        ["--hyperparams", "policy:CnnPolicy"],
        "--hyperparams",
        "policy='CnnPolicy'",
    ),
    **ENV_WRAPPER_CASES,
    "ray not an address": (["--ray", "head"], "--ray", "'head' is not a Ray address; expected HOST:PORT"),
    "sample-burn-in without sequences": (["--sample-burn-in"], "--sample-burn-in", "add --sample-sequence"),
}

TRAIN_CASES = {
    "trial-id negative": (["--trial-id", "-1"], "--trial-id", "expected an integer >= 0 or 'best'"),
    "trial-id a word": (
        ["--trial-id", "last"],
        "--trial-id",
        "'last' is not an integer; expected an integer",
    ),
    "trial-id alone": (["--trial-id", "3"], "--trial-id", "needs both --storage and --study-name"),
    "storage without trial-id": (["--storage", "study.log"], "--storage", "only used with --trial-id"),
    "eval-freq zero": (["--eval-freq", "0"], "--eval-freq", "0 is out of range"),
    "eval-episodes zero": (["--eval-episodes", "0"], "--eval-episodes", "0 is out of range"),
    "verbose unknown": (["-v", "5"], "-v/--verbose", "invalid choice: 5"),
    "n-timesteps zero": (["--n-timesteps", "0"], "--n-timesteps", "0 is out of range"),
    "env single agent": (["--env", "CartPole-v1"], "--env", "Not a multi-agent env"),
    "hyperparams zoo's key": (["--hyperparams", "verbose:2"], "--hyperparams", "set by the zoo's --verbose"),
    **ENV_WRAPPER_CASES,
    "env_wrapper with a bad kwarg value": (
        [*ON_REFERENCE, f"env_wrapper:{{'{TEAM_REWARD}': {{'aggregate': 'max'}}}}"],
        "--hyperparams",
        f"env_wrapper={{'{TEAM_REWARD}': {{'aggregate': 'max'}}}}: aggregate must be one of ('mean', 'sum')",
    ),
    "env_wrapper with an unknown kwarg": (
        [*ON_REFERENCE, f"env_wrapper:{{'{TEAM_REWARD}': {{'mode': 1}}}}"],
        "--hyperparams",
        "TypeError: TeamReward.__init__() got an unexpected keyword argument 'mode'",
    ),
    "env_wrapper that does not fit the env": (  # a Gymnasium wrapper around a PettingZoo env
        [*ON_REFERENCE, f"env_wrapper:{{'{CLIP}': {{'min_reward': -1}}}}"],
        "--hyperparams",
        f"env_wrapper={{'{CLIP}': {{'min_reward': -1}}}}: TypeError: Expected env to be a `gymnasium.Env`",
    ),
}


def assert_refused(parse, argv: list[str], option: str, message: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as raised:
        parse(argv)
    assert raised.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"error: argument {option}: " in error and message in error, error


@pytest.mark.parametrize(("argv", "option", "message"), TUNE_CASES.values(), ids=TUNE_CASES.keys())
def test_tune_refuses(argv: list[str], option: str, message: str, capsys: pytest.CaptureFixture) -> None:
    assert_refused(tune.parse_args, argv, option, message, capsys)


@pytest.mark.parametrize(("argv", "option", "message"), TRAIN_CASES.values(), ids=TRAIN_CASES.keys())
def test_train_refuses(argv: list[str], option: str, message: str, capsys: pytest.CaptureFixture) -> None:
    assert_refused(train.parse_args, argv, option, message, capsys)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("- a list\n", "holds no entries; expected a mapping of env -> values"),
        ("x: [unclosed\n", "cannot be read as YAML"),
        ("other-env:\n  tau: 0.1\n", "no entry for 'sb3_rmaddpg/SimultaneousArrival-v0' and no 'default'"),
        ("default:\n  tua: 0.1\n", "entry 'default': unknown key 'tua' (did you mean 'tau'?)"),
        (
            f"default:\n  env_wrapper: [{TEAM_REWARD}, {TEAM_REWARD}x]\n",
            f"entry 'default': env_wrapper='{TEAM_REWARD}x' cannot be imported (did you mean '{TEAM_REWARD}'",
        ),
        (
            f"default:\n  env_wrapper:\n    - {TEAM_REWARD}:\n        aggregate: sum\n",
            f"entry 'default': env_wrapper={{'{TEAM_REWARD}': {{'aggregate': 'sum'}}}}: "
            "sb3_rmaddpg/SimultaneousArrival-v0 is made as one batched VecEnv",
        ),
    ],
    ids=["not a mapping", "not yaml", "no entry", "bad key", "bad env_wrapper", "env_wrapper on arrival"],
)
def test_a_bad_conf_file_is_refused(
    content: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    conf = tmp_path / "mine.yml"
    conf.write_text(content)
    assert_refused(tune.parse_args, ["--conf-file", str(conf)], "--conf-file", message, capsys)


def test_missing_conf_file_and_paths_that_are_files(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    missing = str(tmp_path / "missing.yml")
    assert_refused(tune.parse_args, ["--conf-file", missing], "--conf-file", "cannot be read as YAML", capsys)
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    for option in ("--log-folder", "--report-dir"):
        assert_refused(tune.parse_args, [option, str(a_file)], option, "is a file; expected a folder", capsys)
    assert_refused(tune.parse_args, ["--storage", str(tmp_path)], "--storage", "is a folder", capsys)


@pytest.mark.parametrize(
    ("storage", "message"),
    [
        ("sqlite:///{tmp}/no/such/folder/x.db", "unable to open database file"),
        ("postgresql+psycopg://zoo:secret@127.0.0.1:1/db", "'postgresql+psycopg://zoo:***@127.0.0.1:1/db'"),
    ],
    ids=["sqlite folder missing", "server not answering"],
)
def test_a_storage_that_cannot_be_opened_exits_naming_it(storage: str, message: str, tmp_path: Path) -> None:
    if "psycopg" in storage:
        pytest.importorskip("psycopg", reason="psycopg (v3) is needed to try a PostgreSQL URL")
    argv = ["--storage", storage.format(tmp=tmp_path), "--log-folder", str(tmp_path)]
    with pytest.raises(SystemExit) as raised:
        tune.main(argv)
    assert isinstance(raised.value.code, str), "a message, so a non-zero exit"
    assert raised.value.code.startswith("--storage ") and "cannot open it" in raised.value.code
    assert message in raised.value.code and "secret" not in raised.value.code


def test_train_names_a_study_that_is_not_in_the_storage(tmp_path: Path) -> None:
    journal = str(tmp_path / "empty.log")
    argv = ["--trial-id", "0", "--storage", journal, "--study-name", "nope", "--log-folder", str(tmp_path)]
    with pytest.raises(SystemExit, match=r"--study-name 'nope': no such study in --storage; it has \[\]"):
        train.main(argv)
    assert not (tmp_path / "rmaddpg").exists()  # no run folder for a run that cannot start


def test_train_best_of_a_study_without_a_complete_trial_exits_naming_it(tmp_path: Path) -> None:
    journal = str(tmp_path / "empty.log")
    optuna.create_study(study_name="none_yet", storage=make_storage(journal))
    argv = [
        "--trial-id",
        "best",
        "--storage",
        journal,
        "--study-name",
        "none_yet",
        "--log-folder",
        str(tmp_path),
    ]
    with pytest.raises(SystemExit, match="--trial-id best: study 'none_yet' has no complete trial yet"):
        train.main(argv)
    assert not (tmp_path / "rmaddpg").exists()


ENJOY_CASES = {
    "no runs": (["--folder", "{tmp}"], "--folder", "no model at {tmp}/rmaddpg/sb3_rmaddpg-Simul"),
    "no such model": (["--model", "{tmp}/nothing.zip"], "--model", "no file at {tmp}/nothing.zip"),
    "exp-id negative": (["--exp-id", "-1"], "--exp-id", "-1 is out of range"),
    "n-episodes zero": (["-n", "0"], "-n/--n-episodes", "0 is out of range"),
    "env unknown": (["--env", "CartPole-v2"], "--env", "closest: ['CartPole-v1'"),
}


@pytest.mark.parametrize(("argv", "option", "message"), ENJOY_CASES.values(), ids=ENJOY_CASES.keys())
def test_enjoy_refuses(argv, option, message, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    argv = [arg.format(tmp=tmp_path) for arg in argv]
    assert_refused(enjoy.parse_args, argv, option, message.format(tmp=tmp_path), capsys)


def test_enjoy_names_the_runs_there_when_the_exp_id_is_not_one(tmp_path: Path, capsys) -> None:
    (tmp_path / "rmaddpg" / "sb3_rmaddpg-SimultaneousArrival-v0_1").mkdir(parents=True)
    message = "runs of sb3_rmaddpg/SimultaneousArrival-v0 there: ['sb3_rmaddpg-SimultaneousArrival-v0_1']"
    assert_refused(enjoy.parse_args, ["-f", str(tmp_path), "--exp-id", "3"], "--exp-id", message, capsys)


def test_an_installed_entrys_env_wrapper_on_the_batched_arrival_task_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    """The installed file's entry is named without an option (no --conf-file to blame), by train and by
    compare_defaults, which trains the arrival task's entry only; and no ZooEnv of it can be made."""
    entry = f"  n_timesteps: 800\n  n_envs: 2\n  env_wrapper: {TEAM_REWARD}\n"
    (tmp_path / "rmaddpg.yml").write_text(f"sb3_rmaddpg/SimultaneousArrival-v0:\n{entry}")
    monkeypatch.setattr(utils, "HYPERPARAMS_DIR", tmp_path)
    message = (
        f"error: entry 'sb3_rmaddpg/SimultaneousArrival-v0': env_wrapper='{TEAM_REWARD}': "
        "sb3_rmaddpg/SimultaneousArrival-v0 is made as one batched VecEnv"
    )
    for main in (train.parse_args, compare_defaults.main):
        with pytest.raises(SystemExit) as raised:
            main(["--output", str(tmp_path / "out.json")] if main is compare_defaults.main else [])
        assert raised.value.code == 2
        assert message in capsys.readouterr().err
    wrappers = utils.env_wrappers(TEAM_REWARD, "test")
    with pytest.raises(ValueError, match="takes no env_wrapper"):
        ZooEnv("sb3_rmaddpg/SimultaneousArrival-v0", "sb3_rmaddpg/SimultaneousArrival-v0", wrappers)


def test_enjoy_names_a_runs_bad_env_wrapper(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A run's config.yml whose env_wrapper no longer imports (a module renamed since): the error names the
    file, the key and the value."""
    run = tmp_path / "rmaddpg" / "mpe2.simple_reference_v3_1"
    run.mkdir(parents=True)
    (run / "mpe2.simple_reference_v3.zip").write_bytes(b"")
    (run / "config.yml").write_text(f"env_wrapper: {TEAM_REWARD}s\n")
    with pytest.raises(SystemExit) as raised:
        enjoy.parse_args(["--env", "mpe2.simple_reference_v3", "-f", str(tmp_path)])
    assert raised.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert f"error: {run}/config.yml: env_wrapper='{TEAM_REWARD}s' cannot be imported (did you mean" in error
    (run / "config.yml").write_text(f"env_wrapper: {TEAM_REWARD}\n")
    args = enjoy.parse_args(["--env", "mpe2.simple_reference_v3", "-f", str(tmp_path)])
    assert args.env == resolve_env("mpe2.simple_reference_v3").with_wrappers(TEAM_REWARD, "test")
