"""Every headline number, generated from or checked against the committed results.

``python -m benchmarks.headline --check`` exits non-zero naming each number in the documents (README.md's
result tables and prose, ``benchmarks/results/README.md``, ``docs/results/*.md``, the paper's
``FINDINGS.md``) that differs from what the committed results give (a study's ``summary.json`` or
``results.md``, its raw runs in ``raw.zip`` with their training logs, read through
:mod:`benchmarks.harness.archive`, the paper's cached reference teams and bounds): file, line, the number
printed, the number the data gives. ``python -m benchmarks.headline`` regenerates the generated blocks in
place, then checks the rest the same way. ``--root`` points both at another copy of the
repository. ``tests/test_headline.py`` runs the check on the repository, which is how CI runs it.

As rl-baselines3-zoo's ``benchmark.md`` (written by a script from the logs), tables are generated: each is a
block between ``<!-- headline:NAME -->`` and ``<!-- /headline -->``, written by one function of
:data:`BLOCKS` from the data. Numbers in prose cannot be regenerated, because the sentence around a number
is itself a claim about it ("on 3 seeds of 4" must be reworded, not renumbered, when a seed changes), so
they are checked instead: each entry of :data:`CLAIMS` is a file, the exact text that holds the numbers,
each number written as the format field that prints it (``"{:+.1f} ± {:.1f} over MADDPG"``), and a
function computing those numbers from the data. The check finds the text (numbers as wildcards, line
breaks as spaces), prints the data's numbers with the fields and compares them with the printed ones; a
registered text found nowhere is reported too, so that a claim cannot drop out of the check by being
reworded. Rows of ``benchmarks/results/README.md`` are sentences, so they are claims rather than a block.

Learners' uncertainties are standard errors over seeds; paired errors over episodes are kept for fixed
policies (scripted teams) and labelled as such. The check reads only JSON, ``.npz``, CSV logs and Markdown
(no torch), so that it takes seconds.

Not covered yet (still hand-checked): settings, dates and timings written as plain text (only the numbers
written as fields are checked); in ``benchmarks/results/README.md`` the speed rows (GRU and compiled
update); in ``FINDINGS.md`` what no committed file holds: the audit's and the paper's own numbers, the
radial model at one cell per step (tests/test_bounds.py checks it within 1%), its covariance, Monte Carlo
checks and values before the correction of 2026-12-21, what is read off the figures or estimated from the
logs' noise, the pilot's timings, and in Part 2 the sweep's wall clock and the 2-seed original-reward runs
(result format 1, since replaced by the ``authors-bug`` runs).
"""

import argparse
import csv
import io
import json
import re
import string
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.harness.archive import finished_runs

ROOT = Path(__file__).resolve().parents[1]
#: A number as the documents print it: sign, thousands separators, decimals, percent.
NUMBER = r"[+-]?\d+(?:,\d{3})*(?:\.\d+)?%?"
BEGIN, END = "<!-- headline:{} -->", "<!-- /headline -->"

README = "README.md"
RESULTS = "benchmarks/results/README.md"
MPE_PAGE = "docs/results/mpe.md"
#: The mpe study's teams that play no rule of the task: "both reference teams" of its page.
MPE_UNSCRIPTED = ["random team", "action-0 team"]
SPREAD_PAGE = "docs/results/comm_spread.md"
FINDINGS = "benchmarks/results/paper/FINDINGS.md"
LEVERS_REPORT = "comm_levers/results.md"

Numbers = tuple[float, ...]
#: The paper reproduction's settings tags (authors' reward): the decisive run, and the 1,600-episode runs of
#: ``authors-bug`` and ``n-agents``.
DECISIVE = "ep6400-bs64-n16-upe1-ls64-original"
AUTHORS_BUG = "ep1600-bs16-n16-upe0.5-ls64-original"
#: The paper-reward reproduction's settings tag (Part 2 of ``FINDINGS.md``).
PAPER_REWARD = "ep1600-bs16-n16-upe0.5-ls64"
#: Where the paper reproduction's results of each reward are, under ``benchmarks/results``.
PAPER_ROOTS = {"paper": "paper", "original": "paper/original-reward"}


def mean_se(values: Any) -> tuple[float, float]:
    """Mean and standard error over the values (seeds), as the reports compute them (ddof 1)."""
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(values.std(ddof=1) / np.sqrt(len(values)))


def mean_std(values: Any) -> tuple[float, float]:
    """Mean and standard deviation over the values (seeds), as the reports' *mean ± std* (ddof 1)."""
    values = np.asarray(values, dtype=float)
    return float(values.mean()), float(values.std(ddof=1))


def versus(ours: Any, theirs: Any) -> tuple[float, float]:
    """Difference of two learners' seed means ± its standard error (independent seeds)."""
    (a, ea), (b, eb) = mean_se(ours), mean_se(theirs)
    return a - b, float(np.hypot(ea, eb))


def _percent(numbers: Numbers, percent: bool) -> Numbers:
    """A report cell's numbers, a percentage as the fraction its ``{:.0%}`` field prints."""
    return tuple(n / 100 for n in numbers) if percent else numbers


def _field(learner: str, r: "Results", task: str = "simple_speaker_listener") -> tuple[Any, ...]:
    """The field study's row of ``learner`` on ``task``: mean, s.e., per-seed returns, shares, steps and
    training seconds to the midpoint (benchmarks/results/field/summary.json)."""
    entry = r.json("field/summary.json")[task]["learners"][learner]
    keys = ("mean", "se", "per_seed", "share", "steps_to_midpoint", "train_s_to_midpoint")
    return tuple(entry[key] for key in keys)


#: The like-for-like spread comparison's (side, settings) pairs.
LIKE_FOR_LIKE = [(side, name) for side in ("ours", "agilerl") for name in ("own", "shared")]


def _like_for_like(r: "Results", settings: str) -> Numbers:
    """The spread comparison at ``settings``, greedy: ours and AgileRL's mean ± s.e. over seeds, and ours -
    AgileRL ± the s.e. of the difference of independent seeds."""
    ours, theirs = (r.like_for_like(side, settings, "greedy") for side in ("ours", "agilerl"))
    return (*mean_se(ours), *mean_se(theirs), *versus(ours, theirs))


def _spread_comparison(r: "Results") -> dict[str, Any]:
    """The like-for-like spread comparison as ``python -m benchmarks.speed spread`` reports it."""
    return r.json("speed/spread.json")["comparison"]


def _collapsed(r: "Results", side: str, settings: str) -> dict[str, list[int]]:
    """Reference team -> the seeds of ``side`` at ``settings`` whose greedy policy scores exactly that team's
    return on every fixed episode (the spread report's ``at_reference``)."""
    return _spread_comparison(r)["sides"][f"{side}/{settings}"]["at_reference"]


def _never_moving(r: "Results") -> Numbers:
    """How many of AgileRL's spread comparison runs (both settings) score the action-0 team's return on every
    episode, of how many."""
    names = ("own", "shared")
    still = sum(len(_collapsed(r, "agilerl", name).get("action-0 team", [])) for name in names)
    return still, sum(len(r.like_for_like("agilerl", name, "greedy")) for name in names)


def _unbeaten_nearest(r: "Results") -> Numbers:
    """The nearest-landmark team's mean ± s.e. on the spread comparison's episodes, where no run of either
    side is above it by two s.e."""
    mean, se = _spread_reference(r, "nearest landmark")
    best = max(max(r.like_for_like(side, name, "greedy")) for side, name in LIKE_FOR_LIKE)
    return only_if(mean, best - mean < 2 * se, "no run above the nearest-landmark team by two s.e."), se


def _sampled_gap(r: "Results") -> float:
    """The largest difference between a side's greedy and sampled mean over seeds in the spread comparison."""
    return max(
        abs(r.like_for_like(side, name, "greedy").mean() - r.like_for_like(side, name, "sampled").mean())
        for side, name in LIKE_FOR_LIKE
    )


def _spread_reference(r: "Results", team: str) -> Numbers:
    """A reference team's mean ± s.e. over the spread comparison's episodes."""
    entry = _spread_comparison(r)["references"][team]
    return entry["mean"], entry["se"]


def _field_team(r: "Results", task: str, team: str) -> float:
    """A scripted team's mean return on ``task`` in the field report's summary."""
    return r.json("field/summary.json")[task]["references"][team]


def _spread_and_reference(r: "Results", *keys: str) -> Numbers:
    """The field study's spread and reference numbers by name, in the order of ``keys`` (a name of several
    numbers gives them all): R-MADDPG's ``spread``, and on reference the team-reward learner's ``team`` and
    its 3-step twin's ``nstep`` (mean, s.e., each seed), with their ``*_shares`` (least, most), ``*_passing``
    (:func:`_passing`) and the channel's ``*_mi`` and ``*_at`` (least and most over seeds); ``nstep_gain``
    (the 3-step learner's mean less the team learner's, and its s.e.); ``own`` (reference on each agent's
    own reward, seed 0) and its channel's ``own_mi`` and ``own_at``; the scripted teams' returns."""
    spread, reference = (_field("rmaddpg", r, task) for task in ("simple_spread", "simple_reference"))
    talk, ignore = "say the other's goal", "ignore the channel"
    channel = r.json("field/channel.json")  # `field channel`'s measures per learner's seed or scripted team
    named: dict[str, Numbers] = {
        "spread": (*spread[:2], *spread[2]),
        "spread_shares": (min(spread[3]), max(spread[3])),
        "nearest": (_field_team(r, "simple_spread", "nearest landmark"),),
        "distinct": (_field_team(r, "simple_spread", "distinct landmarks"),),
        "own": (reference[0],),
        "ignore": (_field_team(r, "simple_reference", ignore),),
        "talk": (_field_team(r, "simple_reference", talk),),
        "own_mi": (channel["rmaddpg"]["seed0"]["mi_goal_word"],),
        "talk_mi": (channel[talk]["scripted"]["mi_goal_word"],),
        "own_at": (channel["rmaddpg"]["seed0"]["at_goal"],),
        "ignore_at": (channel[ignore]["scripted"]["at_goal"],),
    }
    rows = {}
    for name, learner in (("team", "rmaddpg-team"), ("nstep", "rmaddpg-team-nstep3")):
        rows[name] = row = _field(learner, r, "simple_reference")
        seeds = channel[learner].values()
        named |= {
            name: (*row[:2], *row[2]),
            f"{name}_shares": (min(row[3]), max(row[3])),
            f"{name}_passing": _passing(r, learner),
            **{
                f"{name}_{short}": (min(s[key] for s in seeds), max(s[key] for s in seeds))
                for short, key in (("mi", "mi_goal_word"), ("at", "at_goal"))
            },
        }
    named["nstep_gain"] = versus(rows["nstep"][2], rows["team"][2])
    return tuple(number for key in keys for number in named[key])


def _passing(r: "Results", learner: str) -> tuple[int, int]:
    """The fewest and most steps at which ``learner``'s reference curves first reach the team that ignores
    the channel (a seed whose curve never does is an error: the claims say every seed passes)."""
    level = _field_team(r, "simple_reference", "ignore the channel")
    first = [
        next(int(p["steps"]) for p in run["curve"] if p["greedy_return"] >= level)
        for run in r.runs("field", f"raw/simple_reference/{learner}/seed*")
    ]
    return min(first), max(first)


def _peer(r: "Results", *keys: str) -> tuple[Any, ...]:
    """EPyMARL's seed-0 run on speaker-listener from the field report's summary, by ``keys``: ``final``
    (its greedy return), ``share``, ``steps`` and ``seconds`` to the midpoint, ``train_s`` (its training
    seconds), ``ours_train_s`` (R-MADDPG's median) and ``ratio_steps`` / ``ratio_seconds`` (R-MADDPG's time
    to the midpoint over the peer's)."""
    task = r.json("field/summary.json")["simple_speaker_listener"]
    peer, ratio = task["learners"]["epymarl-maddpg"], task["midpoint_ratios"]["rmaddpg/epymarl-maddpg"]
    values = {
        "final": peer["mean"],
        "share": peer["share"][0],
        "steps": peer["steps_to_midpoint"][0],
        "seconds": peer["train_s_to_midpoint"][0],
        "train_s": peer["train_s"][0],
        "ours_train_s": float(np.median(task["learners"]["rmaddpg"]["train_s"])),
        "ratio_steps": ratio["steps_to_midpoint"],
        "ratio_seconds": ratio["train_s_to_midpoint"],
    }
    return tuple(values[key] for key in keys)


def _utd_runs(r: "Results") -> list[dict[str, Any]]:
    """The levers pilot's ``utd-4x+hard-targets`` runs on speaker-listener, by seed."""
    return r.runs("comm_levers", "raw/simple_speaker_listener/utd-4x+hard-targets/seed*")


def _utd(r: "Results") -> Numbers:
    """The levers pilot's ``utd-4x+hard-targets`` runs on speaker-listener, from its report's rows (a row per
    seed) and the runs: the steps to the midpoint between the listener that ignores the word and the team
    that talks (the same on every seed, or an error), the fewest and most training seconds at that curve
    point, the final greedy return (mean, s.e., each seed) and the least and most share of the way."""
    runs = _utd_runs(r)
    rows = ["utd-4x+hard-targets", *(f"utd-4x+hard-targets, seed {k}" for k in range(1, len(runs)))]
    steps = {r.cell(LEVERS_REPORT, "to midpoint", row)[0] for row in rows}
    (midpoint,) = only_if(steps, len(steps) == 1, "every seed past the midpoint at the same curve point")
    finals = [r.cell(LEVERS_REPORT, "final", row)[0] for row in rows]
    return (
        midpoint,
        *_range(next(p["train_s"] for p in run["curve"] if p["steps"] == midpoint) for run in runs),
        *mean_se(finals),
        *finals,
        *_range(r.cell(LEVERS_REPORT, "share", row)[0] / 100 for row in rows),
    )


def _zoo_talk(r: "Results", *keys: str) -> Numbers:
    """The field study's ``rmaddpg-utd4`` row on speaker-listener (the zoo's entry), by ``keys``: ``final``
    (mean, s.e., each seed), ``shares`` (least, most), ``midpoint`` (the fewest and most steps to it: every
    seed passes it, or an error), ``seconds`` (the least and most training seconds to it), ``train_s`` (its
    median training seconds, then the 0.01-rate learner's), ``ratio`` (its time to the midpoint over the
    peer's, in steps and training seconds), ``at_goal_300k`` (the least share of listeners ending at the
    goal at the curve point of 302,400 steps) and ``best_504k`` (the best curve point by 504,000 steps)."""
    task = r.json("field/summary.json")["simple_speaker_listener"]
    row = _field("rmaddpg-utd4", r)
    runs = r.runs("field", "raw/simple_speaker_listener/rmaddpg-utd4/seed*")
    ratio = task["midpoint_ratios"]["rmaddpg-utd4/epymarl-maddpg"]
    named: dict[str, Numbers] = {
        "final": (*row[:2], *row[2]),
        "shares": _range(row[3]),
        "midpoint": only_if(_range(row[4]), None not in row[4], "every seed past the midpoint"),
        "seconds": _range(row[5]),
        "train_s": tuple(
            float(np.median(task["learners"][k]["train_s"])) for k in ("rmaddpg-utd4", "rmaddpg")
        ),
        "ratio": (ratio["steps_to_midpoint"], ratio["train_s_to_midpoint"]),
        "at_goal_300k": (min(p["at_goal"] for run in runs for p in run["curve"] if p["steps"] == 302_400),),
        "best_504k": (
            max(p["greedy_return"] for run in runs for p in run["curve"] if p["steps"] <= 504_000),
        ),
    }
    return tuple(number for key in keys for number in named[key])


def _split(r: "Results", learner: str = "rmaddpg-utd4") -> Numbers:
    """``field split`` on ``learner``'s speaker-listener models: the talking team's return, then the least
    and most gap to it of the learned teams; only if the learned speaker with the scripted listener scores
    the talking team on every seed (to 0.01), which puts the whole gap on the learned listener."""
    talk = _field_team(r, "simple_speaker_listener", "speaker names the goal")
    seeds = r.json("field/split.json")[learner].values()
    swapped_all = all(abs(s["scripted_listener"] - talk) < 0.01 for s in seeds)
    gaps = only_if(
        [talk - s["learned"] for s in seeds], swapped_all, "the scripted listener at the talking team's level"
    )
    return (talk, *_range(gaps))


def _gridworlds(r: "Results") -> tuple[float, ...]:
    """The grid-world study's one-seed rows: LBF's R-MADDPG (team return, EPyMARL's units, times the greedy
    forager), the greedy forager, LBF's MADDPG, RWARE's MADDPG and RWARE's random team."""
    summary = r.json("gridworlds/summary.json")
    lbf, rware = summary["Foraging-2s-8x8-2p-2f-coop-v3"], summary["rware-tiny-2ag-v2"]
    rows = [lbf["learners"]["rmaddpg"], lbf["learners"]["maddpg"], rware["learners"]["maddpg"]]
    only_if(None, all(len(row["per_seed"]) == 1 for row in rows), "one seed of each grid-world row")
    greedy = lbf["references"]["greedy forager"]
    return (
        rows[0]["mean"],
        rows[0]["epymarl_mean"],
        rows[0]["mean"] / greedy,
        greedy,
        rows[1]["mean"],
        rows[2]["mean"],
        rware["references"]["random team"],
    )


