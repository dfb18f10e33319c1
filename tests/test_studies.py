"""The studies on the harness at a tiny size: each trains its grid through the shared command line, writes
one result per run and reports from the finished runs."""

import json
from pathlib import Path

import pytest

from benchmarks.harness.runner import read_result
from benchmarks.studies import action_encoding, fixed_point


def test_action_encoding_trains_both_encodings_and_pairs_them_by_seed(tmp_path, monkeypatch):
    monkeypatch.setattr(action_encoding, "STEPS", 1_700)  # one batch of episodes, then updates
    monkeypatch.setattr(action_encoding, "EVAL_EPISODES", 2)
    action_encoding.STUDY.main(["run", "--seeds", "1", "--out", str(tmp_path)])
    for run in action_encoding.STUDY.runs(["simple_spread"], action_encoding.ENCODINGS, 1):
        result = read_result(run, tmp_path)
        assert result["steps"] == 1_700 and result["train_return"] < 0.0 and result["greedy_return"] < 0.0
    table = (tmp_path / "action_encoding" / "results.md").read_text()
    assert "| greedy (20 fixed episodes) |" in table and table.rstrip().endswith("| 1 |")


def test_fixed_point_compares_each_setting_with_straight_and_with_maddpg(tmp_path, monkeypatch):
    tiny = fixed_point.Probe(episodes=24, warm=4, n_envs=4, batch=8, eval=20, clone_iterations=20)
    monkeypatch.setattr(fixed_point, "PROBE", tiny)
    args = ["run", "--learners", "maddpg", "td3", "--seeds", "1", "--out", str(tmp_path)]
    fixed_point.STUDY.main(args)
    (maddpg, td3) = fixed_point.STUDY.runs(["arrival"], ["maddpg", "td3"], 1)
    result = read_result(td3, tmp_path)
    assert result["model"]["n_critics"] == 2 and result["model"]["policy_delay"] == 2
    assert result["updates"] > tiny.warm and len(result["greedy_returns"]) == tiny.eval
    assert read_result(maddpg, tmp_path)["model"]["n_critics"] == 1
    table = (tmp_path / "fixed_point" / "results.md").read_text()
    assert "| maddpg | 1 |" in table and "| td3 | 1 |" in table
    vs_maddpg = table.split("| td3 | 1 |")[1].split("|")[2]
    difference = sum(result["greedy_returns"]) / tiny.eval - read_result(maddpg, tmp_path)["greedy_return"]
    assert float(vs_maddpg.split("±")[0]) == pytest.approx(difference, abs=0.006)


def test_mpe_trains_a_curve_per_learner_and_reports_it_beside_the_reference_teams(tmp_path, monkeypatch):
    from benchmarks.studies import mpe

    monkeypatch.setattr(mpe, "STEPS", 2 * 1_600)  # two curve points of one 16-env rollout of 100 steps each
    monkeypatch.setattr(mpe, "CURVE_POINTS", 2)
    monkeypatch.setattr(mpe, "CURVE_EPISODES", 2)
    monkeypatch.setattr(mpe, "EVAL_EPISODES", 3)
    monkeypatch.setattr(mpe, "MADDPG_KWARGS", {**mpe.MADDPG_KWARGS, "learning_starts": 800, "batch_size": 4})
    args = ["run", "--tasks", "simple_speaker_listener", "--learners", "maddpg", "rmatd3", "--seeds", "1"]
    mpe.MPE.main([*args, "--out", str(tmp_path)])
    maddpg, rmatd3 = mpe.MPE.runs(["simple_speaker_listener"], ["maddpg", "rmatd3"], 1)
    result = read_result(rmatd3, tmp_path)
    assert [point["steps"] for point in result["curve"]] == [1_600, 3_200]
    assert result["algorithm"]["class"] == "RecurrentMATD3" and result["greedy_return"] < 0.0
    summary = (tmp_path / "mpe" / "summary.json").read_text()
    table = (tmp_path / "mpe" / "results.md").read_text()
    assert "| R-MADDPG, TD3's tricks | " in table and "| *action-0 team* |" in table
    assert '"simple_spread"' in summary and (tmp_path / "mpe" / "curves.png").stat().st_size > 10_000
    # the references are cached per task and played on the same fixed episodes as the learners
    references = mpe.reference_returns("simple_speaker_listener", tmp_path)
    assert references["random team"].shape == (3,) and read_result(maddpg, tmp_path)["greedy_return"] < 0.0


def test_action_zero_team_plays_action_zero_for_every_agent_of_every_env():
    from benchmarks.studies import mpe

    env = mpe.make_env("simple_speaker_listener", 3, 0)
    actions, state = mpe.ActionZero(env.action_space).predict(env.reset(), None, None, True)
    assert state is None and len(actions) == 3
    assert all(action == 0 for joint in actions for action in joint.values())
    assert set(actions[0]) == set(env.action_space.spaces)


def test_early_runs_report_returns_and_how_committed_each_greedy_policy_is(tmp_path, monkeypatch):
    from benchmarks.studies import mpe

    monkeypatch.setattr(mpe, "EARLY_STEPS", 1_600)
    monkeypatch.setattr(mpe, "EARLY_KWARGS", {**mpe.EARLY_KWARGS, "learning_starts": 800, "batch_size": 4})
    monkeypatch.setattr(mpe, "EARLY_TASKS", ["simple_speaker_listener"])
    monkeypatch.setattr(mpe, "EARLY_LEARNERS", ["maddpg"])
    monkeypatch.setattr(mpe, "CURVE_EPISODES", 4)
    monkeypatch.setattr(mpe, "EVAL_EPISODES", 3)
    monkeypatch.setattr(mpe, "TASKS", {"simple_speaker_listener": mpe.TASKS["simple_speaker_listener"]})
    mpe.MPE.main(["early", "--seeds", "1", "--out", str(tmp_path)])
    runs = json.loads((tmp_path / "mpe" / "early.json").read_text())
    shares = runs["simple_speaker_listener/maddpg/seed0"]["greedy_action_share"]
    assert set(shares) == {"listener_0", "speaker_0"}
    assert 1 / 5 <= shares["listener_0"] <= 1 and 1 / 3 <= shares["speaker_0"] <= 1
    table = (tmp_path / "mpe" / "results.md").read_text()
    assert "| simple_speaker_listener | MADDPG | 1 | " in table
    # a second call trains nothing: the finished run is kept as it was
    mpe.early(1, tmp_path)
    assert json.loads((tmp_path / "mpe" / "early.json").read_text()) == runs


def test_spread_is_compared_with_agilerl_from_the_committed_runs():
    from benchmarks.studies import mpe

    lines = mpe.agilerl_lines(Path(__file__).parents[1] / "benchmarks" / "results")
    rows = {line.split(" | ")[0].lstrip("| "): line for line in lines if line.startswith("| ")}
    assert {"ours", "agilerl"} <= set(rows) and "(seed 2)" in rows["agilerl"]
    assert mpe.agilerl_lines(Path("no-such-results")) == []
