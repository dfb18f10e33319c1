"""The studies on the harness at a tiny size: each trains its grid through the shared command line, writes
one result per run and reports from the finished runs."""

import json
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from benchmarks.harness.runner import read_result
from benchmarks.studies import action_encoding, fixed_point
from sb3_rmaddpg.envs.mpe_scripted import REFERENCE_TEAMS


def table_row(table: str, first_cell: str) -> list[str]:
    """The cells of the markdown row of ``table`` that starts with ``first_cell``."""
    (row,) = [line for line in table.splitlines() if line.startswith(f"| {first_cell} |")]
    return [cell.strip() for cell in row.strip("|").split("|")]


def test_action_encoding_trains_both_encodings_and_pairs_them_by_seed(tmp_path, monkeypatch):
    monkeypatch.setattr(action_encoding, "STEPS", 1_700)  # one batch of episodes, then updates
    monkeypatch.setattr(action_encoding, "EVAL_EPISODES", 2)
    models = {}
    evaluate = action_encoding.evaluate

    def keep_model(model: Any) -> float:
        models[model.policy.stored_actions] = model
        return evaluate(model)

    monkeypatch.setattr(action_encoding, "evaluate", keep_model)
    action_encoding.STUDY.main(["run", "--seeds", "1", "--allow-dirty", "--out", str(tmp_path)])
    results = {}
    for run in action_encoding.STUDY.runs(["simple_spread"], action_encoding.ENCODINGS, 1):
        results[run.learner] = result = read_result(run, tmp_path)
        model = models[run.learner]
        assert result["steps"] == result["steps_requested"] == model.num_timesteps == 1_700
        # the trained model's returns: its training episodes', and its greedy play of the fixed episodes
        # again (a greedy policy that is not deterministic, or not the one evaluated, plays them otherwise)
        assert result["train_return"] == np.mean([info["r"] for info in model.ep_info_buffer])
        assert result["greedy_return"] == evaluate(model)
    table = (tmp_path / "action_encoding" / "results.md").read_text()
    for key, name in (
        ("train_return", "training (last 100 episodes)"),
        ("greedy_return", "greedy (20 fixed episodes)"),
    ):
        one_hot, soft = results["one_hot"][key], results["soft"][key]
        cells = [f"{one_hot:.2f} ± 0.00", f"{soft:.2f} ± 0.00", f"{soft - one_hot:+.2f} ± 0.00", "1"]
        assert table_row(table, name)[1:] == cells


