"""The field's protocol on mpe2: its three standard cooperative tasks at the field's budget, every learner of
the package, beside scripted teams that say what "coordinates" and "communicates" mean.

EPyMARL (Papoudakis et al. 2021) trains off-policy learners on MPE for about 2M steps with recurrent actors
and the MAPPO paper 2M-20M; the 300,000 steps of :mod:`benchmarks.studies.mpe` stop before speaker-listener's
agents learn to talk. This study runs mpe2's ``simple_speaker_listener_v4``, ``simple_spread_v4`` and
``simple_reference_v3`` as shipped (25 steps, discrete actions) for :data:`STEPS` steps: MADDPG, R-MADDPG
(LSTM and GRU cells) and RecurrentMATD3, at :data:`FIELD_KWARGS` on :data:`N_ENVS` envs; a greedy curve
point on :data:`CURVE_EPISODES` fixed episodes every :data:`CURVE_EVERY` steps (with the channel's
diagnostics on speaker-listener, :func:`~benchmarks.studies.comm_levers.comm_stats`) and the final greedy
return on :data:`EVAL_EPISODES`; beside each task's pair of scripted teams
(:mod:`sb3_rmaddpg.envs.mpe_scripted`: the one that uses the channel or coordinates, the one that does
without) and the random team::

    python -m benchmarks.studies.field run --seeds 4 --jobs 2
    python -m benchmarks.studies.field report

Tables give every seed's value, the mean ± standard error over seeds, the share of the way from the
uninformed scripted team to the informed one, the wall time and the steps to the midpoint between the two
scripted teams (the first curve point at or above it). Results go to ``benchmarks/results/field/``. The
return is the team's: the sum over steps of the mean over agents of their rewards (what the learners
optimise). Each curve point records the steps that really ran (``learn`` rounds each call up to whole
rollouts of 16 envs x 100 steps), the training seconds so far and the process's resident memory, so that
each run is also the measure of whether time per step and memory stay flat over 2M steps.

The report adds the field's own learners (:data:`PEERS`), run beside ours by their own code and settings in
their own virtual environments (``run`` never trains them) and evaluated on the same fixed episodes: EPyMARL's
MADDPG by :mod:`benchmarks.speed.epymarl_maddpg`, into ``raw/<task>/epymarl-maddpg/seed<k>/``.

Two commands read the trained models (kept on the machine that trained them, not committed) for the report:
``channel`` (whether simple_reference's words name the goals) and ``split`` (whose is a speaker-listener
team's gap to the talking team: its listener's steering, or its speaker's words)::

    python -m benchmarks.studies.field channel
    python -m benchmarks.studies.field split
"""

import json
from collections.abc import Iterator
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from benchmarks.harness.cli import Study
from benchmarks.harness.curves import Curves, learn_until, save_curves
from benchmarks.harness.evaluation import EVAL_SEED_OFFSET, mean_and_error, over_seeds
from benchmarks.harness.runner import Run, save_run, write_json
from benchmarks.studies.comm_levers import BASE_KWARGS, LEVERS, NSTEP_3, comm_point, mutual_information
from benchmarks.studies.mpe import (
    TASKS,
    make_env,
    reference_returns,
    reference_rows,
    returns_of,
    task_results,
)
from sb3_rmaddpg import RecurrentMADDPG, RecurrentMATD3, make_multiagent_vec_env
from sb3_rmaddpg.envs.mpe_scripted import N_MOVES, REFERENCE_SLICES, REFERENCE_TEAMS, pick, steer
from sb3_rmaddpg.envs.rewards import TeamReward
from sb3_rmaddpg.envs.speaker_listener import LISTENER, LISTENER_SLICES, SPEAKER

