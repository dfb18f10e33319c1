"""The simple_spread communication benchmark end to end on a tiny budget: runs on the wrapped env, their
results on the fixed evaluation episodes, and the report (table and figures) from what finished."""

import json

import pandas as pd

from benchmarks import comm_spread
from benchmarks.comm_spread import COMM_BUDGET, EVAL_EPISODES, Settings, report, run_dir, train_run

TINY_SETTINGS = Settings(timesteps=300, n_envs=2, batch_size=4, learning_starts=150)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_runs_and_report(tmp_path):
    runs = [("hidden", "maddpg-fs4"), ("channel", "rmaddpg")]
    for condition, arch in runs:
        result = train_run(condition, arch, 0, TINY_SETTINGS, tmp_path)
        directory = run_dir(tmp_path, TINY_SETTINGS, condition, arch, 0)
        assert json.loads((directory / "result.json").read_text()) == result
        assert result["timesteps"] == TINY_SETTINGS.timesteps and result["n_updates"] > 0
        assert len(result["eval_returns"]) == EVAL_EPISODES and result["eval_return"] < 0.0
        if condition == "channel":
            # Greedy teams spend at most the team's budget per episode.
            assert 0.0 <= result["eval_messages"] <= COMM_BUDGET
        else:
            assert "eval_messages" not in result
    report(TINY_SETTINGS, tmp_path)
    results = pd.read_csv(tmp_path / "results.csv")
    assert sorted(zip(results["condition"], results["arch"])) == sorted(runs)
    text = (tmp_path / "REPORT.md").read_text()
    assert "from 2 finished runs" in text and "| R-MADDPG | - |" in text
    assert "| MADDPG, 4 stacked frames |" in text and "| random team |" in text
    for figure in ("curves.png", "returns.png"):
        assert (tmp_path / figure).read_bytes()[:8] == PNG_MAGIC
    # A run cut short (no result.json yet) is left out of the report, its curve too, and trained again.
    unfinished = run_dir(tmp_path, TINY_SETTINGS, "channel", "maddpg", 0)
    unfinished.mkdir(parents=True)
    finished = run_dir(tmp_path, TINY_SETTINGS, "channel", "rmaddpg", 0)
    config = json.loads((finished / "config.json").read_text())
    (unfinished / "config.json").write_text(json.dumps({**config, "arch": "maddpg"}))
    (unfinished / "progress.csv").write_bytes((finished / "progress.csv").read_bytes())
    assert len(comm_spread.load_results(tmp_path, TINY_SETTINGS)) == 2
    assert set(comm_spread.load_curves(tmp_path, TINY_SETTINGS)["arch"]) == {"maddpg-fs4", "rmaddpg"}
