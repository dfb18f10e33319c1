"""Put the demo's recorded run into the docs: its figures, its summary (the numbers the pages quote) and the
rendered frames of its example episode.

    python docs/_scripts/example_figures.py [--work /tmp/docs_demo]

Trains first with the README's demo (``python -m sb3_rmaddpg.demo --out WORK``: R-MADDPG, partial
observation, 20 messages, 200,000 steps) unless ``WORK/summary.json`` and ``WORK/model.zip`` exist, then
writes to ``docs/_static``: ``demo_summary.json`` (read by the ``demo-summary-table`` directive and the
README test), ``img/learning_curves.png`` and ``img/example_episode.png`` (drawn by the demo's own
functions, so the docs show what the demo shows) and ``img/arrival_frames.png``.
"""

import argparse
import json
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from sb3_rmaddpg import RecurrentMADDPG, demo
from sb3_rmaddpg.experiment import record_episode

STATIC = Path(__file__).resolve().parents[1] / "_static"
FRAME_STEPS = (0, 20, 50, 100)


def arrival_frames(frames: dict[int, object], path: Path) -> None:
    """The renderer's frames of the example episode, side by side."""
    fig, axes = plt.subplots(1, len(frames), figsize=(12, 3.2))
    for ax, (step, frame) in zip(axes, sorted(frames.items())):
        ax.imshow(frame)
        ax.set(title=f"step {step}", xticks=[], yticks=[])
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, default=Path("/tmp/docs_demo"), help="the demo's --out folder")
    args = parser.parse_args()
    if not ((args.work / "summary.json").is_file() and (args.work / "model.zip").is_file()):
        demo.main(["--out", str(args.work)])
    summary = json.loads((args.work / "summary.json").read_text())
    settings = summary["settings"]
    env_kwargs = {"observability": settings["observability"], "comm_budget": settings["comm_budget"]}
    model = RecurrentMADDPG.load(args.work / "model.zip")
    episode = record_episode(model, env_kwargs, seed=settings["seed"], frame_steps=FRAME_STEPS)
    img = STATIC / "img"
    shutil.copyfile(args.work / "summary.json", STATIC / "demo_summary.json")
    demo.plot_learning_curve(args.work / "progress.csv", summary, img / "learning_curves.png")
    title = f"{summary['label']}: one greedy episode (seed {settings['seed']})"
    demo.plot_episode(episode, title, img / "example_episode.png")
    arrival_frames(episode["frames"], img / "arrival_frames.png")
    print(
        f"wrote {STATIC / 'demo_summary.json'} and learning_curves, example_episode, arrival_frames in {img}"
    )


if __name__ == "__main__":
    main()
