"""What ``tune``, ``train`` and ``compare_defaults`` share: algorithms by name, the hyperparameter files,
envs named on the command line, and Optuna storages with their orphaned trials and retries.

**Entries.** A hyperparameter file maps an env (or ``default``) to an entry: the algorithm's constructor
arguments, and the run keys (:data:`RUN_KEYS`) that shape the run instead, as in rl-baselines3-zoo's files:
``n_timesteps``, ``n_envs``, ``env_kwargs`` (a mapping, ``--env-kwargs`` laid over it) and ``env_wrapper``.
``env_wrapper`` names what wraps every copy of the env, the training and the evaluation envs alike, in
order, before the package's adapter sees it (:func:`env_wrappers`): ``module.Wrapper`` (or
``module:Wrapper``), a one-key mapping ``{module.Wrapper: {kwarg: value}}``, or a list of these::

    mpe2.simple_reference_v3:
      env_wrapper:
        - sb3_rmaddpg.envs.rewards.TeamReward:
            aggregate: sum

It is kept in the run's hyperparameters (a run's ``config.yml``, a trial's ``hyperparams``, a study's
settings), so that ``enjoy`` and a trial's rerun wrap the env as the run did. The arrival task's batched
VecEnv takes no wrapper (:class:`ZooEnv`).
"""

import difflib
import functools
import importlib
import inspect
import os
import pkgutil
import socket
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import optuna
import torch as th
import yaml
from optuna.exceptions import UpdateFinishedTrialError
from optuna.storages import BaseStorage, JournalStorage, RDBStorage
from optuna.storages.journal import BaseJournalBackend, JournalFileBackend
from optuna.trial import FrozenTrial, TrialState
from stable_baselines3.common.vec_env import VecEnv

from sb3_rmaddpg import MADDPG, RecurrentMADDPG, RecurrentMATD3, make_arrival_vec_env, make_multiagent_vec_env
from sb3_rmaddpg.common.env_adapter import enable_states, metric_keys
from sb3_rmaddpg.envs import ENV_ID

ALGOS: dict[str, type[RecurrentMATD3]] = {
    "rmaddpg": RecurrentMADDPG,
    "maddpg": MADDPG,
    "rmatd3": RecurrentMATD3,
}
#: The hyperparameter files installed with the package, ``<algo>.yml``.
HYPERPARAMS_DIR = Path(__file__).parent / "hyperparams"
#: Entry of a hyperparameter file for envs without their own.
DEFAULT_ENTRY = "default"
#: Entries of a hyperparameter file that shape the run, not the algorithm's constructor: counts, the
#: env's keyword arguments (``--env-kwargs`` laid over them) and its wrappers, as in rl-zoo's files.
COUNT_KEYS = frozenset({"n_timesteps", "n_envs"})
RUN_KEYS = COUNT_KEYS | {"env_kwargs", "env_wrapper"}
#: What ``env_wrapper`` takes, for its error messages.
ENV_WRAPPER_FORMS = "'module.Wrapper', {'module.Wrapper': {kwarg: value}} or a list of these"
#: Constructor arguments the zoo sets itself, from its own options.
ZOO_SET_KEYS = {
    "env": "--env",
    "seed": "--seed",
    "device": "--device",
    "tensorboard_log": "--log-folder",
    "verbose": "--verbose",
}
#: Seconds between heartbeats (``--heartbeat-interval``): Optuna's on an RDB storage, the zoo's own
#: (:func:`journal_heartbeat`) on a journal file. A RUNNING trial silent for :data:`GRACE_BEATS` of them
#: is failed by the next worker that starts or ends a trial, on any host, and retried.
HEARTBEAT_INTERVAL = 60
#: Heartbeats a RUNNING trial may miss before it counts as its worker's death.
GRACE_BEATS = 3
#: Retries of a killed worker's trial (``--max-retry``), counted from the first trial of its params:
#: one kill is bad luck; params whose every try kills the worker (out of memory, say) are not retried
#: for ever.
MAX_RETRY = 2
#: Seconds a RUNNING trial may go without a recorded worker before any worker fails it as orphaned. The
#: zoo's storages record the worker before Optuna's ``ask`` returns (:class:`WorkerJournalStorage`,
#: :class:`WorkerRDBStorage`), so only a trial made by other code, or a worker killed within the few
#: writes of that record, lacks one. Compared with the trial's start time, so on several machines their
#: clocks must agree to well within this.
ORPHAN_GRACE_SECONDS = 60


