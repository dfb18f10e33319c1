"""save/load: same actions, same continued training (weights, optimisers, buffer, RNG), clear errors."""

import io
import json
import os
import zipfile

import numpy as np
import pytest
import stable_baselines3.common.base_class as sb3_base
import torch as th
from conftest import TINY, TINY_NET, arrival, assert_same_params, make_model, params_of
from mpe2 import simple_speaker_listener_v4

from sb3_rmaddpg import RecurrentMADDPG, make_multiagent_vec_env
from sb3_rmaddpg.common.buffers import STEP_ARRAYS
from sb3_rmaddpg.common.replay import ReplayConfig
from sb3_rmaddpg.rmaddpg.policies import LstmPolicy, MlpPolicy


def rollout_actions(model: RecurrentMADDPG, venv, steps: int = 12) -> list:
    """Deterministic actions (and actor states) along a trajectory of ``venv``, state carried."""
    obs, state, starts, out = venv.reset(), None, np.ones(venv.num_envs, dtype=bool), []
    for _ in range(steps):
        actions, state = model.predict(obs, state=state, episode_start=starts, deterministic=True)
        out.append((actions, state))
        obs, _, starts, _ = venv.step(actions)
    return out


def assert_same_rollouts(a: list, b: list) -> None:
    for (actions_a, state_a), (actions_b, state_b) in zip(a, b):
        np.testing.assert_array_equal(actions_a, actions_b)
        for sa, sb in zip(state_a, state_b):
            np.testing.assert_array_equal(sa, sb)


def assert_same_optimizers(a: th.optim.Optimizer, b: th.optim.Optimizer) -> None:
    state_a, state_b = a.state_dict()["state"], b.state_dict()["state"]
    assert state_a.keys() == state_b.keys() and state_a
    for key in state_a:
        for name in state_a[key]:
            assert th.equal(state_a[key][name], state_b[key][name]), (key, name)


@pytest.mark.parametrize(
    "variant", ["mlp", "lstm", "critic_only", "actor_only", "shared", "stored", "gru", "gru_stored"]
)
def test_load_gives_identical_deterministic_actions(tmp_path, variant):
    model = make_model(variant)
    model.learn(60)
    model.save(tmp_path / "model")  # SB3 adds .zip
    loaded = RecurrentMADDPG.load(tmp_path / "model")
    assert loaded.env is None
    assert_same_params(params_of(model), params_of(loaded))
    assert_same_optimizers(model.policy.actor_optimizer, loaded.policy.actor_optimizer)
    assert_same_optimizers(model.policy.critic_optimizer, loaded.policy.critic_optimizer)
    assert (loaded.sequence_length, loaded.hidden_state, loaded.burn_in) == (
        model.sequence_length,
        model.hidden_state,
        model.burn_in,
    )
    expected = rollout_actions(model, arrival(2, seed=3))
    assert_same_rollouts(expected, rollout_actions(loaded, arrival(2, seed=3)))


