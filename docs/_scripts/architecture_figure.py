"""Draw the architecture page's figure: who calls what between the algorithm, its policy, the networks and
the buffer (the contract of ``sb3_rmaddpg.common.policies``).

    python docs/_scripts/architecture_figure.py  # writes docs/_static/img/who_calls_what.png

Pure matplotlib; rerun it when a call across these boundaries is added or removed.
"""

from pathlib import Path

import matplotlib.pyplot as plt
from method_figures import DENSE_COLOUR, INPUT_COLOUR, LSTM_COLOUR, OUT, arrow, box, save

CONTRACT_COLOUR = "#c7e9c0"

#: (x, y, width, height, text, colour) of each box.
BOXES = {
    "user": (0.5, 0.93, 0.5, 0.06, "user: learn, predict; or LstmPolicy.load(path).predict", INPUT_COLOUR),
    "algorithm": (
        0.5,
        0.74,
        0.62,
        0.13,
        "RecurrentMADDPG (train, _update)\nMultiAgentOffPolicyAlgorithm (collect_rollouts) + SaveLoadMixin",
        DENSE_COLOUR,
    ),
    "env": (0.1, 0.45, 0.18, 0.12, "VecEnv\n+ JointSpaces\n(flat rows)", INPUT_COLOUR),
    "policy": (
        0.5,
        0.45,
        0.4,
        0.16,
        "MultiAgentRecurrentPolicy (the contract)\ninitial_state, reset_state, act, q_values,\npredict; "
        "RMADDPGPolicy adds MADDPG's\nactor_logits, soft_actions, critic steps",
        CONTRACT_COLOUR,
    ),
    "buffer": (0.89, 0.45, 0.2, 0.12, "RecurrentSequence\nBuffer\n(add, sample)", INPUT_COLOUR),
    "layout": (0.16, 0.13, 0.24, 0.1, "AgentLayout\ngroups, offsets, perms", CONTRACT_COLOUR),
    "networks": (0.5, 0.13, 0.26, 0.1, "GroupNet actors, critic,\ntargets (torch)", LSTM_COLOUR),
    "numpy": (0.84, 0.13, 0.26, 0.1, "NumpyActors\n(act on CPU, views of weights)", LSTM_COLOUR),
}

#: (from, to, label, label offset) of each call.
CALLS = [
    ("user", "algorithm", "", (0, 0)),
    ("algorithm", "env", "step(actions)", (-0.05, 0.02)),
    ("algorithm", "policy", "initial_state, reset_state, act,\nq_values; train(): the rest", (0.14, 0.0)),
    ("algorithm", "buffer", "add, sample", (0.06, 0.02)),
    ("policy", "layout", "built from the joint spaces", (-0.11, 0.0)),
    ("policy", "networks", "forward, unroll", (0.07, 0.0)),
    ("policy", "numpy", "act on CPU", (0.05, 0.0)),
]


def edge(name: str, towards: str) -> tuple[float, float]:
    """The middle of the side of box ``name`` that faces box ``towards``."""
    x, y, w, h, *_ = BOXES[name]
    tx, ty, *_ = BOXES[towards]
    if abs(ty - y) > 0.05:
        return x + (tx - x) * 0.25 * (w / 0.62), y + (h / 2 if ty > y else -h / 2)
    return x + (w / 2 if tx > x else -w / 2), y


def who_calls_what() -> Path:
    fig, ax = plt.subplots(figsize=(11, 6.5))
    ax.set(xlim=(-0.05, 1.05), ylim=(0.0, 1.0))
    ax.axis("off")
    for x, y, w, h, text, colour in BOXES.values():
        box(ax, x, y, w, h, text, colour, size=8)
    for start, end, label, (dx, dy) in CALLS:
        a, b = edge(start, end), edge(end, start)
        arrow(ax, a, b)
        ax.text((a[0] + b[0]) / 2 + dx, (a[1] + b[1]) / 2 + dy, label, fontsize=7, ha="center", va="center")
    ax.text(
        0.52,
        0.845,
        "predict: SB3's BaseAlgorithm.predict hands on to policy.predict",
        fontsize=7,
        style="italic",
    )
    ax.set_title("Who calls what: green is the contract of sb3_rmaddpg.common", fontsize=10)
    return save(fig, "who_calls_what.png", dpi=100)


if __name__ == "__main__":
    OUT.mkdir(parents=True, exist_ok=True)
    print(f"wrote {who_calls_what()}")