class EnvWrapperError(ValueError):
    """An ``env_wrapper`` that cannot be applied: the fault of the entry (or ``--hyperparams``) that holds
    it, not of the env, so that the commands name that source."""


@dataclass(frozen=True)
class EnvWrapper:
    """One wrapper of an entry's ``env_wrapper``: its path as written, what it resolved to, and the
    keyword arguments it is called with after the env."""

    path: str
    wrapper: Callable[..., Any]
    kwargs: dict[str, Any] = field(default_factory=dict, hash=False)

    @property
    def spec(self) -> str | dict[str, dict[str, Any]]:
        """The wrapper as an entry writes it."""
        return {self.path: self.kwargs} if self.kwargs else self.path


@dataclass(frozen=True)
class ZooEnv:
    """An env as ``--env`` names it: the text (the study's record and the folder names), what
    makes one copy, a Gymnasium id or a PettingZoo ``ParallelEnv`` factory, and the wrappers of the
    entry's ``env_wrapper`` around each copy.

    :raises ValueError: for wrappers on the arrival task's batched VecEnv, which has no copies to wrap
    """

    name: str
    factory: str | Callable[..., Any]
    wrappers: tuple[EnvWrapper, ...] = ()

    def __post_init__(self) -> None:
        if self.wrappers and self.factory == ENV_ID:
            raise ValueError(
                f"env_wrapper={self.env_wrapper!r}: {ENV_ID} is made as one batched VecEnv (every copy in "
                "one NumPy call per step), which takes no env_wrapper; leave env_wrapper out for this env"
            )

    def __str__(self) -> str:
        return self.name

    @property
    def env_wrapper(self) -> Any:
        """The wrappers as an entry's ``env_wrapper`` writes them (None without any), for messages."""
        specs = [wrapper.spec for wrapper in self.wrappers]
        return None if not specs else specs[0] if len(specs) == 1 else specs

    def with_wrappers(self, env_wrapper: Any, source: str) -> "ZooEnv":
        """This env with the wrappers of an entry's ``env_wrapper`` value (:func:`env_wrappers`) instead
        of any it had: the one place an entry's wrappers meet the env, for every command.

        :param source: where the value comes from, for the message (``--hyperparams``, a file's entry)
        :raises EnvWrapperError: naming ``source``, the key and the bad value
        """
        wrappers = env_wrappers(env_wrapper, source)
        try:
            return replace(self, wrappers=wrappers)
        except ValueError as error:
            raise EnvWrapperError(f"{source}: {error}") from None

    def make(self, n_envs: int, seed: int | None, env_kwargs: dict[str, Any]) -> VecEnv:
        """A monitored VecEnv of ``n_envs`` copies.

        The arrival task gets its batched VecEnv (all copies in one NumPy call per step, several times
        faster than a ``DummyVecEnv``); other envs go through the package's boundary and SB3's
        ``make_vec_env``, each copy wrapped first (:func:`wrapped_env`). Both are monitored, so
        ``evaluate_policy`` reads episode rewards from the monitor.
        """
        if self.factory == ENV_ID:
            return make_multiagent_vec_env(make_arrival_vec_env(n_envs, seed=seed, **env_kwargs))
        factory = (
            functools.partial(wrapped_env, self.factory, self.wrappers) if self.wrappers else self.factory
        )
        return make_multiagent_vec_env(factory, n_envs, seed, env_kwargs=env_kwargs)


def wrapped_env(factory: str | Callable[..., Any], wrappers: Sequence[EnvWrapper], **env_kwargs: Any) -> Any:
    """One copy of the env, made by ``factory`` (a Gymnasium id or a callable) with ``env_kwargs``, inside
    ``wrappers``, the first innermost; the package's adapter takes it from there. A module-level function,
    so that the factory pickles (a ``SubprocVecEnv``, Ray workers)."""
    env = gym.make(factory, **env_kwargs) if isinstance(factory, str) else factory(**env_kwargs)
    for wrapper in wrappers:
        env = wrapper.wrapper(env, **wrapper.kwargs)
    return env


