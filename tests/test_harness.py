"""The benchmark harness: finished runs are skipped, results are written whole, and a study on it trains,
evaluates on the paired episodes and reports (the memory study, at a tiny size)."""

import json
from dataclasses import replace
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
import torch as th

from benchmarks.harness.archive import ARCHIVE, finished_run, finished_runs, pack
from benchmarks.harness.cli import Study
from benchmarks.harness.evaluation import mean_and_error, paired_returns, versus
from benchmarks.harness.runner import Run, read_result, sweep
from sb3_rmaddpg import RecurrentMATD3, make_arrival_vec_env
from sb3_rmaddpg.envs.scripted import GoalSeekers

CALLS: list[Run] = []


def fake_train(run: Run, directory) -> dict:
    CALLS.append(run)
    if run.seed == 1:
        raise RuntimeError("a run that fails")
    return {"steps_requested": 10, "steps": 10, "greedy_return": -float(run.seed)}


def test_a_sweep_skips_finished_runs_and_a_failed_run_leaves_no_result(tmp_path):
    runs = [Run("s", "task", "learner", seed) for seed in range(3)]
    CALLS.clear()
    with pytest.raises(RuntimeError, match="a run that fails"):
        sweep(runs, fake_train, tmp_path, allow_dirty=True)
    assert read_result(runs[0], tmp_path)["greedy_return"] == 0.0
    assert read_result(runs[1], tmp_path) is None
    CALLS.clear()
    sweep([runs[0], runs[2]], fake_train, tmp_path, allow_dirty=True)
    assert [runs[2]] == CALLS  # seed 0 was finished, so only seed 2 trained
    result = json.loads((runs[2].directory(tmp_path) / "result.json").read_text())
    assert result["run"] == {"study": "s", "task": "task", "learner": "learner", "seed": 2}


def write_run(directory, result, model: bool = True) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "result.json").write_text(json.dumps(result))
    if model:
        (directory / "model.zip").write_bytes(b"weights")


def test_packed_runs_read_as_directories_and_a_rerun_shadows_its_packed_copy(tmp_path):
    runs = [Run("s", "task", "learner", seed) for seed in range(3)]
    study = tmp_path / "s"
    for run in runs[:2]:
        write_run(run.directory(tmp_path), {"greedy_return": float(run.seed)})
    in_flight = runs[2].directory(tmp_path) / "checkpoint"
    in_flight.mkdir(parents=True)
    assert pack(study) == 2
    first = (study / ARCHIVE).read_bytes()
    assert not (runs[0].directory(tmp_path) / "result.json").exists()
    assert (runs[0].directory(tmp_path) / "model.zip").read_bytes() == b"weights"  # models stay unpacked
    assert in_flight.is_dir()  # a run in flight is left to resume
    assert [read_result(run, tmp_path) for run in runs] == [
        {"greedy_return": 0.0},
        {"greedy_return": 1.0},
        None,
    ]
    assert [run.name for run in finished_runs(study, "raw/task/learner/seed*")] == ["seed0", "seed1"]

    (runs[1].directory(tmp_path) / "model.zip").unlink()
    write_run(runs[1].directory(tmp_path), {"greedy_return": 10.0}, model=False)  # trained again
    assert read_result(runs[1], tmp_path) == {"greedy_return": 10.0}
    assert isinstance(finished_run(study, "raw/task/learner/seed1"), Path)
    assert pack(study) == 1
    assert read_result(runs[1], tmp_path) == {"greedy_return": 10.0}  # the packed copy was replaced
    assert not runs[1].directory(tmp_path).exists()  # emptied, so removed
    write_run(runs[1].directory(tmp_path), {"greedy_return": 1.0}, model=False)
    pack(study)
    assert (study / ARCHIVE).read_bytes() == first  # the same runs pack to the same bytes


