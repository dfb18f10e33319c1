"""The GPU check's CPU-side parts (``python -m benchmarks.speed gpu``): without CUDA it stops at once saying
why, and its save / load-on-CPU comparison holds for a model trained on the CPU."""

import pytest
import torch as th

from benchmarks.speed import gpu, harness
from benchmarks.speed.workloads import train_and_reload


@pytest.mark.skipif(th.cuda.is_available(), reason="a CUDA device is there: the check would run")
def test_without_cuda_it_exits_with_the_reason(tmp_path):
    with pytest.raises(SystemExit, match=r"No CUDA device: .* the GPU check cannot run here"):
        harness.main("gpu", gpu, ["--output", str(tmp_path / "gpu.json")])
    assert not (tmp_path / "gpu.json").exists()


@pytest.mark.parametrize("rnn_type", gpu.RNN_TYPES)
def test_train_and_reload_on_the_cpu(tmp_path, rnn_type):
    settings = {"n_envs": 2, "total_timesteps": 400, "learning_starts": 200}
    settings.update(batch_size=4, gradient_steps=1, train_freq=50)
    result = train_and_reload(rnn_type, "cpu", settings, tmp_path)
    assert result["updates"] == 2 and result["steps"] == 400 and result["episodes"] >= 2
    assert result["same_greedy_actions_after_cpu_load"] and result["max_state_difference_after_cpu_load"] == 0
    assert result["greedy_actions_compared"] > 0
