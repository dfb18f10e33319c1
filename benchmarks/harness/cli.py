"""The command line every study on the harness shares: ``run`` trains the unfinished runs of a grid (tasks x
learners x seeds) and reports; ``report`` only reports, from the finished runs (packed or not)."""

import argparse
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.harness.runner import RESULTS, Run, sweep
from sb3_rmaddpg.cluster import address

#: Where every study writes, each under its own folder.
ROOT = Path(RESULTS)


def add_sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """``--jobs``, ``--ray [ADDRESS]`` and ``--gpus-per-run``: where a sweep trains its runs
    (:func:`~benchmarks.harness.runner.train_all`), checked by :func:`check_sweep_arguments`; and
    ``--allow-dirty``, the explicit opt-in to train from uncommitted code
    (:func:`~benchmarks.harness.runner.provenance`)."""
    parser.add_argument(
        "--jobs",
        type=int,
        help="runs trained at once, in parallel processes (default 1); with --ray and no address, the "
        "CPUs of the Ray started here (default: all)",
    )
    parser.add_argument(
        "--ray",
        type=address,
        nargs="?",
        const="",
        metavar="ADDRESS",
        help="train every run as a Ray task of one CPU: on a Ray started in this process, or on the "
        "cluster whose head is at ADDRESS (HOST:PORT, or 'auto'); needs the 'cluster' extra",
    )
    parser.add_argument(
        "--gpus-per-run", type=float, default=0.0, help="with --ray: GPUs per run (0.5: two runs share one)"
    )
    parser.add_argument(
        "--allow-dirty",
        action="store_true",
        help="train even though the checkout has uncommitted changes (refused by default, as a result could "
        "not name its code); each result then records its code as COMMIT-dirty with the SHA-256 of the diff",
    )


def check_sweep_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """Stop with a usage error naming the argument when the options of :func:`add_sweep_arguments` do not
    go together."""
    if args.jobs is not None and args.jobs < 1:
        parser.error(f"argument --jobs: {args.jobs} is not a count of runs; expected an integer >= 1")
    if args.ray and args.jobs is not None:
        parser.error(
            f"argument --jobs: with --ray {args.ray} the cluster's CPUs set how many runs train at once"
        )
    if args.gpus_per_run < 0 or (args.gpus_per_run > 0 and args.ray is None):
        parser.error(
            f"argument --gpus-per-run: {args.gpus_per_run:g}; expected a number >= 0, and --ray with it"
        )


@dataclass(frozen=True)
class Study:
    """A study as data: its name, its grid and the two functions the harness calls.

    :param train: ``(run, directory) -> result`` of one run (module-level, so that processes can pickle it),
        holding ``steps_requested`` and ``steps`` (the model's ``num_timesteps``)
    :param report: writes the study's tables and figures from the finished runs under ``root / name``
    :param default_tasks: the tasks a plain ``run`` trains (default: all)
    :param seeds: the seeds a plain ``run`` trains
    :param default_learners: the learners a plain ``run`` trains (default: all)
    :param commands: the study's own commands beside ``run`` and ``report``, ``name -> f(parsed arguments)``
    """

    name: str
    description: str
    tasks: Sequence[str]
    learners: Sequence[str]
    train: Callable[[Run, Path], dict[str, Any]]
    report: Callable[[Path], None]
    default_tasks: Sequence[str] = ()
    seeds: int = 4
    default_learners: Sequence[str] = ()
    commands: Mapping[str, Callable[[argparse.Namespace], None]] = field(default_factory=dict)

    def runs(self, tasks: Sequence[str], learners: Sequence[str], seeds: int, first: int = 0) -> list[Run]:
        """Seed by seed from ``first`` to ``seeds - 1``, so that a sweep cut short holds complete comparisons
        over its first seeds."""
        return [
            Run(self.name, task, learner, seed)
            for seed in range(first, seeds)
            for task in tasks
            for learner in learners
        ]

    def main(self, argv: list[str] | None = None) -> None:
        parser = argparse.ArgumentParser(
            prog=f"python -m benchmarks.studies.{self.name}", description=self.description
        )
        parser.add_argument(
            "command",
            choices=["run", "report", *self.commands],
            help="run: train what is missing, then report",
        )
        parser.add_argument(
            "--tasks", nargs="+", choices=list(self.tasks), default=list(self.default_tasks or self.tasks)
        )
        parser.add_argument(
            "--learners",
            nargs="+",
            choices=list(self.learners),
            default=list(self.default_learners or self.learners),
        )
        parser.add_argument(
            "--seeds", type=int, default=self.seeds, help="seeds 0..N-1 of every task and learner"
        )
        parser.add_argument(
            "--first-seed",
            type=int,
            default=0,
            help="train seeds K..N-1 only: a second lane trains the later seeds beside a first one",
        )
        add_sweep_arguments(parser)
        parser.add_argument("--out", type=Path, default=ROOT, help=f"results go to OUT/{self.name}")
        args = parser.parse_args(argv)
        if args.seeds < 1:
            parser.error(f"argument --seeds: {args.seeds}; expected an integer >= 1")
        if not 0 <= args.first_seed < args.seeds:
            parser.error(
                f"argument --first-seed: {args.first_seed}; expected 0 <= K < --seeds ({args.seeds})"
            )
        check_sweep_arguments(parser, args)
        if args.command in self.commands:
            self.commands[args.command](args)
            return
        if args.command == "run":
            runs = self.runs(args.tasks, args.learners, args.seeds, args.first_seed)
            sweep(runs, self.train, args.out, args.jobs, args.ray, args.gpus_per_run, args.allow_dirty)
        self.report(args.out / self.name)
