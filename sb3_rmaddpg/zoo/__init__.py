"""Hyperparameter zoo for (R-)MADDPG, in the style of rl-baselines3-zoo, installed with the package.

``rmaddpg-zoo-tune`` (:mod:`sb3_rmaddpg.zoo.tune`) searches hyperparameters with Optuna (one process,
several threads, or many processes and machines sharing one storage); ``rmaddpg-zoo-train``
(:mod:`sb3_rmaddpg.zoo.train`) trains with the values of a hyperparameter file, keyed by env (the
installed ``hyperparams/<algo>.yml`` or ``--conf-file``), or with those of one trial of a study. Both take
any multi-agent env: a Gymnasium id, a PettingZoo module or ``module:callable``. They need the ``zoo``
extra (``pip install "sb3_rmaddpg[zoo]"``).
"""

import importlib
import sys
from pathlib import Path

#: What the zoo imports beyond the package's own requirements: module -> the package that provides it.
EXTRA_MODULES = {"optuna": "optuna", "yaml": "pyyaml"}
#: How to install them.
INSTALL = 'pip install "sb3_rmaddpg[zoo]"'


def _run_as_command() -> bool:
    """Whether this process is one of the zoo's commands (``rmaddpg-zoo-*``, ``python -m sb3_rmaddpg.zoo.X``,
    whose package is imported while ``sys.argv[0]`` is still ``-m``, or the repository's ``zoo/`` shims)."""
    program = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path()
    return program.name.startswith("rmaddpg-zoo-") or str(program) == "-m" or program.parent.name == "zoo"


def _check_extra() -> None:
    """Refuse to import without the ``zoo`` extra, naming what is missing and how to install it: a command
    exits with that message alone, an import raises ``ModuleNotFoundError`` with it."""
    missing = []
    for module, package in EXTRA_MODULES.items():
        try:
            importlib.import_module(module)
        except ImportError:
            missing.append(package)
    if missing:
        verb = "is" if len(missing) == 1 else "are"
        message = f"the zoo needs its extra ({' and '.join(missing)} {verb} not installed): {INSTALL}"
        if _run_as_command():
            raise SystemExit(message)
        raise ModuleNotFoundError(message, name=missing[0])


_check_extra()
