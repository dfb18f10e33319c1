"""Train (R-)MADDPG with the zoo's hyperparameters, as rl-zoo's ``train.py``::

    rmaddpg-zoo-train --algo rmaddpg --env sb3_rmaddpg/SimultaneousArrival-v0 \\
        [--env-kwargs observability:partial comm_budget:20] [--hyperparams key:value ...]

(``python -m sb3_rmaddpg.zoo.train``, or ``python -m zoo.train`` from the repository, run the same.)
The values come from the hyperparameter file (``--conf-file``, default the installed
``hyperparams/<algo>.yml``), keyed by env (any that ``--env`` of :mod:`sb3_rmaddpg.zoo.tune` takes),
or its ``default`` entry; ``--trial-id N --storage URL
--study-name S`` lays trial N's values (recorded by ``zoo.tune``; ``--trial-id best``: the study's best
trial) over them instead, and
``--hyperparams`` and ``--n-timesteps`` come last. A trial's run takes its study's env kwargs too (under
``--env-kwargs``, over the entry's): its values were tuned on that env. Each run gets a folder
``<log-folder>/<algo>/<env>_<k>/`` (k counts up) with the model ``<env>.zip``, ``config.yml`` (the
hyperparameters used, the entry's ``env_wrapper`` among them: the wrappers of the training and evaluation
envs, or a trial's), ``args.yml`` (this command's arguments), the best model and evaluations of the
periodic evaluation (``best_model.zip``, ``evaluations.npz``) and the TensorBoard logs, where
``eval/team_dist`` and the other env metrics appear next to SB3's own.
"""

import argparse
from pathlib import Path
from typing import Any

import optuna
import yaml
from optuna.trial import TrialState
from stable_baselines3.common.utils import get_latest_run_id

from sb3_rmaddpg.experiment import EVAL_SEED_OFFSET
from sb3_rmaddpg.zoo.callbacks import MetricEvalCallback
from sb3_rmaddpg.zoo.cli import (
    add_run_args,
    finish_run_args,
    folder,
    integer,
    make_parser,
    non_empty,
    storage,
)
from sb3_rmaddpg.zoo.utils import (
    ZooEnv,
    env_name,
    make_model,
    make_storage,
    set_num_threads,
    trial_entry,
)

DESCRIPTION = """\
Train (R-)MADDPG with the zoo's hyperparameters, as rl-baselines3-zoo's train.py does.

The values are the hyperparameter file's entry for --env (or its 'default' entry), then the values
of one trial of a study (--trial-id with --storage and --study-name), then --hyperparams; a trial's run
also takes the env kwargs its study tuned on (--env-kwargs over them, they over the entry's). The run's
folder <log-folder>/<algo>/<env>_<k>/ gets the model, config.yml, args.yml, the best model of the
periodic evaluation, evaluations.npz and TensorBoard logs."""

EPILOG = """\
examples:
  %(prog)s --env sb3_rmaddpg/SimultaneousArrival-v0 --env-kwargs comm_budget:20
  %(prog)s --env mpe2.simple_spread_v4 --n-timesteps 100000 --hyperparams batch_size:32
  %(prog)s --trial-id 3 --storage logs/rmaddpg/studies/s/journal.log --study-name s
  %(prog)s --trial-id best --storage logs/rmaddpg/studies/s/journal.log --study-name s"""


#: ``--trial-id`` value for the study's best trial.
BEST = "best"


def trial_id(text: str) -> int | str:
    """An argparse type: a trial number (an integer >= 0) or ``best``."""
    if text == BEST:
        return text
    try:
        return integer(0)(text)
    except argparse.ArgumentTypeError as error:
        raise argparse.ArgumentTypeError(f"{error} or {BEST!r}") from None


