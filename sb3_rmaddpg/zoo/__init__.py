"""Hyperparameter zoo for (R-)MADDPG, in the style of rl-baselines3-zoo, installed with the package.

``rmaddpg-zoo-tune`` (:mod:`sb3_rmaddpg.zoo.tune`) searches hyperparameters with Optuna (one process,
several threads, or many processes and machines sharing one storage); ``rmaddpg-zoo-train``
(:mod:`sb3_rmaddpg.zoo.train`) trains with the values of a hyperparameter file, keyed by env (the
installed ``hyperparams/<algo>.yml`` or ``--conf-file``), or with those of one trial of a study. Both take
any multi-agent env: a Gymnasium id, a PettingZoo module or ``module:callable``. They need the ``zoo``
extra (``pip install "sb3_rmaddpg[zoo]"``).
"""
