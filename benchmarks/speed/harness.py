"""The speed suite's harness: what every ``python -m benchmarks.speed COMMAND`` shares.

A command is a module of settings (:data:`SETTINGS`, the ``--quick`` overrides :data:`QUICK`) and a
``measure(run)`` generator that yields the report's entries one by one; the harness parses the command line,
records the machine, stamps every entry with its date and load average, writes the JSON after each entry (a
crash keeps what was measured) and the command's PNG at the end. The timing is here too: :func:`rounds` runs
configurations in rotating rounds and :func:`ratio` compares two of them round by round, since on a shared
machine the load drifts by tens of percent between rounds but hits the runs of one round alike.

Peers are commits given on the command line (``--peer REF``): :func:`peer_trees` exports each with ``git
archive`` and :func:`call_in_tree` runs a workload in a subprocess that imports sb3_rmaddpg from that tree.
"""

import argparse
import ast
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from types import ModuleType
from typing import Any

from sb3_rmaddpg.common.utils import write_atomically

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "benchmarks" / "results" / "speed"
#: Where ``--quick`` runs write unless told otherwise (git-ignored: smoke runs are not results).
QUICK_RESULTS = RESULTS / "quick"
PACKAGES = ("numpy", "torch", "gymnasium", "pettingzoo", "stable_baselines3", "sb3_rmaddpg", "mpe2")

Record = dict[str, Any]
Runs = dict[str, list[Record]]


def package_version(name: str) -> str | None:
    try:
        return version(name)
    except PackageNotFoundError:
        return None


def load_average() -> float:
    return os.getloadavg()[0]


def now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def machine_info() -> dict[str, Any]:
    """What the figures depend on, since they are only comparable on the same machine and load."""
    return {
        "date": now(),
        "cpu_count": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)),
        "load_average_1min": load_average(),
        "processor": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        **{f"{name}_version": package_version(name) for name in PACKAGES},
    }


# -- timing ---------------------------------------------------------------------------------------------


def timed(fn: Callable[[], Any]) -> dict[str, float]:
    """Wall and process CPU seconds of one call of ``fn`` (CPU time is the steadier under load on one
    thread; wall time is what counts with more threads or on a GPU)."""
    start_cpu, start_wall = time.process_time(), time.perf_counter()
    fn()
    return {"wall_s": time.perf_counter() - start_wall, "cpu_s": time.process_time() - start_cpu}


class Stopwatch:
    """Wall time spent inside wrapped callables, to split a run into its parts without a profiler."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)

    def wrap(self, name: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        def timed_call(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - start

        return timed_call

    def split(self, elapsed: float, parts: Sequence[str]) -> dict[str, float]:
        """The seconds of each of ``parts`` since the last split, ``other_s`` for the rest of ``elapsed``."""
        result = {f"{part}_s": self.seconds[part] for part in parts}
        self.seconds.clear()
        return result | {"other_s": elapsed - sum(result.values())}


def rounds(configs: Mapping[str, Callable[[], Mapping[str, Any]]], n_rounds: int) -> Runs:
    """Every configuration once per round for ``n_rounds`` rounds, the order rotating from round to round;
    per configuration its records in round order, each with the one-minute load average after it.

    :raises ValueError: if ``n_rounds`` is below 1 or there is no configuration
    """
    if n_rounds < 1:
        raise ValueError(f"rounds must be at least 1, got {n_rounds}")
    if not configs:
        raise ValueError("rounds needs at least one configuration")
    names = list(configs)
    runs: Runs = {name: [] for name in names}
    for i in range(n_rounds):
        k = i % len(names)
        for name in names[k:] + names[:k]:
            runs[name].append({**configs[name](), "load_average_1min": load_average()})
            shown = {key: round(v, 4) for key, v in runs[name][-1].items() if isinstance(v, float)}
            print(f"round {i} {name}: {shown}", flush=True)
    return runs


def median_of(records: Sequence[Record], key: str) -> float:
    return statistics.median(record[key] for record in records)


def ratio(runs: Runs, numerator: str, denominator: str, key: str) -> float:
    """The median over rounds of ``numerator``'s ``key`` over ``denominator``'s in the same round: for times
    the speed-up of ``denominator``, for rates that of ``numerator``.

    :raises ValueError: if the two ran a different number of rounds
    """
    top, bottom = runs[numerator], runs[denominator]
    if len(top) != len(bottom):
        raise ValueError(f"{numerator} ran {len(top)} rounds and {denominator} {len(bottom)}: not paired")
    return statistics.median(t[key] / b[key] for t, b in zip(top, bottom))


# -- peers: other commits of the repository -------------------------------------------------------------


@contextmanager
def peer_trees(refs: Sequence[str], repo: Path = ROOT) -> Iterator[dict[str, tuple[Path, str]]]:
    """Each of ``refs`` (commits, branches, tags of ``repo``) written out by ``git archive`` to a temporary
    folder for the block's duration: ref -> (folder, full commit hash)."""
    with tempfile.TemporaryDirectory(prefix="speed-peers-") as tmp:
        trees = {}
        for k, ref in enumerate(refs):
            full = subprocess.run(
                ["git", "-C", str(repo), "rev-parse", "--verify", f"{ref}^{{commit}}"],
                capture_output=True,
                text=True,
            )
            if full.returncode != 0:
                raise ValueError(f"--peer {ref!r} is not a commit of {repo}: {full.stderr.strip()}")
            commit = full.stdout.strip()
            archive = subprocess.run(
                ["git", "-C", str(repo), "archive", commit], check=True, capture_output=True
            )
            tree = Path(tmp) / str(k)
            tree.mkdir()
            subprocess.run(["tar", "-x", "-C", str(tree)], input=archive.stdout, check=True)
            trees[ref] = (tree, commit)
        yield trees


