"""``python -m benchmarks.speed {rnn,gpu} [options]``: see :mod:`benchmarks.speed.rnn` and
:mod:`benchmarks.speed.gpu`."""

import sys

from benchmarks.speed import gpu, rnn

COMMANDS = {"rnn": rnn.main, "gpu": gpu.main}


def main(argv: list[str]) -> None:
    if not argv or argv[0] not in COMMANDS:
        sys.exit(f"usage: python -m benchmarks.speed {{{','.join(COMMANDS)}}} [options] (-h for a command's)")
    COMMANDS[argv[0]](argv[1:])


if __name__ == "__main__":
    main(sys.argv[1:])
