"""
The arrival partial-observation learners (20 messages) trained with the replayed-history critic
(``benchmarks/results/paper-critic-fix``), against the committed reproduction (``benchmarks/results/paper``)
at the same settings (``ep1600-bs16-n16-upe0.5-ls64``), run by run and seed by seed.

Runs still training are compared at the last episode both have logged (the mean of the last 100 training
episodes, from ``progress.csv``); finished ones by their ``result.json``. Return (``rollout/ep_rew_mean``)
first, then team distance and difference per step. Writes ``comparison.json`` and ``comparison.txt`` beside
the reruns.

Run from the repository root: ``python -m benchmarks.critic_fix_compare``.
"""

import json
from pathlib import Path

import pandas as pd

RESULTS = Path(__file__).parent / "results"
TAG = "ep1600-bs16-n16-upe0.5-ls64"
NEW, OLD = RESULTS / "paper-critic-fix" / "raw" / TAG, RESULTS / "paper" / "raw" / TAG
LEARNERS = {
    "maddpg": "MADDPG",
    "actor": "recurrent actor",
    "critic": "recurrent critic",
    "rmaddpg": "R-MADDPG",
}
COLUMNS = {
    "rollout/ep_rew_mean": "return",
    "rollout/team_dist": "team_dist",
    "rollout/team_diff": "team_diff",
}


def compare() -> list[dict[str, float | str]]:
    rows = []
    for arch, label in LEARNERS.items():
        for new_run in sorted((NEW / f"partial-b20-{arch}").glob("seed*")):
            old_run = OLD / new_run.relative_to(NEW)
            new, old = (pd.read_csv(run / "progress.csv") for run in (new_run, old_run))
            episode = min(new["time/episodes"].max(), old["time/episodes"].max())
            row: dict[str, float | str] = {"learner": label, "seed": new_run.name, "episodes": int(episode)}
            for name, frame in (("fix", new), ("committed", old)):
                at = frame[frame["time/episodes"] <= episode].iloc[-1]
                row.update({f"{short}_{name}": float(at[column]) for column, short in COLUMNS.items()})
            rows.append(row)
    return rows


def main() -> None:
    rows = compare()
    out = RESULTS / "paper-critic-fix"
    (out / "comparison.json").write_text(json.dumps(rows, indent=2) + "\n")
    table = pd.DataFrame(rows)
    text = table.to_string(index=False, float_format="%.3f")
    (out / "comparison.txt").write_text(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
