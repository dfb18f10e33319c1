"""Seeds reproduce exactly on CPU: same seed, same parameters and replay; another seed, other ones."""

import numpy as np
import pytest
import torch as th
from conftest import TINY, TINY_NET, VARIANTS, BoxTeamEnv, arrival, assert_same_params, params_of
from mpe2 import simple_speaker_listener_v4

from sb3_rmaddpg import RecurrentMADDPG
from sb3_rmaddpg.envs import ENV_ID

ENVS = {
    "arrival-vecenv": lambda seed: {"env": arrival(2, seed=seed)},
    "arrival-id": lambda seed: {"env": ENV_ID, "n_envs": 2, "env_kwargs": {"max_steps": 10}},
    "speaker-listener": lambda seed: {
        "env": simple_speaker_listener_v4.parallel_env,
        "n_envs": 2,
        "env_kwargs": {"max_cycles": 10},
    },
    "box": lambda seed: {"env": BoxTeamEnv, "n_envs": 2},
}


def train(env_name: str, variant: str, seed: int) -> RecurrentMADDPG:
    policy, net_kwargs, kwargs = VARIANTS[variant]
    model = RecurrentMADDPG(
        policy,
        **ENVS[env_name](seed),
        policy_kwargs={**TINY_NET, **net_kwargs},
        seed=seed,
        **TINY,
        **kwargs,
    )
    model.learn(120)
    return model


@pytest.mark.parametrize(
    ("env_name", "variant"),
    [
        ("arrival-vecenv", "lstm"),
        ("arrival-vecenv", "stored"),
        ("arrival-id", "mlp"),
        ("speaker-listener", "burn_in"),
        ("box", "actor_only"),
    ],
)
def test_same_seed_same_result(env_name, variant):
    first, second = train(env_name, variant, 3), train(env_name, variant, 3)
    assert_same_params(params_of(first), params_of(second))
    for name in ("observations", "actions", "rewards", "actor_states", "critic_states"):
        np.testing.assert_array_equal(getattr(first.replay_buffer, name), getattr(second.replay_buffer, name))
    other = params_of(train(env_name, variant, 4))
    assert any(not th.equal(value, other[key]) for key, value in params_of(first).items())
