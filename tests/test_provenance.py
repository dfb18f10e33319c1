"""Every result names the code that trained it: a sweep refuses a checkout with uncommitted changes (its own
outputs aside) before training, records the diff's hash when told to allow them, and refuses a result that
does not say how many steps ran. Each test runs on a git repository of its own in ``tmp_path``."""

import hashlib
import re
import subprocess
from pathlib import Path

import pytest

from benchmarks.harness import runner
from benchmarks.harness.cli import Study
from benchmarks.harness.runner import DirtyCheckoutError, Run, provenance, read_result, sweep
from benchmarks.paper import training
from benchmarks.paper.experiments import QUICK_SETTINGS, RunSpec

TRAINED: list[Run] = []


def fake_train(run: Run, directory: Path) -> dict:
    TRAINED.append(run)
    return {"steps_requested": 100, "steps": 112, "greedy_return": 0.0}


def no_steps(run: Run, directory: Path) -> dict:
    return {"steps": 112, "greedy_return": 0.0}


def git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, check=True, text=True).stdout


@pytest.fixture
def repo(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A checkout with one commit (code and a study's committed report), the harness's code in it, and
    the working directory at its root, as when a study is run."""
    repo = tmp_path / "repo"
    (repo / "benchmarks/results/s").mkdir(parents=True)
    (repo / "benchmarks/results/other").mkdir(parents=True)
    (repo / "code.py").write_text("x = 1\n")
    (repo / "benchmarks/results/s/results.md").write_text("# s\n")
    (repo / "benchmarks/results/other/results.md").write_text("# other\n")
    git(repo, "init", "-q")
    git(repo, "add", ".")
    git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "first")
    monkeypatch.setattr(runner, "CHECKOUT", repo)
    monkeypatch.chdir(repo)
    TRAINED.clear()
    return repo


RUNS = [Run("s", "task", "learner", seed) for seed in range(2)]
ROOT = Path("benchmarks/results")


def test_a_clean_checkout_trains_and_each_result_names_its_commit_and_steps(repo):
    (repo / ROOT / "s/raw").mkdir()
    (repo / ROOT / "s/raw/left-by-a-run.json").write_text("{}")  # runs' outputs are not code
    (repo / ROOT / "s/results.md").write_text("# s, reported\n")  # nor the study's own report
    sweep(RUNS, fake_train, ROOT)
    commit = git(repo, "rev-parse", "--short", "HEAD").strip()
    result = read_result(RUNS[0], ROOT)
    assert TRAINED == RUNS and result["code"] == commit and "diff_sha256" not in result
    assert (result["steps_requested"], result["steps"]) == (100, 112)


@pytest.mark.parametrize(
    ("change", "named"),
    [
        (lambda repo: (repo / "code.py").write_text("x = 2\n"), "code.py (changed)"),
        (lambda repo: (repo / "new.py").write_text("y = 1\n"), "new.py (untracked)"),
        # another study's report is not this sweep's output
        (lambda repo: (repo / ROOT / "other/results.md").write_text(""), "other/results.md (changed)"),
    ],
)
def test_a_dirty_checkout_is_refused_before_anything_trains(repo, change, named):
    change(repo)
    with pytest.raises(
        DirtyCheckoutError, match="uncommitted changes .*--allow-dirty.*: .*" + re.escape(named)
    ):
        sweep(RUNS, fake_train, ROOT)
    assert TRAINED == [] and read_result(RUNS[0], ROOT) is None
    with pytest.raises(DirtyCheckoutError, match=re.escape(named)):  # a run checks again as it starts
        runner._train_one(fake_train, ROOT.resolve(), False, RUNS[0])
    assert TRAINED == []


def test_allowed_a_dirty_checkout_records_the_hash_of_its_diff(repo):
    (repo / "code.py").write_text("x = 2\n")
    Study("s", "a study", ["task"], ["learner"], fake_train, lambda out: None).main(
        ["run", "--seeds", "1", "--allow-dirty", "--out", str(ROOT)]
    )
    result = read_result(RUNS[0], ROOT)
    commit = git(repo, "rev-parse", "--short", "HEAD").strip()
    diff = subprocess.run(["git", "diff", "HEAD", "--binary"], capture_output=True, check=True).stdout
    assert result["code"] == f"{commit}-dirty" and result["dirty_files"] == ["code.py (changed)"]
    assert result["diff_sha256"] == hashlib.sha256(diff).hexdigest()
    # an untracked file is code too: it changes the hash, so two diffs never read as one
    (repo / "new.py").write_text("y = 1\n")
    with_new = provenance(True)
    assert with_new["dirty_files"] == ["code.py (changed)", "new.py (untracked)"]
    assert with_new["diff_sha256"] != result["diff_sha256"]


def test_a_sweep_writing_elsewhere_in_the_checkout_does_not_count_its_own_outputs(repo):
    elsewhere = Path("my-results")
    sweep(RUNS[:1], fake_train, elsewhere)
    sweep(RUNS, fake_train, elsewhere)  # the first run's files, untracked, are this study's outputs
    assert TRAINED == RUNS
    with pytest.raises(
        DirtyCheckoutError, match=re.escape("my-results/s/raw/task/learner/seed0/result.json")
    ):
        sweep([Run("other", "task", "learner", 0)], fake_train, elsewhere)  # but another study's


def test_a_sweep_with_nothing_to_train_does_not_check(repo):
    sweep(RUNS, fake_train, ROOT)
    (repo / "code.py").write_text("x = 2\n")
    sweep(RUNS, fake_train, ROOT)  # all finished: nothing to refuse
    assert TRAINED == RUNS


def test_a_result_without_the_steps_requested_is_refused(repo):
    with pytest.raises(ValueError, match="returned no 'steps_requested': a result must record"):
        sweep(RUNS, no_steps, ROOT)
    assert read_result(RUNS[0], ROOT) is None


def test_outside_a_git_checkout_a_result_could_not_name_its_code(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "CHECKOUT", tmp_path)
    with pytest.raises(DirtyCheckoutError, match="not a git checkout"):
        provenance(False)
    assert provenance(True) == {"code": None}


def test_the_paper_harness_refuses_a_dirty_checkout_before_a_run_starts(repo, tmp_path):
    (repo / "code.py").write_text("x = 2\n")
    spec = RunSpec("maddpg", "partial", 20, 0)
    with pytest.raises(DirtyCheckoutError, match=r"code\.py \(changed\)"):
        training.sweep([spec], QUICK_SETTINGS, tmp_path / "paper")
    with pytest.raises(DirtyCheckoutError, match=r"code\.py \(changed\)"):
        training.train_run(spec, QUICK_SETTINGS, tmp_path / "paper")
    assert not (tmp_path / "paper").exists()


@pytest.mark.parametrize(("flags", "allowed"), [(["--quick"], True), ([], False)])
def test_only_a_paper_smoke_run_may_train_from_a_dirty_checkout(repo, tmp_path, monkeypatch, flags, allowed):
    """A ``--quick`` run publishes nothing (OUT/paper-quick), so it is let through a dirty checkout (and
    records the diff's hash); a real run is not."""
    import benchmarks.paper.__main__ as paper_main

    (repo / "code.py").write_text("x = 2\n")
    given = []

    def stop(runs, settings, root, jobs, ray, gpus, allow_dirty):
        given.append((root.name, allow_dirty))
        raise SystemExit

    monkeypatch.setattr(paper_main, "sweep", stop)
    with pytest.raises(SystemExit):
        paper_main.main(["observability", "--seeds", "1", "--out", str(tmp_path), *flags])
    assert given == [("paper-quick" if allowed else "paper", allowed)]
