"""The repository's ``python -m zoo.tune`` / ``zoo.train`` / ``zoo.compare_defaults``: shims for the
installed :mod:`sb3_rmaddpg.zoo`, kept so that commands run from a checkout keep working."""
