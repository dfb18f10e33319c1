"""Tune (R-)MADDPG with Optuna, as rl-zoo's ``train.py -optimize``.

    python -m zoo.tune --algo rmaddpg --env sb3_rmaddpg/SimultaneousArrival-v0 \\
        --env-kwargs observability:partial comm_budget:20 --n-trials 50 --n-timesteps 200000 \\
        --study-name arrival-po20

**Objective.** Each trial trains for ``--n-timesteps`` from the hyperparameter file's entry with the
sampled values laid over it (:mod:`zoo.samplers`), and is evaluated ``--n-evaluations`` times on
``--eval-episodes`` deterministic episodes (the same episodes for every trial: the eval env has a fixed
seed). By default the value is the last evaluation's mean episode reward: in the arrival task the
reward is ``-(team_dist + team_diff)`` per step, so it scores both reaching the goal and arriving
together; ``--metric team_dist`` (any numeric ``info`` key) instead minimises that key's per-step mean
(the study maximises its negative). Every evaluation is reported to the trial, so the pruner can stop
poor trials early. The last evaluation's metrics are kept on the trial as ``eval_<key>`` user attrs.

**Storage.** Without ``--storage`` the study lives in a journal file next to the logs,
``<log-folder>/<algo>/studies/<study-name>/journal.log``; ``--storage`` takes another journal path or an
SQLAlchemy URL (``postgresql+psycopg://user@host/db``). The study is created or joined
(``load_if_exists``), so any number of processes, on any number of machines, tune one study together;
``--n-jobs`` adds threads in a process. Every finished trial is in the storage the moment it ends. A
killed worker loses only its running trial, which becomes FAIL: through Optuna's heartbeat on RDB
storages, and for a journal file as soon as another worker on the same host starts or ends a trial.

**Trial count.** ``--n-trials`` caps this process's trials (as in rl-zoo); ``--max-total-trials N``
caps the study: exactly N trials end COMPLETE or PRUNED across all workers. Counted are COMPLETE,
PRUNED and RUNNING (rl-zoo's choice, with Optuna's ``MaxTrialsCallback``), so a worker stops as soon as
the trials finished or under way fill the cap; FAIL trials (crashes, killed workers) do not count and
are made up. Because a worker cannot check and create a trial in one step, two workers can each start
one trial more at the same instant: such a trial, numbered after N counted ones, is closed at once as
FAIL (``fail_reason`` "surplus ...") without training, so the cap is never exceeded.

**Failures.** A trial whose losses turn non-finite (``FloatingPointError``) is PRUNED, since divergence
is a verdict on its hyperparameters that the sampler should learn from; any other exception makes it
FAIL. Either way ``fail_reason`` records why, and the study goes on.

**Report.** At the end the best trial is printed, with its values as an entry for
``zoo/hyperparams/<algo>.yml``, and the trials (CSV), the optimisation history and the parameter
importances (PNG, once two trials are complete) are written to the study folder (``--report-dir``).
"""

import argparse
import json
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import optuna
import yaml
from optuna.pruners import BasePruner, MedianPruner, NopPruner, SuccessiveHalvingPruner
from optuna.samplers import BaseSampler, RandomSampler, TPESampler
from optuna.study import MaxTrialsCallback
from optuna.trial import FrozenTrial, TrialState

from zoo.callbacks import REWARD, TrialEvalCallback
from zoo.samplers import SearchSpace, sample_hyperparams
from zoo.utils import (
    EVAL_SEED_OFFSET,
    add_run_args,
    env_name,
    fail_orphaned_trials,
    info_metric_keys,
    make_env,
    make_model,
    make_storage,
    read_hyperparams,
    record_worker,
    set_num_threads,
    trial_entry,
)

#: Trials that hold a place under ``--max-total-trials``.
COUNTED_STATES = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)


class StudyFull(RuntimeError):
    """A trial started after the trials ahead of it filled ``--max-total-trials``."""


