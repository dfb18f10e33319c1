"""Every variant trains a few hundred steps on every kind of env, with SB3's callbacks, logger and tools."""

import glob
import os

import numpy as np
import pytest
import supersuit as ss
import torch as th
from conftest import TINY, TINY_NET, VARIANTS, BoxTeamEnv, CountingEnv, arrival, params_of
from mpe2 import simple_adversary_v3, simple_reference_v3, simple_speaker_listener_v4, simple_spread_v4
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_rmaddpg import MADDPG, RecurrentMADDPG, make_multiagent_vec_env
from sb3_rmaddpg.envs import ENV_ID, SimultaneousArrivalEnv
from sb3_rmaddpg.envs.arrival_v0 import parallel_env as arrival_parallel_env


def learn_and_check(model: RecurrentMADDPG, total_timesteps: int = 200, **learn_kwargs) -> RecurrentMADDPG:
    """Train, then check that updates happened and moved every online network, leaving them finite."""
    before = params_of(model)
    model.learn(total_timesteps, **learn_kwargs)
    after = params_of(model)
    assert model.num_timesteps >= total_timesteps
    assert model._n_updates > 0
    for key in after:
        assert th.isfinite(after[key]).all(), key
    for prefix in ("actors.", "critic.", "actors_target.", "critic_target."):
        assert any(not th.equal(before[k], after[k]) for k in after if k.startswith(prefix)), prefix
    return model


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_variants_learn_on_the_batched_arrival_env(variant):
    policy, net_kwargs, kwargs = VARIANTS[variant]
    model = RecurrentMADDPG(
        policy, arrival(2), policy_kwargs={**TINY_NET, **net_kwargs}, seed=0, **TINY, **kwargs
    )
    learn_and_check(model)
    # arrival episodes are only ever truncated: every end bootstraps
    assert model.replay_buffer.episode_end.any() and not model.replay_buffer.terminated.any()
    if net_kwargs.get("share_parameters"):
        assert model.policy.actors[0].head.weight.shape[0] == 1  # one actor for both agents
        assert model.policy.critic.head.weight.shape[0] == 1


@pytest.mark.parametrize("variant", ["mlp", "lstm", "critic_only", "actor_only"])
def test_variants_learn_on_the_arrival_id_and_parallel_env(variant):
    policy, net_kwargs, _ = VARIANTS[variant]
    for env, n_envs in ((ENV_ID, 2), (arrival_parallel_env, 1)):
        model = RecurrentMADDPG(
            policy,
            env,
            n_envs=n_envs,
            env_kwargs={"max_steps": 10},
            policy_kwargs={**TINY_NET, **net_kwargs},
            seed=0,
            **TINY,
        )
        learn_and_check(model, 100)


@pytest.mark.parametrize(
    "env",
    [
        pytest.param(lambda: SimultaneousArrivalEnv(max_steps=10), id="instance"),
        pytest.param(lambda: arrival_parallel_env(max_steps=10), id="parallel-instance"),
        pytest.param(
            lambda: make_multiagent_vec_env(ENV_ID, n_envs=2, env_kwargs={"max_steps": 10}), id="vecenv"
        ),
    ],
)
def test_env_instances_and_vec_envs(env):
    model = RecurrentMADDPG("LstmPolicy", env(), policy_kwargs=TINY_NET, seed=0, **TINY)
    learn_and_check(model, 100)


def test_n_envs_with_dummy_and_subproc_vec_envs():
    model = RecurrentMADDPG(
        "LstmPolicy",
        ENV_ID,
        n_envs=3,
        vec_env_cls=DummyVecEnv,
        env_kwargs={"max_steps": 10},
        policy_kwargs=TINY_NET,
        seed=0,
        **TINY,
    )
    assert isinstance(model.get_env().unwrapped, DummyVecEnv) and model.n_envs == 3
    learn_and_check(model, 150)

    model = RecurrentMADDPG(
        "LstmPolicy",
        simple_spread_v4.parallel_env,
        n_envs=2,
        vec_env_cls=SubprocVecEnv,
        env_kwargs={"N": 2, "max_cycles": 10, "continuous_actions": True},
        policy_kwargs=TINY_NET,
        seed=0,
        **TINY,
    )
    try:
        assert isinstance(model.get_env().unwrapped, SubprocVecEnv)
        learn_and_check(model, 100)
    finally:
        model.get_env().close()


