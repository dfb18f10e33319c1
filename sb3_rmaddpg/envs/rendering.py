"""
RGB frames of the simultaneous-arrival task, drawn with NumPy alone so rendering adds no dependency.

Agents are filled discs (blue and red first, as in the paper's figure), the goal is black, and an agent
whose message was delivered this step wears a ring in its colour.
"""

import numpy as np

#: Render modes every view accepts.
RENDER_MODES = ("rgb_array",)
AGENT_COLOURS = np.array(
    [
        [31, 119, 180],
        [214, 39, 40],
        [44, 160, 44],
        [255, 127, 14],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)
GOAL_COLOUR = np.array([0, 0, 0], dtype=np.uint8)
BACKGROUND = 255


def check_render_mode(render_mode: str | None) -> None:
    """Reject an unknown render mode when the env is made, not at the first frame."""
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")


def render_frame(positions: np.ndarray, goal: np.ndarray, sent: np.ndarray, size: int = 400) -> np.ndarray:
    """
    Draw one env's state.

    The view spans at least [-1, 1]^2 (where episodes start) and widens to keep every agent in frame, since
    there are no walls.

    :param positions: ``(n_agents, 2)`` agent positions
    :param goal: ``(2,)`` goal position
    :param sent: bool ``(n_agents,)``, the agents whose message was delivered this step
    :param size: frame height and width in pixels
    :return: uint8 ``(size, size, 3)`` frame, y pointing up
    """
    half_width = max(1.0, float(np.abs(positions).max()), float(np.abs(goal).max())) + 0.1
    pixels_per_unit = size / (2.0 * half_width)
    radius = size / 40.0
    rows, cols = np.ogrid[:size, :size]
    frame = np.full((size, size, 3), BACKGROUND, dtype=np.uint8)

    def paint(point: np.ndarray, outer: float, inner: float, colour: np.ndarray) -> None:
        col = (point[0] + half_width) * pixels_per_unit
        row = (half_width - point[1]) * pixels_per_unit
        squared = (rows - row) ** 2 + (cols - col) ** 2
        frame[(squared <= outer**2) & (squared >= inner**2)] = colour

    paint(goal, radius, 0.0, GOAL_COLOUR)
    for agent, (point, communicated) in enumerate(zip(positions, sent)):
        colour = AGENT_COLOURS[agent % len(AGENT_COLOURS)]
        paint(point, radius, 0.0, colour)
        if communicated:
            paint(point, 1.8 * radius, 1.4 * radius, colour)
    return frame
