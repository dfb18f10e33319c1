"""The paper reproduction's quick path end to end: runs in worker processes, their curves and results,
the figures and the table, resuming without retraining, and the example episodes."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import supersuit as ss

from benchmarks.paper.__main__ import main
from benchmarks.paper.experiments import EXPERIMENTS, QUICK_SETTINGS, RunSpec, make_env
from sb3_rmaddpg.envs import arrival_v0

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def check_png(path: Path) -> None:
    assert path.read_bytes()[:8] == PNG_MAGIC, path


def test_quick_sweep_writes_results_and_resumes(tmp_path, capsys):
    args = ["maddpg-budget", "--quick", "--seeds", "1", "--out", str(tmp_path)]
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
        assert 0.0 < result["eval_team_dist"] < 10.0 and 0.0 <= result["eval_team_diff"] < 10.0
        assert 0.0 <= result["messages_sent_last"] <= config.comm_budget
        assert result["reward"] < 0.0 and result["wall_clock_s"] > 0.0
        assert result["paper_settings"]["batch_size"] == 256
        curve = pd.read_csv(directory / "progress.csv")
        assert curve["time/episodes"].iloc[-1] == QUICK_SETTINGS.episodes
        assert np.isfinite(curve["rollout/team_dist"]).all()
        results[config.key] = (directory / "result.json").stat().st_mtime_ns
    check_png(root / "maddpg-budget.png")
    table = (root / "results.md").read_text()
    assert "| MADDPG, 200 messages (partial) | 1 (0) |" in table
    assert "| R-MADDPG, 20 messages (partial) | 1 (0) |" in table
    assert "not run" in table  # the experiments not asked for are listed, not invented

    capsys.readouterr()
    main(args)
    assert f"{len(configs)} of {len(configs)} runs already finished; training 0" in capsys.readouterr().out
    for config in configs:
        directory = config.run(0).directory(root, QUICK_SETTINGS)
        assert (directory / "result.json").stat().st_mtime_ns == results[config.key]


def test_quick_examples_draw_trajectories(tmp_path):
    main(["examples", "--quick", "--seeds", "1", "--out", str(tmp_path)])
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