def make_sampler(name: str, n_startup_trials: int, seed: int | None) -> BaseSampler:
    """rl-zoo's samplers: multivariate TPE, or random search."""
    if name == "tpe":
        with warnings.catch_warnings():  # multivariate TPE is experimental in Optuna, and rl-zoo's choice
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return TPESampler(n_startup_trials=n_startup_trials, multivariate=True, seed=seed)
    return RandomSampler(seed=seed)


def make_pruner(name: str, n_startup_trials: int, n_evaluations: int) -> BasePruner:
    """rl-zoo's pruners: median (after a third of the evaluations), successive halving, or none."""
    if name == "median":
        return MedianPruner(n_startup_trials=n_startup_trials, n_warmup_steps=n_evaluations // 3)
    if name == "halving":
        return SuccessiveHalvingPruner(min_resource=1, reduction_factor=4, min_early_stopping_rate=0)
    return NopPruner()


def check_room(trial: optuna.Trial, max_total_trials: int | None) -> None:
    """Close ``trial`` (and stop this worker) when the trials numbered before it already fill the cap.

    Trial numbers are unique and in order of creation in every Optuna storage, so of two trials
    started at once the later one is the surplus, whatever each worker saw.

    :raises StudyFull: when the trial must not run
    """
    if max_total_trials is None:
        return
    ahead = [
        t for t in trial.study.get_trials(deepcopy=False, states=COUNTED_STATES) if t.number < trial.number
    ]
    if len(ahead) >= max_total_trials:
        trial.study.stop()
        reason = f"surplus: {len(ahead)} trials before it fill --max-total-trials {max_total_trials}"
        trial.set_user_attr("fail_reason", reason)
        raise StudyFull(reason)


class Objective:
    """What one trial does, with the run's settings (rl-zoo's ``ExperimentManager.objective``)."""

    def __init__(self, args: argparse.Namespace, base: dict[str, Any], space: SearchSpace) -> None:
        self.args, self.base, self.space = args, base, space

    def __call__(self, trial: optuna.Trial) -> float:
        args = self.args
        check_room(trial, args.max_total_trials)
        record_worker(trial)
        try:
            return self._train(trial)
        except optuna.TrialPruned:
            raise
        except FloatingPointError as error:
            trial.set_user_attr("fail_reason", f"diverged: {error}")
            raise optuna.TrialPruned(f"diverged: {error}") from error
        except Exception as error:
            trial.set_user_attr("fail_reason", f"{type(error).__name__}: {error}")
            raise

    def _train(self, trial: optuna.Trial) -> float:
        args = self.args
        hyperparams = {**self.base, **sample_hyperparams(trial, self.space, self.base)}
        trial.set_user_attr("hyperparams", hyperparams)
        n_envs = hyperparams.get("n_envs", 1)
        seed = args.seed + trial.number  # a trial's number fixes its seed, whichever worker runs it
        env = make_env(args.env, n_envs, seed, args.env_kwargs)
        eval_env = make_env(args.env, args.eval_episodes, args.seed + EVAL_SEED_OFFSET, args.env_kwargs)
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
            model.learn(args.n_timesteps, callback=callback)
        finally:
            env.close()
            eval_env.close()
        trial.set_user_attr("train_seconds", round(time.perf_counter() - start, 2))
        if callback.eval_idx == 0:
            raise ValueError(f"No evaluation ran in {args.n_timesteps} timesteps; lower --n-evaluations")
        trial.set_user_attr(f"eval_{REWARD}", callback.last_mean_reward)
        for key, value in callback.last_metrics.items():
            trial.set_user_attr(f"eval_{key}", value)
        if callback.is_pruned:
            raise optuna.TrialPruned(f"pruned at evaluation {callback.eval_idx}")
        return callback.objective_value()


def join_study(study: optuna.Study, config: dict[str, Any]) -> None:
    """Record how the study is run, or check that this worker runs it the same way.

    Workers that disagree (another metric, budget, env or search space) would mix incomparable values
    in one study, which Optuna alone notices only for a changed categorical.

    :raises SystemExit: naming the differences
    """
    config = json.loads(json.dumps(config))  # as the storage gives it back: tuples become lists
    recorded = study.user_attrs.get("config")
    if recorded is None:
        study.set_user_attr("config", config)
    elif recorded != config:
        diff = {key: (recorded.get(key), config.get(key)) for key in recorded.keys() | config.keys()}
        diff = {key: pair for key, pair in diff.items() if pair[0] != pair[1]}
        raise SystemExit(f"Study {study.study_name!r} was run with other settings (recorded, given): {diff}")


def write_report(study: optuna.Study, directory: Path) -> list[Path]:
    """Trials as CSV, the optimisation history and, once two trials are complete, the parameter
    importances as PNG (importances need at least two values to compare)."""
    import matplotlib

    matplotlib.use("Agg")  # files only, also on machines without a display
    import matplotlib.pyplot as plt
    from optuna.visualization.matplotlib import plot_optimization_history, plot_param_importances

    directory.mkdir(parents=True, exist_ok=True)
    written = [directory / "trials.csv"]
    study.trials_dataframe().to_csv(written[0], index=False)
    plots = {"optimization_history.png": plot_optimization_history}
    n_complete = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    if n_complete >= 2:
        plots["param_importances.png"] = plot_param_importances
    else:
        print(f"Parameter importances skipped: {n_complete} complete trial(s), 2 needed")
    for name, plot in plots.items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            try:
                axes = plot(study)
            except (ValueError, RuntimeError) as error:  # e.g. every trial with the same params
                print(f"{name} skipped: {error}")
                continue
        axes.figure.savefig(directory / name, bbox_inches="tight", dpi=120)
        plt.close(axes.figure)
        written.append(directory / name)
    return written


def print_best(study: optuna.Study, env_id: str) -> None:
    """The best trial, its sampled params and value, and its full entry for the hyperparameter file."""
    counts = {state.name: len(study.get_trials(deepcopy=False, states=(state,))) for state in TrialState}
    print(f"Trials: {sum(counts.values())} ({', '.join(f'{k} {v}' for k, v in counts.items() if v)})")
    if counts["COMPLETE"] == 0:
        print("No complete trial yet: no best trial")
        return
    best = study.best_trial
    print(f"Best trial: {best.number}")
    print(f"Value: {best.value}")
    print("Params:")
    for key, value in best.params.items():
        print(f"    {key}: {value}")
    metrics = {key: value for key, value in best.user_attrs.items() if key.startswith("eval_")}
    print(f"Last evaluation: {metrics}")
    entry = trial_entry(best)
    print("Entry for the hyperparameter file (add n_timesteps):")
    print(yaml.safe_dump({env_id: entry}, sort_keys=False))


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_run_args(parser)
    parser.add_argument("--n-trials", type=int, default=50, help="trials of this process at most")
    parser.add_argument("--max-total-trials", type=int, default=None, help="trials of the whole study")
    parser.add_argument("--n-jobs", type=int, default=1, help="trials run in parallel threads")
    parser.add_argument("--n-timesteps", type=int, default=200_000, help="training budget per trial")
    parser.add_argument("--n-evaluations", type=int, default=10, help="evaluations (and reports) per trial")
    parser.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation")
    parser.add_argument("--metric", default=REWARD, help="'reward' (maximised) or an info key (minimised)")
    parser.add_argument("--sampler", choices=["tpe", "random"], default="tpe")
    parser.add_argument("--pruner", choices=["median", "halving", "none"], default="median")
    parser.add_argument("--n-startup-trials", type=int, default=10, help="random trials before TPE/pruning")
    parser.add_argument(
        "--batch-sizes", type=int, nargs="+", default=list(SearchSpace.batch_sizes), help="episodes per batch"
    )
    for name in ("gamma", "train-freq", "lstm-hidden-size", "sequence-length", "burn-in"):
        parser.add_argument(f"--sample-{name}", action="store_true", help=f"also sample {name}")
    parser.add_argument("--study-name", default=None, help="default: <algo>-<env>")
    parser.add_argument("--storage", default=None, help="SQLAlchemy URL or journal file (default: embedded)")
    parser.add_argument("--log-folder", type=Path, default=Path("logs"))
    parser.add_argument("--report-dir", type=Path, default=None, help="default: the study folder")
    parser.add_argument("--seed", type=int, default=0, help="trial k trains with seed + k")
    parser.add_argument(
        "--sampler-seed",
        type=int,
        default=None,
        help="for a reproducible single worker; workers need distinct ones",
    )
    parser.add_argument("--device", default="auto")
    parser.add_argument("--num-threads", type=int, default=None, help="torch threads per process")
    args = parser.parse_args(argv)
    if args.max_total_trials is not None and args.max_total_trials < 1:
        parser.error("--max-total-trials must be >= 1")
    args.study_name = args.study_name or f"{args.algo}-{env_name(args.env)}"
    return args


def main(argv: list[str] | None = None) -> optuna.Study:
    args = parse_args(argv)
    set_num_threads(args.num_threads)
    base = {**read_hyperparams(args.algo, args.env), **args.hyperparams}
    space = SearchSpace(
        batch_sizes=tuple(args.batch_sizes),
        gamma=args.sample_gamma,
        train_freq=args.sample_train_freq,
        lstm_hidden_size=args.sample_lstm_hidden_size,
        sequence_length=args.sample_sequence_length,
        burn_in=args.sample_burn_in,
    )
    probe = make_env(args.env, 1, args.seed, args.env_kwargs)  # a wrong env kwarg fails here, not per trial
    metrics = info_metric_keys(probe)
    probe.close()
    if args.metric != REWARD and args.metric not in metrics:
        raise SystemExit(
            f"--metric {args.metric!r} is neither 'reward' nor one of the env's metrics {metrics}"
        )

    study_dir = args.log_folder / args.algo / "studies" / args.study_name
    storage = make_storage(args.storage or str(study_dir / "journal.log"))
    study = optuna.create_study(
        storage=storage,
        study_name=args.study_name,
        sampler=make_sampler(args.sampler, args.n_startup_trials, args.sampler_seed),
        pruner=make_pruner(args.pruner, args.n_startup_trials, args.n_evaluations),
        direction="maximize",
        load_if_exists=True,
    )
    join_study(
        study,
        {
            "algo": args.algo,
            "env": args.env,
            "env_kwargs": args.env_kwargs,
            # what trials take from the file: sampled keys and the budget (--n-timesteps) are overridden
            "hyperparams": {k: v for k, v in base.items() if k not in space.sampled_keys() | {"n_timesteps"}},
            "search_space": space.to_dict(),
            "metric": args.metric,
            "n_timesteps": args.n_timesteps,
            "n_evaluations": args.n_evaluations,
            "eval_episodes": args.eval_episodes,
        },
    )
    orphans = fail_orphaned_trials(study)
    if orphans:
        print(f"Marked FAIL the trials of exited workers: {orphans}")

    # Before each next trial: a worker killed meanwhile must neither hold a place under the cap nor
    # stay RUNNING (for RDB storages Optuna's heartbeat also does this, but only after a grace period).
    callbacks: list[Callable[[optuna.Study, FrozenTrial], Any]] = [lambda s, _: fail_orphaned_trials(s)]
    room = True
    if args.max_total_trials is not None:
        callbacks.append(MaxTrialsCallback(args.max_total_trials, states=COUNTED_STATES))
        counted = len(study.get_trials(deepcopy=False, states=COUNTED_STATES))
        room = counted < args.max_total_trials
        if not room:
            print(f"Study {args.study_name!r} already has {counted} trials done or running: nothing to do")
    try:
        if room:
            study.optimize(
                Objective(args, base, space),
                n_trials=args.n_trials,
                n_jobs=args.n_jobs,
                catch=(Exception,),
                callbacks=callbacks,
                gc_after_trial=True,
            )
    except KeyboardInterrupt:
        print("Interrupted: the finished trials are in the storage")
    print_best(study, args.env)
    for path in write_report(study, args.report_dir or study_dir):
        print(f"Wrote {path}")
    return study


if __name__ == "__main__":
    main()