def test_a_study_command_trains_its_grid_seed_by_seed_then_reports(tmp_path, capsys):
    reported = []
    study = Study("s", "a study", ["task", "other"], ["learner"], fake_train, reported.append, ["task"], 4)
    CALLS.clear()
    study.main(["run", "--seeds", "1", "--allow-dirty", "--out", str(tmp_path)])
    assert [Run("s", "task", "learner", 0)] == CALLS and reported == [tmp_path / "s"]
    study.main(["report", "--out", str(tmp_path)])
    assert [Run("s", "task", "learner", 0)] == CALLS and reported == [tmp_path / "s"] * 2  # nothing trained
    study.main(["run", "--seeds", "3", "--first-seed", "2", "--allow-dirty", "--out", str(tmp_path)])
    assert CALLS[1:] == [Run("s", "task", "learner", 2)]  # a second lane's seeds only
    with pytest.raises(SystemExit):
        study.main(["run", "--seeds", "2", "--first-seed", "2"])
    assert "argument --first-seed: 2; expected 0 <= K < --seeds (2)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        study.main(["run", "--seeds", "0"])
    assert "argument --seeds: 0; expected an integer >= 1" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        study.main(["run", "--gpus-per-run", "1"])
    assert "argument --gpus-per-run: 1; expected a number >= 0, and --ray with it" in capsys.readouterr().err


def test_paired_returns_are_per_episode_and_repeatable():
    def make(n, seed):
        return make_arrival_vec_env(n, seed=seed, goal_steps=1, comm_budget=0, max_steps=20)

    first, second = paired_returns(GoalSeekers(True), make, 6), paired_returns(GoalSeekers(True), make, 6)
    np.testing.assert_array_equal(first, second)
    assert first.shape == (6,) and len(np.unique(first)) == 6  # six different episodes


def test_seed_statistics():
    assert mean_and_error(np.array([1.0, 3.0])) == pytest.approx((2.0, 1.0))
    assert mean_and_error(np.array([5.0])) == (5.0, 0.0)
    diff, error = versus(np.array([1.0, 3.0]), np.array([0.0, 0.0]))
    assert diff == pytest.approx(2.0) and error == pytest.approx(1.0)


def test_the_memory_study_trains_evaluates_and_reports(tmp_path, monkeypatch):
    import benchmarks.studies.memory as memory
    from benchmarks.studies.memory_report import MEMORY, report

    tiny = {name: replace(task, steps=3_200) for name, task in memory.TASKS.items()}
    tiny["first-step"] = replace(
        tiny["first-step"], env_kwargs={**tiny["first-step"].env_kwargs, "max_steps": 20}
    )
    monkeypatch.setattr(memory, "TASKS", tiny)
    monkeypatch.setattr(memory, "CURVE_POINTS", 2)
    monkeypatch.setattr(memory, "CURVE_EPISODES", 4)
    monkeypatch.setattr(memory, "EVAL_EPISODES", 8)
    monkeypatch.setattr(
        memory, "MADDPG_KWARGS", {**memory.MADDPG_KWARGS, "learning_starts": 320, "batch_size": 4}
    )
    MEMORY.main(
        [
            "run",
            "--tasks",
            "first-step",
            "--learners",
            "maddpg",
            "rmaddpg",
            "--seeds",
            "1",
            "--allow-dirty",
            "--out",
            str(tmp_path),
        ]
    )
    for learner in ("maddpg", "rmaddpg"):
        result = read_result(Run("memory", "first-step", learner, 0), tmp_path)
        assert len(result["curve"]) == 2 and result["curve"][-1]["steps"] == 3_200
        assert result["steps"] == result["steps_requested"] == 3_200
        assert len(np.load(Run("memory", "first-step", learner, 0).directory(tmp_path) / "returns.npy")) == 8
    report(tmp_path / "memory")
    page = (tmp_path / "memory" / "results.md").read_text()
    assert "| R-MADDPG |" in page and "*remembering team*" in page
    assert (tmp_path / "memory" / "first-step.png").stat().st_size > 0
    # the critic probe adds this seed's shares beside those of seeds probed elsewhere
    from benchmarks.studies import critic_probe

    probed = tmp_path / "memory" / "critic_probe.json"
    probed.write_text(json.dumps({"share_toward_goal": {"seed3": {"maddpg": 0.5}}}))
    critic_probe.main(["--learners", "maddpg", "rmaddpg", "--episodes", "4", "--out", str(tmp_path)])
    shares = json.loads(probed.read_text())["share_toward_goal"]
    assert shares["seed3"] == {"maddpg": 0.5} and set(shares["seed0"]) == {"maddpg", "rmaddpg"}
    histories = critic_probe.remembering_histories(4)
    for learner, share in shares["seed0"].items():
        model = Run("memory", "first-step", learner, 0).directory(tmp_path) / "model.zip"
        assert share == stepwise_critic_share(critic_probe, model, *histories)


