"""The README's demo: it refuses runs that would never train, reports the steps that really ran, draws its
figures, and the numbers the README and docs quote are those of its recorded run."""

import json
from pathlib import Path

import pytest

from sb3_rmaddpg import demo

ROOT = Path(__file__).resolve().parents[1]
RECORDED = ROOT / "docs" / "_static" / "demo_summary.json"


def test_the_demo_refuses_a_run_that_would_never_train(tmp_path, capsys):
    """The issue's case: 2,000 steps of 16 envs end at 3,200, not past learning_starts=3,200."""
    with pytest.raises(SystemExit) as error:
        demo.main(["--timesteps", "2000", "--out", str(tmp_path / "out")])
    assert error.value.code == 2
    message = capsys.readouterr().err
    assert "--timesteps 2000 would end before training starts" in message
    assert "pass --timesteps 3201 or more" in message
    assert not (tmp_path / "out").exists()


def test_the_demo_reports_the_steps_that_ran(tmp_path, capsys):
    """4 envs, rollouts of 400 steps, training after 400: 900 requested steps run as 1,200, with 2 rollouts
    of 4 updates; greedy points every 400 steps; every file the demo names is written."""
    out = tmp_path / "out"
    args = ["--timesteps", "900", "--n-envs", "4", "--batch-size", "4", "--policy", "MlpPolicy"]
    args += ["--eval-every", "400", "--curve-episodes", "2", "--eval-episodes", "4", "--out", str(out)]
    summary = demo.main(args)
    printed = capsys.readouterr().out
    assert "1,200 steps run (900 requested" in printed and "after 900" not in printed
    assert (summary["steps_requested"], summary["steps_run"], summary["updates"]) == (900, 1200, 8)
    assert [point["steps"] for point in summary["greedy_curve"]] == [400, 800, 1200]
    assert set(summary["evaluation"]) == {"random", "scripted", "trained"}
    assert summary["evaluation"]["scripted"]["messages_sent_last"]["mean"] == 0.0
    for name in ("learning_curve.png", "episode.png", "progress.csv", "model.zip"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "summary.json").read_text()) == summary


def test_the_readme_quotes_the_recorded_run():
    """The README's numbers are the recorded run's (docs/_static/demo_summary.json), so a new run without
    a README update fails here; the docs' table reads the same file at build time."""
    summary = json.loads(RECORDED.read_text())
    evaluation = summary["evaluation"]

    def pair(team: str) -> str:
        return f"{evaluation[team]['team_dist']['mean']:.3f} / {evaluation[team]['team_diff']['mean']:.3f}"

    readme = " ".join((ROOT / "README.md").read_text().split())
    assert f"{summary['steps_run']:,} steps" in readme
    assert f"{summary['train_seconds']:.0f} s of training" in readme
    assert f"trained {pair('trained')}, random {pair('random')}, scripted {pair('scripted')}" in readme