def padded_speaker_listener():
    env = simple_speaker_listener_v4.parallel_env(max_cycles=10)
    return ss.pad_action_space_v0(ss.pad_observations_v0(env))


def stacked_reference():
    return ss.frame_stack_v1(simple_reference_v3.parallel_env(max_cycles=10), 3)


@pytest.mark.parametrize(
    ("make_env", "policy", "net_kwargs", "groups"),
    [
        (lambda: simple_reference_v3.parallel_env(max_cycles=10), "LstmPolicy", {}, [[0, 1]]),
        (padded_speaker_listener, "LstmPolicy", {"share_parameters": True}, [[0, 1]]),
        (stacked_reference, "MlpPolicy", {}, [[0, 1]]),
    ],
    ids=["reference", "padded-shared", "frame-stack"],
)
def test_mpe2_tasks(make_env, policy, net_kwargs, groups):
    model = RecurrentMADDPG(
        policy, make_env, n_envs=2, policy_kwargs={**TINY_NET, **net_kwargs}, seed=0, **TINY
    )
    assert model.policy.groups == groups
    learn_and_check(model, 100)
    assert model.replay_buffer.episode_end.any() and not model.replay_buffer.terminated.any()  # max_cycles


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_variants_learn_on_heterogeneous_speaker_listener(variant):
    policy, net_kwargs, kwargs = VARIANTS[variant]
    model = RecurrentMADDPG(
        policy,
        simple_speaker_listener_v4.parallel_env,
        env_kwargs={"max_cycles": 10},
        policy_kwargs={**TINY_NET, **net_kwargs},
        seed=0,
        **TINY,
        **kwargs,
    )
    assert model.policy.joint.agents == ["listener_0", "speaker_0"]  # Dict spaces sort their keys
    assert model.policy.groups == [[0], [1]]
    assert model.policy.joint.obs_dims == [11, 3]
    assert [codec.logits_dim for codec in model.policy.codecs] == [5, 3]
    learn_and_check(model, 100)


@pytest.mark.parametrize("variant", ["mlp", "lstm", "burn_in"])
def test_box_actions(variant):
    """Box actions stay in the space's (asymmetric) bounds, checked by the env, through terminations."""
    policy, net_kwargs, kwargs = VARIANTS[variant]
    model = RecurrentMADDPG(
        policy,
        BoxTeamEnv,
        n_envs=2,
        env_kwargs={"terminate_at": 4},
        policy_kwargs={**TINY_NET, **net_kwargs},
        seed=0,
        **TINY,
        **kwargs,
    )
    learn_and_check(model, 100)
    assert model.replay_buffer.terminated.any()


