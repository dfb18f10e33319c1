"""R-MADDPG (Wang, Everett, How 2019): MADDPG whose actors and centralised critics may be LSTMs.

One ``train()`` holds the whole MADDPG update for every agent at once; the four architectures of the
paper are policy flags (see :mod:`sb3_rmaddpg.rmaddpg.policies`). Sequences are unrolled from the
state the buffer gives (stored, or zero), the first ``burn_in`` steps without gradient.

Critic histories are the replayed ones: every critic is unrolled over the replayed observations and
actions (the critic loss's own unroll), and only the action of the step being valued is new. Step ``t``'s
TD target is the target critic's value of ``(o_{t+1}, a'_{t+1})``, one LSTM step from the target critic's
state after the real step ``t`` (the target actors are unrolled over ``o_0, ..., o_T``). In agent ``i``'s
policy loss, the value at step ``t`` is one LSTM step from the online critic's (detached) state after the
real step ``t - 1``, with agent ``i``'s current soft action and the others' replayed actions. Those extra
steps run for all ``t`` at once, time folded into the batch.
"""

from collections.abc import Callable
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import polyak_update
from stable_baselines3.common.vec_env import VecEnv

from sb3_rmaddpg.common import validation
from sb3_rmaddpg.common.buffers import HiddenStateMode
from sb3_rmaddpg.common.divergence import DIVERGENCE_THRESHOLD, UpdateGuard
from sb3_rmaddpg.common.learn_plan import TorchThreads
from sb3_rmaddpg.common.networks import clip_grad_norm_per_member
from sb3_rmaddpg.common.off_policy import MultiAgentOffPolicyAlgorithm
from sb3_rmaddpg.common.type_aliases import RecurrentSequenceSamples
from sb3_rmaddpg.rmaddpg.paper import PAPER_HYPERPARAMS
from sb3_rmaddpg.rmaddpg.policies import LstmPolicy, MlpPolicy, RMADDPGPolicy

SelfRecurrentMADDPG = TypeVar("SelfRecurrentMADDPG", bound="RecurrentMADDPG")
#: One update on a batch, returning the per-agent critic and actor losses.
UpdateFunction = Callable[[RecurrentSequenceSamples], tuple[np.ndarray, np.ndarray]]


