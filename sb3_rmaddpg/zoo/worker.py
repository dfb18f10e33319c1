"""One worker of a study: what a trial does, and the workers that run trials, in this process (threads)
or as Ray tasks (``--ray``) on one machine or a cluster, all sharing the study's storage.

A Ray worker gets the parsed options and rebuilds the search space and settings itself; it opens the
study from ``--storage`` as any other process would, so Ray adds nothing to what the storage already
shares: trial numbers, seeds (``--seed`` plus the trial's number), the cap and the settings' record.
"""

import argparse
import time
from collections.abc import Callable
from typing import Any

import optuna
from optuna.study import MaxTrialsCallback
from optuna.trial import FrozenTrial

from sb3_rmaddpg.experiment import EVAL_SEED_OFFSET
from sb3_rmaddpg.zoo.callbacks import REWARD, TrialEvalCallback
from sb3_rmaddpg.zoo.samplers import SearchSpace, sample_hyperparams
from sb3_rmaddpg.zoo.study import (
    COUNTED_STATES,
    Settings,
    SettingsConflict,
    check_room,
    make_pruner,
    make_sampler,
)
from sb3_rmaddpg.zoo.utils import (
    fail_orphaned_trials,
    journal_heartbeat,
    make_model,
    make_storage,
    retried_number,
    set_num_threads,
)


