"""The paper reproduction's quick path end to end: runs in worker processes, their curves and results,
the figures and the table, resuming without retraining, and the example episodes."""

import json
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import supersuit as ss
import torch as th

from benchmarks.harness.archive import pack
from benchmarks.harness.evaluation import evaluate_paired
from benchmarks.paper import training
from benchmarks.paper.__main__ import main
from benchmarks.paper.experiments import (
    ARCHITECTURES,
    DECISIVE_SETTINGS,
    DEFAULT_SETTINGS,
    EXPERIMENTS,
    MAX_STEPS,
    QUICK_SETTINGS,
    Config,
    RunSpec,
    Settings,
    algorithm_of,
    make_env,
    make_model,
)
from benchmarks.paper.plots import report_directory, write_report
from benchmarks.paper.tables import return_table, training_blocks, training_table
from sb3_rmaddpg.envs import arrival_v0

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def check_png(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_MAGIC, path


def test_quick_sweep_writes_results_and_resumes(tmp_path, capsys):
    args = ["maddpg-budget", "--quick", "--seeds", "1", "--allow-dirty", "--out", str(tmp_path)]
    main([*args, "--jobs", "2"])
    root = tmp_path / "paper-quick"
    configs = EXPERIMENTS["maddpg-budget"]
    results = {}
    for config in configs:
        directory = config.run(0).directory(root, QUICK_SETTINGS)
        result = json.loads((directory / "result.json").read_text())
        assert json.loads((directory / "config.json").read_text())["config_key"] == config.key
        assert result["episodes_trained"] == QUICK_SETTINGS.episodes
        assert result["n_updates"] > 0
        assert 0.0 < result["team_dist"] < 6.0 and 0.0 <= result["team_diff"] < 3.0
        assert 0.0 < result["greedy_team_dist"] < 10.0 and 0.0 <= result["greedy_team_diff"] < 10.0
        assert result["steps"] == result["steps_requested"] == QUICK_SETTINGS.episodes * MAX_STEPS
        assert result["code"] == result["provenance"][-1]["code"] and len(result["provenance"]) == 1
        returns = np.load(directory / "eval-returns.npz")
        assert len(returns["greedy"]) == QUICK_SETTINGS.eval_episodes
        # the saved model plays the paired episodes greedily again to the returns recorded
        model = algorithm_of(config.run(0)).load(directory / "model.zip")
        make = partial(make_env, config.run(0), QUICK_SETTINGS)
        replayed = evaluate_paired(model, make, QUICK_SETTINGS.eval_episodes)["greedy"]["return"]
        np.testing.assert_allclose(replayed, returns["greedy"], rtol=1e-6)
        for mode in ("greedy", "sampled"):
            assert result[f"{mode}_return"] == pytest.approx(float(returns[mode].mean()), rel=1e-6)
        assert not (directory / "checkpoint").exists()  # dropped once the run is finished
        assert 0.0 <= result["messages_sent_last"] <= config.comm_budget
        # the clock is training's and evaluation's
        clocks = result["train_wall_clock_s"] + result["eval_wall_clock_s"]
        assert clocks <= result["wall_clock_s"] < clocks + 0.5
        assert result["paper_settings"]["batch_size"] == 256
        curve = pd.read_csv(directory / "progress.csv")
        # the training reward is the curve's last point: the mean return of the episodes trained
        assert result["reward"] == pytest.approx(curve["rollout/ep_rew_mean"].iloc[-1], rel=1e-6)
        assert curve["time/episodes"].iloc[-1] == QUICK_SETTINGS.episodes
        assert np.isfinite(curve["rollout/team_dist"]).all()
        results[config.key] = (directory / "result.json").stat().st_mtime_ns
    check_png(root / "maddpg-budget.png")
    table = (root / "results.md").read_text()
    assert "| partial, maddpg, 200 messages | 1 (0) |" in table
    assert "| partial, rmaddpg, 20 messages | 1 (0) |" in table
    assert "| *straight to the goal (scripted, partial)* | - |" in table
    assert "| partial, rmaddpg, 0 messages | 0 | not run |" in table  # not run: not invented
    assert "## authors-bug" not in table  # authors' reward only

    capsys.readouterr()
    main(args)
    assert f"{len(configs)} of {len(configs)} runs already finished; training 0" in capsys.readouterr().out
    for config in configs:
        directory = config.run(0).directory(root, QUICK_SETTINGS)
        assert (directory / "result.json").stat().st_mtime_ns == results[config.key]

    # Packed, the runs still count as finished and report the same table; their models stay in place.
    table = (root / "results.md").read_text()
    assert pack(root) == len(configs)
    assert not list((root / "raw").rglob("result.json"))
    assert (configs[0].run(0).directory(root, QUICK_SETTINGS) / "model.zip").is_file()
    capsys.readouterr()
    main(args)
    assert f"{len(configs)} of {len(configs)} runs already finished; training 0" in capsys.readouterr().out
    assert (root / "results.md").read_text() == table


def test_quick_examples_draw_trajectories(tmp_path):
    main(["examples", "--quick", "--seeds", "1", "--allow-dirty", "--out", str(tmp_path)])
    root = tmp_path / "paper-quick"
    check_png(root / "examples.png")
    assert (root / "examples.gif").read_bytes()[:6] == b"GIF89a"
    assert "![examples](examples.png)" in (root / "results.md").read_text()


@pytest.mark.parametrize("observability", ["partial", "full"])
def test_batched_frame_stack_equals_supersuit(observability):
    """The frame-stacked MADDPG runs stack with SB3's VecFrameStack on the batched env; it must give
    SuperSuit's frame_stack_v1 observations of the PettingZoo view, also across an episode's end."""
    spec = RunSpec("maddpg-fs4", observability, 20, seed=3)
    batched = make_env(spec, QUICK_SETTINGS, n_envs=1, seed=3)
    stacked = ss.frame_stack_v1(arrival_v0.parallel_env(observability=observability, comm_budget=20), 4)
    obs = batched.reset()
    reference, _ = stacked.reset(seed=3)
    rng = np.random.default_rng(0)
    for step in range(130):
        assert np.array_equal(obs[0], np.stack([reference[agent] for agent in stacked.possible_agents])), step
        actions = np.stack([rng.integers(0, 5, 2), rng.integers(0, 2, 2)], axis=1)
        obs, _, dones, infos = batched.step(actions[None])
        reference, *_ = stacked.step(dict(zip(stacked.possible_agents, actions)))
        if dones[0]:
            terminal = infos[0]["terminal_observation"]
            assert np.array_equal(terminal, np.stack([reference[a] for a in stacked.possible_agents]))
            reference, _ = stacked.reset()


def test_quick_authors_bug_experiment(tmp_path):
    """The authors' observation shift on and off for the four learners (and the authors' single-step
    stored-state replay), partial and full, under the authors' reward; drawn in their units and ours."""
    main(["authors-bug", "--quick", "--seeds", "1", "--allow-dirty", "--out", str(tmp_path), "--jobs", "2"])
    root = tmp_path / "paper-quick" / "original-reward"
    settings = Settings(**{**QUICK_SETTINGS.__dict__, "reward": "original"})
    configs = EXPERIMENTS["authors-bug"]
    assert len(configs) == 24 and sum(config.authors_bug for config in configs) == 12
    for config in configs:
        directory = config.run(0).directory(root, settings)
        result = json.loads((directory / "result.json").read_text())
        assert result["run"]["authors_bug"] == config.authors_bug
        assert result["env"]["reward"] == "original"
        assert result["algorithm_kwargs"].get("sequence_length") == (
            1 if config.buffer == "single-stored" else None
        )
        curve = pd.read_csv(directory / "progress.csv")
        assert np.isfinite(curve["rollout/sq_dist"]).all()  # the authors' units
    check_png(root / "authors-bug.png")
    table = (root / "results.md").read_text()
    assert "| partial, maddpg, 20 messages, authors' bug | 1 (0) |" in table
    assert "| full, critic, 20 messages, replay single-stored | 1 (0) |" in table
    assert "| *radial model (1 cells per step): full* |" in table


def test_observation_shift_stores_the_next_observation_for_later_agents():
    """Agent 0 stores (o_t, o_{t+1}); agent 1 stores (o_{t+1}, o_{t+1}), as the authors' train.py:241."""
    model = make_model(RunSpec("maddpg", "partial", 20, 0, authors_bug=True), QUICK_SETTINGS)
    model.learn(200)
    buffer = model.replay_buffer
    width = buffer.observations.shape[-1] // 2
    obs, next_obs = buffer.observations[:2], buffer.next_observations[:2]
    assert np.array_equal(obs[..., width:], next_obs[..., width:])
    assert np.array_equal(obs[1, :, :width], next_obs[0, :, :width])  # agent 0: o_{t+1} is the next row's o
    assert not np.array_equal(obs[..., :width], next_obs[..., :width])


@pytest.mark.parametrize(
    "spec",
    [
        RunSpec("critic", "partial", 20, 0, buffer="single-stored", authors_bug=True),
        # a RecurrentMATD3 learner: its checkpoint loads as RecurrentMATD3 with its policy delay
        RunSpec("maddpg-delay2", "full", 20, 0),
        # a state critic (decisive-state's) behind the paper's env wrappers, its buffer's states resumed
        RunSpec("rmaddpg-gru-state", "partial", 20, 0),
    ],
    ids=["authors-replay", "policy-delay", "state-critic"],
)
def test_killed_run_resumes_to_the_uninterrupted_result(spec, tmp_path, monkeypatch):
    """A run killed after its first checkpoint, with the next chunk's log already written, resumes from
    that checkpoint and ends with the same curve, weights and evaluation as a run never stopped."""
    settings = Settings(
        episodes=24,
        batch_size=4,
        n_envs=8,
        learning_starts_episodes=8,
        checkpoint_episodes=8,
        eval_episodes=20,
    )
    whole = training.train_run(spec, settings, tmp_path / "whole", allow_dirty=True)

    real_save = training.save_checkpoint

    def killed_at_second_checkpoint(model, directory, progress):
        if progress["chunks"] == 2:
            raise KeyboardInterrupt("killed")
        real_save(model, directory, progress)

    monkeypatch.setattr(training, "save_checkpoint", killed_at_second_checkpoint)
    with pytest.raises(KeyboardInterrupt):
        training.train_run(spec, settings, tmp_path / "killed", allow_dirty=True)
    directory = spec.directory(tmp_path / "killed", settings)
    assert (directory / "log" / "0001.csv").is_file() and not (directory / "result.json").exists()
    monkeypatch.setattr(training, "save_checkpoint", real_save)
    resumed = training.train_run(spec, settings, tmp_path / "killed", allow_dirty=True)

    assert resumed["sessions"] == 2 and whole["sessions"] == 1
    assert len(resumed["provenance"]) == 2 and resumed["code"] == resumed["provenance"][-1]["code"]
    assert resumed["greedy_return"] == whole["greedy_return"]
    assert resumed["sampled_return"] == whole["sampled_return"]
    curves = [
        pd.read_csv(spec.directory(root, settings) / "progress.csv")
        for root in (tmp_path / "whole", tmp_path / "killed")
    ]
    columns = [c for c in curves[0].columns if not c.startswith("time/") or c == "time/episodes"]
    pd.testing.assert_frame_equal(curves[0][columns], curves[1][columns])
    models = [
        algorithm_of(spec).load(spec.directory(root, settings) / "model.zip")
        for root in (tmp_path / "whole", tmp_path / "killed")
    ]
    assert models[1].policy_delay == ARCHITECTURES[spec.arch].matd3_kwargs.get("policy_delay", 1)
    for a, b in zip(models[0].policy.state_dict().values(), models[1].policy.state_dict().values()):
        assert th.equal(a, b)


def test_a_report_under_other_settings_never_overwrites_the_roots(tmp_path):
    """The decisive run trains under its own settings: its report goes to ``reports/<tag>/`` with its
    experiment only, and the root's report (of the default settings) links to it instead."""
    root = tmp_path / "original-reward"
    (root / "results.md").parent.mkdir(parents=True)
    (root / "results.md").write_text("the default settings' report")
    out = report_directory(root, DECISIVE_SETTINGS, DEFAULT_SETTINGS)
    assert out == root / "reports" / DECISIVE_SETTINGS.tag
    assert (
        report_directory(
            root, Settings(**{**DEFAULT_SETTINGS.__dict__, "reward": "original"}), DEFAULT_SETTINGS
        )
        == root
    )
    report = write_report(root, DECISIVE_SETTINGS, 1, ("decisive",), out).read_text()
    assert (root / "results.md").read_text() == "the default settings' report"
    assert "## decisive" in report and "## observability" not in report and "## authors-bug" not in report
    home = write_report(root, Settings(**{**DEFAULT_SETTINGS.__dict__, "reward": "original"}), 1).read_text()
    assert f"[reports/{DECISIVE_SETTINGS.tag}/results.md](reports/{DECISIVE_SETTINGS.tag}/results.md)" in home


def write_references(root: Path, n_agents: int, straight: np.ndarray) -> None:
    """A cached reference-team evaluation whose straight and random teams return ``straight`` (one value
    per paired episode), so a return table is built without playing them."""
    episodes = len(straight)
    team = {
        "return": straight,
        "sq_dist": np.ones(episodes),
        "diff2": np.ones(episodes),
        "agent_dist": np.ones((episodes, n_agents)),
        "messages_sent": np.zeros(episodes),
    }
    labels = ("straight to the goal (scripted, partial)", "random team")
    np.savez(
        root / f"references-original-n{n_agents}-e{episodes}.npz",
        **{f"{label}|{key}": values for label in labels for key, values in team.items()},
    )


def write_run(root: Path, settings: Settings, config: Config, seed: int, greedy: np.ndarray) -> None:
    """A finished run of ``config`` whose paired greedy returns are ``greedy``."""
    directory = config.run(seed).directory(root, settings)
    directory.mkdir(parents=True)
    (directory / "result.json").write_text("{}")
    np.savez(directory / "eval-returns.npz", greedy=greedy)


def test_each_number_of_agents_is_compared_with_its_own_references(tmp_path):
    """Returns grow several-fold from 2 to 4 agents, so a learner's paired difference must be taken to the
    straight-to-goal team of its own number of agents, and each group gets its own reference rows."""
    settings = Settings(**{**DEFAULT_SETTINGS.__dict__, "reward": "original", "eval_episodes": 4})
    configs = [Config("maddpg", "partial", 20, n_agents=n) for n in (3, 4)]
    rows = []
    for config, offset in zip(configs, (10.0, -20.0)):
        n = config.n_agents
        straight = -100.0 * n + np.arange(4.0)
        write_references(tmp_path, n, straight)
        write_run(tmp_path, settings, config, 0, straight + offset)
        rows.append(
            {"config_key": config.key, "run.seed": 0, "greedy_return": float(np.mean(straight + offset))}
        )
    table = return_table(configs, pd.DataFrame(rows), tmp_path, settings, cells_per_step=1).splitlines()
    learners = [line for line in table if line.startswith("| partial, maddpg")]
    assert "3 agents | 1 (0) | -288.5 | +10.0 ± 0.0 |" in learners[0]
    assert "4 agents | 1 (0) | -418.5 | -20.0 ± 0.0 |" in learners[1]
    straight_rows = [line for line in table if line.startswith("| *straight to the goal")]
    assert [row.split(" | ")[0] for row in straight_rows] == [
        "| *straight to the goal (scripted, partial), 3 agents*",
        "| *straight to the goal (scripted, partial), 4 agents*",
    ]
    assert table.index(straight_rows[0]) < table.index(learners[1])  # each group ends with its references


def test_recurrent_learners_are_compared_with_maddpg_over_seeds(tmp_path):
    """Whether recurrence pays is a difference between learners whose error is the seed-to-seed spread:
    each recurrent row's *vs MADDPG* is the difference of seed means ± sqrt(s²/n + s'²/n') against MADDPG
    under the same condition (whatever the replay), and it is left empty with fewer than 2 seeds."""
    settings = Settings(**{**DEFAULT_SETTINGS.__dict__, "reward": "original", "eval_episodes": 4})
    write_references(tmp_path, 2, -70.0 + np.arange(4.0))
    (tmp_path / "bounds.json").write_text(
        json.dumps({"original-cells1": dict.fromkeys(("full", "memory", "memoryless", "straight"), 0.5)})
    )
    returns = {
        Config("maddpg", "partial", 20): (-80.0, -76.0),
        Config("critic", "partial", 20): (-70.0, -74.0),
        Config("critic", "partial", 20, "single-stored"): (-72.0, -72.0),
        Config("actor", "partial", 20): (-60.0,),
    }
    rows = []
    for config, seeds in returns.items():
        for seed, value in enumerate(seeds):
            write_run(tmp_path, settings, config, seed, np.full(4, value))
            rows.append({"config_key": config.key, "run.seed": seed, "greedy_return": value})
    table = return_table(list(returns), pd.DataFrame(rows), tmp_path, settings, cells_per_step=1)
    cells = {row.split(" | ")[0][2:]: row.split(" | ")[4] for row in table.splitlines()[2:6]}
    assert cells == {
        "partial, maddpg, 20 messages": "-",
        "partial, critic, 20 messages": "+6.0 ± 2.8",  # sqrt(8 / 2 + 8 / 2)
        "partial, critic, 20 messages, replay single-stored": "+6.0 ± 2.0",  # sqrt(0 + 8 / 2)
        "partial, actor, 20 messages": "-",
    }


def test_training_blocks_skip_the_start_of_learning_then_take_quarters():
    assert training_blocks(6400) == [(800, 1600), (1600, 3200), (3200, 4800), (4800, 6400)]
    assert training_blocks(1600) == [(200, 400), (400, 800), (800, 1200), (1200, 1600)]


def test_training_table_averages_each_block_per_seed_with_errors_over_seeds():
    """Whether a learner still improves comes from this table: each seed's mean of the logged 100-episode
    returns whose window lies inside the block (a return logged at episode 250 or 450 straddles a block's
    start and is left out), then mean ± std / sqrt(n) over the seeds the return table has (result format
    2), and each seed's change from the first block to the last; configurations without curves are left
    out."""
    configs = [Config("maddpg", "partial", 20), Config("critic", "partial", 20)]
    logged = [250, 300, 400, 450, 500, 800]
    curves = pd.DataFrame(
        {
            "config_key": configs[0].key,
            "seed": [f"seed{seed}" for seed in range(3) for _ in logged],
            "episodes": logged * 3,
            "return": [0.0, -90.0, -80.0, 0.0, -70.0, -60.0]
            + [0.0, -70.0, -70.0, 0.0, np.nan, -64.0]
            + [0.0] * 6,
        }
    )
    # Seed 2 is an older run (result format 1) that the return table leaves out.
    results = pd.DataFrame({"config_key": configs[0].key, "run.seed": [0, 1, 2], "result_format": [2, 2, 1]})
    table = training_table(configs, curves, results, episodes=800, marks=2).splitlines()
    assert table[2] == "| training return over episodes | seeds | 200-400 | 400-800 | last - first |"
    # Block means -85 and -70, then -65 and -64; changes +20 and +6.
    assert table[4:] == ["| partial, maddpg, 20 messages | 2 | -77.5 ± 7.5 | -64.5 ± 0.5 | +13.0 ± 7.0 |"]
