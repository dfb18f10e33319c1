"""``python -m benchmarks.speed COMMAND [--quick] [--set KEY=VALUE ...] [--peer REF ...] [--output PATH]``:
one of :data:`COMMANDS` over :mod:`benchmarks.speed.harness` (``-h`` after a command for its settings)."""

import importlib
import sys

COMMANDS = ("env", "update", "train", "threads", "spread", "rnn", "gpu")


def main(argv: list[str]) -> None:
    if not argv or argv[0] not in COMMANDS:
        sys.exit(f"usage: python -m benchmarks.speed {{{','.join(COMMANDS)}}} [options] (-h for a command's)")
    from benchmarks.speed import harness

    harness.main(argv[0], importlib.import_module(f"benchmarks.speed.{argv[0]}"), argv[1:])


if __name__ == "__main__":
    main(sys.argv[1:])
