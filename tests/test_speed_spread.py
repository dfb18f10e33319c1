"""``python -m benchmarks.speed spread``, ours against AgileRL's MADDPG like for like, without AgileRL: both
sides' evaluation is the MPE study's on the same fixed episodes (bit for bit), greedy and sampled; the
``settings`` axis (each side's own defaults, one shared setting); the quick path end to end with ours only,
resuming; the report's statistics; AgileRL's command line; the old comparison's files still read apart."""

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from benchmarks.harness.evaluation import versus
from benchmarks.speed import agilerl_maddpg as peer
from benchmarks.speed import harness, spread, workloads
from benchmarks.studies import mpe
from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.experiment import EVAL_SEED_OFFSET
from sb3_rmaddpg.zoo.utils import read_hyperparams

RATES = {key: workloads.PAPER_HYPERPARAMS[key] for key in workloads.RATES}


def test_the_peers_copies_of_our_constants_are_ours():
    assert peer.EVAL_SEED_OFFSET == EVAL_SEED_OFFSET
    assert peer.MODES == ("greedy", "sampled")
    assert workloads.RUNNERS == ("ours", "agilerl") and workloads.SETTINGS_NAMES == ("own", "shared")


def untrained(policy: str) -> RecurrentMADDPG:
    return workloads.build_ours(workloads.ours_hyperparams("shared") | {"policy": policy}, seed=3)


@pytest.mark.parametrize("policy", ["MlpPolicy", "LstmPolicy"])
def test_the_fixed_episodes_and_the_return_are_the_mpe_studys_bit_for_bit(policy):
    """Our greedy policy (its recurrent state carried along each episode) scores exactly what the MPE
    study's ``returns_of`` gives it: the same episodes, the same team return, for both sides' one rule."""
    model = untrained(policy)
    greedy = peer.evaluate(workloads.ours_policy_of(model)(True), 8)
    np.testing.assert_array_equal(greedy, mpe.returns_of(model, "simple_spread", 8))
    space = mpe.make_env("simple_spread", 1, 0).action_space
    zero = mpe.returns_of(mpe.ActionZero(space), "simple_spread", 8)
    np.testing.assert_array_equal(peer.evaluate(lambda: lambda obs: dict.fromkeys(obs, 0), 8), zero)


def test_both_modes_are_scored_and_the_sampled_one_repeats_with_its_seed():
    model = untrained("LstmPolicy")
    record = peer.evaluate_modes(workloads.ours_policy_of(model), 6, seed=1)
    assert record["eval_episodes"] == 6 and record["eval_seed_offset"] == EVAL_SEED_OFFSET
    for mode in peer.MODES:
        assert len(record[f"{mode}_returns"]) == 6
        assert record[f"{mode}_return"] == pytest.approx(np.mean(record[f"{mode}_returns"]))
    assert record["greedy_returns"] != record["sampled_returns"]  # an untrained policy is far from peaked
    again = peer.evaluate_modes(workloads.ours_policy_of(model), 6, seed=1)
    assert again == record
    assert (
        peer.evaluate_modes(workloads.ours_policy_of(model), 6, seed=2)["sampled_returns"]
        != (record["sampled_returns"])
    )


def test_each_side_has_its_own_settings_and_the_shared_ones_agree():
    own = workloads.ours_hyperparams("own")
    entry, key = read_hyperparams("rmaddpg", workloads.SPREAD_ZOO_ENV)
    assert key == workloads.SPREAD_ZOO_ENV and own == {k: v for k, v in entry.items() if k != "n_timesteps"}
    assert peer.agilerl_settings("own") == peer.AGILERL_OWN and peer.AGILERL_OWN["maddpg"] == {}
    ours, theirs = workloads.ours_hyperparams("shared"), peer.agilerl_settings("shared", RATES)
    maddpg = theirs["maddpg"]
    assert ours["n_envs"] == theirs["n_envs"] == 1 and ours["batch_size"] == maddpg["batch_size"] == 1024
    assert ours["sequence_length"] == 1 and ours["train_freq"] == maddpg["learn_step"] == peer.TRAIN_FREQ
    assert ours["buffer_size"] == theirs["buffer_size"] and ours["learning_starts"] == maddpg["batch_size"]
    assert ours["learning_rate"] == maddpg["lr_actor"] == maddpg["lr_critic"]
    assert (ours["gamma"], ours["tau"]) == (maddpg["gamma"], maddpg["tau"])
    assert workloads.ours_hyperparams("shared", n_envs=8)["train_freq"] == peer.TRAIN_FREQ // 8
    with pytest.raises(ValueError, match="need the rates"):
        peer.agilerl_settings("shared", {"gamma": 0.95})
    for bad in (lambda: peer.agilerl_settings("theirs"), lambda: workloads.ours_hyperparams("theirs")):
        with pytest.raises(ValueError, match="expected 'own' or 'shared'"):
            bad()