def test_maddpg_is_the_mlp_policy_only():
    learn_and_check(MADDPG("MlpPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0, **TINY), 100)
    with pytest.raises(
        ValueError, match="policy='LstmPolicy' is not allowed: policy must be one of \\['MlpPolicy'\\]"
    ):
        MADDPG("LstmPolicy", arrival(2))


class RecordingWriter(KVWriter):
    def __init__(self) -> None:
        self.records: list[dict] = []

    def write(self, key_values: dict, key_excluded: dict, step: int = 0) -> None:
        self.records.append(dict(key_values))


def test_logger_records_per_agent_losses_rewards_and_info_metrics():
    model = RecurrentMADDPG("LstmPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0, **TINY)
    writer = RecordingWriter()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    model.learn(200, log_interval=2)
    keys = set().union(*writer.records)
    for agent in ("agent_0", "agent_1"):
        assert f"train/critic_loss_{agent}" in keys
        assert f"train/actor_loss_{agent}" in keys
    for key in ("rollout/ep_rew_mean", "rollout/ep_len_mean", "train/n_updates"):
        assert key in keys
    for metric in ("team_dist", "team_diff", "budget_left", "messages_sent"):
        assert f"rollout/{metric}" in keys
    assert not any(k.startswith("rollout/") and "terminal" in k for k in keys)
    last = writer.records[-1]
    assert last["rollout/ep_len_mean"] == 10
    assert 0.0 <= last["rollout/budget_left"] <= 1.0
    assert np.isfinite(last["train/critic_loss_agent_0"])
    mean_critic = (last["train/critic_loss_agent_0"] + last["train/critic_loss_agent_1"]) / 2
    assert last["train/critic_loss"] == pytest.approx(mean_critic, rel=1e-5)


def test_each_agents_return_is_logged_where_the_env_gives_its_own_reward():
    """CountingEnv gives agent i the reward (i + 1) * t: returns 15 and 30 over 5 steps, against SB3's
    ep_rew_mean of the env's reward (t: 15). A team reward alone adds no per-agent keys."""
    model = RecurrentMADDPG("MlpPolicy", CountingEnv(horizon=5), policy_kwargs=TINY_NET, seed=0, **TINY)
    writer = RecordingWriter()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    model.learn(10, log_interval=2)
    last = writer.records[-1]
    assert (last["rollout/ep_rew_mean_agent_0"], last["rollout/ep_rew_mean_agent_1"]) == (15, 30)
    assert last["rollout/ep_rew_mean"] == 15

    model = RecurrentMADDPG("MlpPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0, **TINY)
    model.set_logger(Logger(folder=None, output_formats=[writer := RecordingWriter()]))
    model.learn(40, log_interval=2)
    assert not [key for key in set().union(*writer.records) if key.startswith("rollout/ep_rew_mean_")]


def test_competing_agents_returns_are_logged_apart():
    """simple_adversary: the adversary's reward is the others' with the sign turned, so their mean (SB3's
    ep_rew_mean) says little; each agent's return is logged under its PettingZoo name."""
    env = simple_adversary_v3.parallel_env(max_cycles=10)
    model = RecurrentMADDPG("MlpPolicy", env, policy_kwargs=TINY_NET, seed=0, **TINY)
    model.set_logger(Logger(folder=None, output_formats=[writer := RecordingWriter()]))
    model.learn(20, log_interval=2)
    last = writer.records[-1]
    returns = {agent: last[f"rollout/ep_rew_mean_{agent}"] for agent in ("adversary_0", "agent_0", "agent_1")}
    assert returns["agent_0"] == returns["agent_1"] != returns["adversary_0"]
    assert last["rollout/ep_rew_mean"] == pytest.approx(np.mean(list(returns.values())), rel=1e-5)


def test_info_metric_is_the_episode_mean():
    """rollout/<key> is the mean over each episode's steps of info[key], averaged over recent episodes."""
    model = RecurrentMADDPG("MlpPolicy", BoxTeamEnv(horizon=4), policy_kwargs=TINY_NET, seed=0, **TINY)
    writer = RecordingWriter()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    model.learn(8, log_interval=2)  # two episodes, logged once
    logged = [r for r in writer.records if "rollout/step_reward" in r]
    assert len(logged) == 1
    episode_returns = [info["r"] for info in model.ep_info_buffer]
    assert logged[0]["rollout/step_reward"] == pytest.approx(np.mean(episode_returns) / 4, rel=1e-5)


def test_info_metrics_start_afresh_with_the_env():
    """A new ``learn()`` resets the env: the cut episode's partial sums and the old episodes' means must not
    leak into the new run's rollout/<key> (SB3 resets ep_rew_mean's buffer the same way)."""
    model = RecurrentMADDPG("MlpPolicy", BoxTeamEnv(horizon=4), policy_kwargs=TINY_NET, seed=0, **TINY)
    model.learn(6)  # one episode and half of the next
    writer = RecordingWriter()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    model.learn(8, log_interval=2)  # reset_num_timesteps=True: two fresh episodes
    logged = [r for r in writer.records if "rollout/step_reward" in r]
    episode_returns = [info["r"] for info in model.ep_info_buffer]
    assert len(logged) == 1 and len(episode_returns) == 2
    assert logged[0]["rollout/step_reward"] == pytest.approx(np.mean(episode_returns) / 4, rel=1e-5)


def test_progress_bar():
    pytest.importorskip("tqdm")
    pytest.importorskip("rich")
    model = RecurrentMADDPG("MlpPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0, **TINY)
    model.learn(40, progress_bar=True)
    assert model.num_timesteps == 40


def test_tensorboard_log(tmp_path):
    pytest.importorskip("tensorboard")
    model = RecurrentMADDPG(
        "LstmPolicy", arrival(2), tensorboard_log=str(tmp_path), policy_kwargs=TINY_NET, seed=0, **TINY
    )
    model.learn(100, tb_log_name="tiny", log_interval=1)
    events = glob.glob(str(tmp_path / "tiny_1" / "events.out.tfevents.*"))
    assert events and os.path.getsize(events[0]) > 0


@pytest.mark.parametrize("algorithm", [RecurrentMADDPG, MADDPG])
def test_tensorboard_runs_are_named_after_the_algorithm(tmp_path, algorithm):
    """As SB3's (``TD3_1``, ``DQN_1``): runs of different algorithms in one folder tell themselves apart."""
    pytest.importorskip("tensorboard")
    model = algorithm("MlpPolicy", arrival(2), tensorboard_log=str(tmp_path), policy_kwargs=TINY_NET, **TINY)
    model.learn(20).learn(20, reset_num_timesteps=True)
    assert sorted(path.name for path in tmp_path.iterdir()) == [f"{algorithm.__name__}_{i}" for i in (1, 2)]


def test_the_policies_import_from_the_package():
    from sb3_rmaddpg import LstmPolicy, MlpPolicy

    assert RecurrentMADDPG.policy_aliases == {"MlpPolicy": MlpPolicy, "LstmPolicy": LstmPolicy}


def test_eval_and_checkpoint_callbacks(tmp_path):
    model = RecurrentMADDPG("LstmPolicy", arrival(2), policy_kwargs=TINY_NET, seed=0, **TINY)
    eval_env = make_multiagent_vec_env(arrival(1, seed=7))
    eval_callback = EvalCallback(
        eval_env,
        eval_freq=25,
        n_eval_episodes=2,
        best_model_save_path=str(tmp_path / "best"),
        log_path=str(tmp_path / "eval"),
    )
    checkpoint = CheckpointCallback(25, str(tmp_path / "ckpt"), save_replay_buffer=True)
    model.learn(200, callback=[eval_callback, checkpoint])

    evaluations = np.load(tmp_path / "eval" / "evaluations.npz")
    assert evaluations["results"].shape == (4, 2)  # at 50, 100, 150, 200 steps (25 calls of 2 envs)
    assert np.all(evaluations["ep_lengths"] == 10)
    best = RecurrentMADDPG.load(tmp_path / "best" / "best_model.zip")
    assert best.policy.joint.n_agents == 2

    checkpoints = sorted(glob.glob(str(tmp_path / "ckpt" / "rl_model_*_steps.zip")))
    assert len(checkpoints) == 4
    obs = arrival(2, seed=1).reset()
    expected, _ = model.predict(obs, deterministic=True)
    last = RecurrentMADDPG.load(tmp_path / "ckpt" / "rl_model_200_steps.zip", env=arrival(2))
    np.testing.assert_array_equal(last.predict(obs, deterministic=True)[0], expected)
    last.load_replay_buffer(tmp_path / "ckpt" / "rl_model_replay_buffer_200_steps.pkl")
    # saved in on_step, before the step's transition is stored (as SB3's own rollout loop)
    assert last.replay_buffer.size() == model.replay_buffer.size() - 1
    learn_and_check(last, 40, reset_num_timesteps=False)