def trial_hyperparams(storage: str, study_name: str, number: int | str) -> tuple[dict[str, Any], dict]:
    """The hyperparameters trial ``number`` (or the best one) trained with, less its tuning budget
    ``n_timesteps``, and the env kwargs its study ran with.

    :raises SystemExit: if the study or the trial is not in the storage, the study has no complete trial
        (for ``best``), or the trial recorded no hyperparameters (one that failed early)
    """
    opened = make_storage(storage)
    names = optuna.get_all_study_names(opened)
    if study_name not in names:
        raise SystemExit(f"--study-name {study_name!r}: no such study in --storage; it has {names}")
    study = optuna.load_study(study_name=study_name, storage=opened)
    trials = {trial.number: trial for trial in study.get_trials(deepcopy=False)}
    if number == BEST:
        complete = [trial for trial in trials.values() if trial.state == TrialState.COMPLETE]
        if not complete:
            raise SystemExit(f"--trial-id best: study {study_name!r} has no complete trial yet")
        number = study.best_trial.number
        print(f"Best trial of study {study_name!r}: {number} (value {study.best_trial.value})")
    if number not in trials:
        raise SystemExit(f"Study {study_name!r} has no trial {number} (it has {len(trials)} trials)")
    trial = trials[number]
    if "hyperparams" not in trial.user_attrs:
        raise SystemExit(f"Trial {number} ({trial.state.name}) recorded no hyperparameters")
    return trial_entry(trial), study.user_attrs.get("config", {}).get("env_kwargs", {})


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options, each checked here; the env is made once and stepped, so a bad env, env kwarg or
    hyperparameter key stops the run before its folder exists."""
    parser = make_parser("sb3_rmaddpg.zoo.train", "rmaddpg-zoo-train", DESCRIPTION, EPILOG)
    add_run_args(parser)
    add = parser.add_argument
    add(
        "--n-timesteps",
        type=integer(1),
        default=None,
        help="training budget (default: the entry's n_timesteps)",
    )
    add(
        "--trial-id",
        type=trial_id,
        default=None,
        help="number of a trial whose values to train with, or 'best' (the study's best trial)",
    )
    add("--storage", type=storage, default=None, help="the study's storage (with --trial-id)")
    add("--study-name", type=non_empty, default=None, help="the study (with --trial-id)")
    add("--log-folder", type=folder, default=Path("logs"), help="runs go to <log-folder>/<algo>/<env>_<k>/")
    add("--eval-freq", type=integer(1), default=10_000, help="timesteps between evaluations")
    add("--eval-episodes", type=integer(1), default=20, help="episodes per evaluation")
    add("-v", "--verbose", type=int, choices=[0, 1, 2], default=1, help="SB3's verbosity")
    args = parser.parse_args(argv)
    given = [
        option for option, value in (("--storage", args.storage), ("--study-name", args.study_name)) if value
    ]
    if args.trial_id is not None and len(given) < 2:
        parser.error("argument --trial-id: needs both --storage and --study-name")
    if args.trial_id is None and given:
        parser.error(f"argument {given[0]}: only used with --trial-id N (the trial to train with)")
    # --env-kwargs as given, which a trial's study's env kwargs do not override
    args.given_env_kwargs = dict(args.env_kwargs)
    finish_run_args(parser, args)
    if args.n_timesteps is None and "n_timesteps" not in args.base:
        parser.error(f"argument --n-timesteps: needed, since entry {args.entry!r} has no n_timesteps")
    return args


def main(argv: list[str] | None = None) -> Path:
    """:return: the run's folder"""
    args = parse_args(argv)
    set_num_threads(args.num_threads)
    hyperparams = dict(args.base)
    if args.trial_id is not None:
        values, study_env_kwargs = trial_hyperparams(args.storage, args.study_name, args.trial_id)
        hyperparams.update(values)
        # The env the trial's values were tuned on, as its hyperparameters are reused: the study's env
        # kwargs over the entry's, --env-kwargs over both.
        args.env_kwargs = {**args.env_kwargs, **study_env_kwargs, **args.given_env_kwargs}
        overridden = {key: value for key, value in args.given_env_kwargs.items() if key in study_env_kwargs}
        print(
            f"Env kwargs of study {args.study_name!r}: {study_env_kwargs}; this run's: {args.env_kwargs}"
            + (f" (--env-kwargs {overridden} over the study's)" if overridden else "")
        )
    hyperparams.update(args.hyperparams)
    if args.n_timesteps is not None:
        hyperparams["n_timesteps"] = args.n_timesteps
    if hyperparams.get("env_wrapper") != args.base.get("env_wrapper"):
        # the trial's wrappers (its values were tuned inside them), where they are not the entry's
        source = f"the trial (--trial-id {args.trial_id}) of study {args.study_name!r}"
        try:
            args.env = args.env.with_wrappers(hyperparams.get("env_wrapper"), source)
        except ValueError as error:
            raise SystemExit(str(error)) from None
        print(
            f"Env wrapper of {source}: {args.env.env_wrapper} (the entry's: {args.base.get('env_wrapper')})"
        )

    name = env_name(args.env.name)
    algo_dir = args.log_folder / args.algo
    run_dir = algo_dir / f"{name}_{get_latest_run_id(str(algo_dir), name) + 1}"
    run_dir.mkdir(parents=True)
    (run_dir / "config.yml").write_text(yaml.safe_dump(hyperparams, sort_keys=False))
    (run_dir / "args.yml").write_text(
        yaml.safe_dump({key: str(v) if isinstance(v, Path | ZooEnv) else v for key, v in vars(args).items()})
    )

    n_envs = hyperparams.get("n_envs", 1)
    env = args.env.make(n_envs, args.seed, args.env_kwargs)
    eval_env = args.env.make(args.eval_episodes, args.seed + EVAL_SEED_OFFSET, args.env_kwargs)
    model = make_model(
        args.algo,
        hyperparams,
        env,
        args.seed,
        tensorboard_log=str(run_dir),
        verbose=args.verbose,
        device=args.device,
    )
    callback = MetricEvalCallback(
        eval_env,
        n_eval_episodes=args.eval_episodes,
        eval_freq=max(args.eval_freq // n_envs, 1),
        best_model_save_path=str(run_dir),
        log_path=str(run_dir),
        deterministic=True,
        verbose=args.verbose,
    )
    try:
        model.learn(hyperparams["n_timesteps"], callback=callback, tb_log_name="tensorboard")
    except KeyboardInterrupt:
        print("Interrupted: saving the model as it is")
    finally:
        env.close()
        eval_env.close()
    model.save(run_dir / f"{name}.zip")
    print(f"Saved {run_dir / f'{name}.zip'}")
    return run_dir


def console() -> None:
    """The ``rmaddpg-zoo-train`` command: :func:`main`, whose return value a console script would take
    for its exit status."""
    main()


if __name__ == "__main__":
    main()