STUDY = "field"
STEPS = 2_000_000
EVAL_EPISODES = 500
CURVE_EPISODES = 100
CURVE_EVERY = 100_000
N_ENVS = 16
#: The learners' settings: the MPE study's (16 envs, batches of 32 episodes, 16 updates per 1,600 steps, lr
#: 0.001) with EPyMARL's hard target updates (copies every 50 updates), the lever that brought
#: speaker-listener's communication forward most in the levers pilot (:mod:`benchmarks.studies.comm_levers`,
#: seed 0), and the zoo's entry for it.
FIELD_KWARGS: dict[str, Any] = {**BASE_KWARGS, **LEVERS["hard-targets"]}
#: learner -> (label, colour, algorithm, policy, policy_kwargs)
LEARNERS: dict[str, tuple[str, str, type[RecurrentMATD3], str, dict[str, Any]]] = {
    "maddpg": ("MADDPG", "tab:red", RecurrentMADDPG, "MlpPolicy", {}),
    "rmaddpg": ("R-MADDPG", "tab:green", RecurrentMADDPG, "LstmPolicy", {}),
    "rmaddpg-gru": ("R-MADDPG, GRU cells", "tab:cyan", RecurrentMADDPG, "LstmPolicy", {"rnn_type": "gru"}),
    "rmatd3": ("RecurrentMATD3", "tab:blue", RecurrentMATD3, "LstmPolicy", {}),
    "rmaddpg-team": ("R-MADDPG, team reward", "tab:purple", RecurrentMADDPG, "LstmPolicy", {}),
    "rmaddpg-utd4": ("R-MADDPG, 4x updates", "tab:pink", RecurrentMADDPG, "LstmPolicy", {}),
    # RecurrentMATD3 reduced to R-MADDPG, for its 3-step targets
    "rmaddpg-nstep3": (
        "R-MADDPG, 3-step targets",
        "tab:olive",
        RecurrentMATD3,
        "LstmPolicy",
        {"n_critics": 1},
    ),
    "rmaddpg-team-nstep3": (
        "R-MADDPG, team reward, 3-step targets",
        "tab:brown",
        RecurrentMATD3,
        "LstmPolicy",
        {"n_critics": 1},
    ),
}
#: Learners' keyword arguments over :data:`FIELD_KWARGS`: 3-step targets, since a word acts one step after
#: it is said; EPyMARL's update-to-data ratio (four times the updates, target copies still every 5,000 steps).
LEARNER_KWARGS: dict[str, dict[str, Any]] = {
    **dict.fromkeys(("rmaddpg-nstep3", "rmaddpg-team-nstep3"), NSTEP_3),
    "rmaddpg-utd4": LEVERS["utd-4x+hard-targets"],
}
#: Learners whose agents are all trained on the team's reward (:class:`~sb3_rmaddpg.envs.rewards.TeamReward`:
#: the mean over the agents' rewards, EPyMARL's common reward up to scale) instead of each on its own. They
#: are scored on the task as shipped, whose team return is the same.
TEAM_REWARD = ("rmaddpg-team", "rmaddpg-team-nstep3")
#: learner -> (label, colour) of the field's learners that the report shows beside ours: run by their own
#: code (the module named in the docstring), whose ``result.json`` has this study's shape.
PEERS: dict[str, tuple[str, str]] = {
    "epymarl-maddpg": ("EPyMARL's MADDPG (GRU, peer)", "tab:orange"),
}
#: learner -> (label, colour) of every row of the report: ours, then the peers.
ROWS: dict[str, tuple[str, str]] = {**{name: entry[:2] for name, entry in LEARNERS.items()}, **PEERS}


def team_reward_task(task: str, **kwargs: Any) -> TeamReward:
    """The task as shipped, every agent rewarded with the team's reward."""
    return TeamReward(TASKS[task](**kwargs))


def learner_kwargs(learner: str) -> dict[str, Any]:
    """The algorithm's keyword arguments of ``learner`` beside its policy's."""
    return {**FIELD_KWARGS, **LEARNER_KWARGS.get(learner, {})}


