"""
Size and speed of replay-buffer files: ``save_replay_buffer`` after a short run with the default buffer
(1,000,000 steps), for whole-episode replay and for ``sequence_length`` with stored LSTM states, on the
simultaneous-arrival task (the README's quick start, one env).

The file holds only the stored steps, so its size grows with the run, not with the capacity. Each
configuration reports the file's size, the median seconds of ``save_replay_buffer`` and of
``load_replay_buffer`` (of ``--repeats`` runs), and whether a batch sampled with one seed is the same after
loading.

Run from the repository root: ``python -m benchmarks.buffer_files`` (``--help`` for options).
"""

import argparse
import datetime
import json
import platform
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import torch as th

from sb3_rmaddpg import RecurrentMADDPG, __version__, make_arrival_vec_env

CONFIGS: dict[str, dict[str, Any]] = {
    "whole episodes": {},
    "sequence_length=8, stored states": {"sequence_length": 8, "hidden_state": "stored"},
}
DEFAULT_OUTPUT = Path(__file__).parent / "results" / "buffer_files.json"


def same_batch(model: RecurrentMADDPG, other: RecurrentMADDPG) -> bool:
    """Whether one seed draws the same batch from both models' buffers."""
    batches = []
    for candidate in (model, other):
        th.manual_seed(0)
        candidate.set_random_seed(0)
        batches.append(candidate.replay_buffer.sample(16))
    return all(th.equal(a, b) for a, b in zip(batches[0][:6], batches[1][:6]))


def measure(config: dict[str, Any], steps: int, repeats: int, folder: Path) -> dict[str, Any]:
    model = RecurrentMADDPG("LstmPolicy", make_arrival_vec_env(1, seed=0), seed=0, **config)
    model.learn(steps)  # before the default learning_starts: collection only
    path = folder / "buffer.pkl"
    save_s, load_s = [], []
    loaded = RecurrentMADDPG("LstmPolicy", make_arrival_vec_env(1, seed=1), seed=1, **config)
    for _ in range(repeats):
        start = time.perf_counter()
        model.save_replay_buffer(path)
        save_s.append(time.perf_counter() - start)
        start = time.perf_counter()
        loaded.load_replay_buffer(path)
        load_s.append(time.perf_counter() - start)
    return {
        "steps": model.num_timesteps,
        "buffer_size": model.buffer_size,
        "file_mb": round(path.stat().st_size / 1e6, 3),
        "save_s": round(statistics.median(save_s), 4),
        "load_s": round(statistics.median(load_s), 4),
        "same_batch_after_load": same_batch(model, loaded),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    parser.add_argument("--steps", type=int, nargs="+", default=[2_000, 20_000], help="steps run first")
    parser.add_argument("--repeats", type=int, default=3, help="saves and loads timed per configuration")
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="JSON file for the results")
    args = parser.parse_args()
    th.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name, config in CONFIGS.items():
            for steps in args.steps:
                row = {"config": name, **measure(config, steps, args.repeats, Path(folder))}
                print(json.dumps(row))
                rows.append(row)
    args.output.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "sb3_rmaddpg": __version__,
        "machine": platform.platform(),
        "command": "python -m benchmarks.buffer_files --steps " + " ".join(map(str, args.steps)),
    }
    args.output.write_text(json.dumps({"meta": meta, "results": rows}, indent=2) + "\n")
    print(f"wrote {args.output}")


if __name__ == "__main__":
    main()
