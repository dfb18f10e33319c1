"""MultiAgentOffPolicyAlgorithm: SB3's off-policy machinery for teams of agents with recurrent state.

It subclasses SB3's ``OffPolicyAlgorithm`` (not only ``BaseAlgorithm``) so that ``learn()``,
``train_freq``/``gradient_steps``/``learning_starts``, callbacks, the logger, the progress bar and
``save``/``load`` are SB3's own code. What it adds is only what a team needs: envs adapted at the
boundary (:mod:`sb3_rmaddpg.common.env_adapter`), a rollout loop that carries and resets the actors' and
critics' recurrent state per env, a sequence replay buffer and per-episode means of the env's numeric
``info`` metrics. Subclasses implement ``train()`` only.

What it asks of the policy is :class:`~sb3_rmaddpg.common.policies.MultiAgentRecurrentPolicy`'s contract;
``predict`` with ``state``/``episode_start`` is the policy's (SB3's ``BaseAlgorithm.predict`` hands on to
it, as sb3-contrib's RecurrentPPO). Saves that never leave a half-written file, clear load errors and
replay-buffer files of the stored steps are :mod:`~sb3_rmaddpg.common.save_util`'s.
"""

import dataclasses
import io
import pathlib
import warnings
from collections import deque
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    RolloutReturn,
    Schedule,
    TrainFreq,
    TrainFrequencyUnit,
)
from stable_baselines3.common.utils import safe_mean, should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv

from sb3_rmaddpg.common import validation
from sb3_rmaddpg.common.buffers import RecurrentSequenceBuffer
from sb3_rmaddpg.common.env_adapter import EnvStates, enable_states, make_multiagent_vec_env
from sb3_rmaddpg.common.learn_plan import (
    TorchThreads,
    announce_plan,
    check_torch_threads,
    resolve_torch_threads,
    torch_thread_count,
)
from sb3_rmaddpg.common.metrics import EpisodeMetrics
from sb3_rmaddpg.common.policies import MultiAgentRecurrentPolicy
from sb3_rmaddpg.common.replay import ReplayConfig
from sb3_rmaddpg.common.save_util import SaveLoadMixin, load_buffer, owner_header, save_buffer
from sb3_rmaddpg.common.type_aliases import RNNStates
from sb3_rmaddpg.common.utils import caller_stacklevel

#: attributes that live only within one run, never saved
_PER_RUN_STATE = ("_rnn_states", "_episode_metrics", "_agent_returns", "_last_dump_timesteps", "_env_states")

SelfMultiAgentOffPolicyAlgorithm = TypeVar(
    "SelfMultiAgentOffPolicyAlgorithm", bound="MultiAgentOffPolicyAlgorithm"
)


def _warn_without_cuda(device: th.device | str) -> None:
    """SB3 trains on the CPU when CUDA is asked for and absent, without a word; say it (construction and
    ``load`` both pass here, so once per model)."""
    try:
        asked = th.device(device) if device != "auto" else None
    except (RuntimeError, TypeError):
        return  # SB3 names a malformed device itself
    if asked is not None and asked.type == "cuda" and not th.cuda.is_available():
        warnings.warn(
            f"device={str(device)!r} is asked for but CUDA is not available here: the model trains on the "
            "CPU. Pass device='auto' (or 'cpu') to say so, or check the torch build (torch.version.cuda "
            f"is {th.version.cuda}).",
            UserWarning,
            stacklevel=caller_stacklevel(),  # the user's constructor or load() call
        )


def _replay_setting(name: str) -> property:
    """A read-only attribute of the algorithm that is :attr:`replay_config`'s field ``name``."""
    return property(
        lambda self: getattr(self.replay_config, name),
        doc=f"``replay_config.{name}`` (see :class:`~sb3_rmaddpg.common.replay.ReplayConfig`).",
    )


