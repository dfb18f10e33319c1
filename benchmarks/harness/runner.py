"""Resumable sweeps: each run is a directory, finished once its ``result.json`` exists.

A run that is killed leaves no ``result.json`` and is trained again from the start by the next invocation;
the studies on this harness keep runs to minutes (a run is the unit that resumes), the paper reproduction's
hour-long runs checkpoint within a run (:mod:`benchmarks.paper.training`).
"""

import json
import subprocess
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from datetime import timedelta
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from benchmarks.harness.archive import finished_run
from sb3_rmaddpg.common.utils import write_atomically


@dataclass(frozen=True)
class Run:
    """One training run of a study: a task, a learner and a seed."""

    study: str
    task: str
    learner: str
    seed: int

    def directory(self, root: Path) -> Path:
        return root / self.study / "raw" / self.task / self.learner / f"seed{self.seed}"


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write to a temporary file and rename it, so that a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, (json.dumps(data, indent=2) + "\n").encode())


def read_result(run: Run, root: Path) -> dict[str, Any] | None:
    """The run's result if it finished, from its directory or packed (:mod:`benchmarks.harness.archive`)."""
    study = root / run.study
    finished = finished_run(study, run.directory(root).relative_to(study))
    return None if finished is None else json.loads((finished / "result.json").read_text())


def code_version() -> str | None:
    """The checkout's commit (``-dirty`` with uncommitted changes), so that a result names the code behind
    it; ``None`` outside a git checkout."""
    try:
        described = subprocess.run(
            ["git", "describe", "--always", "--dirty"], capture_output=True, text=True, check=True
        )
    except (OSError, subprocess.CalledProcessError):
        return None
    return described.stdout.strip()


def _train_one(train: Callable[[Run, Path], dict[str, Any]], run: Run, root: Path) -> dict[str, Any]:
    start = time.perf_counter()
    result = {"run": asdict(run), "code": code_version(), **train(run, run.directory(root))}
    result["wall_clock_s"] = time.perf_counter() - start
    write_json(run.directory(root) / "result.json", result)
    return result


def sweep(
    runs: Sequence[Run], train: Callable[[Run, Path], dict[str, Any]], root: Path, jobs: int = 1
) -> None:
    """Train every unfinished run, ``jobs`` at a time (in spawned processes when more than one), printing
    each as it finishes with the sweep's ETA.

    :param train: ``(run, directory) -> result`` (a module-level function, so that processes can pickle
        it); the harness adds the run and its wall clock and writes ``result.json``
    """
    todo = [run for run in runs if read_result(run, root) is None]
    print(f"{len(runs) - len(todo)} of {len(runs)} runs already finished; training {len(todo)}", flush=True)
    start, done = time.perf_counter(), 0

    def report(run: Run, result: dict[str, Any]) -> None:
        nonlocal done
        done += 1
        eta = (time.perf_counter() - start) / done * (len(todo) - done)
        print(
            f"done {run.task} {run.learner} seed {run.seed}: greedy return {result['greedy_return']:.1f} "
            f"({result['wall_clock_s']:.0f} s); {done}/{len(todo)}, ETA {timedelta(seconds=round(eta))}",
            flush=True,
        )

    if jobs == 1:
        for run in todo:
            report(run, _train_one(train, run, root))
        return
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(_train_one, train, run, root): run for run in todo}
        for future in as_completed(futures):
            report(futures[future], future.result())