def only_if(value: Any, holds: bool, condition: str) -> Any:
    """``value`` where ``holds``, else a ValueError, which the check reports as data that gives no such
    claim: for counts (``{:d}`` fields, which NaN cannot fill) printed beside a condition the text states."""
    if not holds:
        raise ValueError(f"the data does not give {condition}")
    return value


def tie(a: float, *others: float, spec: str = ".1f") -> float:
    """``a`` where ``a`` and the others print the same, else NaN (which no printed number matches): for "both
    teams tie at X"."""
    return a if all(format(a, spec) == format(b, spec) for b in others) else float("nan")


class Results:
    """The committed results under one repository root, each file read once."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.results = root / "benchmarks" / "results"
        self._cache: dict[str, Any] = {}

    def _once(self, key: str, load: Callable[[], Any]) -> Any:
        if key not in self._cache:
            self._cache[key] = load()
        return self._cache[key]

    def json(self, relative: str) -> Any:
        """A JSON file under ``benchmarks/results``, or under the root where it starts with ``docs/`` or
        ``zoo/``."""
        path = self.root / relative if relative.startswith(("docs/", "zoo/")) else self.results / relative
        return self._once(relative, lambda: json.loads(path.read_text()))

    def runs(self, study: str, pattern: str) -> list[dict[str, Any]]:
        """The ``result.json`` of a study's finished runs matching ``pattern`` (packed or not), by path."""
        return self._once(
            f"{study}:{pattern}",
            lambda: [
                json.loads((run / "result.json").read_text())
                for run in finished_runs(self.results / study, pattern)
            ],
        )

    def table(self, relative: str, column: str, row: str) -> str:
        """One cell of a committed report's Markdown table: the first table with ``column``, its ``row``."""
        for header, rows in self._once(f"tables:{relative}", lambda: _tables(self.results / relative)):
            if column in header and row in rows:
                return rows[row][header.index(column)]
        raise KeyError(f"{relative}: no table with column {column!r} and row {row!r}")

    def report_setting(self, relative: str, key: str) -> int:
        """An integer setting printed in a report's settings JSON (``"timesteps": 24000``)."""
        return int(re.search(rf'"{key}": (\d+)', (self.results / relative).read_text()).group(1))

    def cell(self, relative: str, column: str, row: str) -> Numbers:
        """The numbers of a report's cell (:meth:`table`)."""
        return tuple(
            float(n.replace(",", "").rstrip("%"))
            for n in re.findall(NUMBER, self.table(relative, column, row))
        )

    # The memory study.

    def memory(self, task: str, learner: str) -> dict[str, Any]:
        return self.json("memory/summary.json")[task]["learners"][learner]

    def memory_ms(self, task: str, learner: str) -> Numbers:
        entry = self.memory(task, learner)
        return entry["mean"], entry["se"]

    def memory_reference(self, task: str, name: str) -> float:
        """A reference team's return; ``"memoryless"`` is the best memoryless team."""
        references = self.json("memory/summary.json")[task]["references"]
        if name == "memoryless":
            return max(value for key, value in references.items() if key.startswith("memoryless"))
        return references[name]

    def memory_runs(self, task: str, learner: str) -> list[dict[str, Any]]:
        return self.runs("memory", f"raw/{task}/{learner}/seed*")

    def memory_seeds(self, task: str, learner: str) -> np.ndarray:
        """Greedy return per seed, in seed order."""
        return np.array([run["greedy_return"] for run in self.memory_runs(task, learner)])

    def memory_gap_closed(self, task: str, learner: str) -> np.ndarray:
        """Per seed, the share of MADDPG's gap (seed mean) to the remembering team that the seed closes."""
        maddpg = self.memory_seeds(task, "maddpg").mean()
        gap = self.memory_reference(task, "remembering team") - maddpg
        return (self.memory_seeds(task, learner) - maddpg) / gap

    def memory_vs(self, task: str, learner: str, other: str) -> Numbers:
        return versus(self.memory_seeds(task, learner), self.memory_seeds(task, other))

    def memory_train_s(self, task: str, learner: str) -> float:
        return float(np.median([run["train_s"] for run in self.memory_runs(task, learner)]))

    def memory_late_curve(self, task: str, learner: str, start: int) -> list[float]:
        """Every seed's greedy curve points at ``start`` steps and after."""
        runs = self.memory_runs(task, learner)
        return [p["greedy_return"] for run in runs for p in run["curve"] if p["steps"] >= start]

    def memory_curve(self, task: str, learner: str, seed: int, steps: int) -> float:
        curve = self.memory_runs(task, learner)[seed]["curve"]
        return next(point["greedy_return"] for point in curve if point["steps"] == steps)

    # The mpe2 reference scores.

    def mpe(self, task: str, learner: str) -> dict[str, Any]:
        return self.json("mpe/summary.json")[task]["learners"][learner]

    def mpe_early(self, task: str, learner: str, key: str = "greedy_return") -> np.ndarray:
        early = self.json("mpe/early.json")
        return np.array(
            [run[key] for name, run in sorted(early.items()) if name.startswith(f"{task}/{learner}/")]
        )

    def mpe_runs(self) -> list[dict[str, Any]]:
        return self.runs("mpe", "raw/*/*/seed*")

    def _mpe_above(self, run: dict[str, Any], point: dict[str, Any], references: list[str] | None) -> bool:
        """Whether a curve point is above the given reference teams of its task (all of them by default)."""
        teams = self.json("mpe/summary.json")[run["run"]["task"]]["references"]
        return point["greedy_return"] > max(teams[name] for name in references or teams)

    def mpe_above(self, steps: int, references: list[str] | None = None) -> int:
        """How many runs' greedy curve is above the reference teams at ``steps``."""
        runs = self.mpe_runs()
        return sum(
            self._mpe_above(run, p, references) for run in runs for p in run["curve"] if p["steps"] == steps
        )

    def mpe_all_above(self, references: list[str] | None = None) -> int:
        """The first curve point from which every run stays above the reference teams."""
        points = sorted({p["steps"] for run in self.mpe_runs() for p in run["curve"]})
        return next(
            steps
            for steps in points
            if all(
                self._mpe_above(run, p, references)
                for run in self.mpe_runs()
                for p in run["curve"]
                if p["steps"] >= steps
            )
        )

    def like_for_like(self, runner: str, settings: str, mode: str) -> np.ndarray:
        """Per seed, the like-for-like comparison's mean team return of ``runner`` at ``settings`` (``own`` or
        ``shared``) evaluated in ``mode`` (``greedy`` or ``sampled``), in seed order (the spread report)."""
        return np.array(_spread_comparison(self)["cells"][f"{settings}/{mode}"][runner]["per_seed"])

    # The paper reproduction (authors' reward, unless a method says otherwise).

    def paper(self, tag: str, config: str) -> list[dict[str, Any]]:
        """A configuration's runs, each ``result.json`` with its paired greedy returns under ``"eval"``."""
        root = self.results / PAPER_ROOTS["original"]

        def load() -> list[dict[str, Any]]:
            runs = []
            for run in finished_runs(root, f"raw/{tag}/{config}/seed*"):
                result = json.loads((run / "result.json").read_text())
                result["eval"] = np.load(io.BytesIO((run / "eval-returns.npz").read_bytes()))["greedy"]
                runs.append(result)
            return runs

        return self._once(f"paper:{tag}/{config}", load)

    def paper_log(self, config: str, column: str, tag: str = AUTHORS_BUG) -> list[dict[int, float]]:
        """Each seed's logged ``column`` of ``progress.csv`` (its training log) by episodes trained."""
        root = self.results / PAPER_ROOTS["original"]

        def load() -> list[dict[int, float]]:
            logs = []
            for run in finished_runs(root, f"raw/{tag}/{config}/seed*"):
                rows = csv.DictReader(io.StringIO((run / "progress.csv").read_text()))
                logs.append({int(row["time/episodes"]): float(row[column]) for row in rows if row[column]})
            return logs

        return self._once(f"log:{tag}/{config}:{column}", load)

    def paper_reference(
        self, team: str, n_agents: int = 2, measure: str = "return", reward: str = "original"
    ) -> np.ndarray:
        """A scripted or random team's paired ``measure`` per episode (``straight``, ``wait``, ``random``)."""
        label = {
            "straight": "straight to the goal (scripted, partial)",
            "wait": "wait for teammate (scripted, full information)",
            "random": "random team",
        }[team]
        path = self.results / PAPER_ROOTS[reward] / f"references-{reward}-n{n_agents}-e1000.npz"
        return self._once(f"ref:{path}:{label}:{measure}", lambda: np.load(path)[f"{label}|{measure}"])

    def values(self, config: str, key: str, tag: str = DECISIVE) -> np.ndarray:
        """A ``result.json`` value of each seed, in seed order."""
        return np.array([run[key] for run in self.paper(tag, config)])

    def greedy(self, config: str, tag: str = DECISIVE) -> np.ndarray:
        return self.values(config, "greedy_return", tag)

    def vs_straight(self, config: str, tag: str = DECISIVE) -> np.ndarray:
        """Per seed, the mean paired difference of the greedy return to walking straight (as many agents)."""
        return np.array(
            [
                (run["eval"] - self.paper_reference("straight", run["env"]["n_agents"])).mean()
                for run in self.paper(tag, config)
            ]
        )

    def vs_straight_episodes(self, config: str, tag: str = DECISIVE) -> Numbers:
        """The seed-averaged learner's paired difference to straight (as many agents) ± its error over
        episodes (the report's *vs straight (paired)*)."""
        runs = self.paper(tag, config)
        straight = self.paper_reference("straight", runs[0]["env"]["n_agents"])
        return mean_se(np.mean([run["eval"] for run in runs], axis=0) - straight)

    def bug_cost(self, config: str) -> float:
        """What the authors' bug costs ``config`` at 1,600 episodes: greedy return without less with."""
        without, with_bug = self.greedy(config, AUTHORS_BUG), self.greedy(f"{config}-authorsbug", AUTHORS_BUG)
        return float(without.mean() - with_bug.mean())

    def n_agents_ratio(self, config: str, n_agents: int) -> float:
        """How many times walking straight's cost a learner with ``n_agents`` ends at (1,600 episodes)."""
        greedy = self.greedy(f"{config}-n{n_agents}", AUTHORS_BUG).mean()
        return float(greedy / self.paper_reference("straight", n_agents).mean())

    def above_straight(self, config: str) -> Numbers:
        """On how many seeds of how many a configuration beats walking straight."""
        per_seed = self.vs_straight(config)
        return int((per_seed > 0).sum()), len(per_seed)

    def bound(self, level: str, reward: str = "original") -> float:
        """The radial model's per-step cost of an information level (4 cells per step)."""
        return self.json(f"{PAPER_ROOTS[reward]}/bounds.json")[f"{reward}-cells4"][level]

    def paired(self, team: str, n_agents: int = 2, reward: str = "original") -> Numbers:
        """A scripted team's paired difference to walking straight ± its error over episodes."""
        team_return, straight = (self.paper_reference(t, n_agents, reward=reward) for t in (team, "straight"))
        return mean_se(team_return - straight)

    def spread(self, task: str, arch: str, key: str = "greedy_return") -> np.ndarray:
        """The comm_spread study's ``key`` per seed of one learner on one task (condition and length)."""
        return np.array([run[key] for run in self.runs("comm_spread", f"raw/{task}/{arch}/seed*")])

    def paper_reward(self, config: str, key: str = "team_dist") -> np.ndarray:
        """The paper-reward reproduction's ``key`` per seed (``team_dist``, ``team_diff``: the last 100
        training episodes; ``eval_*``: the greedy policy's 100 fresh episodes)."""
        runs = self.runs("paper", f"raw/{PAPER_REWARD}/{config}/seed*")
        return np.array([run[key] for run in runs])

    # The fixed-point probe.

    def fixed_point_vs_maddpg(self, setting: str) -> Numbers:
        """Paired by seed, the setting's greedy return less MADDPG's, ± its error over seeds."""
        by_seed = {
            (run["run"]["learner"], run["run"]["seed"]): np.mean(run["greedy_returns"])
            for run in self.runs("fixed_point", "raw/arrival/*/seed*")
        }
        seeds = sorted(seed for name, seed in by_seed if name == setting)
        return mean_se([by_seed[setting, seed] - by_seed["maddpg", seed] for seed in seeds])

    def critic_fix(self, learner: str) -> Numbers:
        """Fix less committed training return ± two standard errors (independent seeds)."""
        rows = [row for row in self.json("paper-critic-fix/comparison.json") if row["learner"] == learner]
        difference, error = versus([r["return_fix"] for r in rows], [r["return_committed"] for r in rows])
        return difference, 2 * error

    def soft_vs_one_hot(self, arch: str) -> Numbers:
        """Soft less one-hot stored actions' greedy return on arrival, paired by seed, ± two s.e."""
        pattern = "raw/ep1600-bs16-n16-upe0.5-ls64/partial-b20-{}/seed*"
        soft, one_hot = (
            np.array([run["greedy_return"] for run in self.runs("paper-critic-fix", pattern.format(name))])
            for name in (f"{arch}-soft", arch)
        )
        difference, error = mean_se(soft - one_hot)
        return difference, 2 * error


def _tables(path: Path) -> list[tuple[list[str], dict[str, list[str]]]]:
    """Every Markdown table of ``path``: its header cells and its rows by first cell."""
    tables: list[tuple[list[str], dict[str, list[str]]]] = []
    previous = ""
    for line in path.read_text().splitlines():
        if line.startswith("|"):
            cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
            if not previous.startswith("|"):
                tables.append((cells, {}))
            elif not set(line) <= set("|-: "):
                tables[-1][1][cells[0]] = cells
        previous = line
    return tables


# Generated blocks.

MEMORY_LEARNERS = {
    "maddpg": "MADDPG",
    "maddpg-fs4": "MADDPG, 4 stacked frames",
    "actor": "recurrent actor (MLP critic)",
    "critic": "recurrent critic (MLP actor)",
    "rmaddpg": "R-MADDPG",
    "rmaddpg-gru": 'R-MADDPG with GRU cells (`rnn_type="gru"`)',
    "rppo": "RecurrentPPO, one shared LSTM (sb3-contrib)",
    "actor-state": 'recurrent actor, state MLP critic (`critic_input="state"`)',
    "rmaddpg-state": "R-MADDPG, state critic",
    "rmaddpg-gru-state": "R-MADDPG with GRU cells, state critic",
    "maddpg-state": "MADDPG, state critic",
}
MEMORY_TASKS = {"first-step": "goal in the first step only", "agent0-b1": "goal seen by agent 0, 1 message"}
MEMORY_REFERENCES = {
    "remembering team": "remembering team (scripted, optimal)",
    "memoryless": "best memoryless team (scripted)",
    "random team": "random team",
}


def memory_table(results: Results) -> str:
    """README's memory table: learners' greedy return ± s.e. over seeds, bold where the learner passes the
    study's bar (its verdict), then the reference teams."""
    summary = results.json("memory/summary.json")
    lines = ["| learner | " + " | ".join(MEMORY_TASKS.values()) + " |", "|---|" + "---|" * len(MEMORY_TASKS)]
    for learner, label in MEMORY_LEARNERS.items():
        cells = []
        for task in MEMORY_TASKS:
            mean, se = results.memory_ms(task, learner)
            cell = f"{mean:.1f} ± {se:.1f}"
            cells.append(f"**{cell}**" if learner in summary[task]["verdict"]["passed"] else cell)
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    for name, label in MEMORY_REFERENCES.items():
        cells = [f"{results.memory_reference(task, name):.1f}" for task in MEMORY_TASKS]
        lines.append(f"| *{label}* | " + " | ".join(cells) + " |")
    return "\n".join(lines)


MPE_LEARNERS = {
    "maddpg": "MADDPG",
    "rmaddpg": "R-MADDPG",
    "rmatd3": "R-MADDPG, TD3's tricks (`RecurrentMATD3`)",
}
MPE_TASKS = {
    "simple_spread": "simple_spread_v4",
    "simple_speaker_listener": "simple_speaker_listener_v4",
    "simple_reference": "simple_reference_v3",
}


def mpe_table(results: Results) -> str:
    """README's mpe2 reference scores: greedy return ± s.e. over seeds, then each task's scripted teams (the
    study's references list the informed one first, then the uninformed one) and the random team."""
    summary = results.json("mpe/summary.json")
    lines = ["| learner | " + " | ".join(MPE_TASKS.values()) + " |", "|---|" + "---|" * len(MPE_TASKS)]
    for learner, label in MPE_LEARNERS.items():
        cells = [
            f"{results.mpe(task, learner)['mean']:.1f} ± {results.mpe(task, learner)['se']:.1f}"
            for task in MPE_TASKS
        ]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    for rank, kind in enumerate(("informed scripted team", "uninformed scripted team")):
        cells = [
            "{1:.1f} ({0})".format(*list(summary[task]["references"].items())[rank]) for task in MPE_TASKS
        ]
        lines.append(f"| *{kind}* | " + " | ".join(cells) + " |")
    cells = [f"{summary[task]['references']['random team']:.1f}" for task in MPE_TASKS]
    lines.append("| *random team* | " + " | ".join(cells) + " |")
    return "\n".join(lines)


