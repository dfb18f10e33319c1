"""What ``zoo.tune``, ``zoo.train`` and ``zoo.compare_defaults`` share: algorithms by name, ``key:value``
arguments, the hyperparameter files, envs and Optuna storages."""

import argparse
import ast
import os
import socket
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import torch as th
import yaml
from optuna.exceptions import UpdateFinishedTrialError
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState
from stable_baselines3.common.vec_env import VecEnv

from sb3_rmaddpg import MADDPG, RecurrentMADDPG, make_arrival_vec_env, make_multiagent_vec_env
from sb3_rmaddpg.common.vec_env import metric_keys
from sb3_rmaddpg.envs import ENV_ID

ALGOS: dict[str, type[RecurrentMADDPG]] = {"rmaddpg": RecurrentMADDPG, "maddpg": MADDPG}
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
#: Entries of a hyperparameter file that shape the run, not the algorithm's constructor.
RUN_KEYS = frozenset({"n_timesteps", "n_envs"})
#: Seconds between heartbeats of an RDB storage; a RUNNING trial silent for three of them is failed
#: by the next worker that starts a trial, so a killed worker's trial does not stay RUNNING forever.
HEARTBEAT_INTERVAL = 60
#: Seed of evaluation envs past the training seeds (``seed + k``), so no run evaluates on its training
#: episodes, and every trial of a study on the same ones.
EVAL_SEED_OFFSET = 1_000_000


def parse_value(text: str) -> Any:
    """A Python literal (``20``, ``1e-3``, ``None``, ``[64, 64]``, ``{'a': 1}``), else the text itself.

    Unlike rl-zoo's ``eval``, bare words stay strings (``observability:partial``), and nothing is executed.
    """
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


class StoreDict(argparse.Action):
    """``--opt key:value key2:value2`` into ``{"key": value, ...}``, as rl-zoo's ``StoreDict``."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: str | Sequence[Any] | None,
        option_string: str | None = None,
    ) -> None:
        pairs = {}
        for item in values or []:
            key, sep, value = str(item).partition(":")
            if not sep or not key:
                parser.error(f"{option_string} expects key:value pairs, got {item!r}")
            pairs[key] = parse_value(value)
        setattr(namespace, self.dest, pairs)


def env_name(env_id: str) -> str:
    """An env id as a folder name (``sb3_rmaddpg/SimultaneousArrival-v0`` has a slash)."""
    return env_id.replace("/", "-").replace(":", "-")


def read_hyperparams(algo: str, env_id: str) -> dict[str, Any]:
    """The entry for ``env_id`` in ``zoo/hyperparams/<algo>.yml``.

    :raises ValueError: naming the file and the ids it has, when ``env_id`` has no entry
    """
    path = HYPERPARAMS_DIR / f"{algo}.yml"
    entries = yaml.safe_load(path.read_text()) or {}
    if env_id not in entries:
        raise ValueError(f"No hyperparameters for {env_id!r} in {path}; it has {sorted(entries)}")
    return dict(entries[env_id])


def make_env(env_id: str, n_envs: int, seed: int | None, env_kwargs: dict[str, Any]) -> VecEnv:
    """A monitored VecEnv of ``n_envs`` copies.

    The arrival task gets its batched VecEnv (all copies in one NumPy call per step, several times
    faster than a ``DummyVecEnv``); other ids go through the package's boundary and SB3's
    ``make_vec_env``. Both are monitored, so ``evaluate_policy`` reads episode rewards from the monitor.
    """
    if env_id == ENV_ID:
        return make_multiagent_vec_env(make_arrival_vec_env(n_envs, seed=seed, **env_kwargs))
    return make_multiagent_vec_env(env_id, n_envs, seed, env_kwargs=env_kwargs)


def info_metric_keys(env: VecEnv) -> list[str]:
    """The numeric ``info`` keys of one random step: the metrics the algorithm and evaluations average."""
    env.reset()
    actions = np.stack([env.action_space.sample() for _ in range(env.num_envs)])
    info = env.step(actions)[3][0]
    return sorted(metric_keys(info))


def add_run_args(parser: argparse.ArgumentParser) -> None:
    """The options ``zoo.tune`` and ``zoo.train`` share: which algorithm, env and file values."""
    parser.add_argument("--algo", choices=sorted(ALGOS), default="rmaddpg")
    parser.add_argument("--env", default="sb3_rmaddpg/SimultaneousArrival-v0", help="Gymnasium env id")
    parser.add_argument("--env-kwargs", nargs="*", action=StoreDict, default={}, help="key:value ...")
    parser.add_argument(
        "--hyperparams", nargs="*", action=StoreDict, default={}, help="key:value over the file's entry"
    )


def trial_entry(trial: optuna.trial.FrozenTrial) -> dict[str, Any]:
    """A trial's hyperparameters as a file entry (the run's budget left out)."""
    return {key: value for key, value in trial.user_attrs["hyperparams"].items() if key != "n_timesteps"}


def make_model(
    algo: str, hyperparams: dict[str, Any], env: VecEnv, seed: int | None, **kwargs: Any
) -> RecurrentMADDPG:
    """The algorithm built from a hyperparameter entry (its run keys left out) on ``env``."""
    algo_kwargs = {key: value for key, value in hyperparams.items() if key not in RUN_KEYS}
    return ALGOS[algo](env=env, seed=seed, **algo_kwargs, **kwargs)


def set_num_threads(num_threads: int | None) -> None:
    """Cap torch's threads: on a few shared cores one thread per process (or per ``n_jobs``) is fastest."""
    if num_threads is not None:
        th.set_num_threads(num_threads)


def make_storage(storage: str) -> BaseStorage:
    """An SQLAlchemy URL (``postgresql+psycopg://...``, ``sqlite:///...``) or a journal file path.

    RDB storages get a heartbeat (:data:`HEARTBEAT_INTERVAL`), so a killed worker's trial becomes FAIL;
    a journal file has none, which :func:`fail_orphaned_trials` makes up for on one host.
    """
    if "://" in storage:
        with warnings.catch_warnings():  # the heartbeat is experimental in Optuna, and needed here
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return RDBStorage(
                storage, heartbeat_interval=HEARTBEAT_INTERVAL, grace_period=3 * HEARTBEAT_INTERVAL
            )
    Path(storage).parent.mkdir(parents=True, exist_ok=True)
    return JournalStorage(JournalFileBackend(storage))


def record_worker(trial: optuna.Trial) -> None:
    """Note which process runs the trial, for :func:`fail_orphaned_trials` and for the report."""
    trial.set_user_attr("host", socket.gethostname())
    trial.set_user_attr("pid", os.getpid())


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def fail_orphaned_trials(study: optuna.Study) -> list[int]:
    """Mark FAIL the RUNNING trials whose worker is gone, so that they neither stay RUNNING forever nor
    hold a place under ``--max-total-trials``.

    Optuna's heartbeat does this for RDB storages (across machines, after a grace period); journal files
    have no heartbeat, so here a trial counts as orphaned when the process recorded by
    :func:`record_worker` ran on this host and has exited.

    :return: the numbers of the trials marked FAIL
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    host, failed = socket.gethostname(), []
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        pid = trial.user_attrs.get("pid")
        if trial.user_attrs.get("host") == host and pid is not None and not _process_alive(pid):
            try:  # another worker starting now may fail it first
                study.tell(trial.number, state=TrialState.FAIL, skip_if_finished=True)
            except UpdateFinishedTrialError:
                continue
            failed.append(trial.number)
    return failed
