"""Wall-clock of one small ``benchmarks.paper`` grid with ``--jobs J`` (spawned processes) and with
``--ray`` (a Ray started in the command with J CPUs), in alternating rounds, each into a fresh folder so
that no run is skipped; the whole command is timed, start-up included (what a user waits for)::

    nice -n 10 python -m benchmarks.ray_sweep_time --rounds 3 --jobs 2

Writes ``benchmarks/results/ray_sweep_time.json`` (every round, the medians, the load average before
and after) and ``.png``. Needs the ``cluster`` extra.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

GRID = ["maddpg-budget", "--quick", "--seeds", "2"]  # 10 runs of 16 episodes


def timed(mode: str, jobs: int) -> float:
    with tempfile.TemporaryDirectory(prefix="ray-sweep-") as out:
        extra = ["--jobs", str(jobs)] + (["--ray"] if mode == "ray" else [])
        start = time.perf_counter()
        command = [sys.executable, "-m", "benchmarks.paper", *GRID, "--out", out, *extra]
        done = subprocess.run(command, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
        return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.ray_sweep_time", description=__doc__)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    args = parser.parse_args()
    load_before = os.getloadavg()
    seconds: dict[str, list[float]] = {"jobs": [], "ray": []}
    for round_ in range(args.rounds):
        for mode in ("jobs", "ray") if round_ % 2 == 0 else ("ray", "jobs"):
            seconds[mode].append(timed(mode, args.jobs))
            print(
                f"round {round_} {mode}: {seconds[mode][-1]:.1f} s (load {os.getloadavg()[0]:.1f})",
                flush=True,
            )
    medians = {mode: statistics.median(values) for mode, values in seconds.items()}
    record = {
        "grid": " ".join(GRID),
        "jobs": args.jobs,
        "seconds": seconds,
        "median_s": medians,
        "ray_over_jobs": medians["ray"] / medians["jobs"],
        "loadavg_before": load_before,
        "loadavg_after": os.getloadavg(),
        "cpus": os.cpu_count(),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "ray_sweep_time.json").write_text(json.dumps(record, indent=2) + "\n")
    print(json.dumps(record, indent=2))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(4, 3))
    ax.bar([f"--jobs {args.jobs}", f"--ray ({args.jobs} CPUs)"], [medians["jobs"], medians["ray"]])
    for k, mode in enumerate(("jobs", "ray")):
        ax.scatter([k] * len(seconds[mode]), seconds[mode], color="black", s=10, zorder=3)
    ax.set_ylabel("wall-clock of the grid (s)")
    ax.set_title(f"{record['grid']}\nload {load_before[0]:.1f} before", fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "ray_sweep_time.png", dpi=120)


if __name__ == "__main__":
    main()