@dataclass(frozen=True)
class Block:
    """A generated block: its file and the function that writes its lines from the data."""

    file: str
    write: Callable[[Results], str]


SPREAD_ARCHS = {
    "maddpg": "MADDPG",
    "maddpg-fs4": "MADDPG, 4 stacked frames",
    "rmaddpg": "R-MADDPG",
    "critic": "recurrent critic",
}


def spread_early_table(results: Results) -> str:
    """The comm_spread page's earlier run (12,000 steps): greedy return mean ± std over seeds (ddof 0, as
    the study's own report), the channel's gain, the channel's messages, then the random team."""
    lines = [
        "| learner | hidden | channel | channel - hidden | messages / episode | seeds |",
        "|---|---|---|---|---|---|",
    ]
    for arch, label in SPREAD_ARCHS.items():
        hidden, channel = results.spread("hidden-t12000", arch), results.spread("channel-t12000", arch)
        messages = results.spread("channel-t12000", arch, "greedy_messages").mean()
        lines.append(
            f"| {label} | {hidden.mean():.1f} ± {hidden.std(ddof=0):.1f} | {channel.mean():.1f} ± "
            f"{channel.std(ddof=0):.1f} | {channel.mean() - hidden.mean():+.1f} | {messages:.1f} "
            f"| {len(hidden)} / {len(channel)} |"
        )
    random = results.json("comm_spread/random.json")["eval_return"]
    lines.append(f"| random team | {random:.1f} | {random:.1f} | | | |")
    return "\n".join(lines)


BLOCKS = {
    "memory-table": Block(README, memory_table),
    "mpe-table": Block(README, mpe_table),
    "comm-spread-t12000": Block(SPREAD_PAGE, spread_early_table),
}


# Checked claims.


@dataclass(frozen=True)
class Claim:
    """Text of ``file`` whose format fields are numbers that ``values`` computes from the data."""

    file: str
    text: str
    values: Callable[[Results], Numbers]

    def specs(self) -> list[str]:
        """Each number's format spec."""
        return [spec or "" for _, field, spec, _ in string.Formatter().parse(self.text) if field is not None]

    def pattern(self) -> re.Pattern[str]:
        """The text with each field a captured number and each run of spaces any whitespace."""
        parts = []
        for literal, field, _, _ in string.Formatter().parse(self.text):
            parts.append(r"\s+".join(re.escape(piece) for piece in re.split(r"\s+", literal)))
            if field is not None:
                parts.append(f"({NUMBER})")
        return re.compile("".join(parts))


#: The memory study's tasks.
B0, B1, B5, B100 = "agent0-b0", "agent0-b1", "agent0-b5", "agent0-b100"
FIRST, LONG, SL = "first-step", "first-step-600k", "speaker-listener"
#: Where README says the long first-step runs are flat: the claim gives their range from there on.
FLAT_FROM = 180_000
#: The memory study's learners but RecurrentPPO, and those with a recurrent critic.
OFF_POLICY = ["maddpg", "maddpg-fs4", "actor", "critic", "rmaddpg", "rmaddpg-gru"]
RECURRENT_CRITICS = ["critic", "rmaddpg", "rmaddpg-gru"]
DEMO = "docs/_static/demo_summary.json"
ZOO = "zoo/reports/arrival-po20/compare_defaults.json"
SPREAD = "comm_spread/REPORT.md"
SPREAD_LEARNERS = ["MADDPG", "MADDPG, 4 stacked frames", "R-MADDPG", "recurrent critic"]
CRITIC_FIX = ["MADDPG", "recurrent actor", "recurrent critic", "R-MADDPG"]
FIXED_POINT = ["twin_critics", "policy_delay2", "n_steps3", "td3", "smoothing0.2", "lambda0.8", "popart"]


def _range(values: Any, percent: bool = False) -> Numbers:
    """Smallest and largest of ``values``; with ``percent`` the smallest in percent (for "66-72%")."""
    values = list(values)
    low, high = float(min(values)), float(max(values))
    return (100 * low, high) if percent else (low, high)


def _half_gap(r: Results, task: str, learner: str) -> Numbers:
    """How many seeds close at least half of MADDPG's gap, of how many."""
    shares = r.memory_gap_closed(task, learner)
    return int((shares >= 0.5).sum()), len(shares)


def _short(r: Results, task: str, learner: str) -> float:
    """How far short of the best memoryless team a learner ends."""
    return r.memory_reference(task, "memoryless") - r.memory(task, learner)["mean"]


def _ppo_arrival(r: Results) -> list[dict[str, float]]:
    """RecurrentPPO's diagnosis on the arrival tasks."""
    return [run for key, run in r.json("memory/ppo_diagnosis.json").items() if not key.startswith(SL)]


def _decisive_within(r: Results) -> Numbers:
    margins = [_vs_maddpg(r, f"partial-b20-{a}") for a in ("actor", "critic", "rmaddpg")]
    return (max(abs(d) for d, _ in margins), *_range(e for _, e in margins))


#: The decisive-state experiment's configurations.
DECISIVE_STATE = ["partial-b20-actor-state", "partial-b20-rmaddpg-gru-state", "partial-b20-rmaddpg-gru"]


def _below_straight(r: Results, config: str) -> Numbers:
    """On how many seeds a configuration is below walking straight, of how many."""
    per_seed = r.vs_straight(config)
    return int((per_seed < 0).sum()), len(per_seed)


def _state_twin(r: Results, config: str, twin: str) -> Numbers:
    """A state-critic configuration's greedy return less its observation-critic twin's on the seeds both
    ran, ± the standard error of that difference over those seeds (the decisive-state experiment)."""
    state = {run["run"]["seed"]: run["greedy_return"] for run in r.paper(DECISIVE, config)}
    observation = {run["run"]["seed"]: run["greedy_return"] for run in r.paper(DECISIVE, twin)}
    seeds = sorted(state.keys() & observation.keys())
    return mean_se([state[seed] - observation[seed] for seed in seeds])


def _vs_maddpg(r: Results, config: str, peer: str = "partial-b20-maddpg") -> Numbers:
    return versus(r.greedy(config), r.greedy(peer))


def _demo(r: Results) -> Numbers:
    evaluation = r.json(DEMO)["evaluation"]
    teams, keys = ("trained", "random", "scripted"), ("team_dist", "team_diff")
    return tuple(evaluation[team][key]["mean"] for team in teams for key in keys)


def _demo_paired(r: Results) -> Numbers:
    paired = r.json(DEMO)["paired_team_dist"]
    return tuple(
        v for team in ("random", "scripted") for v in (abs(paired[team]["mean"]), paired[team]["error"])
    )


def _spread(r: Results, column: str, rows: list[str] = SPREAD_LEARNERS) -> Numbers:
    return tuple(v for row in rows for v in r.cell(SPREAD, column, row))


def _fixed_point(r: Results) -> Numbers:
    maddpg = r.cell("fixed_point/results.md", "vs straight", "maddpg")
    rate_cut = r.fixed_point_vs_maddpg("popart_critic_lr0.001")
    return (-maddpg[0], maddpg[1], *(v for s in FIXED_POINT for v in r.fixed_point_vs_maddpg(s)), *rate_cut)


def _greedy_share(r: Results) -> Numbers:
    """The movers' (every agent but the speaker) share of their most played greedy action, in percent."""
    early = r.json("mpe/early.json").values()
    return _range(
        (s for run in early for a, s in run["greedy_action_share"].items() if a != "speaker_0"), True
    )


def _bug_costs(r: Results) -> Numbers:
    whole = [r.bug_cost(f"partial-b20-{a}") for a in ("critic", "rmaddpg")]
    stored = [r.bug_cost(f"partial-b20-{a}-single-stored") for a in ("critic", "rmaddpg")]
    return r.bug_cost("partial-b20-maddpg"), r.bug_cost("partial-b20-actor"), *_range(whole), *stored


#: FINDINGS' authors' bug table: each row's label and learner (partial and full observation, with and
#: without the bug).
BUG_ROWS = {
    "MADDPG": "maddpg",
    "recurrent actor": "actor",
    "recurrent critic, whole": "critic",
    "R-MADDPG, whole": "rmaddpg",
    "recurrent critic, replay single-stored": "critic-single-stored",
    "R-MADDPG, replay single-stored": "rmaddpg-single-stored",
}
BUG_CONFIGS = [
    f"{o}-b20-{arch}{bug}"
    for o in ("partial", "full")
    for arch in BUG_ROWS.values()
    for bug in ("", "-authorsbug")
]
#: The learners whose critic is trained on the stored observations (MADDPG, the recurrent actor, the
#: recurrent critics replaying whole episodes), then the recurrent critics with the authors' replay.
STORED_OBSERVATIONS = ["maddpg", "actor", "critic", "rmaddpg"]
STORED_STATE = ["critic-single-stored", "rmaddpg-single-stored"]
#: The decisive run's configurations, FINDINGS' names for them, and its report.
DECISIVE_LEARNERS = {
    "partial-b20-maddpg": "MADDPG",
    "partial-b20-actor": "recurrent actor",
    "partial-b20-critic": "recurrent critic",
    "partial-b20-rmaddpg": "R-MADDPG",
    "full-b20-maddpg": "full-observation control",
}
DECISIVE_REPORT = f"paper/original-reward/reports/{DECISIVE}/results.md"
#: The decisive report's training-return blocks (episodes), in the report's column names.
DECISIVE_BLOCKS = ["800-1,600", "1,600-3,200", "3,200-4,800", "4,800-6,400"]
N_AGENTS_LEARNERS = {"MADDPG": "maddpg", "recurrent critic": "critic"}
#: The paper-reward reproduction's experiments (Part 2 of FINDINGS), by configuration.
PAPER_REWARD_EXPERIMENTS = {
    "observability": [
        f"{o}-b20-{a}"
        for o in ("full", "partial")
        for a in ("maddpg", "maddpg-fs4", "actor", "critic", "rmaddpg")
    ],
    "maddpg-budget": [f"partial-b{b}-maddpg" for b in (50, 100, 200)],
    "rmaddpg-budget": [f"partial-b{b}-rmaddpg" for b in (0, 2, 4, 10, 50, 100)],
    "buffer": [f"partial-b20-rmaddpg-{buffer}" for buffer in ("stored", "zero", "burn-in")],
}
PAPER_REWARD_LEARNERS = ["maddpg", "actor", "critic", "rmaddpg"]
PAPER_REWARD_REFERENCE = "scripted: straight to the goal, silent"
PAPER_REPORT = "paper/results.md"
#: FINDINGS' bounds table: the radial model's levels of information.
BOUND_LEVELS = {
    "full": "full information (the exact joint optimum)",
    "memory": "memory, no messages (alternating exact best responses)",
    "memoryless": "memoryless (coordinate descent on stochastic policies)",
    "straight": "straight to the goal",
}


def _seeds(r: Results, configs: list[str], tag: str = AUTHORS_BUG) -> int:
    """How many seeds each of ``configs`` has, which must be as many for all (the text gives one count)."""
    counts = {len(r.paper(tag, config)) for config in configs}
    return only_if(counts.pop(), not counts, f"as many seeds of each of {configs}")


def _paired_episodes(r: Results) -> int:
    """The paired episodes of the reference teams, which every run of FINDINGS' tables was evaluated on."""
    runs = [
        *((DECISIVE, config) for config in DECISIVE_LEARNERS),
        *((AUTHORS_BUG, config) for config in BUG_CONFIGS),
        *((AUTHORS_BUG, f"partial-b20-{a}-n{n}") for a in N_AGENTS_LEARNERS.values() for n in (3, 4)),
    ]
    episodes = len(r.paper_reference("straight"))
    lengths = {len(run["eval"]) for tag, config in runs for run in r.paper(tag, config)}
    return only_if(episodes, lengths == {episodes}, f"every run evaluated on the {episodes} paired episodes")


def _bug_configs(r: Results) -> Numbers:
    """The authors-bug experiment's seeds (first, last), configurations (each with the bug and without)
    and runs, from the committed runs; every configuration has every seed."""
    bugged = {
        run["config_key"] for run in r.runs("paper/original-reward", f"raw/{AUTHORS_BUG}/*-authorsbug/seed*")
    }
    configs = sorted(bugged | {config.removesuffix("-authorsbug") for config in bugged})
    seeds = [run["run"]["seed"] for config in configs for run in r.paper(AUTHORS_BUG, config)]
    first, last = min(seeds), max(seeds)
    return (
        first,
        last,
        len(configs),
        only_if(
            len(seeds), len(seeds) == len(configs) * (last - first + 1), "every seed of every configuration"
        ),
    )


def _bug_row(arch: str) -> Callable[[Results], Numbers]:
    """FINDINGS' authors' bug table: with the bug and without (greedy mean ± std over seeds) and what the
    bug costs, under partial then full observation."""

    def values(r: Results) -> Numbers:
        row: list[float] = []
        for observability in ("partial", "full"):
            config = f"{observability}-b20-{arch}"
            row += [
                *mean_std(r.greedy(f"{config}-authorsbug", AUTHORS_BUG)),
                *mean_std(r.greedy(config, AUTHORS_BUG)),
            ]
            row.append(r.bug_cost(config))
        return tuple(row)

    return values


def _bug_measures(r: Results, key: str, archs: list[str]) -> list[float]:
    """A greedy measure's seed mean for each learner with the bug, partial observation."""
    return [r.values(f"partial-b20-{arch}-authorsbug", key, AUTHORS_BUG).mean() for arch in archs]


def _replay_steadier(r: Results) -> Numbers:
    """The recurrent critics without the bug, partial observation: the authors' replay's greedy means, then
    whole episodes', then the stds of each; the authors' replay better in every condition (observation,
    bug), whole-episode R-MADDPG the most varying."""
    configs = [
        f"partial-b20-{arch}"
        for arch in ("critic-single-stored", "rmaddpg-single-stored", "critic", "rmaddpg")
    ]
    greedy = [r.greedy(config, AUTHORS_BUG) for config in configs]
    better = all(
        r.greedy(f"{o}-b20-{arch}-single-stored{bug}", AUTHORS_BUG).mean()
        > r.greedy(f"{o}-b20-{arch}{bug}", AUTHORS_BUG).mean()
        for o in ("partial", "full")
        for arch in ("critic", "rmaddpg")
        for bug in ("", "-authorsbug")
    )
    stds = [g.std(ddof=1) for g in greedy]
    return only_if(
        (*(g.mean() for g in greedy), *_range(stds[:2]), *_range(stds[2:])),
        better and max(stds) == stds[3],
        "the authors' replay better in every condition, whole-episode R-MADDPG varying most",
    )


def _decisive_row(config: str, cpu: bool = False) -> Callable[[Results], Numbers]:
    """FINDINGS' decisive table: greedy mean ± std over seeds, each seed, vs straight (episodes), vs MADDPG
    (seeds; none for MADDPG itself), then each seed's training wall clock (with seed 0's CPU seconds where
    ``cpu``)."""

    def values(r: Results) -> Numbers:
        greedy, clocks = r.greedy(config), r.values(config, "train_wall_clock_s")
        vs_maddpg = () if config == "partial-b20-maddpg" else _vs_maddpg(r, config)
        seed0 = (clocks[0], r.values(config, "train_cpu_s")[0]) if cpu else (clocks[0],)
        return (
            *mean_std(greedy),
            *greedy,
            *r.vs_straight_episodes(config),
            *vs_maddpg,
            *seed0,
            *clocks[1:],
        )

    return values


def _greedy_vs_sampled(r: Results) -> Numbers:
    """The largest gap between a decisive run's greedy and sampled returns (rounded up), but the recurrent
    critic's seed 3, then that seed's two returns, whose gap is larger."""
    gaps = [
        abs(g - s)
        for config in DECISIVE_LEARNERS
        for seed, (g, s) in enumerate(zip(r.greedy(config), r.values(config, "sampled_return")))
        if (config, seed) != ("partial-b20-critic", 3)
    ]
    greedy, sampled = r.greedy("partial-b20-critic")[3], r.values("partial-b20-critic", "sampled_return")[3]
    bound = float(np.ceil(max(gaps)))
    return only_if(
        (bound, greedy, sampled), abs(greedy - sampled) > bound, "a larger gap on the critic's seed 3"
    )


def _decisive_gain(r: Results) -> list[float]:
    """Each decisive learner's training-return change from the first block to the last (seed mean)."""
    return [r.cell(DECISIVE_REPORT, "last - first", _report_row(config))[0] for config in DECISIVE_LEARNERS]


def _n_agents_row(arch: str) -> Callable[[Results], Numbers]:
    """FINDINGS' n-agents table: greedy mean ± std over seeds and vs straight (episodes), 3 then 4 agents."""

    def values(r: Results) -> Numbers:
        row: list[float] = []
        for n in (3, 4):
            config = f"partial-b20-{arch}-n{n}"
            row += [*mean_std(r.greedy(config, AUTHORS_BUG)), *r.vs_straight_episodes(config, AUTHORS_BUG)]
        return tuple(row)

    return values