def make_model(learner: str, task: str, seed: int) -> RecurrentMATD3:
    _, _, algorithm, policy, policy_kwargs = LEARNERS[learner]
    if learner in TEAM_REWARD:
        env = make_multiagent_vec_env(partial(team_reward_task, task), n_envs=N_ENVS, seed=seed)
    else:
        env = make_env(task, N_ENVS, seed)
    return algorithm(policy, env, seed=seed, policy_kwargs=policy_kwargs, **learner_kwargs(learner))


def resident_mb() -> float:
    """This process's resident memory (MiB, Linux's VmRSS): a 2M-step run's curve of it says whether memory
    stays flat (the replay buffer is preallocated, so it should after the buffer's pages are first
    written)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def curve_point(model: Any, task: str) -> dict[str, float]:
    """A greedy score on the first :data:`CURVE_EPISODES` fixed episodes (with the channel's measures on
    speaker-listener) and the process's resident memory."""
    if task == "simple_speaker_listener":
        return {**comm_point(model), "rss_mb": resident_mb()}
    return {"greedy_return": float(returns_of(model, task, CURVE_EPISODES).mean()), "rss_mb": resident_mb()}


def train(run: Run, directory: Path) -> dict[str, Any]:
    """One learner on one task with one seed: its curve, final greedy returns and model."""
    th.set_num_threads(1)
    model = make_model(run.learner, run.task, run.seed)
    label = f"{run.task} {run.learner} seed {run.seed}"
    curve = learn_until(model, STEPS, CURVE_EVERY, partial(curve_point, task=run.task), label)
    returns = returns_of(model, run.task, EVAL_EPISODES)
    _, _, algorithm, policy, policy_kwargs = LEARNERS[run.learner]
    return save_run(
        directory,
        model,
        returns,
        curve,
        steps_requested=STEPS,
        algorithm={
            "class": algorithm.__name__,
            "policy": policy,
            "policy_kwargs": policy_kwargs,
            **learner_kwargs(run.learner),
        },
        reward="team" if run.learner in TEAM_REWARD else "own",
    )


#: The budgets at which the tables read every curve (the MPE study's, and half the field's).
MILESTONES = (300_000, 1_000_000)


def first_point(curve: list[dict[str, float]], level: float) -> dict[str, float] | None:
    """The first curve point at or above ``level`` (None if none is)."""
    return next((p for p in curve if p["greedy_return"] >= level), None)


def steps_to(curve: list[dict[str, float]], level: float) -> int | None:
    """The steps of the first curve point at or above ``level`` (None if none is)."""
    point = first_point(curve, level)
    return None if point is None else int(point["steps"])


def seconds_to(curve: list[dict[str, float]], level: float) -> float | None:
    """The training seconds of the first curve point at or above ``level`` (None if none is)."""
    point = first_point(curve, level)
    return None if point is None else float(point["train_s"])


def return_at(curve: list[dict[str, float]], steps: int) -> float | None:
    """The greedy return of the first curve point at or past ``steps`` (None if the run stopped before)."""
    return next((float(p["greedy_return"]) for p in curve if p["steps"] >= steps), None)


def _cells(values: list[float | None], fmt: str) -> str:
    return ", ".join("-" if v is None else fmt.format(v) for v in values)


def partial_peers(out: Path, task: str, midpoint: float) -> dict[str, dict[str, Any]]:
    """Peer runs still under way or cut off (``curve.partial.json`` and no ``result.json``), by
    ``<peer>/seed<k>``: how far each got, its curve at :data:`MILESTONES` and when it reached the midpoint
    (not in the tables, which hold finished runs only)."""
    found = {}
    for name in PEERS:
        for path in sorted((out / "raw" / task / name).glob("seed*/curve.partial.json")):
            if (path.parent / "result.json").exists():
                continue
            run = json.loads(path.read_text())
            curve = run["curve"]
            if curve:
                found[f"{name}/{path.parent.name}"] = {
                    "label": ROWS[name][0],
                    "seed": run["run"]["seed"],
                    "code": code_of(run),
                    "steps_requested": run["steps_requested"],
                    "last": curve[-1],
                    "curve_at": {str(m): return_at(curve, m) for m in MILESTONES},
                    "steps_to_midpoint": steps_to(curve, midpoint),
                    "train_s_to_midpoint": seconds_to(curve, midpoint),
                }
    return found


