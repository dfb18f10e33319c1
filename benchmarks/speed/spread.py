"""Returns on mpe2 ``simple_spread_v4`` after training, ours against AgileRL's MADDPG at the settings of the
``train`` command's speed comparison: per runner and seed, the mean per-agent return of the last 100
training episodes and of 20 evaluation episodes on fixed seeds.

Each (runner, seed) is written to ``<output>/<runner>_seed<seed>.json`` (beside the report, in a folder of
its name) as it ends and skipped when there, so the long run resumes where it stopped; the report collects
the finished runs and their medians over seeds. Run one runner at a time beside other work with
``--set runners=['agilerl']``; AgileRL needs its own venv (``AGILERL_PYTHON``).
"""

from collections.abc import Iterator
from typing import Any

from benchmarks.speed.harness import Run
from benchmarks.speed.workloads import collect_returns, run_returns

SETTINGS = {"runners": ["ours", "agilerl"], "seeds": [0, 1, 2], "steps": 300_000, "eval_episodes": 20}
QUICK = {"runners": ["ours"], "seeds": [0], "steps": 1_200, "eval_episodes": 2}


def measure(run: Run) -> Iterator[tuple[str, Any]]:
    s = run.settings
    directory = run.output.with_suffix("")
    run_returns(directory, s["runners"], s["seeds"], s["steps"], s["eval_episodes"])
    yield "returns", collect_returns(directory)
