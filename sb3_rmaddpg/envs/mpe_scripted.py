"""
Reference teams for mpe2's ``simple_speaker_listener_v4``, ``simple_spread_v4`` and ``simple_reference_v3`` as
shipped (discrete actions): rows that a learner's return can be read against, in pairs of a team that uses
what the task rewards (the channel, or coordination) and one that does without.

Every team steers with :func:`steer` and acts through the ``predict`` of SB3's recurrent policies on
:func:`~sb3_rmaddpg.common.env_adapter.make_multiagent_vec_env`'s VecEnv: observations a dict agent ->
``(n_envs, obs_dim)``, actions a list (one per env) of dicts agent -> action. None keeps a state.
"""

from itertools import permutations
from typing import Any

import numpy as np

from sb3_rmaddpg.envs.speaker_listener import LISTENER, LISTENER_SLICES, MOVES, SPEAKER

#: Steering aims at ``target - BRAKE * velocity``. An agent coasting at velocity v travels ``dt / damping
#: v = 0.4 v`` more, so 0.4 would aim its coasting end at the target; 0.25 brakes a little later. On each
#: task's 100 fixed episodes 0.25 scores within 0.1 of the best k in 0.15 to 0.35; 0 overshoots (1 to 5
#: worse), 0.5 brakes early (0.1 to 1.3 worse) and 1 or 2 crawl: the reward counts every step, so arriving
#: early is worth more than a small overshoot.
BRAKE = 0.25
#: No move while the aim is within this on both axes: an agent at its target stands still rather than
#: jitter (a push moves the coasting end by 0.2; resting or not changes the returns by under 0.2).
STOP_RADIUS = 0.05
#: Moves of mpe2's discrete agents; simple_reference's action is ``word * N_MOVES + move``.
N_MOVES = len(MOVES)
#: Where each feature sits in an agent's observation of simple_reference_v3.
REFERENCE_SLICES = {
    "velocity": slice(0, 2),
    "landmarks": slice(2, 8),
    "goal_colour": slice(8, 11),
    "communication": slice(11, 21),
}
#: Weiszfeld iterations for :func:`geometric_median`: about float32 precision for most triangles, and
#: within 0.06 of a median at a landmark (where they converge slowly), under 0.002 off in summed distance.
MEDIAN_ITERATIONS = 30


def steer(relative: np.ndarray, velocity: np.ndarray) -> np.ndarray:
    """The move (0 none, 1 -x, 2 +x, 3 -y, 4 +y) along the larger component of ``relative - BRAKE *
    velocity``, none within :data:`STOP_RADIUS`; ``relative`` is the target seen from the agent."""
    aim = relative - BRAKE * velocity
    return np.where(np.abs(aim).max(axis=-1) < STOP_RADIUS, 0, (aim @ MOVES.T).argmax(axis=-1))


def geometric_median(points: np.ndarray) -> np.ndarray:
    """The point of least summed distance to ``points`` (``(..., n_points, 2)``), by Weiszfeld's
    iterations from their centroid."""
    median = points.mean(axis=-2)
    for _ in range(MEDIAN_ITERATIONS):
        distance = np.linalg.norm(points - median[..., None, :], axis=-1)
        weights = 1 / np.maximum(distance, 1e-9)
        median = (weights[..., None] * points).sum(axis=-2) / weights.sum(axis=-1, keepdims=True)
    return median


