"""Reference teams for the arrival task: rows that any learner's return can be read against. The random team
is what any learning must beat; the scripted ones what the rewards ask for without memory or messages.

The scripted teams act on batched observations ``(..., n_agents, obs_dim)`` in the order of
:meth:`~sb3_rmaddpg.envs.arrival.ArrivalCore.observe` (``[own x, own y, goal x, goal y, one (x, y) slot per
teammate, budget]``), through the recurrent ``predict`` that SB3's evaluation and
:func:`~sb3_rmaddpg.common.evaluation.evaluate_metrics` call, and never communicate.
"""

from typing import Any

import numpy as np

from sb3_rmaddpg.envs.arrival import NO_MESSAGE, STEP_SIZE


def toward_goal(observation: np.ndarray) -> np.ndarray:
    """The physical action that steps along each agent's larger gap to the goal (1 +x, 2 -x, 3 +y, 4 -y)."""
    gap = observation[..., 2:4] - observation[..., 0:2]
    axis = np.abs(gap).argmax(axis=-1)
    forward = np.take_along_axis(gap, axis[..., None], axis=-1)[..., 0] > 0
    return np.where(axis == 0, np.where(forward, 1, 2), np.where(forward, 3, 4))


def silent(physical: np.ndarray) -> np.ndarray:
    """``[physical, verbal]`` actions with every verbal action silent."""
    return np.stack([physical, np.zeros_like(physical)], axis=-1)


class ScriptedTeam:
    """SB3's recurrent ``predict`` around a stateless rule: subclasses say which physical action each agent
    takes (:meth:`physical`), and the team never speaks."""

    def physical(self, observation: np.ndarray) -> np.ndarray:
        """The physical action of every agent in ``observation`` (``(..., n_agents, obs_dim)``)."""
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, None]:
        return silent(self.physical(np.asarray(observation))), None


class StraightToGoal(ScriptedTeam):
    """Every agent steps along its larger gap to the goal: needs neither memory nor messages.

    Under the paper's reward this is optimal up to the jitter at the goal (the team cost is
    ``2 max(d_0, d_1)``, which no waiting lowers). Under the authors' reward the nearer agent should wait,
    which this team does not.

    :param stop_at_goal: stand still within half a step of the goal on both axes, where a step would
        overshoot (no jitter: a near-floor of the per-step team distance)
    """

    def __init__(self, stop_at_goal: bool = False) -> None:
        self.stop_at_goal = stop_at_goal

    def physical(self, observation: np.ndarray) -> np.ndarray:
        physical = toward_goal(observation)
        if self.stop_at_goal:
            gap = observation[..., 2:4] - observation[..., 0:2]
            physical[np.abs(gap).max(axis=-1) < STEP_SIZE / 2] = 0
        return physical


class StandStill(ScriptedTeam):
    """No agent ever moves: the scale of a team distance that learning has to beat."""

    def physical(self, observation: np.ndarray) -> np.ndarray:
        return np.zeros(observation.shape[:-1], dtype=int)


class WaitForTeammate(ScriptedTeam):
    """The authors' reward's myopic rule with full information: an agent steps toward the goal unless the
    step costs the team more than it saves. Needs ``observability="full"`` (teammates' positions).

    Under that reward (``sum_i d_i^2 + 2 sum_{i<j} |d_i - d_j|``) a step of length s toward the goal changes
    the team cost by about ``-2 s d_i + 2 s (n_farther - n_nearer)``, so agent i moves when its distance
    exceeds the number of teammates farther than it minus those nearer: with two agents the farther one
    always moves and the nearer one waits while it is within 1 of the goal. Teammates within half a step
    count as level, so agents level with each other move together.
    """

    def physical(self, observation: np.ndarray) -> np.ndarray:
        teammates = observation[..., 4:-1].reshape(*observation.shape[:-1], -1, 2)
        if (teammates == NO_MESSAGE).all(axis=-1).any():
            raise ValueError("WaitForTeammate needs full observation: a teammate's position slot is empty")
        goal = observation[..., None, 2:4]
        own = np.linalg.norm(observation[..., 0:2] - observation[..., 2:4], axis=-1)
        others = np.linalg.norm(teammates - goal, axis=-1)
        margin = others - own[..., None]
        balance = (margin > STEP_SIZE / 2).sum(-1) - (margin < -STEP_SIZE / 2).sum(-1)
        return np.where(own + STEP_SIZE / 2 > balance, toward_goal(observation), 0)


def _known(values: np.ndarray) -> np.ndarray:
    """Where a pair of goal fields holds a goal (not the ``NO_MESSAGE`` of a hidden goal or empty slot)."""
    return ~(values == NO_MESSAGE).all(axis=-1)


