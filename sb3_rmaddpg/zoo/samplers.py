"""The search space of (R-)MADDPG, as rl-zoo's ``hyperparams_opt.py``: one function from a trial to
constructor keyword arguments.

Always sampled: ``learning_rate`` and ``tau`` (log-uniform: both matter by orders of magnitude) and
``batch_size``, a categorical of *sequence* counts, since the buffer samples whole episodes (or
``sequence_length`` windows), not steps. The rest is opt-in (:class:`SearchSpace`), so that a small
budget is not spread over dimensions that matter less.
"""

from dataclasses import asdict, dataclass
from typing import Any

import optuna

LEARNING_RATE_RANGE = (1e-4, 5e-2)
TAU_RANGE = (1e-3, 0.2)
GAMMAS = (0.9, 0.95, 0.98, 0.99)
TRAIN_FREQS = (25, 50, 100, 200)
LSTM_HIDDEN_SIZES = (32, 64, 128)
#: ``None`` replays whole episodes (the paper's choice).
SEQUENCE_LENGTHS = (None, 10, 25, 50)
BURN_INS = (0, 5, 10)


@dataclass(frozen=True)
class SearchSpace:
    """Which optional hyperparameters a study samples, and the batch sizes it may pick.

    :param batch_sizes: sequences per update to choose from; large ones cost most with whole episodes
    :param gamma: sample the discount from :data:`GAMMAS`
    :param train_freq: sample steps per env between updates from :data:`TRAIN_FREQS`
    :param lstm_hidden_size: sample the LSTM width from :data:`LSTM_HIDDEN_SIZES`
    :param sequence_length: sample from :data:`SEQUENCE_LENGTHS`
    :param burn_in: sample from :data:`BURN_INS`, only where sequences are cut (``sequence_length`` set):
        whole episodes start from a zero state, where a burn-in would only drop steps from the loss
    """

    batch_sizes: tuple[int, ...] = (32, 64, 128, 256)
    gamma: bool = False
    train_freq: bool = False
    lstm_hidden_size: bool = False
    sequence_length: bool = False
    burn_in: bool = False

    def sampled_keys(self) -> set[str]:
        """Constructor arguments the space sets, so whatever the file holds for them does not matter."""
        optional = {
            "gamma": self.gamma,
            "train_freq": self.train_freq,
            "sequence_length": self.sequence_length,
            "burn_in": self.burn_in,
        }
        return {"learning_rate", "tau", "batch_size"} | {key for key, on in optional.items() if on}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, for the study's record of how it was run."""
        return {**asdict(self), "batch_sizes": list(self.batch_sizes)}


def sample_hyperparams(trial: optuna.Trial, space: SearchSpace, base: dict[str, Any]) -> dict[str, Any]:
    """Sampled constructor arguments, to lay over the hyperparameter file's entry ``base``.

    ``policy_kwargs`` comes back merged with ``base``'s, so the result replaces it whole.
    """
    params: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", *LEARNING_RATE_RANGE, log=True),
        "tau": trial.suggest_float("tau", *TAU_RANGE, log=True),
        "batch_size": trial.suggest_categorical("batch_size", list(space.batch_sizes)),
    }
    if space.gamma:
        params["gamma"] = trial.suggest_categorical("gamma", list(GAMMAS))
    if space.train_freq:
        params["train_freq"] = trial.suggest_categorical("train_freq", list(TRAIN_FREQS))
    if space.lstm_hidden_size:
        params["policy_kwargs"] = {
            **base.get("policy_kwargs", {}),
            "lstm_hidden_size": trial.suggest_categorical("lstm_hidden_size", list(LSTM_HIDDEN_SIZES)),
        }
    if space.sequence_length:
        params["sequence_length"] = trial.suggest_categorical("sequence_length", list(SEQUENCE_LENGTHS))
    if space.burn_in and params.get("sequence_length", base.get("sequence_length")) is not None:
        params["burn_in"] = trial.suggest_categorical("burn_in", list(BURN_INS))
    return params
