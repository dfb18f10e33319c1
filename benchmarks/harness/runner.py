"""Resumable sweeps: the one loop that trains a study's unfinished runs, in this process, in spawned
processes or as Ray tasks, printing each as it finishes with the sweep's ETA.

What "finished" means is the caller's: a study's run (:class:`Run`) is finished once its ``result.json``
exists (:func:`sweep`); a run that is killed leaves none and is trained again from the start by the next
invocation, so the studies keep runs to minutes. The paper reproduction's hour-long runs checkpoint within
a run instead (:mod:`benchmarks.paper.training`) and hand this loop their own test of finished.
"""

import json
import subprocess
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from datetime import timedelta
from functools import partial
from multiprocessing import get_context
from pathlib import Path
from typing import Any, TypeVar

from benchmarks.harness.archive import finished_run
from sb3_rmaddpg.common.utils import write_atomically

R = TypeVar("R")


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


class Progress:
    """Prints each finished run with the sweep's progress: runs done, running, and the ETA at the pace
    of this invocation (runs finished per second since it started, so parallel runs count)."""

    def __init__(self, total: int, slots: int) -> None:
        self.total, self.slots, self.done = total, slots, 0
        self.start = time.perf_counter()

    def report(self, line: str) -> None:
        self.done += 1
        left = self.total - self.done
        eta = (time.perf_counter() - self.start) / self.done * left
        print(
            f"done {line}; {self.done}/{self.total} done, {min(left, self.slots)} running, "
            f"ETA {timedelta(seconds=round(eta))}",
            flush=True,
        )


def train_all(
    runs: Sequence[R],
    finished: Callable[[R], bool],
    train: Callable[[R], dict[str, Any]],
    describe: Callable[[R, dict[str, Any]], str],
    jobs: int | None = None,
    ray_address: str | None = None,
    gpus_per_run: float = 0.0,
) -> None:
    """Train every run of ``runs`` that is not ``finished``: in this process, ``jobs`` at a time in
    spawned processes, or as Ray tasks (``ray_address`` set: ``""`` starts Ray in this process with
    ``jobs`` CPUs, else the address of a running cluster's head). ``jobs=1`` (or ``None`` without Ray)
    trains in this process, which saves a worker's start-up (importing torch) per sweep.

    A Ray task takes one CPU and ``gpus_per_run`` GPUs. Its run reads and writes where a local run does,
    so on a cluster of several machines the results (and the repository) must be at the same path on every
    node, e.g. on a shared file system.

    :param train: ``run -> result``, picklable for processes and Ray (a module-level function, or a
        ``functools.partial`` of one)
    :param describe: ``(run, result) -> line`` printed for each run as it finishes, before the progress
    """
    todo = [run for run in runs if not finished(run)]
    print(f"{len(runs) - len(todo)} of {len(runs)} runs already finished; training {len(todo)}", flush=True)
    if ray_address is not None:
        train_on_ray(todo, train, describe, ray_address, jobs, gpus_per_run)
        return
    jobs = jobs or 1
    progress = Progress(len(todo), jobs)
    if jobs == 1:
        for run in todo:
            progress.report(describe(run, train(run)))
        return
    with ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn")) as pool:
        futures = {pool.submit(train, run): run for run in todo}
        for future in as_completed(futures):
            progress.report(describe(futures[future], future.result()))


def _call(train: Callable[[R], dict[str, Any]], run: R) -> dict[str, Any]:
    """A Ray task must be a function, not a ``functools.partial``: this one takes ``train`` as data."""
    return train(run)


def train_on_ray(
    todo: Sequence[R],
    train: Callable[[R], dict[str, Any]],
    describe: Callable[[R, dict[str, Any]], str],
    address: str,
    jobs: int | None,
    gpus: float,
) -> None:
    """Train ``todo`` as Ray tasks, all submitted at once (the cluster queues them), reported as each
    finishes; the first failure stops the sweep (Ray cancels the others when the driver leaves)."""
    from sb3_rmaddpg.cluster import cluster_slots, connect

    if not todo:
        return
    with connect(address, num_cpus=jobs) as ray:
        task = ray.remote(num_cpus=1, num_gpus=gpus)(_call)
        slots = cluster_slots(ray, gpus)
        nodes = sum(node["Alive"] for node in ray.nodes())
        print(f"Ray: {slots} run(s) at once on {nodes} node(s)", flush=True)
        pending = {task.remote(train, run): run for run in todo}
        progress = Progress(len(todo), slots)
        while pending:
            (ready,), _ = ray.wait(list(pending), num_returns=1)
            run = pending.pop(ready)
            progress.report(describe(run, ray.get(ready)))


def _train_one(train: Callable[[Run, Path], dict[str, Any]], root: Path, run: Run) -> dict[str, Any]:
    start = time.perf_counter()
    result = {"run": asdict(run), "code": code_version(), **train(run, run.directory(root))}
    result["wall_clock_s"] = time.perf_counter() - start
    write_json(run.directory(root) / "result.json", result)
    return result


def _describe(run: Run, result: dict[str, Any]) -> str:
    return (
        f"{run.task} {run.learner} seed {run.seed}: greedy return {result['greedy_return']:.1f} "
        f"({result['wall_clock_s']:.0f} s)"
    )


def sweep(
    runs: Sequence[Run],
    train: Callable[[Run, Path], dict[str, Any]],
    root: Path,
    jobs: int | None = 1,
    ray_address: str | None = None,
    gpus_per_run: float = 0.0,
) -> None:
    """Train every run of a study that has no result yet (:func:`train_all`).

    :param train: ``(run, directory) -> result`` (a module-level function, so that processes can pickle
        it); the harness adds the run, the code's commit and its wall clock and writes ``result.json``
    """
    train_all(
        runs,
        lambda run: read_result(run, root) is not None,
        partial(_train_one, train, root.resolve()),
        _describe,
        jobs,
        ray_address,
        gpus_per_run,
    )