def env_wrappers(env_wrapper: Any, source: str) -> tuple[EnvWrapper, ...]:
    """The wrappers an entry's ``env_wrapper`` names, in the order they are applied, each imported with
    :func:`_import_attribute` (as ``--env`` is): ``module.Wrapper`` or ``module:Wrapper``, a one-key
    mapping ``{module.Wrapper: {kwarg: value}}`` (an empty value: no kwargs), or a list of these, as in
    rl-baselines3-zoo; None or ``[]`` for none. Resolved when the entry is read, so that a wrong path
    fails before any env, trial or run folder exists.

    :param source: where the value comes from, for the message (``--hyperparams``, a file's entry)
    :raises EnvWrapperError: naming ``source``, the key and the bad value: a malformed one, a path that
        does not import (with the closest that does), or one that is not callable
    """
    items = env_wrapper if isinstance(env_wrapper, list) else [] if env_wrapper is None else [env_wrapper]
    wrappers = []
    for item in items:
        path, kwargs = (item, {}) if isinstance(item, str) else _wrapper_with_kwargs(item, source)
        if "." not in path and ":" not in path:
            raise EnvWrapperError(
                f"{source}: env_wrapper={path!r} is not an import path; expected {ENV_WRAPPER_FORMS}"
            )
        found = _import_attribute(path)
        if found is None:
            close = _close_paths(path)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise EnvWrapperError(
                f"{source}: env_wrapper={path!r} cannot be imported{hint}; expected module.Wrapper or "
                "module:Wrapper, a wrapper class (or function) that takes the env"
            )
        if inspect.ismodule(found) or not callable(found):
            kind = "a module" if inspect.ismodule(found) else f"a {type(found).__name__}"
            raise EnvWrapperError(
                f"{source}: env_wrapper={path!r} is {kind}, not callable; expected a wrapper class (or "
                "function) that takes the env, e.g. sb3_rmaddpg.envs.rewards.TeamReward"
            )
        wrappers.append(EnvWrapper(path, found, kwargs))
    return tuple(wrappers)


def _wrapper_with_kwargs(item: Any, source: str) -> tuple[str, dict[str, Any]]:
    """``{path: kwargs}``'s path and kwargs, for :func:`env_wrappers`."""
    if not isinstance(item, dict) or len(item) != 1 or not isinstance(next(iter(item)), str):
        raise EnvWrapperError(f"{source}: env_wrapper={item!r}; expected {ENV_WRAPPER_FORMS}")
    ((path, kwargs),) = item.items()
    kwargs = {} if kwargs is None else kwargs
    if not isinstance(kwargs, dict) or not all(isinstance(key, str) for key in kwargs):
        raise EnvWrapperError(
            f"{source}: env_wrapper={item!r}: the kwargs of {path!r} are {kwargs!r}; expected a mapping "
            "of keyword -> value"
        )
    return path, kwargs


def _close_paths(path: str) -> list[str]:
    """The import path closest to ``path`` (a wrong one) among the public names and submodules of the
    longest module it starts with that imports, for a "did you mean"."""
    parts = path.replace(":", ".").split(".")
    for end in range(len(parts) - 1, 0, -1):
        module_path = ".".join(parts[:end])
        try:
            module = importlib.import_module(module_path)
        except (ImportError, ValueError):
            continue
        names = {name for name in dir(module) if not name.startswith("_")}
        names |= {info.name for info in pkgutil.iter_modules(getattr(module, "__path__", []))}
        return difflib.get_close_matches(path, [f"{module_path}.{name}" for name in sorted(names)], n=1)
    return []


def env_name(env: str) -> str:
    """An env as a folder name (``sb3_rmaddpg/SimultaneousArrival-v0`` has a slash, factories a colon)."""
    return env.replace("/", "-").replace(":", "-")


def _import_attribute(path: str) -> Any:
    """``pkg.mod`` (a module) or ``pkg.mod.attr`` / ``pkg.mod:attr`` (an attribute of one), or None."""
    module_name, sep, attribute = path.partition(":")
    candidates = [(module_name, attribute)] if sep else [(path, ""), tuple(path.rsplit(".", 1))]
    for module_path, attr in candidates:
        try:
            module = importlib.import_module(module_path)
        except (ImportError, ValueError):
            continue
        if not attr:
            return module
        if hasattr(module, attr):
            return getattr(module, attr)
    return None