def _training_return(r: Results, config: str, episodes: int) -> np.ndarray:
    """Each seed's logged training return (last 100 episodes, exploring) at ``episodes``."""
    return np.array([log[episodes] for log in r.paper_log(config, "rollout/ep_rew_mean")])


def _still_rising(r: Results) -> Numbers:
    """How many n-agents runs' training return rises from episode 1,200 to 1,600: MADDPG's (all of them),
    the example run's three returns, the recurrent critic's of how many; the two that fall (4 agents) and
    their returns at 800, 1,200 and 1,600."""
    points = (800, 1_200, 1_600)

    def runs(arch: str) -> list[tuple[int, int, np.ndarray]]:
        return [
            (n, seed, returns)
            for n in (3, 4)
            for seed, returns in enumerate(
                np.transpose([_training_return(r, f"partial-b20-{arch}-n{n}", e) for e in points])
            )
        ]

    maddpg, critic = runs("maddpg"), runs("critic")
    falls = [(n, seed, returns) for n, seed, returns in critic if returns[2] <= returns[1]]
    return (
        only_if(
            len(maddpg), all(returns[2] > returns[1] for _, _, returns in maddpg), "every MADDPG run rising"
        ),
        *maddpg[0][2],
        len(critic) - len(falls),
        len(critic),
        *only_if(
            tuple(seed for _, seed, _ in falls),
            [n for n, _, _ in falls] == [4, 4],
            "two falling runs, with 4 agents",
        ),
        *(value for _, _, returns in falls for value in returns),
    )


def _critic_loss(r: Results, config: str) -> float:
    """A configuration's critic loss late in training: the mean of its logged losses over episodes
    1,200-1,600, mean over seeds."""
    return float(
        np.mean(
            [
                np.mean([v for e, v in log.items() if 1_200 < e <= 1_600])
                for log in r.paper_log(config, "train/critic_loss")
            ]
        )
    )


def _paper_reward_runs(r: Results, configs: list[str]) -> Numbers:
    """The first and last seed and the number of runs of the paper-reward configurations."""
    seeds = [
        seed
        for config in configs
        for seed in (run["run"]["seed"] for run in r.runs("paper", f"raw/{PAPER_REWARD}/{config}/seed*"))
    ]
    return min(seeds), max(seeds), len(seeds)


def _paper_reward_seeds(r: Results, configs: list[str]) -> int:
    """How many seeds each of the paper-reward ``configs`` has, as many for all."""
    counts = {_paper_reward_runs(r, [config])[2] for config in configs}
    return only_if(counts.pop(), not counts, f"as many seeds of each of {configs}")


def _worst(r: Results, configs: list[str], key: str = "team_dist") -> str:
    """The paper-reward configuration of the largest seed-mean ``key`` (a cost: the worst)."""
    return max(configs, key=lambda config: r.paper_reward(config, key).mean())


def _paper_reward_ms(r: Results, config: str) -> Numbers:
    """A paper-reward configuration's team distance and difference, each mean ± std over seeds (ddof 1, as
    the report)."""
    return (*mean_std(r.paper_reward(config)), *mean_std(r.paper_reward(config, "team_diff")))


def _report_row(config: str) -> str:
    """A 2-agent, 20-message configuration's row in the paper reports (``partial, maddpg, 20 messages``)."""
    observability, arch = config.split("-b20-")
    return f"{observability}, {arch}, 20 messages"


def _paper_bound(r: Results) -> float:
    """The paper's reward's per-step cost, alike for every level of information (else NaN)."""
    return tie(*(r.bound(level, "paper") for level in BOUND_LEVELS), spec=".4f")


def _critic_no_better(r: Results) -> Numbers:
    """The recurrent critic's greedy and sampled return on 3 agents seed 2, where with 3 and 4 agents it is
    no better than MADDPG (seed means) and varies more (std over seeds)."""
    worse = True
    for n in (3, 4):
        critic, maddpg = (r.greedy(f"partial-b20-{a}-n{n}", AUTHORS_BUG) for a in ("critic", "maddpg"))
        worse &= critic.mean() <= maddpg.mean() and critic.std(ddof=1) > maddpg.std(ddof=1)
    values = (
        r.greedy("partial-b20-critic-n3", AUTHORS_BUG)[2],
        r.values("partial-b20-critic-n3", "sampled_return", AUTHORS_BUG)[2],
    )
    return only_if(
        values, worse, "the recurrent critic no better than MADDPG and more varying, 3 and 4 agents"
    )


def _paper_reward_updates(r: Results) -> int:
    """The updates of each paper-reward run, as many for all."""
    updates = {run["n_updates"] for run in r.runs("paper", f"raw/{PAPER_REWARD}/*/seed*")}
    return only_if(updates.pop(), not updates, "as many updates in every paper-reward run")


def _paper_ratio(r: Results) -> Numbers:
    """How many times a paper-reward run's sampled episodes (its updates times its batch) the paper's
    training samples, to the hundred: FINDINGS says "about" it."""
    run = r.runs("paper", f"raw/{PAPER_REWARD}/partial-b20-maddpg/seed*")[0]
    paper = run["paper_settings"]
    sampled = paper["episodes"] * paper["updates_per_episode"] * paper["batch_size"]
    return (round(sampled / (_paper_reward_updates(r) * run["settings"]["batch_size"]), -2),)


def _straight_best(r: Results) -> Numbers:
    """The straight team's greedy distance / difference (paper-reward report), below every learner's team
    distance (training and greedy)."""
    straight = r.cell(PAPER_REPORT, "greedy: distance", PAPER_REWARD_REFERENCE)[0]
    learners = [config for configs in PAPER_REWARD_EXPERIMENTS.values() for config in configs]
    best = min(min(r.paper_reward(c).mean(), r.paper_reward(c, "eval_team_dist").mean()) for c in learners)
    values = (straight, r.cell(PAPER_REPORT, "greedy: difference", PAPER_REWARD_REFERENCE)[0])
    return only_if(values, best > straight, "every learner's team distance above the straight team's")


