"""Draw the method page's diagrams: what each architecture's actor and critic see, and how replay cuts
sequences (whole episodes, stored state, zero state, burn-in).

    python docs/_scripts/method_figures.py  # writes docs/_static/img/architectures.png, sequence_replay.png

Pure matplotlib, no training: rerun it when the policy or the buffer changes what they do.
"""

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.axes import Axes
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch, Rectangle

OUT = Path(__file__).resolve().parents[1] / "_static" / "img"
LSTM_COLOUR, DENSE_COLOUR, INPUT_COLOUR = "#fdd49e", "#d9e6f2", "#f0f0f0"
ARCHITECTURES = (
    ("MADDPG", False, False, 'MADDPG("MlpPolicy")'),
    ("recurrent actor", True, False, "LstmPolicy,\nrecurrent_critic=False"),
    ("recurrent critic", False, True, "LstmPolicy,\nrecurrent_actor=False"),
    ("R-MADDPG", True, True, '"LstmPolicy"'),
)


def box(ax: Axes, x: float, y: float, w: float, h: float, text: str, colour: str, size: int = 9) -> None:
    ax.add_patch(
        FancyBboxPatch(
            (x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.02", fc=colour, ec="#444444", lw=1.0
        )
    )
    ax.text(x, y, text, ha="center", va="center", fontsize=size)


def arrow(ax: Axes, start: tuple[float, float], end: tuple[float, float], **kwargs: object) -> None:
    ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=10, color="#444444", **kwargs))


def network(ax: Axes, x: float, inputs: str, output: str, recurrent: bool, state: str) -> None:
    """One net bottom-up: inputs, fc64 ReLU, LSTM64 (with its state loop) or fc64 ReLU, linear head."""
    layers = [
        (0.08, inputs, INPUT_COLOUR),
        (0.30, "fc 64, ReLU", DENSE_COLOUR),
        (0.50, "LSTM 64" if recurrent else "fc 64, ReLU", LSTM_COLOUR if recurrent else DENSE_COLOUR),
        (0.70, "linear", DENSE_COLOUR),
        (0.90, output, INPUT_COLOUR),
    ]
    for (y, text, colour), (y_next, _, _) in zip(layers, [*layers[1:], (None, None, None)]):
        box(ax, x, y, 0.78, 0.11, text, colour, size=8)
        if y_next is not None:
            arrow(ax, (x, y + 0.055), (x, y_next - 0.055))
    if recurrent:
        arrow(ax, (x + 0.39, 0.48), (x + 0.39, 0.52), connectionstyle="arc3,rad=-2.5")
        ax.text(x + 0.47, 0.5, state, fontsize=10, va="center", color="#b35806")


def architectures() -> Path:
    fig, axes = plt.subplots(1, 4, figsize=(13, 5.2))
    for ax, (title, recurrent_actor, recurrent_critic, spelling) in zip(axes, ARCHITECTURES):
        ax.set(xlim=(-0.05, 2.15), ylim=(-0.12, 1.0), title=title)
        ax.axis("off")
        network(ax, 0.45, r"$o_i$ (own obs.)", r"$a_i$ logits (5 + 2)", recurrent_actor, r"$h^p_i$")
        network(ax, 1.55, r"$o_1..o_N,\ a_1..a_N$", r"$Q_i$", recurrent_critic, r"$h^q_i$")
        ax.text(0.45, 0.99, "actor i", ha="center", fontsize=9, weight="bold")
        ax.text(1.55, 0.99, "critic i", ha="center", fontsize=9, weight="bold")
        ax.text(1.0, -0.08, spelling, ha="center", va="center", fontsize=8, family="monospace")
    fig.suptitle(
        "Actors see their own observation (messages included); centralised critics see every agent's "
        "observation and action",
        fontsize=10,
    )
    return save(fig, "architectures.png")


def save(fig: plt.Figure, name: str, dpi: int = 110) -> Path:
    """Write ``fig`` to ``docs/_static/img/<name>`` and close it."""
    fig.tight_layout()
    path = OUT / name
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def cells(ax: Axes, row: float, start: int, colours: list[str], label: str, note: str) -> None:
    for offset, colour in enumerate(colours):
        ax.add_patch(Rectangle((start + offset, row), 1, 0.7, fc=colour, ec="white", lw=1.5))
    ax.text(-0.6, row + 0.35, label, ha="right", va="center", fontsize=9, family="monospace")
    ax.text(start + len(colours) + 0.4, row + 0.35, note, ha="left", va="center", fontsize=8)


def sequence_replay() -> Path:
    """One stored episode of 12 steps followed by the next, and what each replay mode samples from it."""
    loss, warm, pad, episode = "#4c78a8", "#f2a541", "#d9d9d9", "#9ecae1"
    fig, ax = plt.subplots(figsize=(12, 4.0))
    length = 12
    cells(ax, 5.0, 0, [episode] * length, "stored episode", "")
    cells(ax, 5.0, length, ["#c6dbef"] * 4, "", "next episode")
    for t in range(0, length + 1, 3):
        ax.text(t + 0.5, 5.95, f"t={t}", ha="center", fontsize=7)
    cells(
        ax,
        3.8,
        0,
        [loss] * length + [pad] * 2,
        "sequence_length=None",
        "whole episodes from the zero state (default); padded to the batch's longest",
    )
    cells(
        ax,
        2.6,
        5,
        [loss] * 4,
        'hidden_state="stored"',
        "state stored at t=5 when the step was collected (the paper's code)",
    )
    cells(ax, 1.4, 5, [loss] * 4, 'hidden_state="zero"', "zero state at t=5")
    cells(
        ax, 0.2, 3, [warm] * 2 + [loss] * 4, "burn_in=2", "stored state at t=3, 2 steps only warm it (R2D2)"
    )
    cells(ax, -1.0, 9, [loss] * 3 + [pad], "near the end", "a sequence never crosses an episode end: mask 0")
    for y in (2.6, 1.4):
        ax.annotate("", xy=(5.0, y + 0.35), xytext=(4.2, y + 0.35), arrowprops={"arrowstyle": "-|>"})
    ax.text(3.7, 2.95, r"$(h, c)_5$", fontsize=8, ha="right", va="center")
    ax.text(3.7, 1.75, "0", fontsize=8, ha="right", va="center")
    handles = [Rectangle((0, 0), 1, 1, fc=c) for c in (loss, warm, pad)]
    ax.legend(
        handles,
        ["in the loss", "burn-in (no loss, no gradient)", "padding (mask 0)"],
        loc="lower left",
        bbox_to_anchor=(0.2, 0.0),
        ncol=3,
        frameon=False,
        fontsize=8,
    )
    ax.set(xlim=(-9.5, 31), ylim=(-2.0, 6.3))
    ax.axis("off")
    ax.set_title("sequence_length=4 unless noted: what one sampled sequence covers", fontsize=10)
    return save(fig, "sequence_replay.png")


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    for written in (architectures(), sequence_replay()):
        print(f"wrote {written}")