def test_agilerls_command_takes_our_rates_only_at_the_shared_settings(monkeypatch):
    commands: list[list[str]] = []

    def fake_run(command: list[str], **kwargs: Any) -> subprocess.CompletedProcess:
        commands.append(command)
        return subprocess.CompletedProcess(command, 0, stdout='{"steps": 8}\n', stderr="")

    monkeypatch.setattr(workloads.subprocess, "run", fake_run)
    assert workloads.run_agilerl(8, 0, None, settings="own", eval_episodes=100) == {"steps": 8}
    workloads.run_agilerl(8, 1, 4, 16, acting_only=True)
    own, shared = (" ".join(command) for command in commands)
    assert "--settings own" in own and "--eval-episodes 100" in own
    assert "--n-envs" not in own and "--learning-rate" not in own
    assert "--settings shared" in shared and "--n-envs 4" in shared and "--acting-only" in shared
    assert all(f"--{key.replace('_', '-')} {value}" in shared for key, value in RATES.items())


def fake_record(runner: str, settings: str, seed: int, greedy: float, sampled: float) -> dict[str, Any]:
    hyperparameters = (
        {"recurrent_maddpg": {"n_envs": 8}} if runner == "ours" else {"maddpg": {"learn_step": 5}}
    )
    return {
        "runner": runner,
        "settings": settings,
        "seed": seed,
        "steps": 300_000,
        "wall_s": 600.0,
        "train_return": greedy,
        "eval_episodes": 100,
        "greedy_return": greedy,
        "sampled_return": sampled,
        "hyperparameters": hyperparameters | {"n_envs": 8},
    }


def test_the_report_compares_the_sides_within_each_setting_and_mode_and_reads_the_old_runs_apart(tmp_path):
    values = {("ours", 0): -15.0, ("ours", 1): -17.0, ("ours", 2): -16.0, ("agilerl", 0): -20.0}
    values[("agilerl", 1)] = -24.0
    for (runner, seed), value in values.items():
        record = fake_record(runner, "own", seed, value, value - 1.0)
        workloads.write_report(workloads.comparison_path(tmp_path, runner, "own", seed), record)
    old = {"runner": "ours", "seed": 0, "steps": 300_000, "train_return": -15.2, "eval_return": -14.5}
    (tmp_path / "ours_seed0.json").write_text(json.dumps(old))
    comparison = workloads.collect_comparison(tmp_path)
    assert set(comparison["cells"]) == {"own/greedy", "own/sampled"}
    greedy = comparison["cells"]["own/greedy"]
    assert greedy["ours"]["seeds"] == [0, 1, 2] and greedy["ours"]["mean"] == pytest.approx(-16.0)
    assert greedy["ours"]["se"] == pytest.approx(1 / np.sqrt(3)) and greedy["ours"]["median"] == -16.0
    assert greedy["agilerl"]["per_seed"] == [-20.0, -24.0]
    difference = versus(np.array([-15.0, -17.0, -16.0]), np.array([-20.0, -24.0]))
    assert greedy["ours_minus_agilerl"] == pytest.approx({"mean": 6.0, "se": difference[1], "seeds": 2})
    assert comparison["cells"]["own/sampled"]["ours"]["mean"] == pytest.approx(-17.0)
    assert comparison["sides"]["agilerl/own"]["wall_h"] == pytest.approx(600 / 3600)
    table = workloads.comparison_table(comparison)
    assert "| own | greedy | -16.0 ± 0.6 (median -16.0) | -22.0 ± 2.0 (median -22.0) | +6.0 ± 2.1 |" in table
    assert "| ours | own | 3 | 300,000 | 10.0 | none | n_envs=8 |" in table
    assert "| agilerl | own | 2 | 300,000 | 10.0 | none | n_envs=8, learn_step=5 |" in table
    previous = workloads.collect_returns(tmp_path)  # the old comparison only, as before
    assert previous["runs"] == {"ours": [old]} and previous["summary"]["ours"]["eval_return"] == -14.5


def test_the_report_names_the_seeds_whose_policy_scores_a_reference_teams_return_on_every_episode(tmp_path):
    """A run whose greedy returns are the action-0 team's on every fixed episode is a policy that never
    moves; one differing on a single episode is not; the reference teams' means are over the runs'
    episodes."""
    still, nearest = np.array([-26.0, -20.0, -30.0, -1.0]), np.array([-16.0, -14.0, -18.0, -2.0])
    episodes = {0: still[:3], 1: still[:3] + np.array([0.0, 0.0, 0.5]), 2: nearest[:3]}
    for seed, returns in episodes.items():
        record = fake_record("agilerl", "own", seed, float(returns.mean()), float(returns.mean()))
        record["greedy_returns"] = returns.tolist()
        workloads.write_report(workloads.comparison_path(tmp_path, "agilerl", "own", seed), record)
    teams = {"action-0 team": still.astype(np.float32), "nearest landmark": nearest.astype(np.float32)}
    comparison = workloads.collect_comparison(tmp_path, teams)
    collapsed = comparison["sides"]["agilerl/own"]["at_reference"]
    assert collapsed == {"action-0 team": [0], "nearest landmark": [2]}
    assert comparison["references"]["action-0 team"]["mean"] == pytest.approx(-76 / 3)
    table = workloads.comparison_table(comparison)
    assert "| 0 (action-0 team); 2 (nearest landmark) |" in table
    assert "Reference teams on the same episodes (± over episodes): action-0 team -25.3 ± 2.9" in table
    assert workloads.collect_comparison(tmp_path)["sides"]["agilerl/own"]["at_reference"] == {}