def resolve_env(text: str) -> ZooEnv:
    """What ``--env`` accepts, tried in this order: a registered Gymnasium id (``module:Env-v0`` imports
    the module first, as ``gym.make`` does), a PettingZoo module with a ``parallel_env`` factory
    (``mpe2.simple_spread_v4``), or any callable that makes an env (``module:callable``,
    ``module.callable``).

    Whether the env is multi-agent is known only once one is made (:func:`check_env`).

    :raises ValueError: naming the forms accepted and the closest registered ids
    """
    if text in gym.registry:
        return ZooEnv(text, text)
    found = _import_attribute(text) if "." in text or ":" in text else None
    if ":" in text and found is None and text.partition(":")[2] in gym.registry:
        return ZooEnv(text, text)  # imported by _import_attribute, which registered the id
    if inspect.ismodule(found) and callable(getattr(found, "parallel_env", None)):
        return ZooEnv(text, found.parallel_env)
    if callable(found) and not inspect.ismodule(found):
        return ZooEnv(text, found)
    close = difflib.get_close_matches(text, list(gym.registry), n=3)
    raise ValueError(
        f"{text!r} is neither a registered Gymnasium id{f' (closest: {close})' if close else ''}, nor a "
        "PettingZoo module with a parallel_env (e.g. mpe2.simple_spread_v4), nor module:callable "
        "returning an env"
    )


def info_metric_keys(env: VecEnv) -> list[str]:
    """The numeric ``info`` keys of one random step: the metrics the algorithm and evaluations average."""
    env.reset()
    actions = np.stack([env.action_space.sample() for _ in range(env.num_envs)])
    info = env.step(actions)[3][0]
    return sorted(metric_keys(info))


def check_env(env: ZooEnv, env_kwargs: dict[str, Any], wrapper_source: str = "hyperparameters") -> list[str]:
    """Make one copy and take one step, so a single-agent env, a wrong env kwarg or a wrapper that does
    not fit the env fails before any trial or study exists.

    :param wrapper_source: where the env's ``env_wrapper`` comes from, for the message
    :return: the env's metrics (:func:`info_metric_keys`)
    :raises ValueError: naming ``--env`` or ``--env-kwargs``, whichever is at fault, or
        :class:`EnvWrapperError` naming ``wrapper_source`` and ``env_wrapper`` when only the wrappers fail
    """
    try:
        probe = env.make(1, 0, env_kwargs)
    except Exception as error:
        raise _env_fault(env, env_kwargs, error, wrapper_source) from error
    try:
        return info_metric_keys(probe)
    finally:
        probe.close()


def _env_fault(env: ZooEnv, env_kwargs: dict[str, Any], error: Exception, wrapper_source: str) -> ValueError:
    """What :func:`check_env` raises: the first of the env itself, its kwargs and its wrappers that fails
    on its own is at fault (a single-agent env comes before the kwargs it does not take)."""
    bare = replace(env, wrappers=())
    steps: list[tuple[str, ZooEnv, dict[str, Any], type[ValueError]]] = [
        (f"--env: {env.name!r}", bare, {}, ValueError)
    ]
    if env_kwargs:
        steps.append((f"--env-kwargs: {env_kwargs!r}", bare, env_kwargs, ValueError))
    if env.wrappers:
        steps.append((f"{wrapper_source}: env_wrapper={env.env_wrapper!r}", env, env_kwargs, EnvWrapperError))
    label, _, _, error_type = steps[-1]  # the whole env, which failed with ``error``
    cause = error
    for step_label, candidate, kwargs, step_type in steps[:-1]:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                candidate.make(1, 0, kwargs).close()
        except Exception as step_error:
            label, cause, error_type = step_label, step_error, step_type
            break
    kind = "" if isinstance(cause, ValueError) else f"{type(cause).__name__}: "
    return error_type(f"{label}: {kind}{cause}")


def check_env_state(env: ZooEnv, env_kwargs: dict[str, Any]) -> None:
    """Make one copy and ask it for its state, so that sampling state critics on an env without one fails
    before any trial exists.

    :raises ValueError: naming the env and what it must implement
    """
    probe = env.make(1, 0, env_kwargs)
    try:
        enable_states(probe)
    finally:
        probe.close()


def read_hyperparams(algo: str, env: str, conf_file: Path | None = None) -> tuple[dict[str, Any], str]:
    """The entry for ``env`` in ``conf_file`` (default: the installed ``hyperparams/<algo>.yml``), or its
    :data:`DEFAULT_ENTRY` when it has none.

    :return: the entry and its key in the file
    :raises ValueError: naming the file and its entries, when it has neither
    """
    path = conf_file or HYPERPARAMS_DIR / f"{algo}.yml"
    entries = yaml.safe_load(path.read_text()) or {}
    key = env if env in entries else DEFAULT_ENTRY
    if key not in entries:
        raise ValueError(
            f"no entry for {env!r} and no {DEFAULT_ENTRY!r} entry in {path}; it has {sorted(entries)}"
        )
    return dict(entries[key]), key