CLAIMS = [
    # README: the summary.
    Claim(
        README,
        "({:,} episodes, {:d} seeds) the recurrent actor, the recurrent critic and R-MADDPG end within "
        "{:.1f} of MADDPG (standard errors {:.1f}-{:.1f})",
        lambda r: (
            r.paper(DECISIVE, "partial-b20-maddpg")[0]["settings"]["episodes"],
            len(r.greedy("partial-b20-maddpg")),
            *_decisive_within(r),
        ),
    ),
    Claim(README, "with LSTMs on {:d} of {:d};", lambda r: _half_gap(r, B1, "rmaddpg")),
    # README: the demo.
    Claim(
        README,
        "seed {:d}, 2026-12-22): {:,} steps, {:d} updates, {:.0f} s of training on {:d} CPUs. Greedy team "
        "distance / difference per step on {:d} fresh episodes",
        lambda r: (
            r.json(DEMO)["settings"]["seed"],
            r.json(DEMO)["steps_run"],
            r.json(DEMO)["updates"],
            r.json(DEMO)["train_seconds"],
            r.json(DEMO)["machine"]["usable_cpus"],
            r.json(DEMO)["settings"]["eval_episodes"],
        ),
    ),
    Claim(README, "trained {:.3f} / {:.3f}, random {:.3f} / {:.3f}, scripted {:.3f} / {:.3f}", _demo),
    Claim(
        README,
        "better than the random one (by {:.3f} ± {:.3f}) and worse than the scripted one (by {:.3f} ± "
        "{:.3f})",
        _demo_paired,
    ),
    # README: the memory study.
    Claim(
        README,
        "Greedy return on 500 fixed episodes after {:,} steps (README quick-start",
        lambda r: (r.memory_runs(B1, "maddpg")[0]["steps"],),
    ),
    Claim(
        README,
        "{:+.1f} ± {:.1f} over MADDPG ({:+.1f} ± {:.1f} over stacked frames), {:.0%} of MADDPG's gap",
        lambda r: (
            *r.memory_vs(B1, "rmaddpg-gru", "maddpg"),
            *r.memory_vs(B1, "rmaddpg-gru", "maddpg-fs4"),
            r.memory(B1, "rmaddpg-gru")["gap_closed"],
        ),
    ),
    Claim(
        README,
        "R-MADDPG falls short of the bar: {:+.1f} ± {:.1f} ({:.1f} standard errors), {:.0%} of the gap, "
        "closing half of it on {:d} seeds of {:d} (seeds 0-3: {:.0%}, {:.0%}, {:.0%}, {:.0%})",
        lambda r: (
            r.memory(B1, "rmaddpg")["vs_maddpg"],
            r.memory(B1, "rmaddpg")["vs_maddpg_se"],
            r.memory(B1, "rmaddpg")["vs_maddpg"] / r.memory(B1, "rmaddpg")["vs_maddpg_se"],
            r.memory(B1, "rmaddpg")["gap_closed"],
            *_half_gap(r, B1, "rmaddpg"),
            *r.memory_gap_closed(B1, "rmaddpg"),
        ),
    ),
    Claim(
        README,
        "closes {:.0%} of the gap on its best seed ({:.1f}; at most {:.0%} on the others)",
        lambda r: (
            max(r.memory_gap_closed(B1, "actor")),
            max(r.memory_seeds(B1, "actor")),
            sorted(r.memory_gap_closed(B1, "actor"))[-2],
        ),
    ),
    Claim(
        README,
        "(R-MADDPG {:.1f} and {:.1f} at {:,}; every curve point of both seeds from {:,} on between {:.1f} "
        "and {:.1f})",
        lambda r: (
            *r.memory_seeds(LONG, "rmaddpg"),
            r.memory_runs(LONG, "rmaddpg")[0]["steps"],
            FLAT_FROM,
            *(f(r.memory_late_curve(LONG, "rmaddpg", FLAT_FROM)) for f in (min, max)),
        ),
    ),
    Claim(
        README,
        "its best move toward the goal in {:.0f}-{:.0%} of steps",
        lambda r: _range(
            (
                s
                for seed in r.json("memory/critic_probe.json")["share_toward_goal"].values()
                for s in seed.values()
            ),
            True,
        ),
    ),
    Claim(
        README,
        "with 5 messages the recurrent actor ({:.1f} ± {:.1f}), R-MADDPG ({:.1f} ± {:.1f}) and GRU R-MADDPG "
        "({:.1f} ± {:.1f}) all pass the bar, {:.0f}-{:.0%} of MADDPG's gap ({:.1f} ± {:.1f})",
        lambda r: (
            *r.memory_ms(B5, "actor"),
            *r.memory_ms(B5, "rmaddpg"),
            *r.memory_ms(B5, "rmaddpg-gru"),
            *_range((r.memory(B5, a)["gap_closed"] for a in ("actor", "rmaddpg", "rmaddpg-gru")), True),
            *r.memory_ms(B5, "maddpg"),
        ),
    ),
    Claim(
        README,
        "remembering teams tie at {:.1f}) and every learner but RecurrentPPO ({:.0f} short) ends "
        "{:.0f}-{:.0f} short of them (MADDPG {:.1f} ± {:.1f}, R-MADDPG {:.1f} ± {:.1f})",
        lambda r: (
            tie(r.memory_reference(B100, "remembering team"), r.memory_reference(B100, "memoryless")),
            _short(r, B100, "rppo"),
            *_range(_short(r, B100, learner) for learner in OFF_POLICY),
            *r.memory_ms(B100, "maddpg"),
            *r.memory_ms(B100, "rmaddpg"),
        ),
    ),
    Claim(
        README,
        "(both teams {:.1f}): every learner but RecurrentPPO ties with the memoryless team (MADDPG {:.1f} ± "
        "{:.1f}, GRU R-MADDPG {:.1f} ± {:.1f}) except LSTM R-MADDPG's seed 2 ({:.1f}; the others {:.1f} to "
        "{:.1f})",
        lambda r: (
            tie(r.memory_reference(B0, "remembering team"), r.memory_reference(B0, "memoryless")),
            *r.memory_ms(B0, "maddpg"),
            *r.memory_ms(B0, "rmaddpg-gru"),
            r.memory_seeds(B0, "rmaddpg")[2],
            *_range(np.delete(r.memory_seeds(B0, "rmaddpg"), 2))[::-1],
        ),
    ),
    Claim(
        README,
        "({:.0f} at 40,000 steps, {:.0f} at 200,000) where the others were at {:.0f} to {:.0f} by 60,000",
        lambda r: (
            r.memory_curve(B0, "rmaddpg", 2, 40_000),
            r.memory_curve(B0, "rmaddpg", 2, 200_000),
            *_range(r.memory_curve(B0, "rmaddpg", seed, 60_000) for seed in (0, 1, 3)),
        ),
    ),
    Claim(
        README,
        "the recurrent critics' learners ({:.1f} to {:.1f} ± {:.1f}) and RecurrentPPO ({:.1f} ± {:.1f}) beat "
        "MADDPG ({:.1f} ± {:.1f}) but not the memoryless team ({:.1f}); none uses memory (remembering team "
        "{:.1f})",
        lambda r: (
            *_range(r.memory(SL, learner)["mean"] for learner in RECURRENT_CRITICS),
            max(r.memory(SL, learner)["se"] for learner in RECURRENT_CRITICS),
            *r.memory_ms(SL, "rppo"),
            *r.memory_ms(SL, "maddpg"),
            r.memory_reference(SL, "memoryless"),
            r.memory_reference(SL, "remembering team"),
        ),
    ),
    Claim(
        README,
        "entropy is {:.0f}-{:.0%} of the uniform one's and its sampled return the random team's ({:.0f} to "
        "{:.0f})",
        lambda r: (
            *_range((run["entropy"] / run["uniform_entropy"] for run in _ppo_arrival(r)), True),
            *_range(run["sampled_return"] for run in _ppo_arrival(r))[::-1],
        ),
    ),
    Claim(
        README,
        "(median {:.0f} and {:.0f} s of training against {:.0f} and {:.0f} s)",
        lambda r: tuple(
            r.memory_train_s(task, learner) for learner in ("rppo", "rmaddpg") for task in (FIRST, B1)
        ),
    ),
    # README: mpe2.
    Claim(
        README,
        "after {:,} steps (16 envs, {:d} seeds;",
        lambda r: (r.mpe_runs()[0]["steps"], r.mpe("simple_spread", "maddpg")["seeds"]),
    ),
    Claim(README, "every run is above random by {:,} steps", lambda r: (r.mpe_all_above(["random team"]),)),
    Claim(
        README,
        "300,000 steps, {:d} seeds a side, every policy greedy and sampled on the same {:d} fixed episodes",
        lambda r: (
            only_if(
                len(r.like_for_like("agilerl", "own", "greedy")),
                len({len(r.like_for_like(side, name, "greedy")) for side, name in LIKE_FOR_LIKE}) == 1,
                "as many seeds on every side and settings",
            ),
            r.json("speed/spread.json")["settings"]["eval_episodes"],
        ),
    ),
    Claim(
        README,
        "ours {:.1f} ± {:.1f} against {:.1f} ± {:.1f} greedy ({:+.1f} ± {:.1f} over seeds); both at one "
        "shared setting (one env, batches of 1,024 transitions, lr 0.01) {:.1f} ± {:.1f} against {:.1f} ± "
        "{:.1f} ({:+.1f} ± {:.1f}); sampled is within {:.1f} of greedy on both sides",
        lambda r: (
            *_like_for_like(r, "own"),
            *_like_for_like(r, "shared"),
            _sampled_gap(r),
        ),
    ),
    Claim(
        README,
        "{:d} of AgileRL's {:d} policies never move (their return is the action-0 team's, {:.1f}, on every "
        "one of the {:d} episodes) and one ends at {:.1f}; none of ours plays a reference team. At 300,000 "
        "steps no run is above the nearest-landmark team ({:.1f} ± {:.1f} on these episodes; by two s.e.): "
        "our spread curve is still rising there (the field study's R-MADDPG: {:.1f} at 300,000 steps, "
        "{:.1f} at 2,000,000)",
        lambda r: (
            *_never_moving(r),
            _spread_reference(r, "action-0 team")[0],
            r.json("speed/spread.json")["settings"]["eval_episodes"],
            only_if(
                min(min(r.like_for_like("agilerl", name, "greedy")) for name in ("own", "shared")),
                not any(_collapsed(r, "ours", name) for name in ("own", "shared")),
                "no run of ours at a reference team",
            ),
            *_unbeaten_nearest(r),
            np.mean(
                r.json("field/summary.json")["simple_spread"]["learners"]["rmaddpg"]["curve_at"]["300000"]
            ),
            _field("rmaddpg", r, "simple_spread")[0],
        ),
    ),
    # benchmarks/results/README.md.
    Claim(
        RESULTS,
        "6,400 episodes, seeds 0-3, {:,} paired episodes): under full observation MADDPG beats walking "
        "straight by {:+.1f} ± {:.1f} per episode (on {:d} seeds of {:d}), a quarter of the waiting team's "
        "{:+.1f} (without the delay {:+.1f} ± {:.1f}, on {:d} seeds of {:d}; delay - none {:+.1f} ± {:.1f})",
        lambda r: (
            len(r.paper_reference("straight")),
            *mean_se(r.vs_straight("full-b20-maddpg-delay2")),
            *r.above_straight("full-b20-maddpg-delay2"),
            r.paired("wait")[0],
            *mean_se(r.vs_straight("full-b20-maddpg")),
            *r.above_straight("full-b20-maddpg"),
            *_vs_maddpg(r, "full-b20-maddpg-delay2", "full-b20-maddpg"),
        ),
    ),
    Claim(
        RESULTS,
        "under partial observation (seeds 0-{:d} of 4)** (decisive settings: authors' reward, partial "
        "observation, 20 messages, 6,400 episodes, {:,} paired episodes; mean ± s.e. over seeds): the "
        "recurrent actor with a state MLP critic {:.1f} ± {:.1f}, {:+.1f} ± {:.1f} vs walking straight "
        "(below it on {:d} seeds of {:d}), state - observation critic {:+.1f} ± {:.1f} on the same seeds; "
        "GRU R-MADDPG with a state critic {:.1f} ± {:.1f}, {:+.1f} ± {:.1f} vs straight ({:d} of {:d} "
        "below), against its observation-critic control {:.1f} ± {:.1f} ({:+.1f} ± {:.1f})",
        lambda r: (
            only_if(
                len(r.greedy("partial-b20-actor-state")) - 1,
                len({len(r.greedy(c)) for c in DECISIVE_STATE}) == 1,
                "as many seeds of every decisive-state configuration",
            ),
            len(r.paper_reference("straight")),
            *mean_se(r.greedy("partial-b20-actor-state")),
            *mean_se(r.vs_straight("partial-b20-actor-state")),
            *_below_straight(r, "partial-b20-actor-state"),
            *_state_twin(r, "partial-b20-actor-state", "partial-b20-actor"),
            *mean_se(r.greedy("partial-b20-rmaddpg-gru-state")),
            *mean_se(r.vs_straight("partial-b20-rmaddpg-gru-state")),
            *_below_straight(r, "partial-b20-rmaddpg-gru-state"),
            *mean_se(r.greedy("partial-b20-rmaddpg-gru")),
            *_state_twin(r, "partial-b20-rmaddpg-gru-state", "partial-b20-rmaddpg-gru"),
        ),
    ),
    Claim(
        RESULTS,
        "the recurrent actor with the delay is where it was without ({:.1f}, {:+.1f} ± {:.1f} vs straight)",
        lambda r: (
            r.greedy("partial-b20-actor-delay2").mean(),
            *mean_se(r.vs_straight("partial-b20-actor-delay2")),
        ),
    ),
    Claim(
        RESULTS,
        "MADDPG / R-MADDPG / R-MADDPG with TD3's tricks {:.1f} / {:.1f} / {:.1f} on simple_spread_v4, {:.1f} "
        "/ {:.1f} / {:.1f} on simple_speaker_listener_v4, {:.1f} / {:.1f} / {:.1f} on simple_reference_v3, "
        "against random {:.1f}, {:.1f}, {:.1f}; every run above random by {:,} steps",
        lambda r: (
            *(r.mpe(task, learner)["mean"] for task in MPE_TASKS for learner in MPE_LEARNERS),
            *(r.json("mpe/summary.json")[task]["references"]["random team"] for task in MPE_TASKS),
            r.mpe_all_above(["random team"]),
        ),
    ),
    Claim(
        RESULTS,
        "R-MADDPG on speaker-listener: {:.1f} ± {:.1f}, one seed {:.1f})",
        lambda r: (
            *mean_se(r.mpe_early("simple_speaker_listener", "rmaddpg")),
            min(r.mpe_early("simple_speaker_listener", "rmaddpg")),
        ),
    ),
    Claim(
        RESULTS,
        "at each library's own settings ours {:.1f} ± {:.1f}, AgileRL's MADDPG {:.1f} ± {:.1f} ({:+.1f} ± "
        "{:.1f}); both at one shared setting {:.1f} ± {:.1f} against {:.1f} ± {:.1f} ({:+.1f} ± {:.1f})",
        lambda r: (*_like_for_like(r, "own"), *_like_for_like(r, "shared")),
    ),
    Claim(
        RESULTS,
        "sampled within {:.1f} of greedy; {:d} of AgileRL's {:d} policies never move (the action-0 team's "
        "return on every episode), none of ours; no run clearly above the nearest-landmark team ({:.1f}) at "
        "300,000",
        lambda r: (
            _sampled_gap(r),
            *_never_moving(r),
            _unbeaten_nearest(r)[0],
        ),
    ),
    Claim(
        RESULTS,
        "with 5 goal messages the recurrent actor ({:.1f} ± {:.1f}), R-MADDPG ({:.1f} ± {:.1f}) and GRU "
        "R-MADDPG ({:.1f} ± {:.1f}) close {:.0f}-{:.0%} of MADDPG's gap ({:.1f}) to the remembering team "
        "({:.1f})",
        lambda r: (
            *r.memory_ms(B5, "actor"),
            *r.memory_ms(B5, "rmaddpg"),
            *r.memory_ms(B5, "rmaddpg-gru"),
            *_range((r.memory(B5, a)["gap_closed"] for a in ("actor", "rmaddpg", "rmaddpg-gru")), True),
            r.memory(B5, "maddpg")["mean"],
            r.memory_reference(B5, "remembering team"),
        ),
    ),
    Claim(
        RESULTS,
        "with 100 memory cannot pay and every learner but RecurrentPPO ({:.0f} short) ends {:.0f}-{:.0f} "
        "short of the memoryless team",
        lambda r: (_short(r, B100, "rppo"), *_range(_short(r, B100, learner) for learner in OFF_POLICY)),
    ),
    Claim(
        RESULTS,
        "ties with the memoryless team ({:.1f}; MADDPG {:.1f} ± {:.1f}) but one slow LSTM R-MADDPG seed "
        "({:.1f})",
        lambda r: (
            r.memory_reference(B0, "memoryless"),
            *r.memory_ms(B0, "maddpg"),
            min(r.memory_seeds(B0, "rmaddpg")),
        ),
    ),
    Claim(
        RESULTS,
        "speaker-listener with the word heard once: recurrent critics and RecurrentPPO {:.1f} to {:.1f} "
        "against MADDPG {:.1f}, none reaching the memoryless team ({:.1f})",
        lambda r: (
            *_range(r.memory(SL, learner)["mean"] for learner in [*RECURRENT_CRITICS, "rppo"])[::-1],
            r.memory(SL, "maddpg")["mean"],
            r.memory_reference(SL, "memoryless"),
        ),
    ),
    Claim(
        RESULTS,
        "critic warmed, {:,} updates; authors' reward, partial, 20 messages; {:d} seeds of every setting): "
        "MADDPG ends {:.1f} ± {:.1f} per episode below straight; twin critics ({:+.1f} ± {:.1f} vs MADDPG), "
        "policy delay 2 ({:+.1f} ± {:.1f}) and 3-step targets ({:+.1f} ± {:.1f}) keep it as well, no better; "
        "TD3 whole ({:+.1f} ± {:.1f}), target smoothing ({:+.1f} ± {:.1f}), λ 0.8 ({:+.1f} ± {:.1f}) and "
        "PopArt ({:+.1f} ± {:.1f}; {:+.1f} ± {:.1f} with the critic's rate cut tenfold)",
        lambda r: (
            r.runs("fixed_point", "raw/arrival/*/seed*")[0]["updates"],
            min(len(r.runs("fixed_point", f"raw/arrival/{s}/seed*")) for s in ["maddpg", *FIXED_POINT]),
            *_fixed_point(r),
        ),
    ),
    Claim(
        RESULTS,
        "seeds 0-3): GRU R-MADDPG {:.1f} ± {:.1f}, {:.0%} of MADDPG's gap to the remembering team ({:.1f}) "
        "closed; LSTM R-MADDPG {:.1f} ± {:.1f} ({:.0%}; half the gap closed on {:d} seeds of {:d}); MADDPG "
        "{:.1f} ± {:.1f}, 4 stacked frames {:.1f} ± {:.1f}",
        lambda r: (
            *r.memory_ms(B1, "rmaddpg-gru"),
            r.memory(B1, "rmaddpg-gru")["gap_closed"],
            r.memory_reference(B1, "remembering team"),
            *r.memory_ms(B1, "rmaddpg"),
            r.memory(B1, "rmaddpg")["gap_closed"],
            *_half_gap(r, B1, "rmaddpg"),
            *r.memory_ms(B1, "maddpg"),
            *r.memory_ms(B1, "maddpg-fs4"),
        ),
    ),
    Claim(
        RESULTS,
        "(best: MADDPG {:.1f} ± {:.1f}, memoryless team {:.1f}; R-MADDPG {:.1f} ± {:.1f}, GRU {:.1f} ± "
        "{:.1f}, LSTM at {:,} steps {:.1f} ± {:.1f} over {:d} seeds)",
        lambda r: (
            *r.memory_ms(FIRST, "maddpg"),
            r.memory_reference(FIRST, "memoryless"),
            *r.memory_ms(FIRST, "rmaddpg"),
            *r.memory_ms(FIRST, "rmaddpg-gru"),
            r.memory_runs(LONG, "rmaddpg")[0]["steps"],
            *r.memory_ms(LONG, "rmaddpg"),
            r.memory(LONG, "rmaddpg")["seeds"],
        ),
    ),
    Claim(
        RESULTS,
        "RecurrentPPO (shared LSTM) has not started learning ({:.1f} / {:.1f}, policy entropy {:.0f}-{:.0%} "
        "of uniform)",
        lambda r: (
            r.memory(FIRST, "rppo")["mean"],
            r.memory(B1, "rppo")["mean"],
            *_range((run["entropy"] / run["uniform_entropy"] for run in _ppo_arrival(r)), True),
        ),
    ),
    Claim(
        RESULTS,
        "{:,} steps, seed {:d}): greedy team distance / difference trained {:.3f} / {:.3f}, random {:.3f} / "
        "{:.3f}, scripted straight-to-goal {:.3f} / {:.3f}",
        lambda r: (r.json(DEMO)["steps_run"], r.json(DEMO)["settings"]["seed"], *_demo(r)),
    ),
    Claim(
        RESULTS,
        "against MADDPG the recurrent actor {:+.1f} ± {:.1f}, the recurrent critic {:+.1f} ± {:.1f}, "
        "R-MADDPG {:+.1f} ± {:.1f}; no partial-observation learner beats walking straight to the goal "
        "({:.1f}; MADDPG {:.1f})",
        lambda r: (
            *(v for a in ("actor", "critic", "rmaddpg") for v in _vs_maddpg(r, f"partial-b20-{a}")),
            r.paper_reference("straight").mean(),
            r.greedy("partial-b20-maddpg").mean(),
        ),
    ),
    Claim(
        RESULTS,
        "MADDPG is level with walking straight: {:+.1f} ± {:.1f} per episode (seeds 0-3: {:+.1f}, {:+.1f}, "
        "{:+.1f}, {:+.1f}), {:+.1f} ± {:.1f} over partial-observation MADDPG",
        lambda r: (
            *mean_se(r.vs_straight("full-b20-maddpg")),
            *r.vs_straight("full-b20-maddpg"),
            *_vs_maddpg(r, "full-b20-maddpg"),
        ),
    ),
    Claim(
        RESULTS,
        "under the paper's reward every level (full information, memory, memoryless, straight) costs {:.4f} "
        "per step",
        lambda r: (_paper_bound(r),),
    ),
    Claim(
        RESULTS,
        "full information is worth {:.3f} per step over walking straight, memory without messages {:.3f}",
        lambda r: tuple(r.bound("straight") - r.bound(level) for level in ("full", "memory")),
    ),
    Claim(
        RESULTS,
        "reward, {:d} paired episodes): waiting for the teammate with full information beats walking "
        "straight by {:+.1f} ± {:.1f} per episode (2 agents), {:+.1f} ± {:.1f} (3), {:+.1f} ± {:.1f} (4); ± "
        "over episodes",
        lambda r: (
            len(r.paper_reference("straight")),
            *r.paired("wait"),
            *r.paired("wait", 3),
            *r.paired("wait", 4),
        ),
    ),
    Claim(
        RESULTS,
        "it costs MADDPG {:.0f} per episode, the recurrent actor {:.0f}, the recurrent critics replaying "
        "whole episodes {:.0f}-{:.0f}, but the recurrent critics trained as the authors' were (single steps "
        "from stored LSTM states) only {:.0f} and {:.0f}",
        _bug_costs,
    ),
    Claim(
        RESULTS,
        "MADDPG and the recurrent critic end {:.1f}-{:.1f}x worse than walking straight",
        lambda r: _range(
            r.n_agents_ratio(a, n) for a in ("partial-b20-maddpg", "partial-b20-critic") for n in (3, 4)
        ),
    ),
    Claim(
        RESULTS,
        "soft - one-hot greedy return on arrival: R-MADDPG {:+.1f} ± {:.1f}, recurrent critic {:+.1f} ± "
        "{:.1f} (± two s.e.)",
        lambda r: (*r.soft_vs_one_hot("rmaddpg"), *r.soft_vs_one_hot("critic")),
    ),
    Claim(
        RESULTS,
        "on simple_spread {:+.1f} ± {:.1f} (two s.e.)",
        lambda r: r.cell("action_encoding/results.md", "soft - one-hot", "greedy (20 fixed episodes)"),
    ),
    Claim(
        RESULTS,
        "**Tuned zoo entry** (lr {:.4f}, tau {:.3f}, batch {:d}) against the paper's defaults at {:,} steps, "
        "{:d} seeds: team distance {:.2f} ± {:.2f} against {:.2f} ± {:.2f} (± std)",
        lambda r: (
            r.json(ZOO)["arms"]["tuned"]["learning_rate"],
            r.json(ZOO)["arms"]["tuned"]["tau"],
            r.json(ZOO)["arms"]["tuned"]["batch_size"],
            r.json(ZOO)["n_timesteps"],
            len(r.json(ZOO)["seeds"]),
            *(
                r.json(ZOO)["summary"][arm]["final_team_dist"][k]
                for arm in ("tuned", "paper")
                for k in ("mean", "std")
            ),
        ),
    ),
    Claim(
        RESULTS,
        "(fix - committed: {:+.1f} to {:+.1f}, two s.e. {:.1f}-{:.1f})",
        lambda r: (
            *_range(r.critic_fix(a)[0] for a in CRITIC_FIX),
            *_range(r.critic_fix(a)[1] for a in CRITIC_FIX),
        ),
    ),
    Claim(
        RESULTS,
        "(channel - hidden between {:+.1f} and {:+.1f}, each within two s.e.) and recurrence does not stand "
        "out (R-MADDPG - MADDPG {:+.1f} ± {:.1f} hidden, {:+.1f} ± {:.1f} with the channel; two s.e.) at "
        "{:,} steps",
        lambda r: (
            *_range(_spread(r, "channel - hidden")),
            *_spread(r, "vs MADDPG, hidden", ["R-MADDPG"]),
            *_spread(r, "vs MADDPG, channel", ["R-MADDPG"]),
            r.report_setting(SPREAD, "timesteps"),
        ),
    ),
    Claim(
        RESULTS,
        "every learner walks to the goal (team distance {:.3f}-{:.3f}, walking straight {:.3f})",
        lambda r: (
            *_range(
                r.paper_reward(f"partial-b20-{arch}").mean()
                for arch in ("maddpg", "actor", "critic", "rmaddpg")
            ),
            *r.cell("paper/results.md", "greedy: distance", "scripted: straight to the goal, silent"),
        ),
    ),
    # docs/results/mpe.md.
    Claim(
        MPE_PAGE,
        "({:+.1f} to {:+.1f} over random)",
        lambda r: _range(
            r.mpe(task, learner)["vs_random"][0] for task in MPE_TASKS for learner in MPE_LEARNERS
        ),
    ),
    Claim(
        MPE_PAGE,
        "{:+.1f} ± {:.1f} on spread, {:+.1f} ± {:.1f} on speaker-listener, {:+.1f} ± {:.1f} on reference; "
        "TD3's tricks change R-MADDPG by at most {:.1f}",
        lambda r: (
            *(v for task in MPE_TASKS for v in r.mpe(task, "rmaddpg")["vs_maddpg"]),
            max(abs(r.mpe(task, "rmatd3")["mean"] - r.mpe(task, "rmaddpg")["mean"]) for task in MPE_TASKS),
        ),
    ),
    Claim(MPE_PAGE, "each mover playing its most common move in {:.0f}-{:.0%} of steps", _greedy_share),
    Claim(
        MPE_PAGE,
        "drifts far ({:.1f} greedy; the others {:.1f} to {:.1f})",
        lambda r: (
            min(r.mpe_early("simple_speaker_listener", "rmaddpg")),
            *_range(sorted(r.mpe_early("simple_speaker_listener", "rmaddpg"))[1:])[::-1],
        ),
    ),
    Claim(
        MPE_PAGE,
        "Every run is above both reference teams by {:,} steps and stays there ({:d} of the {:d} runs by "
        "60,000)",
        lambda r: (
            r.mpe_all_above(MPE_UNSCRIPTED),
            r.mpe_above(60_000, MPE_UNSCRIPTED),
            len(r.mpe_runs()),
        ),
    ),
    Claim(
        MPE_PAGE,
        "ours {:.1f} ± {:.1f} against {:.1f} ± {:.1f} at each library's own settings, {:.1f} ± {:.1f} "
        "against {:.1f} ± {:.1f} at one shared setting; {:d} of AgileRL's {:d} policies never move",
        lambda r: (
            *_like_for_like(r, "own")[:4],
            *_like_for_like(r, "shared")[:4],
            *_never_moving(r),
        ),
    ),
    Claim(
        README,
        "GRU R-MADDPG with a state critic {:.1f} ± {:.1f} against {:.1f} ± {:.1f} with the observation "
        "critic ({:+.1f} ± {:.1f}), R-MADDPG {:.1f} ± {:.1f} against {:.1f} ± {:.1f}, MADDPG {:.1f} ± {:.1f} "
        "against {:.1f} ± {:.1f}",
        lambda r: (
            *r.memory_ms(B1, "rmaddpg-gru-state"),
            *r.memory_ms(B1, "rmaddpg-gru"),
            *r.memory_vs(B1, "rmaddpg-gru-state", "rmaddpg-gru"),
            *(
                value
                for name in ("rmaddpg", "maddpg")
                for s in ("-state", "")
                for value in r.memory_ms(B1, name + s)
            ),
        ),
    ),
    Claim(
        README,
        "heads for the landmarks' centroid ({:.1f}; the best, GRU R-MADDPG with a state critic, {:.1f} ± "
        "{:.1f})",
        lambda r: (
            r.memory_reference(SL, "memoryless"),
            *only_if(
                r.memory_ms(SL, "rmaddpg-gru-state"),
                max(MEMORY_LEARNERS, key=lambda name: r.memory_ms(SL, name)[0]) == "rmaddpg-gru-state",
                "GRU R-MADDPG with a state critic as the best learner on speaker-listener",
            ),
        ),
    ),
    Claim(
        RESULTS,
        "GRU R-MADDPG with a state critic {:.1f} ± {:.1f} against {:.1f} ± {:.1f} with the observation "
        "critic, MADDPG {:.1f} ± {:.1f} against {:.1f} ± {:.1f}; on the speaker-listener memory task every "
        "learner ends level with or below the centroid team ({:.1f}; best GRU R-MADDPG with a state critic "
        "{:.1f} ± {:.1f})",
        lambda r: (
            *(
                v
                for name in ("rmaddpg-gru-state", "rmaddpg-gru", "maddpg-state", "maddpg")
                for v in r.memory_ms(B1, name)
            ),
            r.memory_reference(SL, "memoryless"),
            *r.memory_ms(SL, "rmaddpg-gru-state"),
        ),
    ),
    # The state critics on first-step, from the memory study's summary (README.md and the results page):
    # mean ± s.e. over seeds, the share of MADDPG's gap closed and its range over seeds.
    *(
        Claim(
            file,
            text,
            lambda r, with_margin=with_margin: tuple(
                value
                for name in ("rmaddpg-gru-state", "rmaddpg-state", "actor-state", "maddpg-state")
                for entry in (r.json("memory/summary.json")["first-step"]["learners"][name],)
                for value in (
                    entry["mean"],
                    entry["se"],
                    # the README gives the best learner's margin over MADDPG too
                    *(
                        (entry["vs_maddpg"], entry["vs_maddpg_se"])
                        if with_margin and name == "rmaddpg-gru-state"
                        else ()
                    ),
                    entry["gap_closed"],
                    min(entry["gap_closed_per_seed"]),
                    max(entry["gap_closed_per_seed"]),
                )
            ),
        )
        for file, text, with_margin in (
            (
                README,
                "critic {:.1f} ± {:.1f} ({:+.1f} ± {:.1f} over MADDPG; {:.0%} of MADDPG's gap to the "
                "remembering team closed, {:.0%}-{:.0%} per seed), with LSTMs {:.1f} ± {:.1f} ({:.0%}; "
                "{:.0%}-{:.0%}), a recurrent actor with a state MLP critic {:.1f} ± {:.1f} ({:.0%}; "
                "{:.0%}-{:.0%}), while MADDPG with a state critic stays memoryless ({:.1f} ± {:.1f}, {:.0%}; "
                "{:.0%}-{:.0%})",
                True,
            ),
            (
                RESULTS,
                "GRU cells and a state critic {:.1f} ± {:.1f} ({:.0%} of the gap closed; {:.0%}-{:.0%} per "
                "seed), with LSTMs {:.1f} ± {:.1f} ({:.0%}; {:.0%}-{:.0%}), a recurrent actor with a state "
                "MLP critic {:.1f} ± {:.1f} ({:.0%}; {:.0%}-{:.0%}), MADDPG with a state critic {:.1f} ± "
                "{:.1f} ({:.0%}; {:.0%}-{:.0%})",
                False,
            ),
        )
    ),
    # The field study's first run (benchmarks/results/field/summary.json).
    *(
        Claim(
            file,
            text,
            lambda r, references=references, peer=peer: (
                *_field("rmaddpg", r)[:2],
                *_field("rmaddpg", r)[2],
                min(_field("rmaddpg", r)[3]),
                max(_field("rmaddpg", r)[3]),
                *(
                    r.json("field/summary.json")["simple_speaker_listener"]["references"][team]
                    for team in ("listener ignores the word", "speaker names the goal")
                    if references
                ),
                *(f(_field("rmaddpg", r)[k]) for k in (4, 5) for f in (min, max)),
                *_peer(r, *peer),
            ),
        )
        for file, text, references, peer in (
            (
                README,
                "{:.1f} ± {:.1f} (seeds {:.1f}, {:.1f}, {:.1f}, {:.1f}), {:.0%}-{:.0%} of the way from the "
                "listener that ignores the word to the team that talks, past their midpoint at {:,} to {:,} "
                "steps ({:.0f} to {:.0f} s of training on one core). The field's own learner beside it, "
                "EPyMARL's MADDPG at its own settings (GRU actors, one env; "
                "`benchmarks/speed/epymarl_maddpg.py` in EPyMARL's venv, seed 0, evaluated on the same "
                "episodes), passed the midpoint sooner in steps, at {:,}, and later in training time, "
                "{:,.0f} s, and ends at {:.1f} ({:.0%} of the way; one seed, {:,.0f} s of training against "
                "R-MADDPG's median {:,.0f} s, each beside one other training run on the 2 cores): R-MADDPG's "
                "time to the midpoint over the peer's is {:.2f} in steps and {:.2f} in training seconds",
                False,
                (
                    "steps",
                    "seconds",
                    "final",
                    "share",
                    "train_s",
                    "ours_train_s",
                    "ratio_steps",
                    "ratio_seconds",
                ),
            ),
            (
                RESULTS,
                "{:.1f} ± {:.1f} over 4 seeds ({:.1f}, {:.1f}, {:.1f}, {:.1f}), {:.0%}-{:.0%} of the way "
                "from the listener that ignores the word ({:.1f}) to the team that talks ({:.1f}); their "
                "midpoint passed at {:,} to {:,} steps, {:.0f} to {:.0f} s of training. EPyMARL's MADDPG at "
                "its own settings (GRU actors, one env, seed 0, same episodes): {:.1f} at 2,000,000 steps "
                "({:.0%}), midpoint at {:,} steps, {:,.0f} s of training; ours over the peer's time to the "
                "midpoint {:.2f} in steps, {:.2f} in training seconds",
                True,
                ("final", "share", "steps", "seconds", "ratio_steps", "ratio_seconds"),
            ),
        )
    ),
    # The field study on spread and reference (benchmarks/results/field/summary.json and channel.json).
    Claim(
        README,
        "R-MADDPG ends at {:.1f} ± {:.1f} over 4 seeds ({:.1f}, {:.1f}, {:.1f}, {:.1f}), above the team "
        "whose agents each head for their nearest landmark ({:.1f}) on every seed and {:.0%}-{:.0%} of the "
        "way to the team on distinct landmarks ({:.1f}), still rising at 2,000,000 steps. On reference, on "
        "each agent's own reward R-MADDPG ends below the team that ignores the channel: {:.1f} against "
        "{:.1f} (seed 0). Its words name the goals in part ({:.2f} bits between the goal an agent sees and "
        "the word it says, {:.2f} for the team that talks) but the agents do not go where they are told "
        "({:.0%} end nearest their own goal, {:.0%} for the team that ignores the channel;",
        lambda r: only_if(
            _spread_and_reference(
                r,
                *("spread", "nearest", "spread_shares", "distinct", "own", "ignore"),
                *("own_mi", "talk_mi", "own_at", "ignore_at"),
            ),
            min(_field("rmaddpg", r, "simple_spread")[3]) > 0
            and _field("rmaddpg", r, "simple_reference")[0]
            < _field_team(r, "simple_reference", "ignore the channel"),
            "every spread seed above the nearest-landmark team, reference below the channel-ignoring team",
        ),
    ),
    Claim(
        README,
        "R-MADDPG ends above the team that ignores the channel on every seed: {:.1f} ± {:.1f} over 4 seeds "
        "({:.1f}, {:.1f}, {:.1f}, {:.1f}), {:.0%}-{:.0%} of the way to the team that talks ({:.1f}). Its "
        "channel emerges late: its curve first passes the team that ignores the channel at {:,} to {:,} "
        "steps, and at 2,000,000 its words carry {:.2f}-{:.2f} bits and {:.0%}-{:.0%} of the agents end "
        "nearest their own goal.",
        lambda r: only_if(
            _spread_and_reference(r, "team", "team_shares", "talk", "team_passing", "team_mi", "team_at"),
            min(_field("rmaddpg-team", r, "simple_reference")[3]) > 0,
            "every team-reward seed above the channel-ignoring team",
        ),
    ),
    Claim(
        README,
        "it ends at {:.1f} ± {:.1f} over 4 seeds ({:.1f}, {:.1f}, {:.1f}, {:.1f}), {:.0%}-{:.0%} of the way, "
        "{:.1f} ± {:.1f} above the team reward alone, past the team that ignores the channel at {:,} to {:,} "
        "steps, its words carrying {:.2f}-{:.2f} bits and {:.0%}-{:.0%} of its agents ending at their own "
        "goal.",
        lambda r: only_if(
            _spread_and_reference(
                r, "nstep", "nstep_shares", "nstep_gain", "nstep_passing", "nstep_mi", "nstep_at"
            ),
            (gain := _spread_and_reference(r, "nstep_gain"))[0] > 2 * gain[1],
            "3-step targets above the team reward alone by more than 2 s.e. over seeds",
        ),
    ),
    Claim(
        RESULTS,
        "spread {:.1f} ± {:.1f} over 4 seeds ({:.1f}, {:.1f}, {:.1f}, {:.1f}), {:.0%}-{:.0%} of the way from "
        "the team whose agents head for their nearest landmark ({:.1f}) to the team on distinct landmarks "
        "({:.1f}); reference on each agent's own reward {:.1f} (seed 0), below the team that ignores the "
        "channel ({:.1f}), its agents at their own goal in {:.0%} of episodes; every agent on the team's "
        "reward (`TeamReward`, as EPyMARL trains) {:.1f} ± {:.1f} over 4 seeds ({:.1f}, {:.1f}, {:.1f}, "
        "{:.1f}), {:.0%}-{:.0%} of the way to the team that talks ({:.1f}); with 3-step targets as well "
        "{:.1f} ± {:.1f} ({:.1f}, {:.1f}, {:.1f}, {:.1f}), {:.0%}-{:.0%}",
        lambda r: _spread_and_reference(
            r,
            *("spread", "spread_shares", "nearest", "distinct", "own", "ignore", "own_at"),
            *("team", "team_shares", "talk", "nstep", "nstep_shares"),
        ),
    ),
    # The grid-world study's first runs (benchmarks/results/gridworlds/summary.json): one seed each.
    *(
        Claim(
            file,
            "(`Foraging-2s-8x8-2p-2f-coop-v3`, sight 2) R-MADDPG's team return is {:.3f} ({:.3f} in "
            "EPyMARL's units), {:.1f} times the greedy forager's ({:.3f}), MADDPG's {:.3f}; on the warehouse "
            "(`rware-tiny-2ag-v2`) MADDPG {:.3f} against the random team's {:.3f}",
            _gridworlds,
        )
        for file in (README, RESULTS)
    ),
    # The zoo's fault benchmark (benchmarks/results/faults/zoo.json).
    Claim(
        RESULTS,
        "journal file {:d} kills ({:d} mid-trial), {:d} complete trials, {:d} lost, {:d} run twice, {:d} "
        "left running or waiting; PostgreSQL {:d} kills ({:d} mid-trial), {:d} complete, {:d} lost, {:d} run "
        "twice, {:d} left running or waiting. On each, {:d} sets of params were killed, {:d} (journal) and "
        "{:d} (PostgreSQL) of them three times",
        lambda r: (
            *(
                r.json("faults/zoo.json")[storage][key]
                for storage in ("journal", "postgresql")
                for key in (
                    "kills",
                    "kills_mid_trial",
                    "finished",
                    "lost",
                    "duplicated",
                    "left_running_or_waiting",
                )
            ),
            only_if(
                r.json("faults/zoo.json")["journal"]["killed_params"],
                r.json("faults/zoo.json")["journal"]["killed_params"]
                == r.json("faults/zoo.json")["postgresql"]["killed_params"],
                "as many sets of params killed on each storage",
            ),
            r.json("faults/zoo.json")["journal"]["given_up_at_max_retry"],
            r.json("faults/zoo.json")["postgresql"]["given_up_at_max_retry"],
        ),
    ),
    # The resumable-run fault benchmark (benchmarks/results/faults/kills_50.json).
    Claim(
        RESULTS,
        "{:d} kills, {:d} of them during a checkpoint write, none left no usable checkpoint",
        lambda r: only_if(
            (r.json("faults/kills_50.json")["kills"], r.json("faults/kills_50.json")["during_write"]),
            r.json("faults/kills_50.json")["no_usable_checkpoint"] == 0
            and r.json("faults/kills_50.json")["bit_identical"],
            "every kill leaving a usable checkpoint and bit-identical final weights",
        ),
    ),
    # The levers pilot's update-rate runs (benchmarks/results/comm_levers/results.md).
    Claim(
        RESULTS,
        "R-MADDPG passes the midpoint at {:,.0f} steps on each of 3 seeds (the peer at {:,.0f} on its one "
        "seed, hard targets at 0.01 updates per step at {:,.0f} to {:,.0f}), after {:.0f} to {:.0f} s of "
        "training, and ends at {:.1f} ± {:.1f} ({:.1f}, {:.1f}, {:.1f}; {:.0%}-{:.0%} of the way)",
        lambda r: (
            _utd(r)[0],
            _peer(r, "steps")[0],
            *_range(_field("rmaddpg", r, "simple_speaker_listener")[4]),
            *_utd(r)[1:],
        ),
    ),
    # The zoo's speaker-listener entry in the field study (benchmarks/results/field/summary.json, split.json).
    *(
        Claim(
            file,
            "R-MADDPG ends at {:.1f} ± {:.1f} over 4 seeds ({:.1f}, {:.1f}, {:.1f}, {:.1f}), {:.0%}-{:.0%} "
            "of the way from the listener that ignores the word to the team that talks, past their midpoint "
            "at {:,.0f} to {:,.0f} steps, after {:.0f} to {:.0f} s of training: its time to the midpoint "
            "over the peer's is {:.2f} in steps and {:.2f} in training seconds",
            lambda r: _zoo_talk(r, "final", "shares", "midpoint", "seconds", "ratio"),
        )
        for file in (README, RESULTS)
    ),
    Claim(
        README,
        "Four times the updates cost {:,.0f} s of training per run against {:,.0f} s. It does not reach the "
        "team that talks ({:.1f}) within 500,000 steps: its best curve point by 504,000 is {:.1f} (100 fixed "
        "episodes). The word is there by then (at 302,400 steps every seed's listener ends at the goal in "
        "at least {:.0%} of the episodes)",
        lambda r: only_if(
            (
                *_zoo_talk(r, "train_s"),
                talk := _field_team(r, "simple_speaker_listener", "speaker names the goal"),
                best := _zoo_talk(r, "best_504k")[0],
                *_zoo_talk(r, "at_goal_300k"),
            ),
            best < talk,
            "every curve point by 504,000 steps below the team that talks",
        ),
    ),
    *(
        Claim(
            file,
            "brings every seed's team to the talking team's return, {:.2f} (`python -m "
            "benchmarks.studies.field split`), so the whole gap left, {:.2f} to {:.2f}, is the learned "
            "listener's",
            _split,
        )
        for file in (README, RESULTS)
    ),
    Claim(
        README,
        "3-step targets (the word acts one step after it is said) end at {:.1f} ({:.0%} of the way from the "
        "listener that ignores the word to the team that talks, past the midpoint at {:,.0f} steps), hard "
        "target updates every 50 updates at {:.1f} ({:.0%}, at {:,.0f}) and a learning rate of 0.01 at "
        "{:.1f} ({:.0%}, at {:,.0f}), where the MPE study's settings end at {:.1f} ({:.0%}:",
        lambda r: tuple(
            value
            for lever, columns in (
                ("nstep-3", ("final", "share", "to midpoint")),
                ("hard-targets", ("final", "share", "to midpoint")),
                ("lr-0.01", ("final", "share", "to midpoint")),
                ("base", ("final", "share")),
            )
            for column in columns
            for value in _percent(r.cell(LEVERS_REPORT, column, lever), column == "share")
        ),
    ),
    # docs/results/comm_spread.md, from the study's REPORT.md.
    Claim(
        SPREAD_PAGE,
        "All four learners end between {:.1f} and {:.1f}, against {:.1f} for a random team",
        lambda r: (
            *_range(
                r.cell(SPREAD, column, row)[0] for row in SPREAD_LEARNERS for column in ("hidden", "channel")
            ),
            r.cell(SPREAD, "hidden", "random team")[0],
        ),
    ),
    Claim(
        SPREAD_PAGE,
        "is ahead of plain MADDPG by {:+.1f} ± {:.1f}, because plain MADDPG does slightly *worse* with the "
        "channel than without it ({:+.1f} ± {:.1f})",
        lambda r: (
            *_spread(r, "vs MADDPG, channel", ["MADDPG, 4 stacked frames"]),
            *_spread(r, "channel vs hidden", ["MADDPG"]),
        ),
    ),
    Claim(
        SPREAD_PAGE,
        "Channel minus hidden: MADDPG {:+.1f} ± {:.1f}, stacked frames {:+.1f} ± {:.1f}, R-MADDPG {:+.1f} ± "
        "{:.1f}, recurrent critic {:+.1f} ± {:.1f}",
        lambda r: _spread(r, "channel vs hidden"),
    ),
    Claim(
        SPREAD_PAGE,
        "nearly all of their 10 messages ({:.1f}-{:.1f} per episode)",
        lambda r: _range(_spread(r, "messages / episode")),
    ),
    Claim(
        SPREAD_PAGE,
        "(R-MADDPG - MADDPG: {:+.1f} ± {:.1f} without the channel, {:+.1f} ± {:.1f} with it), and the "
        "recurrent critic alone is level with MADDPG ({:+.1f} ± {:.1f}, {:+.1f} ± {:.1f})",
        lambda r: tuple(
            v
            for row in ("R-MADDPG", "recurrent critic")
            for column in ("vs MADDPG, hidden", "vs MADDPG, channel")
            for v in _spread(r, column, [row])
        ),
    ),
    Claim(
        SPREAD_PAGE,
        "the lead is {:+.1f} ± {:.1f} and {:+.1f} ± {:.1f}",
        lambda r: (
            *_spread(r, "vs MADDPG, hidden", ["R-MADDPG"]),
            *_spread(r, "vs MADDPG, channel", ["R-MADDPG"]),
        ),
    ),
    Claim(
        SPREAD_PAGE,
        "At 480 episodes R-MADDPG led MADDPG by {:+.1f} ± {:.1f} (hidden) and {:+.1f} ± {:.1f} (channel)",
        lambda r: tuple(
            v
            for task in ("hidden-t12000", "channel-t12000")
            for v in np.multiply(versus(r.spread(task, "rmaddpg"), r.spread(task, "maddpg")), (1, 2))
        ),
    ),
    Claim(
        SPREAD_PAGE,
        "its hidden row moved from {:.1f} to {:.1f}",
        lambda r: (r.spread("hidden-t12000", "maddpg").mean(), r.cell(SPREAD, "hidden", "MADDPG")[0]),
    ),
    # FINDINGS.md: what memory and messages are worth (the radial model's bounds under both rewards).
    *(
        Claim(
            FINDINGS,
            f"| {label} | {{:.4f}} | {{:.4f}} |",
            lambda r, level=level: (r.bound(level), r.bound(level, "paper")),
        )
        for level, label in BOUND_LEVELS.items()
    ),
    Claim(
        FINDINGS,
        "Under the paper's reward all four levels cost the same",
        lambda r: only_if(
            (), not np.isnan(_paper_bound(r)), "the four levels' costs alike under the paper's reward"
        ),
    ),
    Claim(
        FINDINGS,
        "full information is worth {:.3f} per step ({:.1f} per episode) over walking straight, memory "
        "without messages {:.3f} ({:.1f})",
        lambda r: tuple(
            v
            for level in ("full", "memory")
            for gap in (r.bound("straight") - r.bound(level),)
            for v in (gap, 100 * gap)
        ),
    ),
    Claim(
        FINDINGS,
        "our memoryless descent gains only {:.4f} over straight",
        lambda r: (r.bound("straight") - r.bound("memoryless"),),
    ),
    Claim(
        FINDINGS,
        "Gaps at 4 cells per step: full-straight {:.3f} (audit 0.116), memory-straight {:.3f} (audit 0.052)",
        lambda r: tuple(r.bound("straight") - r.bound(level) for level in ("full", "memory")),
    ),
    # FINDINGS.md: the scripted teams (original-reward/references-*.npz, references-paper-n2-e1000.npz).
    Claim(
        FINDINGS,
        "### Scripted teams on the env ({:d} paired episodes",
        lambda r: (len(r.paper_reference("straight")),),
    ),
    *(
        Claim(
            FINDINGS,
            f"| {n} | {{:.1f}} | {{:.1f}} | {{:+.1f}} ± {{:.1f}} | {{:.1f}} |",
            lambda r, n=n: (
                r.paper_reference("straight", n).mean(),
                r.paper_reference("wait", n).mean(),
                *r.paired("wait", n),
                r.paper_reference("random", n).mean(),
            ),
        )
        for n in (2, 3, 4)
    ),
    Claim(
        FINDINGS,
        "waiting trades Σd² ({:.3f} -> {:.3f} per step) for a much smaller 2|Δd| ({:.3f} -> {:.3f}): the "
        "waiting team's Euclidean team distance is *larger* than walking straight's",
        lambda r: only_if(
            tuple(
                r.paper_reference(team, measure=m).mean()
                for m in ("sq_dist", "diff2")
                for team in ("straight", "wait")
            ),
            r.paper_reference("wait", measure="team_dist").mean()
            > r.paper_reference("straight", measure="team_dist").mean(),
            "a larger team distance waiting than walking straight",
        ),
    ),
    Claim(
        FINDINGS,
        "the same waiting team is slightly worse than walking straight ({:.1f} vs {:.1f}, paired difference "
        "{:+.1f} ± {:.2f};",
        lambda r: (
            r.paper_reference("wait", reward="paper").mean(),
            r.paper_reference("straight", reward="paper").mean(),
            *r.paired("wait", reward="paper"),
        ),
    ),
    Claim(
        FINDINGS,
        "waiting is worth far more ({:+.1f}, {:+.1f})",
        lambda r: (r.paired("wait", 3)[0], r.paired("wait", 4)[0]),
    ),
    Claim(
        FINDINGS,
        "{:.1f} per episode better than walking straight on the same episodes, close to the radial model's "
        "value of full information ({:.1f})",
        lambda r: (r.paired("wait")[0], 100 * (r.bound("straight") - r.bound("full"))),
    ),
    # FINDINGS.md: the authors' bug (its runs in original-reward/raw.zip).
    Claim(FINDINGS, "Seeds {:d}-{:d} of all {:d} configurations ({:d} runs) have finished", _bug_configs),
    Claim(
        FINDINGS,
        "Greedy return on {:d} paired episodes, mean ± std over",
        lambda r: (_paired_episodes(r),),
    ),
    Claim(
        FINDINGS,
        "mean ± std over the {:d} seeds; *vs straight* (in",
        lambda r: (_seeds(r, BUG_CONFIGS),),
    ),
    *(
        Claim(
            FINDINGS,
            f"| {label} | " + " | ".join(["{:.1f} ± {:.1f}", "{:.1f} ± {:.1f}", "{:.0f}"] * 2) + " |",
            _bug_row(arch),
        )
        for label, arch in BUG_ROWS.items()
    ),
    Claim(
        FINDINGS,
        "| *straight to the goal (scripted)* | {:.1f} | {:.1f} | | {:.1f} | {:.1f} | |",
        lambda r: (r.paper_reference("straight").mean(),) * 4,
    ),
    Claim(
        FINDINGS,
        "| *wait for teammate (scripted, full information)* | | | | {:.1f} | {:.1f} | |",
        lambda r: (r.paper_reference("wait").mean(),) * 2,
    ),
    Claim(
        FINDINGS,
        "loses {:.0f}-{:.0f} per episode",
        lambda r: _range(r.bug_cost(f"partial-b20-{arch}") for arch in STORED_OBSERVATIONS),
    ),
    Claim(
        FINDINGS,
        "(d_1 {:.2f}-{:.2f} against d_0 {:.2f}-{:.2f})",
        lambda r: (
            *_range(_bug_measures(r, "greedy_agent1_dist", STORED_OBSERVATIONS)),
            *_range(_bug_measures(r, "greedy_agent0_dist", STORED_OBSERVATIONS)),
        ),
    ),
    Claim(
        FINDINGS,
        "state stored at acting time, lose {:.0f} and {:.0f}:",
        lambda r: tuple(r.bug_cost(f"partial-b20-{arch}") for arch in STORED_STATE),
    ),
    Claim(
        FINDINGS,
        "MADDPG and the recurrent actor sit at {:.1f} / {:.1f} and {:.1f} / {:.1f}, the stored-state "
        "recurrent critic at {:.2f} / {:.2f} and R-MADDPG at {:.2f} / {:.2f}",
        lambda r: tuple(
            -v
            for arch in ("maddpg", "actor", *STORED_STATE)
            for v in _bug_measures(r, "greedy_sq_dist", [arch]) + _bug_measures(r, "greedy_diff2", [arch])
        ),
    ),
    Claim(
        FINDINGS,
        "the recurrent critics near -0.6), over {:d} seeds",
        lambda r: (
            _seeds(r, [f"partial-b20-{arch}-authorsbug" for arch in ("maddpg", "actor", *STORED_STATE)]),
        ),
    ),
    Claim(
        FINDINGS,
        "Under full observation the bug costs far less ({:.0f}-{:.0f})",
        lambda r: _range(r.bug_cost(f"full-b20-{arch}") for arch in BUG_ROWS.values()),
    ),
    Claim(
        FINDINGS,
        "(partial: {:.1f} / {:.1f} against {:.1f} / {:.1f} for whole episodes) and the steadiest between "
        "seeds (std {:.1f}-{:.1f} against {:.0f}-{:.0f}); whole-episode R-MADDPG varies most",
        _replay_steadier,
    ),
    # FINDINGS.md: the authors' bug's replay claim, then the decisive run.
    Claim(
        FINDINGS,
        "with the authors' replay ({:.1f} ± {:.1f} and {:.1f} ± {:.1f} vs straight, standard errors over "
        "seeds), under full observation the recurrent critic with that replay ({:.1f} ± {:.1f}). With full "
        "information a scripted team that waits is {:.1f} ± {:.1f} (over episodes)",
        lambda r: (
            *(
                v
                for config in ("partial-b20-critic", "partial-b20-rmaddpg", "full-b20-critic")
                for v in mean_se(r.vs_straight(f"{config}-single-stored", AUTHORS_BUG))
            ),
            *r.paired("wait"),
        ),
    ),
    *(
        Claim(
            FINDINGS,
            f"| {label} | 0-3 | {{:.1f}} ± {{:.1f}} ({', '.join(['{:.1f}'] * 4)}) | {{:+.1f}} ± {{:.1f}} | "
            + ("|" if config == "partial-b20-maddpg" else "{:+.1f} ± {:.1f} |")
            + f" {{:,.0f}}{' (CPU {:,.0f})' if cpu else note}, {{:,.0f}}, {{:,.0f}}, {{:,.0f}} s |",
            _decisive_row(config, cpu),
        )
        for label, config, cpu, note in [
            ("MADDPG, partial", "partial-b20-maddpg", True, ""),
            ("recurrent actor, partial", "partial-b20-actor", False, " (two sessions)"),
            ("recurrent critic, partial", "partial-b20-critic", False, ""),
            ("R-MADDPG, partial", "partial-b20-rmaddpg", False, ""),
            ("MADDPG, full observation (control)", "full-b20-maddpg", False, ""),
        ]
    ),
    Claim(
        FINDINGS,
        "| *straight to the goal / wait for teammate (full information)* | | {:.1f} / {:.1f} | 0 / {:+.1f} ± "
        "{:.1f} | | |",
        lambda r: (r.paper_reference("straight").mean(), r.paper_reference("wait").mean(), *r.paired("wait")),
    ),
    Claim(
        FINDINGS,
        "the full-observation control does on {:d} seeds of {:d} ({:+.1f}, {:+.1f} and {:+.1f} per episode; "
        "seed 1 {:+.1f}), {:+.1f} ± {:.1f} over all four (standard error over seeds: not resolved; ± {:.1f} "
        "over the episodes of the seed-averaged team)",
        lambda r: (
            *r.above_straight("full-b20-maddpg"),
            *np.delete(r.vs_straight("full-b20-maddpg"), 1),
            r.vs_straight("full-b20-maddpg")[1],
            *mean_se(r.vs_straight("full-b20-maddpg")),
            r.vs_straight_episodes("full-b20-maddpg")[1],
        ),
    ),
    Claim(
        FINDINGS,
        "Full information buys MADDPG {:.1f} ± {:.1f} per episode over partial observation",
        lambda r: _vs_maddpg(r, "full-b20-maddpg"),
    ),
    Claim(
        FINDINGS,
        "MADDPG is {:.1f} short, the recurrent critic {:.1f}, the recurrent actor {:.1f} and R-MADDPG {:.1f}",
        lambda r: tuple(
            -r.vs_straight(f"partial-b20-{a}").mean() for a in ("maddpg", "critic", "actor", "rmaddpg")
        ),
    ),
    Claim(
        FINDINGS,
        "against MADDPG the recurrent actor gains {:+.1f} ± {:.1f}, the recurrent critic {:+.1f} ± {:.1f} "
        "and R-MADDPG {:+.1f} ± {:.1f}",
        lambda r: tuple(v for a in ("actor", "critic", "rmaddpg") for v in _vs_maddpg(r, f"partial-b20-{a}")),
    ),
    Claim(
        FINDINGS,
        "({:.1f} ± {:.1f} below the recurrent actor by the same formula)",
        lambda r: _vs_maddpg(r, "partial-b20-actor", "partial-b20-rmaddpg"),
    ),
    Claim(
        FINDINGS,
        "with a smaller 2|Δd| than straight's ({:.3f} against {:.3f}) bought with a larger Σd² ({:.3f} "
        "against {:.3f})",
        lambda r: tuple(
            v
            for key in ("diff2", "sq_dist")
            for v in (
                r.values("full-b20-maddpg", f"greedy_{key}").mean(),
                r.paper_reference("straight", measure=key).mean(),
            )
        ),
    ),
    Claim(FINDINGS, "far from the scripted waiting team's {:+.1f}.", lambda r: (r.paired("wait")[0],)),
    Claim(
        FINDINGS,
        "per episode over partial observation, about {:.0f} standard errors over seeds",
        lambda r: (np.divide(*_vs_maddpg(r, "full-b20-maddpg")),),
    ),
    Claim(
        FINDINGS,
        "no learner beats straight, on average or on more than one seed (the recurrent actor's seed 1 ties "
        "it at {:.1f})",
        lambda r: only_if(
            (tie(r.greedy("partial-b20-actor")[1], r.paper_reference("straight").mean()),),
            all(
                r.above_straight(c)[0] <= 1 and r.vs_straight(c).mean() < 0
                for c in DECISIVE_LEARNERS
                if c.startswith("partial")
            ),
            "no partial-observation learner above straight on average or on more than one seed",
        ),
    ),
    Claim(
        FINDINGS,
        "(standard errors over {:d} seeds each)",
        lambda r: (_seeds(r, list(DECISIVE_LEARNERS), DECISIVE),),
    ),
    Claim(
        FINDINGS,
        "within {:.0f} per episode of each other (from each run's `result.json`), except the recurrent "
        "critic's seed 3 (greedy {:.1f}, sampled {:.1f})",
        _greedy_vs_sampled,
    ),
    Claim(
        FINDINGS,
        "Ranked by sampled return the recurrent critic ({:.1f} ± {:.1f}) and actor ({:.1f} ± {:.1f}) are "
        "{:.1f}-{:.1f} better than MADDPG ({:.1f} ± {:.1f})",
        lambda r: (
            *mean_std(r.values("partial-b20-critic", "sampled_return")),
            *mean_std(r.values("partial-b20-actor", "sampled_return")),
            *_range(
                r.values(c, "sampled_return").mean() - r.values("partial-b20-maddpg", "sampled_return").mean()
                for c in ("partial-b20-critic", "partial-b20-actor")
            ),
            *mean_std(r.values("partial-b20-maddpg", "sampled_return")),
        ),
    ),
    Claim(FINDINGS, "by {:.0f}-{:.0f} per episode in training return", lambda r: _range(_decisive_gain(r))),
    Claim(
        FINDINGS,
        ", ".join(f"{label} " + " / ".join(["{:.1f} ± {:.1f}"] * 4) for label in DECISIVE_LEARNERS.values())
        + "; each seed's change from the first block to the last, mean ± standard error: "
        + ", ".join(
            f"{label} {{:+.1f}} ± {{:.1f}}"
            for label in ("MADDPG", "actor", "critic", "R-MADDPG", "full observation")
        ),
        lambda r: (
            *(
                v
                for config in DECISIVE_LEARNERS
                for block in DECISIVE_BLOCKS
                for v in r.cell(DECISIVE_REPORT, block, _report_row(config))
            ),
            *(
                v
                for config in DECISIVE_LEARNERS
                for v in r.cell(DECISIVE_REPORT, "last - first", _report_row(config))
            ),
        ),
    ),
    Claim(
        FINDINGS,
        "A gain of {:.0f}-{:.0f} over 4,800 episodes is small against MADDPG's {:.1f} short of straight",
        lambda r: (*_range(_decisive_gain(r)), -r.vs_straight("partial-b20-maddpg").mean()),
    ),
    Claim(
        FINDINGS,
        "MADDPG partial moved from {:.1f} to {:.1f}, the recurrent actor from {:.1f} to {:.1f}, the "
        "recurrent critic from {:.1f} to {:.1f}, R-MADDPG from {:.1f} to {:.1f}, full-observation MADDPG "
        "from {:.1f} to {:.1f}: the decisive settings (batches of 64, twice the updates per episode) come "
        "within about {:.0f} per episode of their final training return by episode 1,600",
        lambda r: (
            *(
                v
                for config in DECISIVE_LEARNERS
                for v in (r.greedy(config, AUTHORS_BUG).mean(), r.greedy(config).mean())
            ),
            np.ceil(max(_decisive_gain(r))),
        ),
    ),
    Claim(
        FINDINGS,
        "(std {:.0f}-{:.0f} at 1,600 default episodes, {:.0f}-{:.0f} here)",
        lambda r: tuple(
            v
            for tag in (AUTHORS_BUG, DECISIVE)
            for v in _range(
                r.greedy(f"partial-b20-{arch}", tag).std(ddof=1) for arch in ("actor", "critic", "rmaddpg")
            )
        ),
    ),
    # FINDINGS.md: more agents (the n-agents runs and their training logs, original-reward/raw.zip).
    *(
        Claim(
            FINDINGS,
            f"| {label} | " + " | ".join(["{:.1f} ± {:.1f}", "{:+.1f} ± {:.1f}"] * 2) + " |",
            _n_agents_row(arch),
        )
        for label, arch in N_AGENTS_LEARNERS.items()
    ),
    Claim(
        FINDINGS,
        "| *straight to the goal (scripted)* | {:.1f} | 0 | {:.1f} | 0 |",
        lambda r: tuple(r.paper_reference("straight", n).mean() for n in (3, 4)),
    ),
    *(
        Claim(
            FINDINGS,
            f"| *{label}* | {{:.1f}} | {{:+.1f}} ± {{:.1f}} | {{:.1f}} | {{:+.1f}} ± {{:.1f}} |",
            lambda r, team=team: tuple(
                v for n in (3, 4) for v in (r.paper_reference(team, n).mean(), *r.paired(team, n))
            ),
        )
        for team, label in (
            ("wait", "wait for teammate (scripted, full information)"),
            ("random", "random team"),
        )
    ),
    Claim(
        FINDINGS,
        "At the budget that leaves the same two learners {:.0f}-{:.0f} short of straight with two agents",
        lambda r: _range(
            -r.vs_straight(f"partial-b20-{arch}", AUTHORS_BUG).mean() for arch in N_AGENTS_LEARNERS.values()
        ),
    ),
    Claim(
        FINDINGS,
        "MADDPG ends {:.1f}x (3 agents) and {:.1f}x (4 agents) worse than walking straight, and with 4 "
        "agents both are about as bad as a random team (the recurrent critic worse)",
        lambda r: only_if(
            (r.n_agents_ratio("partial-b20-maddpg", 3), r.n_agents_ratio("partial-b20-maddpg", 4)),
            r.greedy("partial-b20-critic-n4", AUTHORS_BUG).mean() < r.paper_reference("random", 4).mean(),
            "the recurrent critic worse than the random team with 4 agents",
        ),
    ),
    Claim(
        FINDINGS,
        "which grows with the team ({:+.1f} and {:+.1f})",
        lambda r: (r.paired("wait", 3)[0], r.paired("wait", 4)[0]),
    ),
    Claim(
        FINDINGS,
        "still rises from episode 1,200 to 1,600 in all {:d} MADDPG runs (e.g. 3 agents seed 0: {:,.0f} at "
        "800, {:,.0f} at 1,200, {:,.0f} at 1,600) and in {:d} of {:d} recurrent-critic runs; the other two "
        "(4 agents, seeds {:d} and {:d}) fall back ({:,.0f} at 800, {:,.0f} at 1,200, {:,.0f} at 1,600 and "
        "{:,.0f}, {:,.0f}, {:,.0f})",
        _still_rising,
    ),
    Claim(
        FINDINGS,
        "MADDPG's critic loss (the mean of its logged losses over episodes 1,200-1,600, mean over seeds) is "
        "{:.0f} with 3 agents and {:.0f} with 4, against {:.1f} with two (the recurrent critic's {:.0f}, "
        "{:.0f} and {:.1f})",
        lambda r: tuple(
            _critic_loss(r, f"partial-b20-{arch}{n}")
            for arch in N_AGENTS_LEARNERS.values()
            for n in ("-n3", "-n4", "")
        ),
    ),
    Claim(
        FINDINGS,
        "The recurrent critic is no better than MADDPG here and varies far more between seeds (greedy "
        "{:,.0f} against sampled {:,.0f} on 3 agents seed 2)",
        _critic_no_better,
    ),
    Claim(
        FINDINGS,
        "`decisive` is complete at {:d} seeds of each learner ({:d} runs)",
        lambda r: (
            _seeds(r, list(DECISIVE_LEARNERS), DECISIVE),
            sum(len(r.paper(DECISIVE, c)) for c in DECISIVE_LEARNERS),
        ),
    ),
    # FINDINGS.md, part 2: the paper-reward reproduction (paper/raw.zip, paper/results.md).
    *(
        Claim(
            FINDINGS,
            f"| {experiment}{detail} | paper | {{:d}}-{{:d}} | {{:d}} |",
            lambda r, configs=configs: _paper_reward_runs(r, configs),
        )
        for experiment, detail, configs in (
            (
                "observability",
                " (5 learners x full/partial, 20 messages)",
                PAPER_REWARD_EXPERIMENTS["observability"],
            ),
            (
                "maddpg-budget",
                " (MADDPG 50/100/200 messages; 20 shared with observability)",
                PAPER_REWARD_EXPERIMENTS["maddpg-budget"],
            ),
            (
                "rmaddpg-budget",
                " (R-MADDPG 0/2/4/10/50/100; 20 shared)",
                PAPER_REWARD_EXPERIMENTS["rmaddpg-budget"],
            ),
            (
                "buffer",
                " (25-step sequences: stored, zero, stored + 10-step burn-in)",
                PAPER_REWARD_EXPERIMENTS["buffer"],
            ),
        )
    ),
    Claim(
        FINDINGS,
        "8 updates per 16 episodes ({:d} updates per run)",
        lambda r: (_paper_reward_updates(r),),
    ),
    Claim(
        FINDINGS,
        "one update per episode: about {:.0f} times as many sampled steps",
        _paper_ratio,
    ),
    Claim(
        FINDINGS,
        "MADDPG {:.3f} team distance / {:.3f} difference ({:.0f} s, {:.0f} s CPU), R-MADDPG {:.3f} / {:.3f} "
        "({:.0f} s, {:.0f} s CPU)",
        lambda r: tuple(
            r.paper_reward(f"partial-b20-{arch}", key)[0]
            for arch in ("maddpg", "rmaddpg")
            for key in ("team_dist", "team_diff", "wall_clock_s", "train_cpu_s")
        ),
    ),
    Claim(
        FINDINGS,
        "Under partial observation with 20 messages ({:d} seeds, last 100 training episodes), team distance "
        "/ difference: recurrent critic {:.3f} ± {:.3f} / {:.3f} ± {:.3f}, MADDPG {:.3f} ± {:.3f} / {:.3f} ± "
        "{:.3f}, recurrent actor {:.3f} ± {:.3f} / {:.3f} ± {:.3f}, R-MADDPG {:.3f} ± {:.3f} / {:.3f} ± "
        "{:.3f}. All four learn to go to the goal (random team: {:.2f} / {:.2f}), and their spread ({:.3f} "
        "to {:.3f})",
        lambda r: (
            _paper_reward_seeds(r, [f"partial-b20-{arch}" for arch in PAPER_REWARD_LEARNERS]),
            *(
                v
                for arch in ("critic", "maddpg", "actor", "rmaddpg")
                for v in _paper_reward_ms(r, f"partial-b20-{arch}")
            ),
            *r.cell(PAPER_REPORT, "greedy: distance", "random team"),
            *r.cell(PAPER_REPORT, "greedy: difference", "random team"),
            *_range(r.paper_reward(f"partial-b20-{arch}").mean() for arch in PAPER_REWARD_LEARNERS),
        ),
    ),
    Claim(
        FINDINGS,
        "With the greedy policy R-MADDPG is the worst of the four ({:.3f} / {:.3f})",
        lambda r: only_if(
            tuple(
                r.paper_reward("partial-b20-rmaddpg", f"eval_{key}").mean()
                for key in ("team_dist", "team_diff")
            ),
            _worst(r, [f"partial-b20-{a}" for a in PAPER_REWARD_LEARNERS], "eval_team_dist")
            == "partial-b20-rmaddpg",
            "R-MADDPG's greedy team distance the largest of the four",
        ),
    ),
    Claim(
        FINDINGS,
        "Under full observation all four match ({:.3f}-{:.3f} / {:.3f}-{:.3f})",
        lambda r: tuple(
            v
            for key in ("team_dist", "team_diff")
            for v in _range(r.paper_reward(f"full-b20-{a}", key).mean() for a in PAPER_REWARD_LEARNERS)
        ),
    ),
    Claim(
        FINDINGS,
        "MADDPG on 4 stacked frames is the worst learner in both settings ({:.3f} partial, {:.3f} full)",
        lambda r: only_if(
            tuple(r.paper_reward(f"{o}-b20-maddpg-fs4").mean() for o in ("partial", "full")),
            all(
                _worst(r, [f"{o}-b20-{a}" for a in ("maddpg-fs4", *PAPER_REWARD_LEARNERS)])
                == f"{o}-b20-maddpg-fs4"
                for o in ("partial", "full")
            ),
            "stacked frames the worst in both settings",
        ),
    ),
    Claim(
        FINDINGS,
        "MADDPG improves slightly with more messages ({:.3f} at 20, {:.3f} at 200); R-MADDPG shows no trend "
        "from 0 to 100 messages ({:.2f}-{:.2f}, {:d} seeds)",
        lambda r: (
            r.paper_reward("partial-b20-maddpg").mean(),
            r.paper_reward("partial-b200-maddpg").mean(),
            *_range(
                r.paper_reward(c).mean()
                for c in (*PAPER_REWARD_EXPERIMENTS["rmaddpg-budget"], "partial-b20-rmaddpg")
            ),
            _paper_reward_seeds(r, PAPER_REWARD_EXPERIMENTS["rmaddpg-budget"]),
        ),
    ),
    Claim(
        FINDINGS,
        "The scripted straight-to-goal team (greedy {:.3f} / {:.3f}) is better than every learner",
        _straight_best,
    ),
    Claim(
        FINDINGS,
        "beats the straight-to-goal team's {:.3f}",
        lambda r: r.cell(PAPER_REPORT, "greedy: difference", PAPER_REWARD_REFERENCE),
    ),
    Claim(
        FINDINGS,
        "Replay options (R-MADDPG, partial, {:d} seeds, equal trained steps per update): 25-step sequences "
        "with a 10-step burn-in {:.3f} / {:.3f}, stored state {:.3f} / {:.3f}, zero state {:.3f} / {:.3f}, "
        "whole episodes ({:d} seeds) {:.3f} / {:.3f}",
        lambda r: (
            _paper_reward_seeds(r, PAPER_REWARD_EXPERIMENTS["buffer"]),
            *(
                v
                for buffer in ("-burn-in", "-stored", "-zero")
                for key in ("team_dist", "team_diff")
                for v in (r.paper_reward(f"partial-b20-rmaddpg{buffer}", key).mean(),)
            ),
            _paper_reward_seeds(r, ["partial-b20-rmaddpg"]),
            r.paper_reward("partial-b20-rmaddpg").mean(),
            r.paper_reward("partial-b20-rmaddpg", "team_diff").mean(),
        ),
    ),
]