class MultiAgentOffPolicyAlgorithm(SaveLoadMixin, OffPolicyAlgorithm):
    """Base class for centralised-critic multi-agent learners (MADDPG, R-MADDPG, ...).

    :param env: an env id, a Gymnasium env with joint spaces, a PettingZoo ``ParallelEnv``, a
        callable making either, or an SB3 ``VecEnv`` (e.g. ``make_arrival_vec_env``)
    :param replay_config: what a replayed sequence is (length, start state, burn-in); ``None``: whole
        episodes. Subclasses build it from their ``sequence_length``, ``hidden_state`` and ``burn_in``
        arguments, before the env is made.
    :param n_envs: copies of the env to run side by side (env id or callable only)
    :param vec_env_cls: ``DummyVecEnv`` (default) or ``SubprocVecEnv`` for those copies
    :param env_kwargs: keyword arguments for the env id or callable
    :param torch_threads: torch threads on CPU while ``learn`` runs (restored after): ``"auto"`` is 1,
        fastest for these small networks, unless you set a count yourself (``th.set_num_threads`` or
        ``OMP_NUM_THREADS``); ``None`` leaves torch's setting alone. Ignored on a GPU.
    """

    replay_buffer: RecurrentSequenceBuffer
    policy: MultiAgentRecurrentPolicy
    #: What ``policy`` must derive from, when given as a class.
    policy_base: ClassVar[type[MultiAgentRecurrentPolicy]] = MultiAgentRecurrentPolicy

    def __init__(
        self,
        policy: str | type,
        env: GymEnv | str | Any | None,
        learning_rate: float | Schedule,
        buffer_size: int,
        learning_starts: int,
        batch_size: int,
        tau: float,
        gamma: float,
        train_freq: int | tuple[int, str],
        gradient_steps: int,
        replay_config: ReplayConfig | None = None,
        n_envs: int = 1,
        vec_env_cls: type[VecEnv] | None = None,
        env_kwargs: dict[str, Any] | None = None,
        torch_threads: TorchThreads = "auto",
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        device: th.device | str = "auto",
        monitor_wrapper: bool = True,
        seed: int | None = None,
        _init_setup_model: bool = True,
    ) -> None:
        policy = self._check_policy(policy)
        learning_rate = validation.learning_rate("learning_rate", learning_rate)
        buffer_size = validation.integer("buffer_size", buffer_size, minimum=1)
        learning_starts = validation.integer("learning_starts", learning_starts, minimum=0)
        batch_size = validation.integer("batch_size", batch_size, minimum=1)
        tau = validation.number("tau", tau, 0, 1, low_open=True)
        gamma = validation.number("gamma", gamma, 0, 1)
        train_freq = validation.train_freq(train_freq)
        # -1: as many updates as steps collected (SB3's convention); 0 would never train
        gradient_steps = validation.integer("gradient_steps", gradient_steps, minimum=1, also=(-1,))
        stats_window_size = validation.integer("stats_window_size", stats_window_size, minimum=1)
        verbose = validation.integer("verbose", verbose, minimum=0)
        seed = validation.integer("seed", seed, minimum=0, none_ok=True)
        validation.boolean("monitor_wrapper", monitor_wrapper)
        policy_kwargs = validation.keywords("policy_kwargs", policy_kwargs)
        _warn_without_cuda(device)
        if env is not None:
            env = make_multiagent_vec_env(
                env, n_envs, seed, vec_env_cls, env_kwargs, monitor_wrapper=monitor_wrapper
            )
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            monitor_wrapper=monitor_wrapper,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Box, spaces.Discrete, spaces.MultiDiscrete, spaces.Dict),
        )
        self.replay_config = ReplayConfig() if replay_config is None else replay_config
        self.torch_threads = check_torch_threads(torch_threads)
        self._last_dump_timesteps: int | None = None
        self._rnn_states: RNNStates | None = None
        self._episode_metrics = EpisodeMetrics(0)
        self._agent_returns = np.zeros((0, 0))
        self.ep_metric_buffer: dict[str, deque] = {}
        #: The env's state space where the critics take the state (``policy_kwargs`` ``critic_input``).
        self.state_space: spaces.Box | None = None
        self._env_states: EnvStates | None = None
        if _init_setup_model:
            self._setup_model()

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """Adapt any supported multi-agent env (also on ``load`` and ``set_env``), then SB3's checks."""
        venv = make_multiagent_vec_env(env, monitor_wrapper=monitor_wrapper)
        return BaseAlgorithm._wrap_env(venv, verbose, monitor_wrapper)

    sequence_length = _replay_setting("sequence_length")
    hidden_state = _replay_setting("hidden_state")
    burn_in = _replay_setting("burn_in")

    def _take_replay_settings(self) -> None:
        """Fold replay settings that ``load`` set as plain attributes into :attr:`replay_config`: zips
        saved before the settings were one config hold them so, as do ``load(path, burn_in=...)``'s
        keywords. The properties above would hide them otherwise."""
        given = {
            field.name: self.__dict__.pop(field.name)
            for field in dataclasses.fields(ReplayConfig)
            if field.name in self.__dict__
        }
        if given:
            self.replay_config = dataclasses.replace(self.replay_config, **given)

    def _setup_model(self) -> None:
        self._take_replay_settings()
        validation.require(
            getattr(self, "observation_space", None) is not None,
            "env",
            None,
            "an env id, env, PettingZoo ParallelEnv, callable or VecEnv (None only inside load)",
        )
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self._check_policy_kwargs()
        state_kwargs = {}
        if self.policy_kwargs.get("critic_input", "obs") != "obs":
            self._enable_states(self.env)
            state_kwargs["state_dim"] = int(np.prod(self.state_space.shape))
        self.policy = self.policy_class(
            self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs, **state_kwargs
        ).to(self.device)
        self.replay_buffer = self._make_replay_buffer()
        self._convert_train_freq()

    def _check_policy_kwargs(self) -> None:
        """Refuse a ``policy_kwargs`` key the policy does not take, naming the closest ones
        (``lstm_hidden`` -> ``lstm_hidden_size``), before a bare ``TypeError`` from deep in its constructor.
        The spaces and schedule are the algorithm's to pass; a policy taking any keyword is not checked."""
        accepted = validation.init_keywords(self.policy_class)
        if accepted is not None:
            own = {"observation_space", "action_space", "lr_schedule"}
            validation.known_keywords(
                f"policy_kwargs of {self.policy_class.__name__}", self.policy_kwargs, accepted - own
            )

    def _enable_states(self, env: VecEnv | None) -> None:
        """Have ``env`` give its states to the critics (:func:`~.env_adapter.enable_states`).

        A model keeps the state space it was built with: a loaded model, or one given a new env, refuses an
        env whose state differs; loaded without an env, it keeps the saved space until it gets one."""
        if env is None:
            validation.require(
                self.state_space is not None,
                "env",
                None,
                "an env with a state: the critics take the env's state (critic_input) and none is known yet",
            )
            return
        space = enable_states(env)
        if self.state_space is not None and space != self.state_space:
            raise ValueError(
                f"The env's state_space {space} differs from the model's {self.state_space}: its critics "
                "were built for that state"
            )
        self.state_space = space
        self._env_states = EnvStates(space)

    def _make_replay_buffer(self) -> RecurrentSequenceBuffer:
        """An empty buffer of this model's capacity and settings."""
        return RecurrentSequenceBuffer(
            self.buffer_size,
            self.n_envs,
            obs_dim=self.policy.obs_dim,
            action_dim=self.policy.action_dim,
            n_agents=self.policy.joint.n_agents,
            actor_state_size=self.policy.actor_state_size,
            critic_state_size=self.policy.critic_state_size,
            state_parts=len(self.policy.state_parts),
            replay=self.replay_config,
            device=self.device,
            state_dim=self.policy.state_dim if self.policy.uses_state else 0,
        )

    def _buffer_owner(self) -> dict[str, Any]:
        """What a replay-buffer file records of this model, and loading checks."""
        return owner_header(
            type(self).__name__, self.observation_space, self.action_space, self.policy.joint.agents
        )

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """Save the replay buffer's stored steps (not its empty capacity), atomically, with a header that
        :meth:`load_replay_buffer` checks (:mod:`~sb3_rmaddpg.common.save_util`); ``.pkl`` is added to a
        path without a suffix, as in SB3."""
        save_buffer(path, self.replay_buffer, self._buffer_owner())

    def load_replay_buffer(
        self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True
    ) -> None:
        """Load a buffer saved by :meth:`save_replay_buffer` into one of this model's capacity (the trajectory
        in progress is kept; ``truncate_last_traj`` is SB3's, for HER only).

        :raises ValueError: naming the file, if it is no buffer file of this package (a model zip, truncated,
            damaged) or comes from a model with other spaces, agents, number of envs or stored states
        """
        buffer = self._make_replay_buffer()
        load_buffer(path, buffer, self._buffer_owner())
        self.replay_buffer = buffer

    @classmethod
    def _check_policy(cls, policy: Any) -> type:
        """An alias of ``policy_aliases`` or a subclass of ``policy_base``, as the class to build."""
        allowed = f"one of {sorted(cls.policy_aliases)} or a subclass of {cls.policy_base.__qualname__}"
        if isinstance(policy, str):
            validation.require(policy in cls.policy_aliases, "policy", policy, allowed)
            return cls.policy_aliases[policy]
        if isinstance(policy, type) and not issubclass(policy, cls.policy_base):
            raise TypeError(
                f"policy={policy.__module__}.{policy.__qualname__} is not allowed: policy must be {allowed} "
                f"for {cls.__name__}. A model saved by another algorithm (R-MADDPG's LstmPolicy, SB3's TD3, "
                "...) loads only with the class that saved it."
            )
        return validation.subclass("policy", policy, cls.policy_base, allowed)

    @property
    def _steps_critic(self) -> bool:
        """Whether the rollout steps the critics too: only to store their states for the buffer."""
        return self.replay_config.stores_states and self.policy.critic_state_size > 0

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *_PER_RUN_STATE]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.actor_optimizer", "policy.critic_optimizer"], []

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        """SB3's, plus the per-episode state that must restart with it.

        SB3 resets the env when ``reset_num_timesteps`` or when there is no last observation (after
        ``load`` or ``set_env``); the episodes in progress end there, so their recurrent state and partial
        info sums go too. Like SB3's ``ep_info_buffer``, the info means restart with the step count.
        """
        if self._env_states is not None and not len(self._env_states.current):
            # the states of the episodes in progress are not in the model's file (``resume`` keeps them,
            # ``load(..., force_reset=False)`` cannot): a state critic's envs start new episodes
            self._last_obs = None
        env_reset = reset_num_timesteps or self._last_obs is None
        requested = total_timesteps
        total_timesteps, callback = super()._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        if self._env_states is not None and env_reset:
            self._env_states.reset(self.env)
        if env_reset or self._rnn_states is None:
            self._rnn_states = self.policy.initial_state(self.n_envs)
            self._episode_metrics = EpisodeMetrics(self.n_envs)
            self._agent_returns = np.zeros((self.n_envs, self.policy.joint.n_agents))
        if reset_num_timesteps:
            self.ep_metric_buffer = {}
            self._last_dump_timesteps = None
        announce_plan(self, requested, total_timesteps)
        return total_timesteps, callback

    def learn(  # type: ignore[override]
        self: SelfMultiAgentOffPolicyAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMultiAgentOffPolicyAlgorithm:
        """SB3's ``learn`` on ``torch_threads`` CPU threads. ``log_interval`` counts episodes, as SB3's,
        but dumps once per step however many intervals the envs' episodes cross together.
        ``tb_log_name`` defaults to the algorithm's class name, as SB3's (TensorBoard runs
        ``RecurrentMADDPG_1``, ``MADDPG_1``, ...)."""
        tb_log_name = type(self).__name__ if tb_log_name is None else tb_log_name
        with torch_thread_count(resolve_torch_threads(self.torch_threads, self.device)):
            return super().learn(
                total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar
            )

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: RecurrentSequenceBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """SB3's rollout loop, carrying recurrent state and storing it where the buffer needs it.

        The policy acts from the first step (its own sampling explores, as the original code);
        ``learning_starts`` only delays training.
        """
        if env.num_envs > 1 and train_freq.unit == TrainFrequencyUnit.EPISODE:
            raise ValueError(
                "train_freq counted in episodes needs a single env; count it in steps with n_envs > 1"
            )
        self.policy.set_training_mode(False)
        joint = self.policy.joint
        num_collected_steps, num_collected_episodes = 0, 0
        callback.on_rollout_start()
        continue_training = True
        while should_collect_more_steps(train_freq, num_collected_steps, num_collected_episodes):
            obs = joint.flatten_obs(self._last_obs)
            joint.check_finite(obs)
            joint.warn_out_of_bounds(obs)
            states = self._rnn_states
            if self._last_episode_starts.any():  # else the reset would multiply every state by one
                starts = th.as_tensor(self._last_episode_starts, device=self.device)
                states = RNNStates(*(self.policy.reset_state(state, starts) for state in states))
            with th.no_grad():
                obs_tensor = th.as_tensor(obs, device=self.device)
                actions, encoding, actor_state = self.policy.act(
                    obs_tensor, states.actor, deterministic=False
                )
                critic_state = states.critic
                env_states = None if self._env_states is None else self._env_states.current
                if self._steps_critic:
                    seen = self.policy.critic_observations(
                        obs_tensor,
                        None if env_states is None else th.as_tensor(env_states, device=self.device),
                    )
                    _, critic_state = self.policy.q_values(
                        seen.unsqueeze(1), encoding.unsqueeze(1), states.critic
                    )
            new_obs, rewards, dones, infos = env.step(joint.to_env_actions(actions))
            self.num_timesteps += env.num_envs
            num_collected_steps += 1
            next_env_states = (
                None
                if self._env_states is None
                else self._env_states.step(env, infos, dones, self.num_timesteps)
            )

            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(
                    num_collected_steps * env.num_envs, num_collected_episodes, continue_training=False
                )

            agent_rewards = joint.agent_rewards(rewards, infos)
            self._update_info_buffer(infos, dones)
            self._update_info_metrics(infos, dones)
            self._update_agent_returns(agent_rewards, infos, dones)
            truncated = np.array([info.get("TimeLimit.truncated", False) for info in infos], dtype=bool)
            replay_buffer.add(
                obs,
                joint.next_observations(joint.flatten_obs(new_obs), dones, infos),
                encoding.cpu().numpy(),
                agent_rewards,
                terminated=dones & ~truncated,
                episode_end=dones,
                episode_start=self._last_episode_starts,
                states=states,
                env_states=env_states,
                next_env_states=next_env_states,
            )
            self._rnn_states = RNNStates(actor_state, critic_state)
            self._last_obs, self._last_episode_starts = new_obs, dones
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_step()
            if dones.any():
                previous, ended = self._episode_num, int(dones.sum())
                num_collected_episodes += ended
                self._episode_num += ended
                if log_interval is not None and self._episode_num // log_interval > previous // log_interval:
                    self.dump_logs()  # once, however many intervals the envs' episodes crossed together
        callback.on_rollout_end()
        return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, continue_training)

    def _update_info_metrics(self, infos: list[dict[str, Any]], dones: np.ndarray) -> None:
        """Average each numeric ``info`` value over its episode (the paper's per-step measures), and keep
        its value at the episode's end as ``<key>_last`` (what a counter such as messages_sent means)."""
        for episode in self._episode_metrics.add(infos, dones):
            for key, mean in episode.means.items():
                self._record_metric(key, mean)
                self._record_metric(f"{key}_last", episode.last[key])

    def _update_agent_returns(
        self, agent_rewards: np.ndarray, infos: list[dict[str, Any]], dones: np.ndarray
    ) -> None:
        """Sum each agent's own reward over its episode and keep it as ``ep_rew_mean_<agent>`` (logged as
        ``rollout/ep_rew_mean_<agent>`` beside SB3's ``ep_rew_mean`` of the env's reward), where the env
        reports per-agent rewards: in a competitive env the agents' returns differ, and their mean hides
        it."""
        if not infos or "agent_rewards" not in infos[0]:
            return
        self._agent_returns += agent_rewards
        for env in np.flatnonzero(dones):
            for agent, value in zip(self.policy.joint.agents, self._agent_returns[env]):
                self._record_metric(f"ep_rew_mean_{agent}", value)
            self._agent_returns[env] = 0.0

    def _record_metric(self, key: str, value: float) -> None:
        buffer = self.ep_metric_buffer.setdefault(key, deque(maxlen=self._stats_window_size))
        buffer.append(float(value))

    def dump_logs(self) -> None:
        """SB3's, plus the episode means of the env's metrics; a second call at the same step does
        nothing, so that progress.csv and TensorBoard get one point per step."""
        if self._last_dump_timesteps == self.num_timesteps:
            return
        for key, values in self.ep_metric_buffer.items():
            self.logger.record(f"rollout/{key}", safe_mean(list(values)))
        super().dump_logs()
        self._last_dump_timesteps = self.num_timesteps

    def set_env(self, env: GymEnv | Any, force_reset: bool = True) -> None:
        """SB3's ``set_env``, with an error that says what to do when the number of envs differs."""
        venv = self._wrap_env(env, self.verbose)
        if venv.num_envs != self.n_envs:
            raise ValueError(
                f"set_env needs as many envs as the model has ({self.n_envs}), got {venv.num_envs}: the "
                "replay buffer and the recurrent states are sized per env. To go on with another number "
                f"of envs, save the model and load it with the new one: {type(self).__name__}.load(path, "
                "env=new_env)"
            )
        super().set_env(venv, force_reset)
        if self.policy.uses_state:
            self._enable_states(self.env)
