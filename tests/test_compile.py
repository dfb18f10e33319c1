"""``compile_update=True``: the update traced by torch.compile gives the eager update's losses and weights."""

import functools

import numpy as np
import pytest
import torch as th
from conftest import make_model, params_of


def three_updates(variant: str, compile_update: bool) -> tuple[list[list[float]], dict[str, th.Tensor]]:
    """The logged losses of three updates on the same seeded batches, and the weights after them."""
    model = make_model(variant, compile_update=compile_update, learning_starts=10**9)
    model.learn(40)  # fills the buffer; no update yet
    np.random.seed(0)
    losses = []
    for _ in range(3):
        model.train(1, 4)
        losses.append([model.logger.name_to_value[f"train/{name}_loss"] for name in ("critic", "actor")])
    return losses, params_of(model)


@pytest.mark.parametrize("variant", ["lstm", "gru"])
def test_compiled_update_matches_eager(monkeypatch, variant):
    """Dynamo and AOTAutograd trace the update (graph breaks at the native kernels, the finiteness checks
    and the backward calls) to the eager numbers. The backend is ``aot_eager``: inductor's C++ code
    generation takes minutes on a shared CPU, so ``benchmarks/speed/rnn.py`` measures that one."""
    th._dynamo.reset()
    th._dynamo.utils.counters.clear()
    monkeypatch.setattr(th, "compile", functools.partial(th.compile, backend="aot_eager"))
    eager_losses, eager_params = three_updates(variant, compile_update=False)
    assert not th._dynamo.utils.counters["stats"]["unique_graphs"]
    compiled_losses, compiled_params = three_updates(variant, compile_update=True)
    assert th._dynamo.utils.counters["stats"]["unique_graphs"] > 0  # compiled, not the eager function
    np.testing.assert_allclose(compiled_losses, eager_losses, rtol=1e-4, atol=1e-6)
    assert eager_params.keys() == compiled_params.keys()
    for name, value in eager_params.items():  # Adam's first steps are about lr = 0.01 whatever the gradient's
        # size, so float32 rounding in a reordered sum moves a weight by some 1e-5 (the losses agree to 1e-6)
        th.testing.assert_close(compiled_params[name], value, rtol=0.0, atol=1e-4, msg=name)
    assert any(
        not th.equal(value, params_of(make_model(variant))[name]) for name, value in eager_params.items()
    )
