"""What brings communication forward on speaker-listener: one practitioners' lever at a time.

The 300,000 steps of :mod:`benchmarks.studies.mpe` stop before speaker-listener's agents learn to talk: at
its settings (16 envs, batches of 32 episodes, 16 updates per 1,600 steps, lr 0.001) MADDPG and R-MADDPG pass
from the listener that ignores the word to the communicating team between 400,000 and 800,000 steps. This
pilot trains R-MADDPG on mpe2's ``simple_speaker_listener_v4`` as shipped (25 steps, discrete actions), seed
0, with one lever changed at a time (:data:`LEVERS`: learning rate, entropy bonus, hard target updates,
n-step targets, Gumbel temperature, update-to-data ratio, batch, target update rate, actor regularisation,
stored soft actions) for
:data:`STEPS` steps, a curve point every :data:`CURVE_EVERY` steps on :data:`CURVE_EPISODES` fixed episodes
with the channel's diagnostics (:func:`comm_stats`: the speaker's word entropy, the mutual information
between the goal and the word and between the word heard and the listener's move), and the final greedy
return on :data:`EVAL_EPISODES` fixed episodes::

    python -m benchmarks.studies.comm_levers run --seeds 1 --jobs 2
    python -m benchmarks.studies.comm_levers report

One seed per lever: a pilot that says which levers to run on every seed, not a result about any of them.
Results go to ``benchmarks/results/comm_levers/``. The return is the team's: the sum over steps of the mean
over agents of their rewards (what the learners optimise). Each curve point records the steps that really
ran (``learn`` rounds each call up to whole rollouts of 16 envs x 100 steps).
"""

import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from benchmarks.harness.archive import finished_runs
from benchmarks.harness.cli import Study
from benchmarks.harness.curves import learn_until
from benchmarks.harness.evaluation import EVAL_SEED_OFFSET
from benchmarks.harness.runner import Run, save_run
from benchmarks.studies.memory import MADDPG_KWARGS
from benchmarks.studies.mpe import make_env, reference_returns
from sb3_rmaddpg import RecurrentMADDPG, RecurrentMATD3
from sb3_rmaddpg.common.type_aliases import RNNState
from sb3_rmaddpg.envs.mpe_scripted import REFERENCE_TEAMS

STUDY = "comm_levers"
TASK = "simple_speaker_listener"
STEPS = 1_000_000
EVAL_EPISODES = 500
CURVE_EPISODES = 100
CURVE_EVERY = 100_000
N_ENVS = 16
#: The MPE study's settings, the pilot's base.
BASE_KWARGS: dict[str, Any] = MADDPG_KWARGS
#: RecurrentMATD3 reduced to R-MADDPG (one critic, no delay, no smoothing), for the levers only it has.
AS_MADDPG: dict[str, Any] = {"policy_delay": 1, "target_policy_noise": 0.0}
#: EPyMARL's hard target updates every 200 episodes: 50 updates here (16 per 64 episodes).
HARD_TARGETS: dict[str, Any] = {"tau": 1.0, "target_update_interval": 50}
#: 3-step targets (the word acts one step after it is said), on RecurrentMATD3 reduced to R-MADDPG.
NSTEP_3: dict[str, Any] = {"n_steps": 3, **AS_MADDPG}
#: The field study's setting at EPyMARL's update-to-data ratio (0.04 updates per step), its target copies
#: still every 5,000 steps (200 updates here): the zoo's speaker-listener entry.
UTD_4X_HARD_TARGETS: dict[str, Any] = {"gradient_steps": 64, "tau": 1.0, "target_update_interval": 200}
#: lever -> R-MADDPG's keyword arguments over :data:`BASE_KWARGS`; with ``n_steps`` it runs as
#: RecurrentMATD3 reduced to R-MADDPG.
LEVERS: dict[str, dict[str, Any]] = {
    "base": {},
    "lr-0.01": {"learning_rate": 0.01},  # the MADDPG paper's MPE rate
    "entropy-0.05": {"actor_entropy": 0.05},
    "hard-targets": HARD_TARGETS,
    # the two levers that brought communication forward on their own (seed 0), together
    "lr-0.01+hard-targets": {"learning_rate": 0.01, **HARD_TARGETS},
    "nstep-3": NSTEP_3,
    # the field study's setting (hard targets) with the lever that passed the midpoint soonest (seed 0)
    "nstep-3+hard-targets": {**NSTEP_3, **HARD_TARGETS},
    "gumbel-2": {"policy_kwargs": {"gumbel_temperature": 2.0}},
    "utd-4x": {"gradient_steps": 64},
    "utd-4x+hard-targets": UTD_4X_HARD_TARGETS,
    # the zoo's entry with 3-step targets: past the midpoint by 200,000 steps, its listener still steers
    # short of the talking team's (benchmarks.studies.field split), and n-step targets carry each step's
    # reward back faster
    "utd-4x+hard-targets+nstep-3": {**UTD_4X_HARD_TARGETS, **NSTEP_3},
    "batch-128": {"batch_size": 128},
    "tau-0.05": {"tau": 0.05},
    "actor-reg-0.1": {"actor_regularization": 0.1},
    "soft-actions": {"policy_kwargs": {"stored_actions": "soft"}},
    "lr-0.003": {"learning_rate": 0.003},
}