# The check.

#: What a value function raises where the data it reads is missing (a run, a key, a report's cell).
MISSING = (OSError, KeyError, IndexError, StopIteration, ValueError)


@dataclass(frozen=True)
class Problem:
    """A number that differs from the data, or a registered text or block that is not there."""

    file: str
    line: int
    message: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line}: {self.message}" if self.line else f"{self.file}: {self.message}"


def _line(text: str, offset: int) -> int:
    return text.count("\n", 0, offset) + 1


def _block_span(text: str, name: str) -> tuple[int, int] | None:
    """Start and end offsets of the lines between ``name``'s markers (``None`` where they are missing)."""
    begin, end = BEGIN.format(name), END
    start = text.find(begin)
    if start < 0 or text.find(end, start) < 0:
        return None
    first = text.index("\n", start) + 1
    return first, text.index(end, start)


def check_block(name: str, text: str, generated: str) -> Iterator[Problem]:
    """Each number of the block in ``text`` that differs from ``generated``'s, line by line."""
    file = BLOCKS[name].file
    span = _block_span(text, name)
    if span is None:
        yield Problem(file, 0, f"generated block {name!r} not found (markers {BEGIN.format(name)} ... {END})")
        return
    offset = _line(text, span[0])
    printed, wanted = text[span[0] : span[1]].rstrip("\n").split("\n"), generated.split("\n")
    for i in range(max(len(printed), len(wanted))):
        old, new = (printed[i] if i < len(printed) else ""), (wanted[i] if i < len(wanted) else "")
        if old == new:
            continue
        olds, news = re.findall(NUMBER, old), re.findall(NUMBER, new)
        if re.sub(NUMBER, "#", old) == re.sub(NUMBER, "#", new):
            for a, b in zip(olds, news):
                if a != b:
                    yield Problem(file, offset + i, f"printed {a}, the data gives {b} ({name})")
        else:
            yield Problem(file, offset + i, f"printed {old!r}, the data gives {new!r} ({name})")