def test_the_committed_old_comparison_still_reads():
    old = workloads.collect_returns(harness.RESULTS / "spread")
    assert set(old["summary"]) == {"ours", "agilerl"} and old["steps"] == [300_000]
    assert all(s["seeds"] == [0, 1, 2] for s in old["summary"].values())
    assert workloads.collect_comparison(harness.RESULTS / "spread")["cells"].keys() <= {
        f"{name}/{mode}" for name in workloads.SETTINGS_NAMES for mode in peer.MODES
    }


@pytest.mark.filterwarnings("ignore:learn\\(total_timesteps=200\\) will make no updates")
def test_the_quick_run_trains_ours_at_both_settings_and_resumes(tmp_path, monkeypatch):
    output = tmp_path / "spread.json"
    argv = ["--quick", "--set", "steps=200", "--set", "eval_episodes=3", "--output", str(output)]
    report = harness.main("spread", spread, argv)
    directory = tmp_path / "spread"
    assert sorted(p.name for p in directory.iterdir()) == ["ours_own_seed0.json", "ours_shared_seed0.json"]
    for name in ("own", "shared"):
        record = json.loads((directory / f"ours_{name}_seed0.json").read_text())
        assert (record["runner"], record["settings"], record["seed"]) == ("ours", name, 0)
        assert record["steps"] >= 200 and record["wall_s"] > 0 and record["eval_episodes"] == 3
        assert len(record["greedy_returns"]) == len(record["sampled_returns"]) == 3
        given = record["hyperparameters"]["recurrent_maddpg"]
        expected = workloads.ours_hyperparams(name)
        assert {key: given[key] for key in expected} == json.loads(json.dumps(expected))
        filled = set(given) - set(expected)  # the package's defaults, filled in beside the settings
        assert given["seed"] == 0 and {"actor_entropy", "max_grad_norm"} <= filled
        assert record["code"] and record["steps_requested"] == 200  # the commit and the steps asked for
    assert set(report["comparison"]["cells"]) == {
        "own/greedy",
        "own/sampled",
        "shared/greedy",
        "shared/sampled",
    }
    assert "old_comparison" not in report
    table = output.with_suffix(".md").read_text()
    assert "| own | greedy |" in table and "| shared | sampled |" in table and "| ours | own | 1 |" in table

    def no_training(*args: Any) -> None:
        raise AssertionError("a finished run was trained again")

    monkeypatch.setattr(workloads, "train_ours", no_training)
    again = harness.main("spread", spread, argv)
    assert again["comparison"] == report["comparison"]


def test_unknown_runners_or_settings_stop_before_anything_runs(tmp_path):
    with pytest.raises(ValueError, match=r"runners \['theirs'\]"):
        workloads.run_returns(tmp_path, ["ours", "theirs"], ["own"], [0], 10, 1)
    with pytest.raises(ValueError, match=r"settings \['tuned'\]"):
        workloads.run_returns(tmp_path, ["ours"], ["tuned"], [0], 10, 1)
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(
    workloads.agilerl_missing() is not None, reason="AgileRL's venv (AGILERL_PYTHON) is not here"
)
@pytest.mark.parametrize("settings", ["own", "shared"])
def test_agilerl_trains_at_both_settings_and_scores_both_modes(settings):
    """Where AgileRL's venv is installed: a few steps of theirs, its hyperparameters and both evaluations."""
    record = workloads.run_agilerl(64, 0, None, settings=settings, eval_episodes=2)
    assert record["settings"] == settings and record["steps"] == 64
    assert len(record["greedy_returns"]) == len(record["sampled_returns"]) == 2
    given = record["hyperparameters"]
    expected = {"batch_size": 64, "learn_step": 5, "lr_actor": 0.001, "lr_critic": 0.01, "O_U_noise": True}
    if settings == "shared":
        expected = {"batch_size": 1024, "learn_step": 100} | {"lr_actor": RATES["learning_rate"]}
    assert {key: given["maddpg"][key] for key in expected} == expected
    assert given["n_envs"] == (8 if settings == "own" else 1) and given["network_groups"] == ["agent"]


def test_the_peer_imports_without_agilerl():
    """Our venv imports it for the evaluation and the settings; AgileRL loads only where it trains."""
    code = "import sys, benchmarks.speed.agilerl_maddpg; "
    code += "print(any(m.startswith('agilerl') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], cwd=Path(harness.ROOT), capture_output=True, text=True)
    assert out.stdout.strip() == "False", out.stderr