def stepwise_critic_share(
    critic_probe: ModuleType,
    path: Path,
    obs: np.ndarray,
    actions: np.ndarray,
    distance: np.ndarray,
    gain: np.ndarray,
) -> float:
    """The critic probe's share computed another way: each step's five moves of agent 0 valued by unrolling
    the critic over the history up to that step with the move as its last action (the training path),
    not by one step from the replayed history's states (the probe's)."""
    policy = RecurrentMATD3.load(path, device="cpu").policy
    episodes, towards = len(obs), []
    with th.no_grad():
        for step in range(2, min(60, obs.shape[1])):
            values = []
            for move in range(len(critic_probe.MOVES)):
                history = actions[:, : step + 1].copy()
                history[:, step, 0, 0] = move
                zero = policy.initial_state(episodes).critic
                q, _ = policy.q_values(th.tensor(obs[:, : step + 1]), critic_probe.encode(history), zero)
                values.append(q[0, :, step].numpy())
            best = np.argmax(values, axis=0)
            far = distance[:, step] > 0.1
            towards += list(gain[np.arange(episodes), step, best][far] > 0)
    return float(np.mean(towards))


def test_the_memory_verdict_needs_both_margins_and_half_the_gap():
    from benchmarks.studies.memory_report import memory_verdict

    def row(*returns):
        return {"returns": np.array(returns, dtype=float)}

    rows = {
        "maddpg": row(-170, -171, -169),
        "maddpg-fs4": row(-160, -161, -159),
        "actor": row(-100, -101, -99),  # beats both by far, closes 64% of the gap
        "critic": row(-158, -159, -157),  # beats both, closes 11%
        "rmaddpg": row(-100, -160, -40),  # closes 64% on average, but beats stacked frames by 60 ± 35 only
    }
    assert memory_verdict(rows, remember=-60.0)["passed"] == ["actor"]
    # the stricter bar: 80% of the gap on every seed, not only on average
    steady = {"rmaddpg-gru-state": row(-71, -72, -70), "rmaddpg-state": row(-60, -60, -100)}  # 90%; 88%
    verdict = memory_verdict({**rows, **steady}, remember=-60.0)
    assert verdict["passed"] == ["actor", "rmaddpg-gru-state", "rmaddpg-state"]
    assert verdict["every_seed"] == ["rmaddpg-gru-state"]  # the other's third seed closes 64%
    assert "every seed: **R-MADDPG, GRU cells, state critic**" in verdict["lines"][-1]
    assert memory_verdict({"actor": row(-100, -101)}, remember=-60.0)["passed"] == []
    no_gap = memory_verdict(rows, remember=-170.0)  # where memory cannot pay, nobody passes
    assert no_gap["passed"] == [] and "cannot pay" in no_gap["lines"][0]
    # a memoryless team as good as the remembering one: MADDPG's gap is one of learning, not of memory
    learning_gap = memory_verdict(rows, remember=-60.0, memoryless_team=-60.5)
    assert learning_gap["passed"] == [] and "best memoryless team (-60.5)" in learning_gap["lines"][0]


def test_the_ppo_diagnosis_keeps_the_entries_of_models_trained_elsewhere(tmp_path, monkeypatch):
    # Models are not committed: a diagnosis where only some are present must not drop the others' entries.
    import benchmarks.studies.memory as memory

    path = tmp_path / "memory" / "ppo_diagnosis.json"
    path.parent.mkdir()
    path.write_text(json.dumps({"first-step/seed0": {"entropy": 2.0}, "agent0-b5/seed1": {"entropy": 9.0}}))
    model = Run("memory", "agent0-b5", "rppo", 1).directory(tmp_path) / "model.zip"
    model.parent.mkdir(parents=True)
    model.write_bytes(b"")
    monkeypatch.setattr(memory, "ppo_diagnosis", lambda task, seed, root: {"entropy": float(seed)})
    memory.diagnose(["agent0-b5"], 2, tmp_path)
    assert json.loads(path.read_text()) == {
        "agent0-b5/seed1": {"entropy": 1.0},
        "first-step/seed0": {"entropy": 2.0},
    }
