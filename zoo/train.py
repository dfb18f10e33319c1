"""Train (R-)MADDPG with the zoo's hyperparameters, as rl-zoo's ``train.py``.

    python -m zoo.train --algo rmaddpg --env sb3_rmaddpg/SimultaneousArrival-v0 \\
        [--env-kwargs observability:partial comm_budget:20] [--hyperparams key:value ...]

The values come from ``zoo/hyperparams/<algo>.yml``, keyed by env id; ``--trial-id N --storage URL
--study-name S`` lays trial N's values (recorded by ``zoo.tune``) over them instead, and
``--hyperparams`` and ``--n-timesteps`` come last. Each run gets a folder
``<log-folder>/<algo>/<env>_<k>/`` (k counts up) with the model ``<env>.zip``, ``config.yml`` (the
hyperparameters used), ``args.yml`` (this command's arguments), the best model and evaluations of the
periodic evaluation (``best_model.zip``, ``evaluations.npz``) and the TensorBoard logs, where
``eval/team_dist`` and the other env metrics appear next to SB3's own.
"""

import argparse
from pathlib import Path
from typing import Any

import optuna
import yaml
from stable_baselines3.common.utils import get_latest_run_id

from zoo.callbacks import MetricEvalCallback
from zoo.utils import (
    EVAL_SEED_OFFSET,
    add_run_args,
    env_name,
    make_env,
    make_model,
    make_storage,
    read_hyperparams,
    set_num_threads,
    trial_entry,
)


def trial_hyperparams(storage: str, study_name: str, number: int) -> dict[str, Any]:
    """The hyperparameters trial ``number`` trained with, less its tuning budget ``n_timesteps``.

    :raises SystemExit: if the trial is not in the study or recorded none (a trial that failed early)
    """
    study = optuna.load_study(study_name=study_name, storage=make_storage(storage))
    trials = {trial.number: trial for trial in study.get_trials(deepcopy=False)}
    if number not in trials:
        raise SystemExit(f"Study {study_name!r} has no trial {number} (it has {len(trials)} trials)")
    trial = trials[number]
    if "hyperparams" not in trial.user_attrs:
        raise SystemExit(f"Trial {number} ({trial.state.name}) recorded no hyperparameters")
    return trial_entry(trial)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_run_args(parser)
    parser.add_argument("--n-timesteps", type=int, default=None, help="default: the file's n_timesteps")
    parser.add_argument("--trial-id", type=int, default=None, help="number of the trial to retrain")
    parser.add_argument("--storage", default=None, help="the study's storage (for --trial-id)")
    parser.add_argument("--study-name", default=None, help="the study (for --trial-id)")
    parser.add_argument("--log-folder", type=Path, default=Path("logs"))
    parser.add_argument("--eval-freq", type=int, default=10_000, help="timesteps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--num-threads", type=int, default=None, help="torch threads")
    parser.add_argument("-v", "--verbose", type=int, default=1)
    args = parser.parse_args(argv)
    if args.trial_id is not None and (args.storage is None or args.study_name is None):
        parser.error("--trial-id needs --storage and --study-name")
    return args


def main(argv: list[str] | None = None) -> Path:
    """:return: the run's folder"""
    args = parse_args(argv)
    set_num_threads(args.num_threads)
    hyperparams = read_hyperparams(args.algo, args.env)
    if args.trial_id is not None:
        hyperparams.update(trial_hyperparams(args.storage, args.study_name, args.trial_id))
    hyperparams.update(args.hyperparams)
    if args.n_timesteps is not None:
        hyperparams["n_timesteps"] = args.n_timesteps

    name = env_name(args.env)
    algo_dir = args.log_folder / args.algo
    run_dir = algo_dir / f"{name}_{get_latest_run_id(str(algo_dir), name) + 1}"
    run_dir.mkdir(parents=True)
    (run_dir / "config.yml").write_text(yaml.safe_dump(hyperparams, sort_keys=False))
    (run_dir / "args.yml").write_text(
        yaml.safe_dump({key: str(v) if isinstance(v, Path) else v for key, v in vars(args).items()})
    )

    n_envs = hyperparams.get("n_envs", 1)
    env = make_env(args.env, n_envs, args.seed, args.env_kwargs)
    eval_env = make_env(args.env, args.eval_episodes, args.seed + EVAL_SEED_OFFSET, args.env_kwargs)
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


if __name__ == "__main__":
    main()