def call_in_tree(tree: Path, module_file: Path, call: str, threads: int) -> dict[str, Any]:
    """``call`` (e.g. ``"worker([64], 3, 1)"``) of the module at ``module_file``, in a subprocess that imports
    sb3_rmaddpg from ``tree`` (its working directory and ``PYTHONPATH``) with ``threads`` OpenMP threads; the
    module is loaded by path, so nothing of this tree shadows ``tree``. Its JSON result.

    :raises RuntimeError: if the subprocess imported sb3_rmaddpg from anywhere else
    """
    code = (
        "import importlib.util, json, sb3_rmaddpg; "
        f"spec = importlib.util.spec_from_file_location({module_file.stem!r}, {str(module_file)!r}); "
        "module = importlib.util.module_from_spec(spec); spec.loader.exec_module(module); "
        f"print(json.dumps({{'sb3_rmaddpg': sb3_rmaddpg.__file__, **module.{call}}}))"
    )
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": str(threads)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"{call} in {tree} failed:\n{out.stderr[-3000:]}")
    result = json.loads(out.stdout.strip().splitlines()[-1])
    if not result.pop("sb3_rmaddpg").startswith(str(tree)):
        raise RuntimeError(f"the worker for {tree} imported sb3_rmaddpg from elsewhere")
    return result


# -- figures --------------------------------------------------------------------------------------------