def pick(landmarks: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``landmarks[..., index, :]`` per leading index: ``(..., n, 2)`` and ``(...)`` -> ``(..., 2)``."""
    return np.take_along_axis(landmarks, index[..., None, None], axis=-2)[..., 0, :]


class MpeTeam:
    """SB3's recurrent ``predict`` around a stateless rule: subclasses give every agent's actions for all
    envs at once (:meth:`act`)."""

    def act(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Agent -> its actions ``(n_envs,)`` for observations agent -> ``(n_envs, obs_dim)``."""
        raise NotImplementedError

    def predict(
        self,
        observation: dict[str, np.ndarray],
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[list[dict[str, int]], None]:
        actions = self.act({agent: np.asarray(obs) for agent, obs in observation.items()})
        agents = list(actions)
        return [dict(zip(agents, map(int, joint))) for joint in zip(*actions.values())], None


class SpeakerNamesGoal(MpeTeam):
    """
    simple_speaker_listener: the speaker says the goal's index (its observation is the goal's colour,
    brightest in the landmark's own channel), the listener steers to the landmark it hears, and to the
    landmarks' centroid in step 0, before the first word arrives (1.3 better than standing still then).
    About the optimum: the goal is known from step 1 on and the listener heads straight for it.
    """

    def act(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        speaker, listener = observation[SPEAKER], observation[LISTENER]
        landmarks = listener[:, LISTENER_SLICES["landmarks"]].reshape(len(listener), -1, 2)
        target = self.target(landmarks, listener[:, LISTENER_SLICES["communication"]])
        return {
            SPEAKER: speaker.argmax(axis=1),
            LISTENER: steer(target, listener[:, LISTENER_SLICES["velocity"]]),
        }

    def target(self, landmarks: np.ndarray, heard: np.ndarray) -> np.ndarray:
        """Where the listener heads: the named landmark, the centroid while no word was heard."""
        named = pick(landmarks, heard.argmax(axis=1))
        return np.where(heard.max(axis=1, keepdims=True) > 0, named, landmarks.mean(axis=1))


class IgnoringListener(SpeakerNamesGoal):
    """
    simple_speaker_listener without the channel: the listener heads for the landmarks' centroid whatever it
    hears. The best it can do uninformed: the goal is uniform over the landmarks, and the expected squared
    distance ``|x - c|^2 + mean_i |l_i - c|^2`` to it (c the centroid) is least at ``x = c``.
    """

    def target(self, landmarks: np.ndarray, heard: np.ndarray) -> np.ndarray:
        return landmarks.mean(axis=1)


class SpreadTeam(MpeTeam):
    """simple_spread: every agent steers to the landmark :meth:`choose` gives it."""

    def act(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        obs = np.stack(list(observation.values()), axis=1)  # (n_envs, n_agents, obs_dim)
        n_agents = obs.shape[1]
        landmarks = obs[..., 4 : 4 + 2 * n_agents].reshape(*obs.shape[:2], n_agents, 2)
        moves = steer(pick(landmarks, self.choose(obs)), obs[..., 0:2])
        return dict(zip(observation, moves.T))

    def choose(self, obs: np.ndarray) -> np.ndarray:
        """Each agent's landmark index ``(n_envs, n_agents)`` for observations ``(n_envs, n_agents, obs_dim)``
        (``[velocity, position, landmarks, other agents, communication]``, all relative to the agent)."""
        raise NotImplementedError


class AssignedLandmarks(SpreadTeam):
    """
    Coordinated: each agent goes to its landmark in the assignment of agents to distinct landmarks of least
    summed distance, recomputed every step (0.2 better than keeping the first step's). Every agent sees
    all positions, so all compute the same assignment without a word. Covering every landmark is what the
    reward (the summed distance from each landmark to its nearest agent) asks for.
    """

    def choose(self, obs: np.ndarray) -> np.ndarray:
        n_envs, n_agents = obs.shape[:2]
        start = 4 + 2 * n_agents
        landmarks = obs[..., 4:start].reshape(n_envs, n_agents, n_agents, 2)
        others = obs[..., start : start + 2 * (n_agents - 1)].reshape(n_envs, n_agents, n_agents - 1, 2)
        # every agent in world order, as agent i sees it: itself at i (0, 0), the others around it
        agents = np.arange(n_agents)
        slot = np.where(agents < agents[:, None], agents + 1, agents) * (agents != agents[:, None])
        seen = np.concatenate([np.zeros((n_envs, n_agents, 1, 2)), others], axis=2)[:, agents[:, None], slot]
        distance = np.linalg.norm(seen[:, :, :, None] - landmarks[:, :, None], axis=-1)  # viewer, agent, lm
        orders = np.array(list(permutations(range(n_agents))))  # agent -> landmark
        best = orders[distance[:, :, agents, orders].sum(axis=-1).argmin(axis=-1)]  # (n_envs, viewer, agent)
        return best[:, agents, agents]


class NearestLandmark(SpreadTeam):
    """Uncoordinated: each agent goes to its nearest landmark, so agents near one landmark double up on it
    (and collide) while others stay uncovered."""

    def choose(self, obs: np.ndarray) -> np.ndarray:
        n_agents = obs.shape[1]
        landmarks = obs[..., 4 : 4 + 2 * n_agents].reshape(*obs.shape[:2], n_agents, 2)
        return np.linalg.norm(landmarks, axis=-1).argmin(axis=-1)


class SayOthersGoal(MpeTeam):
    """
    simple_reference: each agent says the other's goal (the colour in its observation is the other agent's
    goal landmark's, brightest in that landmark's channel) and steers to the landmark it hears; in step 0,
    before any word, to the landmarks' :func:`geometric_median`, as :class:`IgnoreChannel`. About the optimum:
    both goals are known from step 1 on.
    """

    def act(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        actions = {}
        for agent, obs in observation.items():
            landmarks = obs[:, REFERENCE_SLICES["landmarks"]].reshape(len(obs), -1, 2)
            target = self.target(landmarks, obs[:, REFERENCE_SLICES["communication"]])
            moves = steer(target, obs[:, REFERENCE_SLICES["velocity"]])
            actions[agent] = self.word(obs[:, REFERENCE_SLICES["goal_colour"]]) * N_MOVES + moves
        return actions

    def word(self, goal_colour: np.ndarray) -> np.ndarray:
        """What the agent says: the index of the other's goal."""
        return goal_colour.argmax(axis=1)

    def target(self, landmarks: np.ndarray, heard: np.ndarray) -> np.ndarray:
        """Where the agent heads: the landmark heard, the geometric median while no word was heard."""
        named = pick(landmarks, heard.argmax(axis=1))
        return np.where(heard.max(axis=1, keepdims=True) > 0, named, geometric_median(landmarks))


class IgnoreChannel(SayOthersGoal):
    """
    simple_reference without the channel: agents say word 0 and head for the landmarks' geometric median
    whatever they hear. The best uninformed: an agent's goal is uniform over the landmarks (its observation
    shows only the other's goal, drawn independently), and the reward is the plain distance, whose
    expectation is least at the geometric median (0.5 better than the centroid on 100 fixed episodes).
    """

    def word(self, goal_colour: np.ndarray) -> np.ndarray:
        return np.zeros(len(goal_colour), dtype=int)

    def target(self, landmarks: np.ndarray, heard: np.ndarray) -> np.ndarray:
        return geometric_median(landmarks)


#: mpe2 scenario (its module's name without the version) -> its scripted teams by name: first the team that
#: uses the channel or coordinates, then the one that does without.
REFERENCE_TEAMS: dict[str, dict[str, type[MpeTeam]]] = {
    "simple_speaker_listener": {
        "speaker names the goal": SpeakerNamesGoal,
        "listener ignores the word": IgnoringListener,
    },
    "simple_spread": {"distinct landmarks": AssignedLandmarks, "nearest landmark": NearestLandmark},
    "simple_reference": {"say the other's goal": SayOthersGoal, "ignore the channel": IgnoreChannel},
}