def make_model(lever: str, seed: int) -> RecurrentMATD3:
    """R-MADDPG (LSTM) on :data:`N_ENVS` copies of speaker-listener with ``lever``'s settings."""
    kwargs = {**BASE_KWARGS, **LEVERS[lever]}
    algorithm: type[RecurrentMATD3] = RecurrentMADDPG
    if "n_steps" in kwargs:
        algorithm = RecurrentMATD3
        kwargs["policy_kwargs"] = {"n_critics": 1, **kwargs.get("policy_kwargs", {})}
    return algorithm("LstmPolicy", make_env(TASK, N_ENVS, seed), seed=seed, **kwargs)


def mutual_information(pairs: list[tuple[int, int]]) -> float:
    """The plug-in mutual information (bits) of the empirical joint distribution of ``pairs``."""
    joint, n = Counter(pairs), len(pairs)
    left, right = Counter(a for a, _ in pairs), Counter(b for _, b in pairs)
    return float(sum(c / n * np.log2(c * n / (left[a] * right[b])) for (a, b), c in joint.items()))


def entropy(values: list[int]) -> float:
    """The plug-in entropy (bits) of ``values``."""
    p = np.array(list(Counter(values).values()), dtype=float) / len(values)
    return float(-(p * np.log2(p)).sum()) + 0.0  # no -0.0 for a single value


def word_values(
    policy: Any, obs: th.Tensor, encoding: th.Tensor, state: RNNState, speaker: int
) -> tuple[np.ndarray, RNNState]:
    """The speaker's critic's value of this step's joint action with each word in turn, the listener's move
    kept, from the critic's ``state`` after the episode so far; and the state after the step taken.

    :param obs: flat joint observations ``(n_envs, obs_dim)``
    :param encoding: the joint action taken, as the critics take it ``(n_envs, action_dim)``
    :return: values ``(n_envs, words)`` and the critics' next state
    """
    if policy.uses_state:
        raise ValueError(f"word values need a critic of observations, not {policy.critic_input!r}")
    low, high = (int(i) for i in policy.layout.action_offsets[speaker : speaker + 2])
    n, words = len(obs), high - low
    alternatives = encoding.repeat(words, 1)
    alternatives[:, low:high] = th.eye(words).repeat_interleave(n, dim=0)
    repeated = tuple(part.repeat(1, words, 1) for part in state)
    q, _ = policy.q_values(obs.repeat(words, 1)[:, None], alternatives[:, None], repeated)
    _, state = policy.q_values(obs[:, None], encoding[:, None], state)
    return q[speaker, :, 0].view(words, n).T.numpy(), state