def test_zip_with_the_replay_settings_as_attributes_loads_them(tmp_path):
    """A zip written when the three replay settings were attributes of their own (not one ReplayConfig)
    loads with them, into the model and its buffer; ``load``'s keywords still override one of them."""
    model = make_model("burn_in", hidden_state="zero")
    model.save(tmp_path / "model.zip")
    with zipfile.ZipFile(tmp_path / "model.zip") as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(members["data"])
    del data["replay_config"]
    data.update(sequence_length=4, hidden_state="zero", burn_in=2)
    members["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(tmp_path / "old.zip", "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    expected = ReplayConfig(sequence_length=4, hidden_state="zero", burn_in=2)
    for path in ("model.zip", "old.zip"):
        loaded = RecurrentMADDPG.load(tmp_path / path)
        assert loaded.replay_config == loaded.replay_buffer.replay == expected
        assert (loaded.sequence_length, loaded.hidden_state, loaded.burn_in) == (4, "zero", 2)
        assert "burn_in" not in vars(loaded)
    overridden = RecurrentMADDPG.load(tmp_path / "old.zip", burn_in=1)
    assert overridden.replay_buffer.replay == ReplayConfig(sequence_length=4, hidden_state="zero", burn_in=1)


def test_load_heterogeneous_dict_env(tmp_path):
    def make_env():
        return simple_speaker_listener_v4.parallel_env(max_cycles=10)

    model = make_model(env=make_multiagent_vec_env(make_env, n_envs=2, seed=0))
    model.learn(40)
    buffer = io.BytesIO()
    model.save(buffer)
    buffer.seek(0)
    loaded = RecurrentMADDPG.load(buffer, env=make_multiagent_vec_env(make_env, n_envs=2))
    assert loaded.policy.groups == [[0], [1]]
    venvs = [make_multiagent_vec_env(make_env, n_envs=2, seed=4) for _ in range(2)]
    assert_same_rollouts(rollout_actions(model, venvs[0]), rollout_actions(loaded, venvs[1]))


def test_continued_training_is_identical_after_load(tmp_path):
    """Resuming from a checkpoint (model + replay buffer, same seeds, same fresh env) trains exactly as
    the original model trains on from the same point; without the buffer it would not."""
    model = make_model("stored")
    model.learn(96)  # whole rollouts: 12 of train_freq=4 steps in 2 envs
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")

    def resume(candidate: RecurrentMADDPG) -> RecurrentMADDPG:
        candidate.set_random_seed(1)  # global RNGs and the env's next reset
        candidate.learn(96, reset_num_timesteps=False)
        return candidate

    loaded = RecurrentMADDPG.load(tmp_path / "model.zip", env=arrival(2))
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    no_buffer = RecurrentMADDPG.load(tmp_path / "model.zip", env=arrival(2))
    model.set_env(arrival(2))  # the same fresh env as the loaded ones (this discards the last obs)
    for candidate in (model, loaded, no_buffer):
        resume(candidate)
    assert model.num_timesteps == loaded.num_timesteps == 192
    assert model._n_updates == loaded._n_updates
    assert_same_params(params_of(model), params_of(loaded))
    assert_same_optimizers(model.policy.actor_optimizer, loaded.policy.actor_optimizer)
    for name in ("observations", "actions", "rewards", "actor_states", "critic_states", "episode_start"):
        np.testing.assert_array_equal(getattr(model.replay_buffer, name), getattr(loaded.replay_buffer, name))
    after = params_of(no_buffer)
    assert any(not th.equal(after[k], v) for k, v in params_of(model).items())


@pytest.mark.parametrize("variant", ["stored", "gru_stored"])
def test_replay_buffer_roundtrip(tmp_path, variant):
    model = make_model(variant)
    model.learn(40)
    model.save_replay_buffer(tmp_path / "buffer")
    other = make_model(variant, seed=1)
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    saved, loaded = model.replay_buffer, other.replay_buffer
    for name in ("pos", "full", "max_episode_length"):
        assert getattr(loaded, name) == getattr(saved, name), name
    for name in STEP_ARRAYS:
        np.testing.assert_array_equal(getattr(saved, name), getattr(loaded, name))
    assert np.count_nonzero(saved.actor_states) and np.count_nonzero(saved.critic_states)


def test_lstm_buffer_is_refused_by_a_gru_model(tmp_path):
    """A GRU model stores (h,) states where an LSTM's buffer holds (h, c): loading says so, not 'damaged'."""
    model = make_model("stored")
    model.learn(12)
    model.save_replay_buffer(tmp_path / "buffer")
    with pytest.raises(ValueError, match=r"state_parts is 2 in the file but 1 .*same rnn_type"):
        make_model("gru_stored").load_replay_buffer(tmp_path / "buffer.pkl")


@pytest.mark.parametrize(
    ("policy_class", "rnn_type"), [(LstmPolicy, "lstm"), (LstmPolicy, "gru"), (MlpPolicy, "lstm")]
)
def test_policy_save_and_load(tmp_path, policy_class, rnn_type):
    net_kwargs = {**TINY_NET, "optimizer_kwargs": {"eps": 1e-5}, "lstm_hidden_size": 8, "rnn_type": rnn_type}
    model = RecurrentMADDPG(policy_class, arrival(2), policy_kwargs=net_kwargs, seed=0, **TINY)
    model.learn(40)
    model.policy.save(tmp_path / "policy.zip")
    policy = policy_class.load(tmp_path / "policy.zip")
    assert type(policy) is policy_class
    assert policy.actor_optimizer.defaults["eps"] == 1e-5 and policy.lstm_hidden_size == 8
    assert policy.rnn_type == rnn_type
    assert_same_params(params_of(model), dict(policy.state_dict()))
    obs = th.as_tensor(model.policy.joint.flatten_obs(arrival(3, seed=2).reset()))
    state = model.policy.initial_state(3).actor
    expected = model.policy.act(obs, state, deterministic=True)
    got = policy.act(obs, state, deterministic=True)
    for a, b in zip(expected[0], got[0]):
        np.testing.assert_array_equal(a, b)


def test_load_with_a_different_env_is_refused(tmp_path):
    model = make_model()
    model.save(tmp_path / "model.zip")
    with pytest.raises(ValueError, match="Observation spaces do not match"):
        RecurrentMADDPG.load(tmp_path / "model.zip", env=arrival(2, n_agents=3))


def test_load_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"No saved RecurrentMADDPG at .*missing"):
        RecurrentMADDPG.load(tmp_path / "missing")


def test_load_random_bytes(tmp_path):
    path = tmp_path / "junk.zip"
    path.write_bytes(np.random.default_rng(0).bytes(2048))
    with pytest.raises(ValueError, match=r"Cannot load a RecurrentMADDPG from .*junk.zip"):
        RecurrentMADDPG.load(path)


@pytest.mark.parametrize("fraction", [0.1, 0.5, 0.9, 0.99])
def test_load_truncated_zip(tmp_path, fraction):
    make_model().save(tmp_path / "model.zip")
    data = (tmp_path / "model.zip").read_bytes()
    path = tmp_path / "truncated.zip"
    path.write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(ValueError, match=r"Cannot load a RecurrentMADDPG from .*truncated.zip"):
        RecurrentMADDPG.load(path)


def test_failed_save_keeps_the_previous_file(tmp_path, monkeypatch):
    model = make_model()
    path = tmp_path / "model.zip"
    model.save(path)
    before = path.read_bytes()

    def broken_save(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(sb3_base, "save_to_zip_file", broken_save)
    model.learn(20)
    with pytest.raises(OSError, match="disk full"):
        model.save(path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["model.zip"]  # no temporary file left behind
