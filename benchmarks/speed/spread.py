"""Returns on mpe2 ``simple_spread_v4`` after training, ours (RecurrentMADDPG) against AgileRL's MADDPG, like
for like: each side at two ``settings``, ``own`` (each at its own documented defaults: ours our zoo's entry,
AgileRL its MADDPG's constructor defaults in its docs' training loop) and ``shared`` (both at one setting, the
``train`` command's speed comparison's: one env, batches of 1024 transitions, one update per 100 env steps,
the paper's rates), and each trained policy scored on the same fixed episodes (episode k: the env reset with
seed ``EVAL_SEED_OFFSET + k``, as the MPE study's) both greedy and sampled, by one team return (the sum over
steps of the agents' mean reward). See :mod:`benchmarks.speed.agilerl_maddpg` for what greedy and sampled
are on each side.

Each (runner, settings, seed) is written to ``<output>/<runner>_<settings>_seed<seed>.json`` (beside the
report, in a folder of its name) as it ends and skipped when there, so the long run resumes where it stopped;
the report (JSON, and a markdown table beside it) collects the finished runs: per settings and eval mode each
side's mean ± standard error and median over seeds, and ours - AgileRL; beside them the MPE study's reference
teams on the same episodes, and the seeds whose policy scores exactly one of them on every episode. Run one
runner at a time beside other work with ``--set runners=['agilerl']``; AgileRL needs its own venv
(``AGILERL_PYTHON``). The folder's
``<runner>_seed<seed>.json`` are the OLD comparison (not like for like: ours sampled, AgileRL in its
evaluation mode, 20 episodes), kept and reported apart as ``old_comparison``.
"""

from collections.abc import Iterator
from typing import Any

from benchmarks.speed.harness import RESULTS, Run
from benchmarks.speed.workloads import collect_comparison, collect_returns, comparison_table, run_returns
from benchmarks.studies.mpe import reference_returns

SETTINGS = {
    "runners": ["ours", "agilerl"],
    "settings": ["own", "shared"],
    "seeds": [0, 1, 2, 3, 4],
    "steps": 300_000,
    "eval_episodes": 100,
}
QUICK = {"runners": ["ours"], "settings": ["own", "shared"], "seeds": [0], "steps": 1_200, "eval_episodes": 2}


def measure(run: Run) -> Iterator[tuple[str, Any]]:
    s = run.settings
    directory = run.output.with_suffix("")
    run_returns(directory, s["runners"], s["settings"], s["seeds"], s["steps"], s["eval_episodes"])
    comparison = collect_comparison(directory, reference_returns("simple_spread", RESULTS.parent))
    run.output.with_suffix(".md").parent.mkdir(parents=True, exist_ok=True)
    run.output.with_suffix(".md").write_text(comparison_table(comparison))
    yield "comparison", comparison
    old = collect_returns(directory)
    if old["runs"]:
        yield "old_comparison", old