def partial_peer_lines(partial: dict[str, dict[str, Any]]) -> list[str]:
    """The report's list of :func:`partial_peers`."""
    lines = []
    for run in partial.values():
        last, reach = run["last"], run["steps_to_midpoint"]
        at = ", ".join(f"{int(m):,}: {_cells([value], '{:.1f}')}" for m, value in run["curve_at"].items())
        reached = (
            "not yet"
            if reach is None
            else f"at {reach:,} steps, {run['train_s_to_midpoint']:.0f} s of training"
        )
        lines.append(
            f"- {run['label']}, seed {run['seed']} ({run['code']}): {last['steps']:,} of "
            f"{run['steps_requested']:,} steps in {last['train_s']:.0f} s of training, last curve "
            f"point {last['greedy_return']:.1f}; at {at}; midpoint {reached}."
        )
    if not lines:
        return []
    heading = f"Peer runs not finished (curve points on {CURVE_EPISODES} fixed episodes; no final score yet):"
    return [heading, "", *lines, ""]


def midpoint_ratios(entries: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Each of our learners' time to the midpoint over each finished peer's, as ``"<ours>/<peer>"``: the
    ratio of their medians over seeds, in steps and in training seconds (below 1: ours sooner); None where a
    seed of either never reached it (its median would hide that)."""

    def median(values: list[Any]) -> float | None:
        return None if not values or None in values else float(np.median(values))

    ratios = {}
    for peer in (name for name in PEERS if name in entries):
        for ours in (name for name in LEARNERS if name in entries):
            ratio: dict[str, Any] = {
                "seeds": [len(entries[ours]["per_seed"]), len(entries[peer]["per_seed"])]
            }
            for key in ("steps_to_midpoint", "train_s_to_midpoint"):
                mine, theirs = median(entries[ours][key]), median(entries[peer][key])
                ratio[key] = None if mine is None or theirs is None else mine / theirs
            ratios[f"{ours}/{peer}"] = ratio
    return ratios


def ratio_lines(ratios: dict[str, dict[str, Any]]) -> list[str]:
    """The report's sentence per pair of :func:`midpoint_ratios`."""
    lines = []
    for pair, ratio in ratios.items():
        ours, peer = pair.split("/")
        cells = ", ".join(
            f"{label} {'-' if ratio[key] is None else f'{ratio[key]:.2f}'}"
            for label, key in (("steps", "steps_to_midpoint"), ("training seconds", "train_s_to_midpoint"))
        )
        lines.append(
            f"- {ROWS[ours][0]} / {ROWS[peer][0]}: {cells} (seeds: {' / '.join(map(str, ratio['seeds']))})."
        )
    if not lines:
        return []
    heading = (
        "Time to the midpoint, ours over the peer's (ratio of the medians over seeds; below 1: ours sooner):"
    )
    return [heading, "", *lines, ""]


def save_resources(runs: dict[str, list[dict[str, float]]], path: Path) -> None:
    """Resident memory and training seconds per curve interval against steps, one line per run (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (memory, seconds) = plt.subplots(1, 2, figsize=(12, 4))
    for label, curve in runs.items():
        steps = [p["steps"] for p in curve]
        train_s = np.diff([0.0, *(p["train_s"] for p in curve)])
        memory.plot(steps, [p.get("rss_mb", np.nan) for p in curve], label=label)
        seconds.plot(steps, train_s, label=label)
    memory.set(xlabel="env steps", ylabel="resident memory (MiB)", title="memory")
    seconds.set(xlabel="env steps", ylabel="training s per interval", title="time")
    seconds.set_ylim(bottom=0)
    memory.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def code_of(result: dict[str, Any]) -> str:
    """The code behind a result: this repository's commit, and a peer's repository and commit beside it."""
    peer = result.get("peer")
    code = str(result.get("code"))
    return f"{code} ({peer['repository']}@{str(peer['commit'])[:7]})" if peer else code


def reference_channel(model: Any, episodes: int) -> dict[str, float]:
    """Play the first ``episodes`` fixed episodes of simple_reference greedily and measure both halves of its
    channel: whether the words name the goals, and whether the agents go where they are told.

    Each agent sees the colour of the *other* agent's goal landmark (colour k is landmark k) and says one of
    10 words with its move (``word * N_MOVES + move``).

    :return: ``mi_goal_word``: bits between the colour an agent sees and the word it says, over steps and
        episodes, averaged over the agents (log2 3 = 1.58 for words that name the goals); ``at_goal``: the
        share of agents whose last observation has their own goal as the nearest landmark (1.0 for the
        scripted team that talks, about 1/3 for agents that ignore the words)
    """
    env = make_env("simple_reference", episodes, EVAL_SEED_OFFSET)
    obs, state, starts = env.reset(), None, np.ones(episodes, dtype=bool)
    agents = sorted(obs)
    goal_word: dict[str, list[tuple[int, int]]] = {agent: [] for agent in agents}
    for _ in range(25):
        last = obs
        actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        starts = np.zeros(episodes, dtype=bool)
        for agent in agents:
            colours = obs[agent][:, REFERENCE_SLICES["goal_colour"]].argmax(-1)
            goal_word[agent] += [(int(c), int(joint[agent]) // N_MOVES) for c, joint in zip(colours, actions)]
        obs, _, _, _ = env.step(actions)
    at_goal = []
    for agent, other in zip(agents, agents[::-1]):
        landmarks = last[agent][:, REFERENCE_SLICES["landmarks"]].reshape(episodes, -1, 2)
        own_goal = last[other][:, REFERENCE_SLICES["goal_colour"]].argmax(-1)
        at_goal.append(np.linalg.norm(landmarks, axis=-1).argmin(-1) == own_goal)
    return {
        "mi_goal_word": float(np.mean([mutual_information(pairs) for pairs in goal_word.values()])),
        "at_goal": float(np.mean(at_goal)),
    }


def trained_models(out: Path, task: str) -> Iterator[tuple[str, str, RecurrentMATD3]]:
    """``(learner, seed directory, model)`` of every trained model of ``task`` under ``out/raw`` (models are
    not committed: the runs trained on this machine), learners in :data:`LEARNERS`' order."""
    for learner, (_, _, algorithm, _, _) in LEARNERS.items():
        for path in sorted((out / "raw" / task / learner).glob("seed*/model.zip")):
            yield learner, path.parent.name, algorithm.load(path, device="cpu")


def channel(args: Any) -> None:
    """``channel``: :func:`reference_channel` of every trained simple_reference model here (models are not
    committed: this measures the runs trained on this machine) on :data:`CURVE_EPISODES` fixed episodes, and
    of the two scripted teams, into ``channel.json``, which the report shows."""
    out = args.out / STUDY
    found: dict[str, dict[str, dict[str, float]]] = {}
    for name, team in REFERENCE_TEAMS["simple_reference"].items():
        found[name] = {"scripted": reference_channel(team(), CURVE_EPISODES)}
    for learner, seed, model in trained_models(out, "simple_reference"):
        found.setdefault(learner, {})[seed] = reference_channel(model, CURVE_EPISODES)
    write_json(out / "channel.json", found)
    for name, seeds in found.items():
        for seed, stats in seeds.items():
            mi, at_goal = stats["mi_goal_word"], stats["at_goal"]
            print(f"{name} {seed}: I(goal; word) {mi:.2f} bits, at goal {at_goal:.2f}")


def speaker_code(model: Any, episodes: int) -> np.ndarray:
    """Counts ``(step, word, goal)`` of ``model``'s speaker, greedy on the first ``episodes`` fixed episodes
    of speaker-listener: its code, which need not be the scripted one's (word k = landmark k) nor the same
    in every step (a listener that remembers needs only the first word)."""
    env = make_env("simple_speaker_listener", episodes, EVAL_SEED_OFFSET)
    obs, state, starts = env.reset(), None, np.ones(episodes, dtype=bool)
    counts = np.zeros((25, 3, 3), dtype=int)
    for step in range(25):
        actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        np.add.at(counts[step], ([int(a[SPEAKER]) for a in actions], obs[SPEAKER].argmax(-1)), 1)
        obs, _, starts, _ = env.step(actions)
    return counts


class FirstWordListener:
    """A learned speaker-listener team whose listener is scripted: it reads the first word it hears by the
    learned speaker's first-step code (word -> the landmark it most often names then), remembers that
    landmark and steers to it as the talking team's listener does (to the centroid before the word
    arrives). With a first word that names the goal, this team scores the talking team's return."""

    def __init__(self, model: Any, code: np.ndarray) -> None:
        self.model, self.first_code = model, code[0].argmax(axis=1)

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: tuple[Any, np.ndarray] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[list[dict[str, int]], tuple[Any, np.ndarray]]:
        listener = np.asarray(observation[LISTENER])
        model_state, landmark = state if state is not None else (None, np.full(len(listener), -1))
        actions, model_state = self.model.predict(observation, model_state, episode_start, deterministic)
        heard = listener[:, LISTENER_SLICES["communication"]]
        landmark = np.where(np.asarray(episode_start, dtype=bool), -1, landmark)
        landmark = np.where(
            (landmark < 0) & (heard.max(axis=1) > 0), self.first_code[heard.argmax(axis=1)], landmark
        )
        landmarks = listener[:, LISTENER_SLICES["landmarks"]].reshape(len(listener), -1, 2)
        target = np.where(
            (landmark >= 0)[:, None], pick(landmarks, np.maximum(landmark, 0)), landmarks.mean(1)
        )
        moves = steer(target, listener[:, LISTENER_SLICES["velocity"]])
        state = (model_state, landmark)
        return [{**joint, LISTENER: int(move)} for joint, move in zip(actions, moves)], state


def listener_split(model: Any, episodes: int) -> dict[str, Any]:
    """Whose is a learned speaker-listener team's gap to the talking team, on the first ``episodes`` fixed
    episodes: the team's greedy return, and the same speaker with :class:`FirstWordListener` (what that
    recovers is the learned listener's steering; what it leaves, the speaker's first word); and per step the
    share of episodes whose word names its goal by that step's code (1 for a word naming every goal apart).
    """
    code = speaker_code(model, episodes)
    return {
        "learned": float(returns_of(model, "simple_speaker_listener", episodes).mean()),
        "scripted_listener": float(
            returns_of(FirstWordListener(model, code), "simple_speaker_listener", episodes).mean()
        ),
        "word_purity": (code.max(axis=2).sum(axis=1) / episodes).tolist(),
    }


def split(args: Any) -> None:
    """``split``: :func:`listener_split` of every trained speaker-listener model here (models are not
    committed: this measures the runs trained on this machine) on :data:`EVAL_EPISODES` fixed episodes, into
    ``split.json``, which the report shows."""
    out = args.out / STUDY
    found: dict[str, dict[str, dict[str, Any]]] = {}
    for learner, seed, model in trained_models(out, "simple_speaker_listener"):
        found.setdefault(learner, {})[seed] = stats = listener_split(model, EVAL_EPISODES)
        learned, swapped = stats["learned"], stats["scripted_listener"]
        print(f"{learner} {seed}: {learned:.2f}, with the scripted listener {swapped:.2f}")
    write_json(out / "split.json", found)


def split_lines(out: Path, informed: float) -> list[str]:
    """The report's table of ``split.json`` (written by the ``split`` command), if there is one."""
    path = out / "split.json"
    if not path.is_file():
        return []
    lines = [
        "Whose is the gap to the talking team (`python -m benchmarks.studies.field split`, greedy, "
        f"{EVAL_EPISODES} fixed episodes): *scripted listener*, the learned speaker with a scripted listener "
        "that reads the first word by the speaker's own first-step code, remembers it and steers as the "
        f"talking team's listener (which scores {informed:.2f}); *words name the goal*, the share of "
        "episodes whose word names its goal by that step's code, in steps 1 / 2 / 25 (1/3 to 1: a code may "
        "merge goals once the listener has heard).",
        "",
        "| learner | seed | greedy return | scripted listener | listener's share of the gap "
        "| words name the goal |",
        "|---|---|---|---|---|---|",
    ]
    for name, seeds in json.loads(path.read_text()).items():
        for seed, stats in seeds.items():
            learned, swapped, purity = stats["learned"], stats["scripted_listener"], stats["word_purity"]
            share = (swapped - learned) / (informed - learned) if informed != learned else float("nan")
            lines.append(
                f"| {ROWS[name][0]} | {seed} | {learned:.2f} | {swapped:.2f} | {share:.0%} | "
                f"{purity[0]:.2f} / {purity[1]:.2f} / {purity[-1]:.2f} |"
            )
    return [*lines, ""]


def channel_lines(out: Path) -> list[str]:
    """The report's table of ``channel.json`` (written by the ``channel`` command), if there is one."""
    path = out / "channel.json"
    if not path.is_file():
        return []
    found = json.loads(path.read_text())
    lines = [
        "The channel on simple_reference (`python -m benchmarks.studies.field channel`, greedy, the first "
        f"{CURVE_EPISODES} fixed episodes): *I(goal; word)*, bits between the goal colour an agent sees "
        "and the word it says (log2 3 = 1.58 for words that name the goals), mean over the two agents; "
        "*at goal*, the share of agents ending nearest their own goal (1/3 by chance).",
        "",
        "| learner or team | seed | I(goal; word) | at goal |",
        "|---|---|---|---|",
    ]
    for name, seeds in found.items():
        label = ROWS[name][0] if name in ROWS else f"*{name}*"
        for seed, stats in seeds.items():
            lines.append(f"| {label} | {seed} | {stats['mi_goal_word']:.2f} | {stats['at_goal']:.2f} |")
    return [*lines, ""]


def report(out: Path) -> None:
    """``results.md``, ``summary.json`` and ``curves.png`` (one panel per task) from the finished runs."""
    out.mkdir(parents=True, exist_ok=True)
    lines = [
        "# The field's protocol on mpe2",
        "",
        "Written by `python -m benchmarks.studies.field report` (`benchmarks/studies/field.py`); runs by "
        f"`python -m benchmarks.studies.field run --seeds 4 --jobs 2`. Each learner on {N_ENVS} envs with "
        f"`{FIELD_KWARGS}` for {STEPS:,} env steps; greedy return on {EVAL_EPISODES} fixed episodes, per "
        "seed and mean ± standard error over seeds (scripted and random teams: ± over episodes). *Share* is "
        "the way from the uninformed scripted team to the informed one (0 = uninformed, 1 = informed); "
        "*to midpoint* the steps of the first curve point (100 fixed episodes) at or above their midpoint. "
        "Peers (*peer* rows) run their own code at their own settings (`benchmarks/speed/epymarl_maddpg.py` "
        "for EPyMARL's MADDPG: its `maddpg.yaml`, one env; each `result.json`'s `peer` names the commit, "
        "the settings and the few changed) and are evaluated here on the same episodes, greedy as ours.",
        "",
    ]
    summary: dict[str, Any] = {}
    panels = []
    for task in TASKS:
        references = reference_returns(task, out.parent)
        informed, uninformed = (float(references[name].mean()) for name in REFERENCE_TEAMS[task])
        midpoint = (informed + uninformed) / 2
        results = task_results(out, task, ROWS)
        lines += [
            f"## {task}",
            "",
            "| learner | greedy return | per seed | share | at 300k / 1M (curve, mean) | to midpoint (steps) "
            "| to midpoint (train s) | train s (median) | code |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        entries = {}
        for name, runs in results.items():
            values = np.array([r["greedy_return"] for r in runs])
            mean, error = mean_and_error(values)
            share = (values - uninformed) / (informed - uninformed)
            reach = [steps_to(r["curve"], midpoint) for r in runs]
            seconds = [seconds_to(r["curve"], midpoint) for r in runs]
            at = {m: [return_at(r["curve"], m) for r in runs] for m in MILESTONES}
            entries[name] = {
                "mean": mean,
                "se": error,
                "per_seed": values.tolist(),
                "share": share.tolist(),
                "steps_to_midpoint": reach,
                "train_s_to_midpoint": seconds,
                "curve_at": {str(m): values_at for m, values_at in at.items()},
                "train_s": [r["train_s"] for r in runs],
            }
            per_seed = ", ".join(f"{v:.1f}" for v in values)
            shares = ", ".join(f"{s:.0%}" for s in share)
            milestones = " / ".join(
                "-" if None in values_at else f"{np.mean(values_at):.1f}" for values_at in at.values()
            )
            commits = ", ".join(sorted({code_of(r) for r in runs}))
            lines.append(
                f"| {ROWS[name][0]} | {over_seeds(mean, error, len(runs))} | {per_seed} | {shares} | "
                f"{milestones} | {_cells(reach, '{:,}')} | {_cells(seconds, '{:.0f}')} | "
                f"{np.median(entries[name]['train_s']):.0f} | {commits} |"
            )
        lines += reference_rows(references, 7)
        lines += [""] if results else ["", "No runs yet.", ""]
        ratios = midpoint_ratios(entries)
        partial = partial_peers(out, task, midpoint)
        lines += ratio_lines(ratios) + partial_peer_lines(partial)
        if task == "simple_reference":
            lines += channel_lines(out)
        if task == "simple_speaker_listener":
            lines += split_lines(out, informed)
        summary[task] = {
            "learners": entries,
            "midpoint_ratios": ratios,
            "partial_peers": partial,
            "references": {name: float(values.mean()) for name, values in references.items()},
            "midpoint": midpoint,
        }
        curves = {name: Curves(*ROWS[name], [r["curve"] for r in runs]) for name, runs in results.items()}
        panels.append((task, curves, summary[task]["references"]))
    save_curves(panels, f"greedy return ({CURVE_EPISODES} fixed episodes)", out / "curves.png")
    lines += ["![curves](curves.png)", ""]
    runs = {
        f"{task} {name} seed {run['run']['seed']}": run["curve"]
        for task in TASKS
        for name, found in task_results(out, task, ROWS).items()
        for run in found
    }
    if runs:
        save_resources(runs, out / "resources.png")
        lines += [
            "## Memory and time over a run",
            "",
            "Each run's resident memory and its training seconds per curve interval (100,000 steps), from "
            "its curve points: the replay buffer is preallocated, so memory rises while its pages are first "
            "written (up to its 1,000,000 steps) and is flat after; seconds per interval follow the "
            "machine's load (other runs and tests beside it), not the step count.",
            "",
            "![resources](resources.png)",
            "",
        ]
    (out / "results.md").write_text("\n".join(lines))
    write_json(out / "summary.json", summary)
    print("\n".join(lines))


FIELD = Study(
    STUDY,
    __doc__.split("\n", 1)[0],
    list(TASKS),
    list(LEARNERS),
    train,
    report,
    commands={"channel": channel, "split": split},
)

if __name__ == "__main__":
    FIELD.main()