def check_hyperparams(algo: str, hyperparams: dict[str, Any], source: str) -> None:
    """Refuse keys the algorithm's constructor does not take, and bad values of the keys the zoo reads
    itself (the run keys, the policy's name), before any trial fails on them; the algorithm checks the
    values of the rest when a trial builds it.

    :param source: where the keys come from, for the message (``--hyperparams``, a file's entry)
    :raises ValueError: naming the key, where it came from and what is allowed
    """
    allowed = set(inspect.signature(ALGOS[algo]).parameters) - set(ZOO_SET_KEYS) - {"_init_setup_model"}
    allowed |= RUN_KEYS
    for key in hyperparams:
        if key in ZOO_SET_KEYS:
            raise ValueError(f"{source}: {key!r} is set by the zoo's {ZOO_SET_KEYS[key]} option; use that")
        if key not in allowed:
            close = difflib.get_close_matches(key, sorted(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"{source}: unknown key {key!r}{hint}; {algo} takes {sorted(allowed)}")
    for key in COUNT_KEYS & hyperparams.keys():
        value = hyperparams[key]
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{source}: {key}={value!r}; expected an integer >= 1")
    env_kwargs = hyperparams.get("env_kwargs", {})
    if not isinstance(env_kwargs, dict) or not all(isinstance(key, str) for key in env_kwargs):
        raise ValueError(f"{source}: env_kwargs={env_kwargs!r}; expected a mapping of keyword -> value")
    env_wrappers(hyperparams.get("env_wrapper"), source)
    policies = sorted(ALGOS[algo].policy_aliases)
    if isinstance(hyperparams.get("policy"), str) and hyperparams["policy"] not in policies:
        raise ValueError(f"{source}: policy={hyperparams['policy']!r}; {algo} takes {policies}")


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


def safe_url(storage: str) -> str:
    """The storage as it may be printed: an SQLAlchemy URL with its password hidden."""
    if "://" not in storage:
        return storage
    try:
        from sqlalchemy.engine import make_url

        return make_url(storage).render_as_string(hide_password=True)
    except Exception:  # not a URL SQLAlchemy can read: nothing to hide reliably
        return storage.split("://")[0] + "://..."


#: The RDB storage's argument for what to do with a trial its heartbeat found stale (renamed in Optuna 4.9).
_STALE_CALLBACK = next(
    name
    for name in ("heartbeat_stale_trial_callback", "failed_trial_callback")
    if name in inspect.signature(RDBStorage).parameters
)


def make_storage(
    storage: str, heartbeat_interval: int = HEARTBEAT_INTERVAL, max_retry: int = MAX_RETRY
) -> BaseStorage:
    """An SQLAlchemy URL (``postgresql+psycopg://...``, ``sqlite:///...``) or a journal file path.

    RDB storages get Optuna's heartbeat, so a killed worker's trial becomes FAIL on any host after
    :data:`GRACE_BEATS` silent beats (timed by the database's clock), and is retried (:func:`retry_trial`);
    a journal file has no heartbeat in Optuna, which :func:`journal_heartbeat` and
    :func:`fail_orphaned_trials` make up for. Both record each trial's worker as it starts
    (:class:`WorkerRDBStorage`, :class:`WorkerJournalStorage`).

    :raises SystemExit: naming ``--storage`` (its password hidden) when it cannot be opened
    """
    try:
        if "://" in storage:
            with warnings.catch_warnings():  # the heartbeat is experimental in Optuna, and needed here
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return WorkerRDBStorage(
                    storage,
                    heartbeat_interval=heartbeat_interval,
                    grace_period=GRACE_BEATS * heartbeat_interval,
                    **{_STALE_CALLBACK: functools.partial(retry_trial, max_retry=max_retry)},
                )
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        return WorkerJournalStorage(JournalFileBackend(storage), heartbeat_interval)
    except Exception as error:  # SQLAlchemy's, the driver's or the filesystem's: all say "cannot open"
        reason = str(getattr(error, "orig", None) or error).strip().splitlines()[0]
        raise SystemExit(
            f"--storage {safe_url(storage)!r}: cannot open it: {type(error).__name__}: {reason}"
        ) from None


class _RecordsWorker:
    """A storage that records which process runs a trial (user attrs ``host`` and ``pid``) as the trial
    becomes RUNNING, for :func:`fail_orphaned_trials` and the report.

    Optuna's ``ask`` makes a trial RUNNING, then samples, then hands it to the objective: a record made
    there leaves a window in which a killed worker's trial cannot be told from a live one until
    :data:`ORPHAN_GRACE_SECONDS` have passed (a restart that finishes sooner ends with it RUNNING, holding
    a place under ``--max-total-trials``). Here the record is made before ``ask`` returns. Where it takes
    several writes, the first heartbeat goes first and the pid last: until the pid is there the grace
    covers the trial from any host, after it the pid (this host) and the heartbeat (any host) do.
    """

    def _worker_attrs(self) -> dict[str, Any]:
        """The user attrs recorded on a trial this process runs, in the order they are written."""
        return {"host": socket.gethostname(), "pid": os.getpid()}

    def _first_beat(self, trial_id: int) -> None:
        """A heartbeat the storage keeps apart from the user attrs, recorded before them."""

    def _record_worker(self, trial_id: int) -> None:
        self._first_beat(trial_id)
        for key, value in self._worker_attrs().items():
            self.set_trial_user_attr(trial_id, key, value)  # type: ignore[attr-defined]

    def set_trial_state_values(
        self, trial_id: int, state: TrialState, values: Sequence[float] | None = None
    ) -> bool:
        taken = super().set_trial_state_values(trial_id, state=state, values=values)  # type: ignore[misc]
        if taken and state == TrialState.RUNNING:  # a WAITING trial (a retry), taken by this process
            self._record_worker(trial_id)
        return taken


class WorkerJournalStorage(_RecordsWorker, JournalStorage):
    """A journal file whose trials record their worker and a first heartbeat with the worker's interval
    (:func:`journal_heartbeat` beats on) from the moment they are RUNNING: a new trial in the one write
    that creates it."""

    def __init__(self, backend: BaseJournalBackend, heartbeat_interval: int = HEARTBEAT_INTERVAL) -> None:
        super().__init__(backend)
        self.heartbeat_interval = heartbeat_interval

    def _worker_attrs(self) -> dict[str, Any]:
        beat = {"heartbeat": time.time(), "heartbeat_interval": self.heartbeat_interval}
        return {**beat, **super()._worker_attrs()}

    def create_new_trial(self, study_id: int, template_trial: FrozenTrial | None = None) -> int:
        if template_trial is None:  # ask's: RUNNING, nothing set (add_trial's templates are run by no one)
            template_trial = optuna.trial.create_trial(
                state=TrialState.RUNNING, user_attrs=self._worker_attrs()
            )
        return super().create_new_trial(study_id, template_trial)


class WorkerRDBStorage(_RecordsWorker, RDBStorage):
    """An RDB storage whose trials record Optuna's first heartbeat, then their worker, as they become
    RUNNING (without the beat, a trial whose worker died before its heartbeat thread started is never
    stale to Optuna, and on another host never orphaned to the zoo)."""

    def _first_beat(self, trial_id: int) -> None:
        self.record_heartbeat(trial_id)

    def _create_new_trial(self, study_id: int, template_trial: FrozenTrial | None = None) -> FrozenTrial:
        # what the _CachedStorage Optuna wraps every RDB storage in calls, not create_new_trial
        trial = super()._create_new_trial(study_id, template_trial)
        if template_trial is None:  # ask's, not add_trial's
            self._record_worker(trial._trial_id)
        return trial


@contextmanager
def journal_heartbeat(trial: optuna.Trial, interval: int) -> Iterator[None]:
    """Beat for ``trial`` every ``interval`` seconds while the block runs (user attrs ``heartbeat``, the
    time, and ``heartbeat_interval``), where the storage is a journal file, which Optuna gives no
    heartbeat: so a worker on any host can tell that the trial's worker died, and when (the machines'
    clocks must agree to well within :data:`GRACE_BEATS` beats). Optuna beats for RDB storages itself."""
    storage = trial.study._storage
    if not isinstance(storage, JournalStorage):
        yield
        return
    # the storage, not the trial: the trial's cached attrs are the objective's thread's
    storage.set_trial_user_attr(trial._trial_id, "heartbeat_interval", interval)
    stop = threading.Event()

    def beat() -> None:
        while True:
            try:
                storage.set_trial_user_attr(trial._trial_id, "heartbeat", time.time())
            except UpdateFinishedTrialError:  # another worker took it for dead: nothing left to beat for
                return
            if stop.wait(interval):
                return

    thread = threading.Thread(target=beat, name=f"heartbeat-{trial.number}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()


def retried_number(trial: optuna.Trial | optuna.trial.FrozenTrial) -> int:
    """The number of the first trial of ``trial``'s params when it is a retry, else its own: what fixes
    its seed, so that a retry trains as the killed trial would have."""
    if isinstance(trial, optuna.Trial):  # a live trial's system attrs are the storage's (Optuna 5)
        trial = trial.study._storage.get_trial(trial._trial_id)
    return trial.system_attrs.get("failed_trial", trial.number)


def retry_trial(study: optuna.Study, trial: optuna.trial.FrozenTrial, max_retry: int = MAX_RETRY) -> None:
    """Add a WAITING trial with the params of ``trial`` (which a killed worker left), run first by the
    next worker that starts a trial, unless its params have had ``max_retry`` retries.

    The lineage is recorded as Optuna's ``RetryFailedTrialCallback`` records it (system attrs
    ``failed_trial``, the first trial of the params, and ``retry_history``), so its ``retried_trial_number``
    and ``retry_history`` read it. Unlike that callback, the dead trial's user attrs (its worker, its
    ``fail_reason``) are not copied: the retry records its own, and a retry that carried the dead
    worker's pid could be failed as orphaned before its worker records itself.
    """
    history = [*trial.system_attrs.get("retry_history", []), trial.number]
    if len(history) > max_retry:
        return
    system_attrs = {"failed_trial": retried_number(trial), "retry_history": history}
    study.add_trial(
        optuna.trial.create_trial(
            state=TrialState.WAITING,
            params=trial.params,
            distributions=trial.distributions,
            system_attrs=system_attrs,
        )
    )


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _orphan_reason(trial: optuna.trial.FrozenTrial, host: str, now: float) -> str | None:
    """Why a RUNNING trial has no live worker, or None while it may have one."""
    attrs = trial.user_attrs
    pid = attrs.get("pid")
    if pid is None:
        started = trial.datetime_start.timestamp() if trial.datetime_start else now
        if now - started > ORPHAN_GRACE_SECONDS:
            return f"orphaned: no worker recorded within {ORPHAN_GRACE_SECONDS} s of its start"
        return None
    if attrs.get("host") == host and not _process_alive(pid):
        return f"orphaned: its worker (pid {pid} on {host}) exited"
    beat, interval = attrs.get("heartbeat"), attrs.get("heartbeat_interval")
    if beat is not None and interval is not None and now - beat > GRACE_BEATS * interval:
        worker = f"pid {pid} on {attrs.get('host')}"
        return f"orphaned: no heartbeat from its worker ({worker}) for {now - beat:.0f} s"
    return None


def fail_orphaned_trials(study: optuna.Study, max_retry: int = MAX_RETRY) -> list[int]:
    """Mark FAIL the RUNNING trials whose worker is gone, so that they neither stay RUNNING forever nor
    hold a place under ``--max-total-trials``, and retry each (:func:`retry_trial`).

    Optuna's heartbeat does this for RDB storages (across machines, after a grace period, retrying
    through the storage's callback) once a trial has beaten. Here, on every storage, a trial is orphaned
    when the process recorded by the storage (:class:`WorkerJournalStorage`, :class:`WorkerRDBStorage`)
    ran on this host and has exited (at once, without waiting for a grace period), or when no process
    was recorded :data:`ORPHAN_GRACE_SECONDS` after its start; on a journal file, also when its
    :func:`journal_heartbeat` has been silent for :data:`GRACE_BEATS` beats (a worker on any host).
    Of two workers failing one trial at once, the storage lets one succeed: only that one retries it.

    :return: the numbers of the trials marked FAIL here (not those of Optuna's heartbeat)
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    host, now, failed = socket.gethostname(), time.time(), []
    storage = study._storage
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        reason = _orphan_reason(trial, host, now)
        if reason is None:
            continue
        try:  # another worker starting now may fail it first
            storage.set_trial_user_attr(trial._trial_id, "fail_reason", reason)
            storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL)
        except UpdateFinishedTrialError:
            continue
        failed.append(trial.number)
        retry_trial(study, storage.get_trial(trial._trial_id), max_retry)
    return failed