def test_fixed_point_compares_each_setting_with_straight_and_with_maddpg(tmp_path, monkeypatch):
    tiny = fixed_point.Probe(episodes=24, warm=4, n_envs=4, batch=8, eval=20, clone_iterations=20)
    monkeypatch.setattr(fixed_point, "PROBE", tiny)
    args = ["run", "--learners", "maddpg", "td3", "--seeds", "1", "--allow-dirty", "--out", str(tmp_path)]
    fixed_point.STUDY.main(args)
    (maddpg, td3) = fixed_point.STUDY.runs(["arrival"], ["maddpg", "td3"], 1)
    result = read_result(td3, tmp_path)
    assert result["model"]["n_critics"] == 2 and result["model"]["policy_delay"] == 2
    assert result["updates"] > tiny.warm and len(result["greedy_returns"]) == tiny.eval
    assert result["steps"] == result["steps_requested"] == tiny.episodes * 100  # arrival's episodes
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
    args += ["--allow-dirty"]
    mpe.MPE.main([*args, "--out", str(tmp_path)])
    maddpg, rmatd3 = mpe.MPE.runs(["simple_speaker_listener"], ["maddpg", "rmatd3"], 1)
    result = read_result(rmatd3, tmp_path)
    assert [point["steps"] for point in result["curve"]] == [1_600, 3_200]
    assert result["steps"] == result["steps_requested"] == 3_200
    assert result["algorithm"]["class"] == "RecurrentMATD3"
    summary = json.loads((tmp_path / "mpe" / "summary.json").read_text())
    table = (tmp_path / "mpe" / "results.md").read_text()
    assert "| R-MADDPG, TD3's tricks | " in table and "| *action-0 team* |" in table
    assert "simple_spread" in summary and (tmp_path / "mpe" / "curves.png").stat().st_size > 10_000
    # the references are cached per task and played on the same fixed episodes as the learners
    references = mpe.reference_returns("simple_speaker_listener", tmp_path)
    assert references["random team"].shape == (3,)
    entries = summary["simple_speaker_listener"]["learners"]
    greedy = {}
    for run in (maddpg, rmatd3):
        directory, algorithm = run.directory(tmp_path), mpe.LEARNERS[run.learner][2]
        returns = np.load(directory / "returns.npy")
        # the saved model plays the fixed episodes again to the returns recorded
        replayed = mpe.returns_of(algorithm.load(directory / "model.zip"), "simple_speaker_listener", 3)
        np.testing.assert_allclose(replayed, returns, rtol=1e-6)
        greedy[run.learner] = read_result(run, tmp_path)["greedy_return"]
        assert greedy[run.learner] == pytest.approx(float(returns.mean()), rel=1e-6)
        # the report's "vs random": the learner less the random team, on the same episodes
        vs_random = greedy[run.learner] - float(references["random team"].mean())
        assert entries[run.learner]["vs_random"][0] == pytest.approx(vs_random, abs=1e-5)
    assert entries["rmatd3"]["vs_maddpg"] == pytest.approx([greedy["rmatd3"] - greedy["maddpg"], 0.0])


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
    played: dict[str, list[int]] = defaultdict(list)
    shares_of = mpe.greedy_action_shares

    def recording_actions(policy: Any, task: str, episodes: int) -> dict[str, float]:
        predict = policy.predict

        def recorded(*args: Any, **kwargs: Any) -> tuple[Any, Any]:
            actions, state = predict(*args, **kwargs)
            for joint in actions:
                for agent, action in joint.items():
                    played[agent].append(int(action))
            return actions, state

        policy.predict = recorded
        return shares_of(policy, task, episodes)

    monkeypatch.setattr(mpe, "greedy_action_shares", recording_actions)
    mpe.MPE.main(["early", "--seeds", "1", "--out", str(tmp_path)])
    runs = json.loads((tmp_path / "mpe" / "early.json").read_text())
    shares = runs["simple_speaker_listener/maddpg/seed0"]["greedy_action_share"]
    # the share of each agent's most played action among the greedy actions it played: 4 episodes of 25
    assert {agent: len(actions) for agent, actions in played.items()} == {"listener_0": 100, "speaker_0": 100}
    assert shares == {agent: Counter(a).most_common(1)[0][1] / len(a) for agent, a in played.items()}
    table = (tmp_path / "mpe" / "results.md").read_text()
    cells = table_row(table, "simple_speaker_listener")
    assert cells[:3] == ["simple_speaker_listener", "MADDPG", "1"]
    assert cells[5] == ", ".join(f"{agent} {share:.2f}" for agent, share in sorted(shares.items()))
    # a second call trains nothing: the finished run is kept as it was
    mpe.early(1, tmp_path)
    assert json.loads((tmp_path / "mpe" / "early.json").read_text()) == runs


def test_spread_is_compared_with_agilerl_from_the_committed_runs():
    from benchmarks.studies import mpe

    lines = mpe.agilerl_lines(Path(__file__).parents[1] / "benchmarks" / "results")
    rows = {line.split(" | ")[0].lstrip("| "): line for line in lines if line.startswith("| ")}
    assert {"ours", "agilerl"} <= set(rows) and "(seed 2)" in rows["agilerl"]
    assert mpe.agilerl_lines(Path("no-such-results")) == []


