"""SB3 evaluation callbacks that also measure the env's own metrics, and report to an Optuna trial."""

from typing import Any

import numpy as np
import optuna
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_rmaddpg.common.metrics import EpisodeMetrics

#: ``--metric`` value that means the evaluation mean episode reward.
REWARD = "reward"


class MetricEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` that also averages the env's numeric ``info`` values (``team_dist``,
    ``team_diff``, ...) over each evaluation episode's steps with the accumulator behind the algorithm's
    ``ep_metric_buffer`` (:class:`~sb3_rmaddpg.common.metrics.EpisodeMetrics`), so evaluations speak the
    paper's per-step measures and not only the return.

    The means of the last evaluation are in ``last_metrics`` (also for ``callback_after_eval``) and
    logged as ``eval/<key>``.
    """

    def __init__(self, eval_env: VecEnv, **kwargs: Any) -> None:
        super().__init__(eval_env, **kwargs)
        self.last_metrics: dict[str, float] = {}
        self._episode_metrics: dict[str, list[float]] = {}
        self._metrics = EpisodeMetrics(self.eval_env.num_envs)

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        """Called by ``evaluate_policy`` for each env after each step (SB3's hook for ``is_success``)."""
        super()._log_success_callback(locals_, globals_)
        for episode in self._metrics.add([locals_["info"]], [locals_["done"]], envs=[locals_["i"]]):
            for key, mean in episode.means.items():
                episodes = self._episode_metrics.setdefault(key, [])
                episodes.append(mean)
                # Kept up to date episode by episode, so that EvalCallback's logger dump and its
                # callback_after_eval, both run before _on_step returns, see this evaluation's means.
                self.last_metrics[key] = float(np.mean(episodes))
                self.logger.record(f"eval/{key}", self.last_metrics[key])

    def _is_evaluation_step(self) -> bool:
        return self.eval_freq > 0 and self.n_calls % self.eval_freq == 0

    def _on_step(self) -> bool:
        if self._is_evaluation_step():
            self.last_metrics, self._episode_metrics = {}, {}
            self._metrics = EpisodeMetrics(self.eval_env.num_envs)
        return super()._on_step()


class TrialEvalCallback(MetricEvalCallback):
    """rl-zoo's ``TrialEvalCallback``: report each evaluation to the trial and stop training when the
    pruner says so (``is_pruned``), so bad trials cost a fraction of their budget.

    :param trial: the trial to report to, at steps 1, 2, ... (one per evaluation)
    :param metric: :data:`REWARD` for the mean episode reward (maximised), or an ``info`` key whose
        per-step mean is minimised; the value reported is then its negative, so that the study always
        maximises
    """

    def __init__(self, eval_env: VecEnv, trial: optuna.Trial, metric: str = REWARD, **kwargs: Any) -> None:
        super().__init__(eval_env, **kwargs)
        self.trial, self.metric = trial, metric
        self.eval_idx = 0
        self.is_pruned = False

    def objective_value(self) -> float:
        """The last evaluation as the study's objective (higher is better)."""
        if self.metric == REWARD:
            return self.last_mean_reward
        return -self.last_metrics[self.metric]

    def _on_step(self) -> bool:
        if not self._is_evaluation_step():
            return True
        continue_training = super()._on_step()
        self.eval_idx += 1
        self.trial.report(self.objective_value(), self.eval_idx)
        if self.trial.should_prune():
            self.is_pruned = True
            return False
        return continue_training