def check_claim(claim: Claim, text: str, results: Results) -> Iterator[Problem]:
    """Each occurrence of the claim's text whose numbers differ from the data's; the text if missing."""
    matches = list(claim.pattern().finditer(text))
    if not matches:
        yield Problem(claim.file, 0, f"registered text not found: {claim.text!r}")
        return
    try:
        values, specs = claim.values(results), claim.specs()
    except MISSING as error:
        yield Problem(
            claim.file, _line(text, matches[0].start()), f"the data gives no {claim.text!r}: {error!r}"
        )
        return
    if len(values) != len(specs):
        raise ValueError(f"{claim.text!r} has {len(specs)} numbers, its function gives {len(values)}")
    for match in matches:
        for group, (value, spec) in enumerate(zip(values, specs), start=1):
            wanted = format(value, spec)
            if match.group(group) != wanted:
                line = _line(text, match.start(group))
                yield Problem(
                    claim.file,
                    line,
                    f"printed {match.group(group)}, the data gives {wanted} in {claim.text!r}",
                )


def documents() -> list[str]:
    """Every file that holds a generated block or a checked claim."""
    return sorted({block.file for block in BLOCKS.values()} | {claim.file for claim in CLAIMS})


def check(root: Path = ROOT, write: bool = False) -> list[Problem]:
    """The problems of the documents under ``root`` against its data; with ``write``, the blocks are
    regenerated first."""
    results = Results(root)
    texts = {file: (root / file).read_text() if (root / file).is_file() else None for file in documents()}
    problems: list[Problem] = []
    for file, text in texts.items():
        if text is None:
            problems.append(Problem(file, 0, "not found"))
    for name, block in BLOCKS.items():
        text = texts[block.file]
        if text is None:
            continue
        try:
            generated = block.write(results)
        except MISSING as error:
            problems.append(Problem(block.file, 0, f"the data gives no block {name!r}: {error!r}"))
            continue
        span = _block_span(text, name)
        if write and span is not None and text[span[0] : span[1]] != generated + "\n":
            text = texts[block.file] = text[: span[0]] + generated + "\n" + text[span[1] :]
            (root / block.file).write_text(text)
        problems += check_block(name, text, generated)
    for claim in CLAIMS:
        if texts[claim.file] is not None:
            problems += check_claim(claim, texts[claim.file], results)
    return problems


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.headline", description=__doc__.split("\n")[0])
    parser.add_argument(
        "--check", action="store_true", help="only check: write nothing, exit 1 on a difference"
    )
    parser.add_argument("--root", type=Path, default=ROOT, help="the repository (documents and results)")
    args = parser.parse_args(argv)
    problems = check(args.root, write=not args.check)
    for problem in problems:
        print(problem)
    numbers = sum(claim.pattern().groups for claim in CLAIMS)
    print(
        f"{len(BLOCKS)} generated blocks and {len(CLAIMS)} claims ({numbers} numbers) in {len(documents())} "
        f"files: {len(problems)} problem(s)"
    )
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
