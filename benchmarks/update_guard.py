"""
Cost of the divergence guard: seconds per ``train()`` update with the guard (copy the weights and Adam's
state, check every weight) and without it, interleaved on one model so that machine noise hits both alike.

Run from the repository root: ``python -m benchmarks.update_guard`` (``--help`` for options).
"""

import argparse
import contextlib
import json
import statistics
import time
from pathlib import Path
from typing import Any

import torch as th

from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env
from sb3_rmaddpg.common.divergence import UpdateGuard

DEFAULT_OUTPUT = Path(__file__).parent / "results" / "update_guard.json"


def time_updates(model: RecurrentMADDPG, updates: int) -> float:
    """Seconds per update of ``model.train``."""
    start = time.perf_counter()
    model.train(gradient_steps=updates, batch_size=model.batch_size)
    return (time.perf_counter() - start) / updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed rounds of each (default: %(default)s)")
    parser.add_argument("--updates", type=int, default=5, help="updates per round (default: %(default)s)")
    parser.add_argument(
        "--batch-size", type=int, default=32, help="episodes per batch (default: %(default)s)"
    )
    parser.add_argument(
        "--output", type=Path, default=DEFAULT_OUTPUT, help="JSON file (default: %(default)s)"
    )
    args = parser.parse_args()
    th.set_num_threads(1)
    results: dict[str, Any] = {"settings": vars(args) | {"output": str(args.output)}, "policies": {}}
    for policy in ("MlpPolicy", "LstmPolicy"):
        model = RecurrentMADDPG(
            policy, make_arrival_vec_env(4, seed=0), batch_size=args.batch_size, learning_starts=0, seed=0
        )
        model.learn(400)  # one episode per env in the buffer to sample from
        guarded = UpdateGuard.update
        times: dict[str, list[float]] = {"guard": [], "no_guard": []}
        for _ in range(args.repeats):
            UpdateGuard.update = guarded  # type: ignore[method-assign]
            times["guard"].append(time_updates(model, args.updates))
            UpdateGuard.update = lambda self, label, describe: contextlib.nullcontext()  # type: ignore[method-assign]
            times["no_guard"].append(time_updates(model, args.updates))
        UpdateGuard.update = guarded  # type: ignore[method-assign]
        medians = {key: statistics.median(values) for key, values in times.items()}
        ratios = [g / n for g, n in zip(times["guard"], times["no_guard"])]
        n_weights = sum(t.numel() for t in model.policy.state_dict().values())
        results["policies"][policy] = {
            "seconds_per_update": medians,
            "median_ratio_guard_over_no_guard": statistics.median(ratios),
            "weights_checked": n_weights,
            "raw": times,
        }
        print(
            f"{policy}: {medians['guard'] * 1e3:.1f} ms per update with the guard, "
            f"{medians['no_guard'] * 1e3:.1f} ms without (median ratio {statistics.median(ratios):.3f}; "
            f"{n_weights} weights)"
        )
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(results, indent=1) + "\n")


if __name__ == "__main__":
    main()
