"""The action codecs on their own: what reaches the env, what the critic sees, and what they refuse."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_rmaddpg.common.distributions import CategoricalCodec, TanhCodec, make_codec


def test_discrete_greedy_action_is_the_argmax_shifted_by_start() -> None:
    codec = make_codec(spaces.Discrete(4, start=2))
    logits = np.array([[0.1, 2.0, -1.0, 0.5], [3.0, 0.0, 0.0, 0.0]], dtype=np.float32)
    choice, encoding = codec.act(logits, deterministic=True)
    assert choice.tolist() == [[1], [0]]
    np.testing.assert_array_equal(encoding, [[0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    assert codec.to_env(choice).tolist() == [3, 2]  # Discrete: one scalar per row


def test_sampled_discrete_actions_follow_the_softmax_of_the_logits() -> None:
    """Gumbel-max sampling: the frequencies of the executed actions are softmax(logits)."""
    np.random.seed(0)
    logits = np.array([1.0, 0.0, -1.0, 0.5], dtype=np.float32)
    choice, _ = make_codec(spaces.Discrete(4)).act(np.tile(logits, (40_000, 1)), deterministic=False)
    frequencies = np.bincount(choice.ravel(), minlength=4) / choice.size
    expected = th.softmax(th.as_tensor(logits, dtype=th.float64), dim=0).numpy()
    np.testing.assert_allclose(frequencies, expected, atol=0.01)


@pytest.mark.parametrize("stored_actions", ["one_hot", "soft"])
def test_multidiscrete_parts_are_encoded_one_by_one(stored_actions: str) -> None:
    """Each sub-action has its own categorical; the encoding's argmax per part is the executed action, and
    a 2-D nvec comes back in the space's own shape."""
    space = spaces.MultiDiscrete([[3, 4]], start=[[1, 0]])
    codec = make_codec(space, stored_actions=stored_actions)
    assert codec.logits_dim == codec.critic_dim == 7
    np.random.seed(1)
    choice, encoding = codec.act(np.random.standard_normal((64, 7)).astype(np.float32), deterministic=False)
    assert choice.shape == (64, 2)
    first, second = np.split(encoding, [3], axis=-1)
    for part, chosen in ((first, choice[:, 0]), (second, choice[:, 1])):
        np.testing.assert_allclose(part.sum(axis=-1), np.ones(64), rtol=1e-6)
        np.testing.assert_array_equal(part.argmax(axis=-1), chosen)
        if stored_actions == "one_hot":
            assert set(np.unique(part).tolist()) <= {0.0, 1.0}
        else:
            assert ((part > 0) & (part < 1)).any()
    env_action = codec.to_env(choice)
    assert env_action.shape == (64, 1, 2)
    assert all(space.contains(a) for a in env_action)


def test_soft_sample_is_a_differentiable_distribution_per_part() -> None:
    codec = make_codec(spaces.MultiDiscrete([2, 3]), gumbel_temperature=0.5)
    logits = th.randn(8, 5, requires_grad=True)
    sample = codec.soft_sample(logits)
    assert th.allclose(sample[:, :2].sum(-1), th.ones(8)) and th.allclose(sample[:, 2:].sum(-1), th.ones(8))
    (sample * th.arange(5.0)).sum().backward()
    assert logits.grad is not None and logits.grad.abs().sum() > 0


def test_box_actions_map_minus_one_and_one_to_the_bounds() -> None:
    space = spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 10.0], np.float32))
    codec = make_codec(space, noise_std=0.0)
    action = codec.to_env(np.array([[-1.0, 1.0], [0.0, 0.0]]))
    assert action.dtype == np.float32
    assert action.tolist() == [[-2.0, 10.0], [0.0, 5.0]]
    greedy, encoding = codec.act(np.array([[100.0, -100.0]], dtype=np.float32), deterministic=True)
    np.testing.assert_array_equal(greedy, encoding)
    np.testing.assert_allclose(greedy, [[1.0, -1.0]])


def test_box_exploration_noise_stays_inside_the_bounds() -> None:
    codec = TanhCodec(spaces.Box(-1.0, 1.0, shape=(3,)), noise_std=5.0)
    np.random.seed(2)
    noisy, _ = codec.act(np.zeros((1000, 3), dtype=np.float32), deterministic=False)
    assert np.abs(noisy).max() <= 1.0 and noisy.std() > 0.5
    np.testing.assert_array_equal(codec.act(np.zeros((4, 3), np.float32), deterministic=True)[0], 0.0)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: make_codec(spaces.Box(-np.inf, np.inf, shape=(2,))), "finite bounds"),
        (lambda: make_codec(spaces.MultiBinary(3)), "must be Discrete, MultiDiscrete or Box"),
        (lambda: CategoricalCodec(spaces.Discrete(3), temperature=0.0), "gumbel_temperature must be > 0"),
        (lambda: CategoricalCodec(spaces.Discrete(3), stored_actions="hard"), "stored_actions must be"),
    ],
)
def test_codecs_refuse_what_they_cannot_encode(make, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make()