def step_toward(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The physical action along the larger gap to ``target``; standing still within half a step of it."""
    gap = target - position
    physical = toward_goal(np.concatenate([position, target], axis=-1))
    physical[np.abs(gap).max(axis=-1) < STEP_SIZE / 2] = 0
    return physical


class GoalSeekers:
    """
    Reference teams for the arrival task's memory settings (``goal_steps``, ``goal_seen_by``, ``message``):
    an agent walks straight to the goal while it knows it, and otherwise heads for ``fallback``.

    What an agent knows of the goal comes from its goal field and, with ``goal_messages``, from the goal a
    teammate's message carried. With ``memory`` it keeps the last goal it knew (the recurrent state, one
    goal per agent, reset at episode starts); without, it knows only what this observation shows. Agent 0
    communicates while it knows the goal and a teammate may not: with memory once (its first step, which is
    all a remembering teammate needs), without memory in every step the budget allows.

    Under the paper's reward (team cost ``2 max_i d_i`` per step for two agents) walking straight to a known
    goal is optimal, so the remembering team is the optimum wherever every agent learns the goal at the
    start; an agent that does not know it can do no better than to stand where the expected cost is least,
    about the centre of the square for a goal uniform on it. The memoryless team is the best memoryless rule
    we know: once the goal is gone its own position says nothing of the goal, so it can only head for a
    fixed point; ``fallback`` says which (``"centre"`` or ``"still"``).

    :param memory: remember the goal once known
    :param fallback: ``"centre"`` (head for (0, 0) and stay) or ``"still"`` (stand still)
    :param goal_messages: the env's messages carry the goal (``message="goal"``), so agent 0 speaks
    """

    FALLBACKS = ("centre", "still")

    def __init__(self, memory: bool, fallback: str = "centre", goal_messages: bool = False) -> None:
        if fallback not in self.FALLBACKS:
            raise ValueError(f"fallback must be one of {self.FALLBACKS}, got {fallback!r}")
        self.memory, self.fallback, self.goal_messages = memory, fallback, goal_messages

    def predict(
        self,
        observation: np.ndarray,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """
        :param state: ``(goal (n_envs, n_agents, 2), known bool (n_envs, n_agents))``, None at the start
        :return: actions ``(n_envs, n_agents, [physical, verbal])`` and the next state (None without memory)
        """
        obs = np.asarray(observation)
        n_envs, n_agents = obs.shape[:2]
        goal, known = obs[..., 2:4].copy(), _known(obs[..., 2:4])
        if self.goal_messages:
            slots = obs[..., 4:-1].reshape(n_envs, n_agents, n_agents - 1, 2)
            heard = _known(slots)
            first = heard.argmax(axis=-1)
            use = heard.any(axis=-1) & ~known
            goal[use] = np.take_along_axis(slots, first[..., None, None], axis=2)[:, :, 0][use]
            known |= use
        fresh = (
            np.ones(n_envs, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool)
        )
        if self.memory:
            if state is not None:
                kept_goal, kept = state
                kept = kept & ~fresh[:, None]
                goal = np.where(known[..., None], goal, kept_goal)
                known = known | kept
            next_state = (goal.copy(), known.copy())
        target = np.where(known[..., None], goal, 0.0)
        physical = step_toward(obs[..., 0:2], target)
        if self.fallback == "still":
            physical[~known] = 0
        verbal = np.zeros_like(physical)
        if self.goal_messages:
            speaks = known[:, 0] & (fresh if self.memory else True)
            verbal[:, 0] = speaks
        return np.stack([physical, verbal], axis=-1), (next_state if self.memory else None)


class RandomTeam:
    """Uniformly random actions (moves and messages), the baseline to beat; for any env's joint action space.

    :param action_space: the env's joint action space, seeded here with ``seed``
    """

    def __init__(self, action_space: Any, seed: int) -> None:
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(
        self, observation: Any, state: Any, episode_start: Any, deterministic: bool
    ) -> tuple[np.ndarray | list, None]:
        """One sample per env: stacked, or a list for ``Dict``/``Tuple`` spaces (a VecEnv's format)."""
        n_envs = len(next(iter(observation.values())) if isinstance(observation, dict) else observation)
        samples = [self.joint_action() for _ in range(n_envs)]
        return (samples if isinstance(samples[0], (dict, tuple)) else np.stack(samples)), None

    def joint_action(self) -> Any:
        """One env's joint action (a subclass's fixed team overrides it and keeps the batching)."""
        return self.action_space.sample()
