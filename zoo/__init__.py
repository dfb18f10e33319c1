"""Hyperparameter zoo for (R-)MADDPG, in the style of rl-baselines3-zoo.

``python -m zoo.tune`` searches hyperparameters with Optuna (one process, several threads, or many
processes and machines sharing one storage); ``python -m zoo.train`` trains with the values kept in
``zoo/hyperparams/<algo>.yml``, keyed by env id, or with those of one trial of a study.
"""