class RecurrentMADDPG(MultiAgentOffPolicyAlgorithm):
    """Recurrent Multi-Agent DDPG. Defaults are the paper's (Section 5.1:
    :data:`~sb3_rmaddpg.rmaddpg.paper.PAPER_HYPERPARAMS`).

    :param policy: ``"LstmPolicy"`` (R-MADDPG), ``"MlpPolicy"`` (MADDPG) or a policy class
    :param env: see :class:`~sb3_rmaddpg.common.off_policy.MultiAgentOffPolicyAlgorithm`
    :param learning_rate: Adam learning rate of actors and critics
    :param buffer_size: replay capacity in steps
    :param learning_starts: steps collected before training (256 episodes of 100 steps)
    :param batch_size: sequences (whole episodes by default) per update
    :param tau: soft target update coefficient
    :param gamma: discount factor
    :param train_freq: update the model every ``train_freq`` steps (of each env)
    :param gradient_steps: updates per ``train_freq``
    :param max_grad_norm: gradient norm clip, per agent and network
    :param actor_regularization: weight of the mean squared actor logits in the policy loss
    :param sequence_length: steps per replayed sequence (``None``: whole episodes)
    :param hidden_state: ``"stored"`` (the paper's) or ``"zero"`` recurrent state at sequence starts
    :param burn_in: steps at each sequence start that only warm the recurrent state (R2D2)
    :param divergence_threshold: an update that makes any weight non-finite or larger than this in
        absolute value is undone and stops training (see
        :data:`~sb3_rmaddpg.common.divergence.DIVERGENCE_THRESHOLD`)
    :param compile_update: run each update through ``torch.compile`` (inductor; compiled on the first update,
        again when a batch's shape is new). The native LSTM/GRU kernels stay eager (compiling them unrolls
        every step into the graph). Off by default: on CPU it was no faster than eager (0.92-0.99x at 64
        episodes, 1 thread) after compiling for 15-35 s (``python -m benchmarks.speed rnn``)
    :param torch_threads: torch threads on CPU while ``learn`` runs: ``"auto"`` (1 unless you set a
        count yourself), an int, or ``None`` to leave torch alone; see the base class
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy, "LstmPolicy": LstmPolicy}
    policy: RMADDPGPolicy
    #: What ``policy`` must be (a class, or an alias of ``policy_aliases``).
    policy_base: ClassVar[type[RMADDPGPolicy]] = RMADDPGPolicy

    def __init__(
        self,
        policy: str | type[RMADDPGPolicy],
        env: GymEnv | str | VecEnv | Any | None,
        learning_rate: float | Schedule = PAPER_HYPERPARAMS["learning_rate"],
        buffer_size: int = PAPER_HYPERPARAMS["buffer_size"],
        learning_starts: int = PAPER_HYPERPARAMS["learning_starts"],
        batch_size: int = PAPER_HYPERPARAMS["batch_size"],
        tau: float = PAPER_HYPERPARAMS["tau"],
        gamma: float = PAPER_HYPERPARAMS["gamma"],
        train_freq: int | tuple[int, str] = PAPER_HYPERPARAMS["train_freq"],
        gradient_steps: int = PAPER_HYPERPARAMS["gradient_steps"],
        max_grad_norm: float = 0.5,
        actor_regularization: float = 1e-3,
        sequence_length: int | None = None,
        hidden_state: HiddenStateMode = "stored",
        burn_in: int = 0,
        divergence_threshold: float = DIVERGENCE_THRESHOLD,
        compile_update: bool = False,
        n_envs: int = 1,
        vec_env_cls: type[VecEnv] | None = None,
        env_kwargs: dict[str, Any] | None = None,
        torch_threads: TorchThreads = "auto",
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        device: th.device | str = "auto",
        seed: int | None = None,
        _init_setup_model: bool = True,
    ) -> None:
        self.max_grad_norm = validation.number("max_grad_norm", max_grad_norm, 0, low_open=True)
        self.actor_regularization = validation.number("actor_regularization", actor_regularization, 0)
        self.divergence_threshold = validation.number(
            "divergence_threshold", divergence_threshold, 0, low_open=True
        )
        self.compile_update = validation.boolean("compile_update", compile_update)
        self._compiled_update: UpdateFunction | None = None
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
            sequence_length=sequence_length,
            hidden_state=hidden_state,
            burn_in=burn_in,
            n_envs=n_envs,
            vec_env_cls=vec_env_cls,
            env_kwargs=env_kwargs,
            torch_threads=torch_threads,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    def train(self, gradient_steps: int, batch_size: int = PAPER_HYPERPARAMS["batch_size"]) -> None:
        """Do ``gradient_steps`` updates on batches of ``batch_size`` sequences and log the losses."""
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.policy.actor_optimizer, self.policy.critic_optimizer])
        critic_losses, actor_losses = [], []
        guard = UpdateGuard(
            self.policy,
            [self.policy.actor_optimizer, self.policy.critic_optimizer],
            self.divergence_threshold,
        )
        update = self._update_function()
        for _ in range(gradient_steps):
            with guard.update(f"Update {self._n_updates}", self._describe_diverged):
                critic_loss, actor_loss = update(self.replay_buffer.sample(batch_size))
            critic_losses.append(critic_loss)
            actor_losses.append(actor_loss)
            self._n_updates += 1
        critic_mean, actor_mean = np.mean(critic_losses, axis=0), np.mean(actor_losses, axis=0)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", float(critic_mean.mean()))
        self.logger.record("train/actor_loss", float(actor_mean.mean()))
        for agent, critic, actor in zip(self.policy.joint.agents, critic_mean, actor_mean):
            self.logger.record(f"train/critic_loss_{agent}", float(critic))
            self.logger.record(f"train/actor_loss_{agent}", float(actor))

    def _update_function(self) -> UpdateFunction:
        """:meth:`_update`, or with ``compile_update`` its ``torch.compile``, built on first use (a compiled
        function is not saved: a loaded model compiles it again)."""
        if not self.compile_update:
            return self._update
        if self._compiled_update is None:
            self._compiled_update = th.compile(self._update)
        return self._compiled_update

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_compiled_update"]

    def _check_finite(self, losses: th.Tensor, name: str) -> None:
        """Stop before a non-finite loss is back-propagated, naming the agent and the loss (``train``'s
        :class:`~sb3_rmaddpg.common.divergence.UpdateGuard` then undoes the update's earlier steps)."""
        if not th.isfinite(losses).all():
            agents = [a for a, ok in zip(self.policy.joint.agents, th.isfinite(losses).tolist()) if not ok]
            raise FloatingPointError(
                f"Non-finite {name} loss for agent(s) {agents} at update {self._n_updates}: "
                f"{losses.tolist()}."
            )

    def _describe_diverged(self, diverged: dict[str, tuple[list[int], float]]) -> str:
        """Name the networks and agents of :meth:`UpdateGuard.diverged`'s weights, for the error."""
        policy, agents_of = self.policy, {}
        for name, (members, _) in diverged.items():
            net, rest = name.split(".", 1)
            network = net.removesuffix("_target")
            group = (
                policy.groups[int(rest.split(".")[0])]
                if network == "actors"
                else range(policy.joint.n_agents)
            )
            hit = list(group) if policy.share_parameters else [list(group)[m] for m in members]
            agents_of.setdefault(network.removesuffix("s"), set()).update(hit)
        return " and ".join(
            f"the {net} weights of agent(s) {[policy.joint.agents[a] for a in sorted(hit)]}"
            for net, hit in agents_of.items()
        )

    def _update(self, data: RecurrentSequenceSamples) -> tuple[np.ndarray, np.ndarray]:
        """One MADDPG update of every agent's critic, then actor, then the targets.

        :return: per-agent critic and actor losses.
        """
        policy, k = self.policy, self.burn_in
        obs, actions = data.observations, data.actions
        mask = data.mask[:, k:]
        n_valid = mask.sum().clamp(min=1.0)

        def masked_mean(values: th.Tensor) -> th.Tensor:  # (n_agents, batch, time) -> (n_agents,)
            return (values * mask).sum(dim=(1, 2)) / n_valid

        with th.no_grad():
            # a'_{t+1} is the target actors' action at o_{t+1}. Recurrent target actors are unrolled over the
            # real observations o_0, ..., o_T; memoryless ones need only o_1, ..., o_T (half the work on
            # single transitions).
            target_obs, steps = data.next_observations, data.next_observations.shape[1]
            if policy.actor_state_size:
                target_obs = th.cat([obs[:, :1], target_obs], dim=1)
            target_logits, _ = policy.actor_logits(target_obs, data.states.actor, target=True)
            next_actions = policy.soft_actions(target_logits)[:, -steps:]
            # The target critic's history is the replayed one; only the step to o_{t+1} takes a'_{t+1}.
            next_q = policy.next_q_values(
                obs, actions, data.next_observations, next_actions, data.states.critic
            )[:, :, k:]
            rewards, not_done = data.rewards[:, k:].permute(2, 0, 1), 1.0 - data.dones[:, k:]
            target_q = rewards + self.gamma * not_done * next_q
            actor_state, critic_state = data.states
            if k:  # burn-in: warm the online networks' states on the first k steps
                _, actor_state = policy.actor_logits(obs[:, :k], actor_state)
                _, critic_state = policy.q_values(obs[:, :k], actions[:, :k], critic_state)
        obs, actions = obs[:, k:], actions[:, k:]

        q, after = policy.critic_unroll(obs, actions, critic_state)
        critic_loss = masked_mean((q - target_q) ** 2)
        self._check_finite(critic_loss, "critic")
        policy.critic_optimizer.zero_grad()
        critic_loss.sum().backward()
        clip_grad_norm_per_member(policy.critic, self.max_grad_norm)
        policy.critic_optimizer.step()

        # Agent i's value at step t: one step from the critic's state after the real step t - 1 (as its
        # critic loss saw it), with agent i's current soft action and the others' replayed actions.
        before = tuple(
            th.cat([s0.unsqueeze(2), s[:, :, :-1]], dim=2).detach() for s0, s in zip(critic_state, after)
        )
        logits, _ = policy.actor_logits(obs, actor_state)
        own_actions = policy.replace_own_actions(actions, policy.soft_actions(logits))
        policy.critic.requires_grad_(False)  # the policy loss only moves the actors
        q_pi = policy.q_step(obs, own_actions, before)
        policy.critic.requires_grad_(True)
        logit_penalty = th.cat([(lg**2).mean(dim=-1) for lg in logits])[policy.agent_perm]
        actor_loss = masked_mean(-q_pi + self.actor_regularization * logit_penalty)
        self._check_finite(actor_loss, "actor")
        policy.actor_optimizer.zero_grad()
        actor_loss.sum().backward()
        for actor in policy.actors:
            clip_grad_norm_per_member(actor, self.max_grad_norm)
        policy.actor_optimizer.step()

        polyak_update(policy.critic.parameters(), policy.critic_target.parameters(), self.tau)
        polyak_update(policy.actors.parameters(), policy.actors_target.parameters(), self.tau)
        return critic_loss.detach().cpu().numpy(), actor_loss.detach().cpu().numpy()


class MADDPG(RecurrentMADDPG):
    """MADDPG (Lowe et al. 2017): :class:`RecurrentMADDPG` restricted to the non-recurrent policy."""

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    policy_base: ClassVar[type[RMADDPGPolicy]] = MlpPolicy