class Objective:
    """What one trial does, with the run's settings (rl-zoo's ``ExperimentManager.objective``).

    ``numbers`` collects this worker's trials, for the verdict at the end (:func:`check_outcome`).
    """

    def __init__(self, args: argparse.Namespace, space: SearchSpace, settings: Settings) -> None:
        self.args, self.space, self.settings = args, space, settings
        self.numbers: list[int] = []

    def __call__(self, trial: optuna.Trial) -> float:
        self.numbers.append(trial.number)
        check_room(trial, self.args.max_total_trials)
        try:
            with journal_heartbeat(trial, self.args.heartbeat_interval):
                return self._train(trial)
        except optuna.TrialPruned:
            raise
        except FloatingPointError as error:
            trial.set_user_attr("fail_reason", f"diverged: {error}")
            raise optuna.TrialPruned(f"diverged: {error}") from error
        except Exception as error:
            if isinstance(error, SettingsConflict):
                trial.study.stop()
            trial.set_user_attr("fail_reason", f"{type(error).__name__}: {error}")
            raise

    def _train(self, trial: optuna.Trial) -> float:
        args = self.args
        # the budget this trial trains for (--n-timesteps), not the file's
        sampled = sample_hyperparams(trial, self.space, args.base)
        hyperparams = {**args.base, **sampled, "n_timesteps": args.n_timesteps}
        trial.set_user_attr("hyperparams", hyperparams)
        n_envs = hyperparams.get("n_envs", 1)
        # a trial's number fixes its seed, whichever worker runs it; a retry's, the retried trial's
        seed = args.seed + retried_number(trial)
        env = args.env.make(n_envs, seed, args.env_kwargs)
        eval_env = args.env.make(args.eval_episodes, args.seed + EVAL_SEED_OFFSET, args.env_kwargs)
        callback = TrialEvalCallback(
            eval_env,
            trial,
            metric=args.metric,
            n_eval_episodes=args.eval_episodes,
            eval_freq=max(args.n_timesteps // args.n_evaluations // n_envs, 1),
            deterministic=True,
            verbose=0,
        )
        start = time.perf_counter()
        try:
            model = make_model(args.algo, hyperparams, env, seed, device=args.device)
            self.settings.record(trial.study)  # the trial started cleanly: its settings work
            model.learn(args.n_timesteps, callback=callback)
        finally:
            env.close()
            eval_env.close()
        trial.set_user_attr("train_seconds", round(time.perf_counter() - start, 2))
        # whole rollouts of train_freq steps of every env, or fewer where the pruner stopped it
        trial.set_user_attr("timesteps_run", model.num_timesteps)
        if callback.eval_idx == 0:
            raise ValueError(f"No evaluation ran in {args.n_timesteps} timesteps; lower --n-evaluations")
        trial.set_user_attr(f"eval_{REWARD}", callback.last_mean_reward)
        for key, value in callback.last_metrics.items():
            trial.set_user_attr(f"eval_{key}", value)
        if callback.is_pruned:
            raise optuna.TrialPruned(f"pruned at evaluation {callback.eval_idx}")
        return callback.objective_value()


def study_settings(args: argparse.Namespace) -> tuple[SearchSpace, Settings]:
    """The search space of the options, and the settings every worker of the study must share."""
    space = SearchSpace(
        batch_sizes=tuple(args.batch_sizes),
        gamma=args.sample_gamma,
        train_freq=args.sample_train_freq,
        lstm_hidden_size=args.sample_lstm_hidden_size,
        sequence_length=args.sample_sequence_length,
        burn_in=args.sample_burn_in,
        td3=args.sample_td3,
        targets=args.sample_targets,
        normalize_returns=args.sample_normalize_returns,
        critic_learning_rate=args.sample_critic_learning_rate,
        critic_input=args.sample_critic_input,
    )
    settings = Settings(
        {
            "algo": args.algo,
            "env": args.env.name,
            "env_kwargs": args.env_kwargs,
            # what trials take from the file: sampled keys and the budget (--n-timesteps) are overridden
            "hyperparams": {
                k: v for k, v in args.base.items() if k not in space.sampled_keys() | {"n_timesteps"}
            },
            "search_space": space.to_dict(),
            "metric": args.metric,
            "n_timesteps": args.n_timesteps,
            "n_evaluations": args.n_evaluations,
            "eval_episodes": args.eval_episodes,
        }
    )
    return space, settings


def open_study(args: argparse.Namespace, sampler_seed: int | None) -> optuna.Study:
    """Create or join the study in ``args.storage_name``, with this worker's sampler."""
    return optuna.create_study(
        storage=make_storage(args.storage_name, args.heartbeat_interval, args.max_retry),
        study_name=args.study_name,
        sampler=make_sampler(args.sampler, args.n_startup_trials, sampler_seed),
        pruner=make_pruner(args.pruner, args.n_startup_trials, args.n_evaluations),
        direction="maximize",
        load_if_exists=True,
    )


def run_worker(
    args: argparse.Namespace,
    n_trials: int,
    n_jobs: int,
    sampler_seed: int | None,
    study: optuna.Study | None = None,
) -> list[int]:
    """Tune: up to ``n_trials`` trials in ``n_jobs`` threads, in ``study`` (default: opened here);
    :return: the numbers of the trials run."""
    space, settings = study_settings(args)
    study = study or open_study(args, sampler_seed)
    # Before each next trial: a worker killed meanwhile must neither hold a place under the cap nor
    # stay RUNNING, and its trial is retried first (for RDB storages Optuna's heartbeat also does this,
    # but only after a grace period).
    callbacks: list[Callable[[optuna.Study, FrozenTrial], Any]] = [
        lambda s, _: fail_orphaned_trials(s, args.max_retry)
    ]
    if args.max_total_trials is not None:
        callbacks.append(MaxTrialsCallback(args.max_total_trials, states=COUNTED_STATES))
        counted = len(study.get_trials(deepcopy=False, states=COUNTED_STATES))
        if counted >= args.max_total_trials:
            print(f"Study {args.study_name!r} already has {counted} trials done or running: nothing to do")
            return []
    objective = Objective(args, space, settings)
    try:
        study.optimize(
            objective,
            n_trials=n_trials,
            n_jobs=n_jobs,
            catch=(Exception,),
            callbacks=callbacks,
            gc_after_trial=True,
        )
    except KeyboardInterrupt:
        print("Interrupted: the finished trials are in the storage")
    return objective.numbers


def ray_worker(args: argparse.Namespace, n_trials: int, sampler_seed: int | None) -> list[int]:
    """One worker as a Ray task: its one CPU runs one trial at a time, on one torch thread unless
    ``--num-threads`` says otherwise."""
    set_num_threads(args.num_threads or 1)
    return run_worker(args, n_trials, 1, sampler_seed)


def run_on_ray(args: argparse.Namespace) -> list[int]:
    """``--n-jobs`` workers as Ray tasks, sharing ``--n-trials`` as threads would; with
    ``--sampler-seed S`` worker ``k`` samples with seed ``S + k``, so that no two propose alike.

    :return: the numbers of the trials run by every worker
    """
    from sb3_rmaddpg.cluster import cluster_slots, connect

    if args.ray and "://" not in args.storage_name:
        print(
            f"Note: the journal file {args.storage_name} is shared only by nodes that see it at this path "
            "(a shared file system); a cluster of several machines needs an RDB --storage"
        )
    with connect(args.ray, num_cpus=args.n_jobs if args.n_jobs > 0 else None) as ray:
        n_workers = min(cluster_slots(ray) if args.n_jobs == -1 else args.n_jobs, args.n_trials)
        shares = [args.n_trials // n_workers + (k < args.n_trials % n_workers) for k in range(n_workers)]
        seeds = [None if args.sampler_seed is None else args.sampler_seed + k for k in range(n_workers)]
        print(f"Ray: {n_workers} worker(s) of {shares} trial(s)")
        task = ray.remote(num_cpus=1)(ray_worker)
        try:
            numbers = ray.get([task.remote(args, n, seed) for n, seed in zip(shares, seeds)])
        except KeyboardInterrupt:  # leaving Ray stops the workers; their running trials become FAIL
            print("Interrupted: the finished trials are in the storage")
            return []
    return sorted(number for worker in numbers for number in worker)