def test_word_values_are_the_speakers_critic_on_each_word_with_the_listeners_move_kept(monkeypatch):
    """A stand-in critic whose value is a known function of the joint action: the speaker's row must read
    each word's value, every alternative must keep the listener's columns, and comm_stats' gap and
    advantage must be those values' spread and the said word's margin."""
    import torch as th

    from benchmarks.studies import comm_levers
    from benchmarks.studies.mpe import make_env
    from sb3_rmaddpg import RecurrentMADDPG

    model = RecurrentMADDPG("MlpPolicy", make_env("simple_speaker_listener", 2, 0), seed=0)
    policy = model.policy
    speaker = policy.joint.agents.index("speaker_0")
    low, high = (int(i) for i in policy.layout.action_offsets[speaker : speaker + 2])
    word_value = th.tensor([0.0, 1.0, 5.0])
    seen = []

    def q_values(obs: th.Tensor, actions: th.Tensor, state: Any, target: bool = False) -> Any:
        seen.append(actions.clone())
        value = actions[..., low:high] @ word_value
        q = th.stack([value if agent == speaker else -value for agent in range(2)])
        return q, state

    monkeypatch.setattr(policy, "q_values", q_values)
    obs = th.as_tensor(policy.joint.flatten_obs(make_env("simple_speaker_listener", 3, 0).reset()))
    encoding = th.zeros(3, policy.action_dim)
    encoding[:, low + 1] = 1.0  # every speaker says word 1
    listener_columns = [c for c in range(policy.action_dim) if not low <= c < high]
    encoding[:, listener_columns[0]] = 1.0
    values, _ = comm_levers.word_values(policy, obs, encoding, policy.initial_state(3).critic, speaker)
    np.testing.assert_array_equal(values, np.tile(word_value.numpy(), (3, 1)))
    alternatives = seen[0][:, 0]
    assert th.equal(alternatives[:, listener_columns], encoding[:, listener_columns].repeat(3, 1))

    seen.clear()
    stats = comm_levers.comm_stats(model, 4)
    taken = [a[:, 0, low:high].argmax(-1) for a in seen if len(a) == 4][:24]  # the heard steps' words
    margin = th.tensor([0.0 - 3.0, 1.0 - 2.5, 5.0 - 0.5])  # each word's value minus the others' mean
    assert stats["word_value_gap"] == 5.0
    assert stats["said_word_advantage"] == pytest.approx(margin[th.cat(taken)].mean().item())
    monkeypatch.setattr(policy, "critic_input", "state")
    with pytest.raises(ValueError, match="critic of observations"):
        comm_levers.word_values(policy, obs, encoding, policy.initial_state(3).critic, speaker)


def test_the_reference_channel_tells_the_talking_team_from_the_one_that_ignores_it(tmp_path: Path) -> None:
    """``field channel``: words that name the goals carry log2 3 bits and send each agent to its own goal;
    a team that ignores the channel carries none and ends at its goal by chance (1/3)."""
    from benchmarks.studies import field

    field.FIELD.main(["channel", "--out", str(tmp_path)])
    found = json.loads((tmp_path / "field" / "channel.json").read_text())
    talking, ignoring = (found[name]["scripted"] for name in REFERENCE_TEAMS["simple_reference"])
    assert talking["mi_goal_word"] > 1.5 and talking["at_goal"] > 0.95
    assert ignoring["mi_goal_word"] == 0.0 and 0.2 < ignoring["at_goal"] < 0.5
    table = field.channel_lines(tmp_path / "field")
    assert f"| *say the other's goal* | scripted | {talking['mi_goal_word']:.2f} |" in "\n".join(table)


class FirstWordOnly:
    """A speaker-listener team whose speaker names the goal only in step 0, by a code of its own (goal k ->
    word k + 1 mod 3), and says word 0 after; its listener ignores the channel."""

    def __init__(self) -> None:
        self.team = REFERENCE_TEAMS["simple_speaker_listener"]["listener ignores the word"]()

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        actions, _ = self.team.predict(observation)
        step = 0 if state is None or np.all(episode_start) else state + 1
        goals = np.asarray(observation["speaker_0"]).argmax(-1)
        words = (goals + 1) % 3 if step == 0 else np.zeros_like(goals)
        return [{**joint, "speaker_0": int(word)} for joint, word in zip(actions, words)], step


def test_the_listener_split_reads_a_speakers_own_first_word_and_remembers_it(tmp_path: Path) -> None:
    """``field split``: a scripted listener that reads the first word by the speaker's own code and remembers
    it recovers the talking team's return from a team whose listener ignores a speaker who names the goal in
    step 0 only, so the whole gap is the listener's; the per-step share of words naming their goal shows the
    code (every goal apart in step 0, one word after)."""
    from benchmarks.studies import field
    from benchmarks.studies.mpe import returns_of

    talking, ignoring = (team() for team in REFERENCE_TEAMS["simple_speaker_listener"].values())
    found = field.listener_split(FirstWordOnly(), 50)
    assert found["scripted_listener"] == pytest.approx(
        returns_of(talking, "simple_speaker_listener", 50).mean()
    )
    assert found["learned"] == pytest.approx(returns_of(ignoring, "simple_speaker_listener", 50).mean())
    assert found["learned"] < found["scripted_listener"] - 5
    purity = found["word_purity"]
    assert purity[0] == 1.0 and max(purity[1:]) < 0.6
    (tmp_path / "split.json").write_text(json.dumps({"rmaddpg": {"seed0": found}}))
    line = field.split_lines(tmp_path, found["scripted_listener"])[-2]
    assert line.startswith("| R-MADDPG | seed0 |") and "| 100% |" in line