@dataclass
class Panel:
    """Grouped bars: for each name of ``series`` one bar per group, with ``labels`` over the bars (per series,
    one per group), ``notes`` under each group and ``corner`` text at the top right."""

    title: str
    ylabel: str
    groups: list[str]
    series: dict[str, list[float]]
    labels: dict[str, list[str]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    corner: str = ""


def bar_panels(panels: Sequence[Panel], path: Path, title: str) -> None:
    """The panels side by side under ``title``, written as a PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    # a panel widens with its groups, so that each group's notes fit under it
    widths = [max(5.5, 2.8 * len(panel.groups)) for panel in panels]
    fig, axes = plt.subplots(
        1, len(panels), figsize=(sum(widths), 4.8), squeeze=False, gridspec_kw={"width_ratios": widths}
    )
    for ax, panel in zip(axes[0], panels):
        width = 0.8 / len(panel.series)
        for j, (name, values) in enumerate(panel.series.items()):
            xs = [x + (j - (len(panel.series) - 1) / 2) * width for x in range(len(values))]
            ax.bar(xs, values, width, label=name, color=f"C{j}")
            for x, value, text in zip(xs, values, panel.labels.get(name, [])):
                ax.text(x, value, text, ha="center", va="bottom", fontsize=7)
        ax.set_xticks(range(len(panel.groups)), panel.groups, fontsize=8)
        for x, note in enumerate(panel.notes):
            ax.text(x, -0.14, note, transform=ax.get_xaxis_transform(), ha="center", va="top", fontsize=7)
        if panel.corner:
            ax.text(0.99, 0.98, panel.corner, transform=ax.transAxes, ha="right", va="top", fontsize=7)
        ax.set_title(panel.title, fontsize=9)
        ax.set_ylabel(panel.ylabel)
        ax.legend(fontsize=7, loc="upper left")
        ax.margins(y=0.2)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def machine_title(report: dict[str, Any]) -> str:
    """The figure's line on when and under what load it was measured."""
    machine = report["machine"]
    return (
        f"{machine['date'][:16]} UTC, {machine['usable_cpus']} CPUs, one-minute load "
        f"{machine['load_average_1min']:.1f}-{machine.get('load_average_1min_end', float('nan')):.1f}"
    )


# -- the command line -----------------------------------------------------------------------------------


@dataclass
class Run:
    """What a command's ``measure`` gets: its settings, the peers named on the command line and where
    the report goes (a command that writes more files puts them beside it)."""

    settings: dict[str, Any]
    peers: list[str]
    output: Path


def parse_setting(text: str, settings: Mapping[str, Any]) -> tuple[str, Any]:
    """``KEY=VALUE`` of ``--set``: VALUE as a Python literal (else a string).

    :raises ValueError: if there is no ``=`` or KEY is not one of ``settings``
    """
    key, sep, value = text.partition("=")
    if not sep:
        raise ValueError(f"--set {text!r}: expected KEY=VALUE")
    if key not in settings:
        raise ValueError(f"--set {key}: not a setting of this command (settings: {', '.join(settings)})")
    try:
        return key, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return key, value


def write_report(path: Path, report: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomically(path, (json.dumps(report, indent=2) + "\n").encode())


def main(name: str, command: ModuleType, argv: Sequence[str]) -> dict[str, Any]:
    """Run ``command`` (a module of this package) as ``python -m benchmarks.speed NAME ARGV...``; the report
    written (``--output``, default ``benchmarks/results/speed/NAME.json``; a PNG beside it if the command
    draws one). A command with ``PARTS`` keeps the entries of the parts not run from the previous report."""
    settings: dict[str, Any] = dict(command.SETTINGS)
    parser = argparse.ArgumentParser(
        prog=f"python -m benchmarks.speed {name}",
        description=f"{command.__doc__}\nsettings (--set KEY=VALUE): {json.dumps(settings)}\n"
        f"--quick: {json.dumps(command.QUICK)}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--quick", action="store_true", help="smoke run: the smallest sizes")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="change a setting")
    if getattr(command, "PEERS", False):
        parser.add_argument("--peer", action="append", default=[], metavar="REF", help="a commit to compare")
    parser.add_argument(
        "--output", type=Path, help=f"JSON path (default {RESULTS.relative_to(ROOT)}/{name}.json)"
    )
    args = parser.parse_args(argv)
    if args.quick:
        settings |= command.QUICK
    try:
        settings |= dict(parse_setting(text, settings) for text in args.set)
    except ValueError as error:
        parser.error(str(error))
    output = args.output or (QUICK_RESULTS if args.quick else RESULTS) / f"{name}.json"
    parts = getattr(command, "PARTS", None)
    previous = json.loads(output.read_text()) if parts and output.exists() else {}
    report: dict[str, Any] = {key: value for key, value in previous.items() if key in (parts or ())}
    stamps = {key: value for key, value in previous.get("measured", {}).items() if key in report}
    report |= {"command": name, "machine": machine_info(), "settings": settings, "measured": stamps}
    run = Run(settings, getattr(args, "peer", []), output)
    entries = command.measure(run)
    while True:
        start = {"date": now(), "load": load_average(), "clock": time.perf_counter()}
        try:
            key, value = next(entries)
        except StopIteration:
            break
        report[key] = value
        report["measured"][key] = {
            "date": start["date"],
            "seconds": time.perf_counter() - start["clock"],
            "load_average_1min": [start["load"], load_average()],
        }
        report["machine"]["load_average_1min_end"] = load_average()
        write_report(output, report)
    write_report(output, report)
    if hasattr(command, "plot"):
        command.plot(report, output.with_suffix(".png"))
        print(f"wrote {output} and {output.with_suffix('.png')}")
    else:
        print(f"wrote {output}")
    return report
