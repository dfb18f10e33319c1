"""The README's demo: it refuses runs that would never train, reports the steps that really ran, draws its
figures, and the numbers the README and docs quote are those of its recorded run."""

import json
import shutil
import subprocess
import sys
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


def test_the_demo_fits_one_screen_and_ends_with_its_verdict(tmp_path):
    """What a person sees at 8,000 steps (stdout and stderr, as run from a shell): the progress bar, one
    table and a last line saying how the trained team compares with both baselines, with paired errors."""
    out = tmp_path / "out"
    command = [sys.executable, "-m", "sb3_rmaddpg.demo", "--timesteps", "8000", "--out", str(out)]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr
    lines = (result.stdout + result.stderr).splitlines()
    assert len(lines) < 60, "\n".join(lines)
    summary = json.loads((out / "summary.json").read_text())
    assert lines[-1] == demo.verdict(summary["paired_team_dist"], 200)
    assert "random team" in lines[-1] and "scripted team" in lines[-1]


@pytest.mark.parametrize(
    ("mean", "error", "relation"),
    [(0.3, 0.05, "is worse than the scripted team"), (-0.3, 0.05, "is better than the scripted team"),
     (0.09, 0.05, "ties with the scripted team")],
)  # fmt: skip
def test_the_verdict_says_better_worse_or_ties_by_how_much(mean, error, relation):
    """A paired difference within two standard errors of zero is a tie; otherwise the sign decides."""
    paired = {"random": {"mean": -1.5, "error": 0.05}, "scripted": {"mean": mean, "error": error}}
    sentence = demo.verdict(paired, 200)
    assert "is better than the random team by 1.500 ± 0.050" in sentence
    assert relation in sentence and f"{error:.3f}" in sentence
    assert ("so the scripted team is the bar" in sentence) == (relation.startswith("is worse"))


def test_demo_results_are_not_committed():
    """The demo writes demo_results/ in the clone it runs from; git must not offer it for a commit."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    ignored = subprocess.run(["git", "check-ignore", "-q", "demo_results/summary.json"], cwd=ROOT)
    assert ignored.returncode == 0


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