@th.no_grad()
def comm_stats(model: Any, episodes: int, deterministic: bool = True) -> dict[str, Any]:
    """Play the first ``episodes`` fixed episodes of speaker-listener and measure the channel.

    The goal is the landmark whose colour the speaker sees (the argmax of its observation); the word is the
    speaker's action; the listener hears it in its next observation (the last 3 values, one-hot) and moves.
    The critic's word values (:func:`word_values`) say whether the speaker's gradient can carry a
    convention: a critic that values every word alike (while the listener ignores what it hears) gives the
    speaker nothing to follow, which is the deadlock communication must break.

    :return: ``returns`` per episode; ``word_entropy`` (bits, of the speaker's words over all steps);
        ``mi_goal_word`` (bits; log2 3 = 1.58 for a speaker that names each goal with its own word);
        ``mi_heard_move`` (bits, between the word in the listener's observation and its move, from the
        second step on, where it has heard one: low even for a team that talks, since the move also
        depends on where the landmark is); ``at_goal``, the share of episodes whose listener is nearest to
        the goal landmark in its last step (1/3 by chance, about that for a listener that ignores the word);
        ``word_value_gap``, the speaker's critic's best word's value minus its worst's, and
        ``said_word_advantage``, the word said minus the mean of the others, both averaged over the steps
        whose word is heard (all but the last), in return units
    """
    policy = model.policy
    policy.set_training_mode(False)
    env = make_env(TASK, episodes, EVAL_SEED_OFFSET)
    speaker = policy.joint.agents.index("speaker_0")
    obs, states = env.reset(), policy.initial_state(episodes)
    actor_state, critic_state = states.actor, states.critic
    returns = np.zeros(episodes)
    goal_word: list[tuple[int, int]] = []
    heard_move: list[tuple[int, int]] = []
    gaps, advantages = [], []
    for step in range(25):
        flat = th.as_tensor(policy.joint.flatten_obs(obs), device=policy.device)
        per_agent, encoding, actor_state = policy.act(flat, actor_state, deterministic)
        values, critic_state = word_values(policy, flat, encoding, critic_state, speaker)
        words = per_agent[speaker].astype(int)
        if step < 24:  # the last step's word is never heard
            said = values[np.arange(episodes), words]
            gaps.append(values.max(-1) - values.min(-1))
            advantages.append(said - (values.sum(-1) - said) / (values.shape[1] - 1))
        actions = policy.joint.to_env_actions(per_agent)
        goals, heard = obs["speaker_0"].argmax(-1), obs["listener_0"][:, -3:].argmax(-1)
        for k, joint in enumerate(actions):
            goal_word.append((int(goals[k]), int(joint["speaker_0"])))
            if step:
                heard_move.append((int(heard[k]), int(joint["listener_0"])))
        if step == 24:
            landmarks = obs["listener_0"][:, 2:8].reshape(episodes, 3, 2)
            at_goal = float((np.linalg.norm(landmarks, axis=-1).argmin(-1) == goals).mean())
        obs, rewards, starts, _ = env.step(actions)
        returns += rewards
    if not starts.all():
        raise RuntimeError("speaker-listener's episodes should all end after 25 steps")
    return {
        "returns": returns,
        "word_entropy": entropy([w for _, w in goal_word]),
        "mi_goal_word": mutual_information(goal_word),
        "mi_heard_move": mutual_information(heard_move),
        "at_goal": at_goal,
        "word_value_gap": float(np.mean(gaps)),
        "said_word_advantage": float(np.mean(advantages)),
    }


def comm_point(model: Any) -> dict[str, float]:
    """A curve point: the greedy return and :func:`comm_stats` on :data:`CURVE_EPISODES` fixed episodes."""
    stats = comm_stats(model, CURVE_EPISODES)
    return {"greedy_return": float(stats.pop("returns").mean()), **stats}


