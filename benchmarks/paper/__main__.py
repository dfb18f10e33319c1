"""Command line of the paper reproduction; see :mod:`benchmarks.paper`."""

import argparse
from pathlib import Path

from benchmarks.harness.cli import add_sweep_arguments, check_sweep_arguments
from benchmarks.paper.experiments import (
    DEFAULT_SETTINGS,
    EXAMPLES_CONFIG,
    EXPERIMENT_SETTINGS,
    EXPERIMENTS,
    ORIGINAL_REWARD_EXPERIMENTS,
    QUICK_SETTINGS,
    Settings,
    runs_of,
)
from benchmarks.paper.training import sweep

#: What ``all`` runs: the paper's three experiments of Section 5.2, then its example episodes.
PAPER_EXPERIMENTS = ("observability", "maddpg-budget", "rmaddpg-budget")


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.paper",
        description="Reproduce the experiments of Wang, Everett and How (2019), R-MADDPG, on arrival.",
    )
    parser.add_argument(
        "experiment",
        choices=[*EXPERIMENTS, "examples", "all", "report", "references"],
        help="an experiment; 'all' runs the paper's three and its examples; 'report' only redraws; "
        "'references' evaluates the scripted teams (2-4 agents) and the radial model's bounds",
    )
    parser.add_argument("--seeds", type=int, default=4, help="seeds 0..N-1 of every configuration")
    parser.add_argument(
        "--episodes", type=int, help=f"training episodes per run ({DEFAULT_SETTINGS.episodes})"
    )
    parser.add_argument("--batch-size", type=int, help=f"episodes per update ({DEFAULT_SETTINGS.batch_size})")
    parser.add_argument("--n-envs", type=int, help=f"envs stepped together ({DEFAULT_SETTINGS.n_envs})")
    parser.add_argument(
        "--updates-per-episode",
        type=float,
        help=f"gradient steps per collected episode ({DEFAULT_SETTINGS.updates_per_episode:g})",
    )
    parser.add_argument(
        "--reward",
        choices=["paper", "original"],
        help="the env's reward: the paper's equation (default) or the authors' code's; original-reward "
        "runs and their report go to OUT/paper/original-reward",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("benchmarks/results"), help="results go to OUT/paper"
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="a smoke run of minutes, written to OUT/paper-quick (allowed from a checkout with changes)",
    )
    add_sweep_arguments(parser)
    args = parser.parse_args(argv)
    check_sweep_arguments(parser, args)
    return args


def settings_of(args: argparse.Namespace) -> Settings:
    """The quick or the experiment's settings, with any setting given on the command line replaced; the
    experiments of :data:`ORIGINAL_REWARD_EXPERIMENTS` default to the authors' reward."""
    base = QUICK_SETTINGS if args.quick else EXPERIMENT_SETTINGS.get(args.experiment, DEFAULT_SETTINGS)
    if args.experiment in ORIGINAL_REWARD_EXPERIMENTS:
        base = Settings(**{**base.__dict__, "reward": "original"})
    given = {
        "episodes": args.episodes,
        "batch_size": args.batch_size,
        "n_envs": args.n_envs,
        "updates_per_episode": args.updates_per_episode,
        "reward": args.reward,
    }
    return Settings(**{**base.__dict__, **{key: value for key, value in given.items() if value is not None}})


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    settings = settings_of(args)
    root = args.out / ("paper-quick" if args.quick else "paper")
    if settings.reward != "paper":
        root = root / f"{settings.reward}-reward"
    root.mkdir(parents=True, exist_ok=True)
    if args.experiment == "references":
        from benchmarks.paper.tables import references_report

        print(f"wrote {references_report(root, settings, cells_per_step=1 if args.quick else 4)}")
        return
    experiments = {"all": PAPER_EXPERIMENTS, "examples": (), "report": ()}.get(
        args.experiment, (args.experiment,)
    )
    runs = runs_of(experiments, args.seeds)
    if args.experiment in ("examples", "all") and EXAMPLES_CONFIG.run(0) not in runs:
        runs.append(EXAMPLES_CONFIG.run(0))
    # A smoke run publishes nothing (OUT/paper-quick), so it may run from a checkout with changes; its
    # results still record the code as COMMIT-dirty with the diff's hash.
    sweep(runs, settings, root, args.jobs, args.ray, args.gpus_per_run, args.allow_dirty or args.quick)
    # Plotting pulls in matplotlib, which the training workers never need.
    from benchmarks.paper.plots import example_model, plot_examples, report_directory, write_report

    if args.experiment in ("examples", "all"):
        plot_examples(example_model(root, settings), root / "examples.png")
    # The radial model's bounds on a coarse grid in a smoke run (seconds), a finer one otherwise.
    out = report_directory(root, settings, QUICK_SETTINGS if args.quick else DEFAULT_SETTINGS)
    print(f"wrote {write_report(root, settings, 1 if args.quick else 4, experiments, out)}")


if __name__ == "__main__":
    main()
