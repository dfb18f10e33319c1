"""The command line every study on the harness shares: ``run`` trains the unfinished runs of a grid (tasks x
learners x seeds) and reports; ``report`` only reports, from the finished runs (packed or not)."""

import argparse
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from benchmarks.harness.runner import Run, sweep

#: Where every study writes, each under its own folder.
ROOT = Path("benchmarks/results")


@dataclass(frozen=True)
class Study:
    """A study as data: its name, its grid and the two functions the harness calls.

    :param train: ``(run, directory) -> result`` of one run (module-level, so that processes can pickle it)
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

    def runs(self, tasks: Sequence[str], learners: Sequence[str], seeds: int) -> list[Run]:
        """Seed by seed, so that a sweep cut short holds complete comparisons over its first seeds."""
        return [
            Run(self.name, task, learner, seed)
            for seed in range(seeds)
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
        parser.add_argument("--jobs", type=int, default=1, help="runs trained at once, in spawned processes")
        parser.add_argument("--out", type=Path, default=ROOT, help=f"results go to OUT/{self.name}")
        args = parser.parse_args(argv)
        for name in ("seeds", "jobs"):
            if getattr(args, name) < 1:
                parser.error(f"argument --{name}: {getattr(args, name)}; expected an integer >= 1")
        if args.command in self.commands:
            self.commands[args.command](args)
            return
        if args.command == "run":
            sweep(self.runs(args.tasks, args.learners, args.seeds), self.train, args.out, args.jobs)
        self.report(args.out / self.name)