def train(run: Run, directory: Path) -> dict[str, Any]:
    """One lever (``run.learner``): its curve with diagnostics, its final greedy returns and channel."""
    th.set_num_threads(1)
    model = make_model(run.learner, run.seed)
    curve = learn_until(model, STEPS, CURVE_EVERY, comm_point, f"{run.learner} seed {run.seed}")
    final = comm_stats(model, EVAL_EPISODES)
    returns = final.pop("returns")
    return save_run(
        directory,
        model,
        returns,
        curve,
        steps_requested=STEPS,
        final=final,
        algorithm={
            "class": type(model).__name__,
            "policy": "LstmPolicy",
            **BASE_KWARGS,
            **LEVERS[run.learner],
        },
    )


def report(out: Path) -> None:
    """``results.md``: per lever the greedy return every 200,000 steps, the final return, its share of the
    way from the listener that ignores the word to the team that talks, the steps to their midpoint and the
    final channel."""
    runs = {
        (r.parent.name, r.name): json.loads((r / "result.json").read_text())
        for r in finished_runs(out, f"raw/{TASK}/*/seed*")
    }
    references = reference_returns(TASK, out.parent)  # the mpe study's, on the same fixed episodes
    informed, uninformed = (float(references[name].mean()) for name in REFERENCE_TEAMS[TASK])
    midpoint = (informed + uninformed) / 2
    lines = [
        "# Levers for communication on speaker-listener (R-MADDPG, seed 0 of each)",
        "",
        "Written by `python -m benchmarks.studies.comm_levers report`; runs by `python -m "
        f"benchmarks.studies.comm_levers run --seeds 1 --jobs 2`. Base settings `{BASE_KWARGS}` on "
        f"{N_ENVS} envs, one lever changed at a time (`LEVERS` in `benchmarks/studies/comm_levers.py`); "
        f"greedy return on {CURVE_EPISODES} fixed episodes along the curve and on {EVAL_EPISODES} at the "
        f"end. *Share*: the way from the listener that ignores the word ({uninformed:.1f}) to the speaker "
        f"that names the goal ({informed:.1f}); *to midpoint*: the first curve point at or above "
        f"{midpoint:.2f}; "
        "I(goal; word) in bits (log2 3 = 1.58 for a word per goal); *at goal*: the share of the final "
        "episodes whose listener ends nearest the goal (1.0 for the scripted team that talks, 0.24 for the "
        "one that ignores the word); *value gap*: the speaker's critic's best word's value minus its worst's "
        "at the end (`comm_stats`; '-' for runs trained before it was measured). Seed 0 of each (a row "
        "per further seed where one ran): a pilot "
        "that says which levers to run on every seed, not a result about any lever; train s were measured on "
        "a shared, loaded machine.",
        "",
        "| lever | return at 200k / 400k / 600k / 800k / 1M | final | share | to midpoint | I(goal; word) | "
        "at goal | value gap | train s | code |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for (lever, seed), result in sorted(
        runs.items(), key=lambda item: (list(LEVERS).index(item[0][0]), item[0][1])
    ):
        # seed 0 is the pilot's row of each lever; a lever with more seeds gets a row for each
        label = lever if seed == "seed0" else f"{lever}, {seed.replace('seed', 'seed ')}"
        at = {round(p["steps"] / 200_000): p["greedy_return"] for p in result["curve"]}
        points = " / ".join(f"{at[k]:.1f}" if k in at else "-" for k in range(1, 6))
        final = result["final"]
        reached = next((p["steps"] for p in result["curve"] if p["greedy_return"] >= midpoint), None)
        share = (result["greedy_return"] - uninformed) / (informed - uninformed)
        at_goal, gap = (f"{final[key]:.2f}" if key in final else "-" for key in ("at_goal", "word_value_gap"))
        lines.append(
            f"| {label} | {points} | {result['greedy_return']:.1f} | {share:.0%} | "
            f"{'-' if reached is None else f'{reached:,}'} | {final['mi_goal_word']:.2f} | {at_goal} | "
            f"{gap} | {result['train_s']:.0f} | {result.get('code')} |"
        )
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.md").write_text("\n".join([*lines, ""]))
    print("\n".join(lines))


COMM_LEVERS = Study(STUDY, __doc__.split("\n", 1)[0], [TASK], list(LEVERS), train, report, seeds=1)

if __name__ == "__main__":
    COMM_LEVERS.main()
