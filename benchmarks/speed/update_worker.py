"""One R-MADDPG update (``train(1, batch)``: sampling, targets, both losses, backward, clipping, Adam, the
soft target update) on the arrival task, timed inside one process.

:func:`worker` runs in a subprocess whose sb3_rmaddpg may be another commit's
(:func:`benchmarks.speed.harness.call_in_tree` loads this file by path there), so it imports nothing but
sb3_rmaddpg's public names and uses the package's defaults (the paper's networks and hyperparameters, the
arrival env's defaults) as that commit has them. The other functions run in this tree only.
"""

import statistics
import time
from typing import Any


def filled_model(
    batch: int,
    policy_kwargs: dict[str, Any] | None = None,
    model_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
) -> Any:
    """An R-MADDPG at the package's defaults (then ``model_kwargs``) whose buffer holds ``batch`` seeded
    arrival episodes (16 envs) and which has not been updated yet."""
    from sb3_rmaddpg import RecurrentMADDPG, make_arrival_vec_env

    env = make_arrival_vec_env(16, seed=0)
    episode = env.core.max_steps
    model = RecurrentMADDPG(
        "LstmPolicy",
        env,
        batch_size=batch,
        learning_starts=10**9,  # only collect
        buffer_size=batch * episode,
        seed=0,
        device=device,
        policy_kwargs=policy_kwargs,
        **(model_kwargs or {}),
    )
    model.learn(batch * episode)
    return model


def worker(
    batch_sizes: list[int],
    updates: int,
    threads: int,
    policy_kwargs: dict[str, Any] | None = None,
    model_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
) -> dict[str, float]:
    """Milliseconds per update (median of ``updates``) per batch size: ``"<batch>"`` the process's CPU time
    (steady under load with one thread), ``"<batch>_wall"`` wall time (the measure on a GPU: every update
    ends by copying its losses to the host), ``"<batch>_first_s"`` the first update's wall seconds (a compiled
    update's compile time)."""
    import numpy as np
    import torch as th

    th.set_num_threads(threads)
    result = {}
    for batch in batch_sizes:
        model = filled_model(batch, policy_kwargs, model_kwargs, device)
        np.random.seed(0)
        start = time.perf_counter()
        model.train(1, batch)  # warm-up
        result[f"{batch}_first_s"] = time.perf_counter() - start
        cpu, wall = [], []
        for _ in range(updates):
            start_cpu, start_wall = time.process_time(), time.perf_counter()
            model.train(1, batch)
            cpu.append(time.process_time() - start_cpu)
            wall.append(time.perf_counter() - start_wall)
        result[str(batch)] = 1000 * statistics.median(cpu)
        result[f"{batch}_wall"] = 1000 * statistics.median(wall)
    return result


def alternating(batch: int, timed: int, configs: dict[str, tuple[dict[str, Any], dict[str, Any]]]) -> dict:
    """The models of ``configs`` (name -> policy_kwargs, model_kwargs), warm, updated in turns ``timed`` times
    on one thread in this process: CPU ms per update, and the median per-turn speed-up of each over the first.
    The ratios least hit by load drifts, which move those of separate processes by tens of percent."""
    import numpy as np
    import torch as th

    from benchmarks.speed.harness import median_of, ratio, rounds
    from benchmarks.speed.harness import timed as time_call

    th.set_num_threads(1)
    models = {name: filled_model(batch, *kwargs) for name, kwargs in configs.items()}
    np.random.seed(0)
    for model in models.values():
        model.train(1, batch)  # warm-up (and a compiled update's compilation)

    def update(model: Any) -> Any:
        return lambda: {"cpu_ms": 1000 * time_call(lambda: model.train(1, batch))["cpu_s"]}

    runs = rounds({name: update(model) for name, model in models.items()}, timed)
    first, *others = models
    return {
        "cpu_ms": {name: median_of(records, "cpu_ms") for name, records in runs.items()},
        **{f"{other}_vs_{first}": ratio(runs, first, other, "cpu_ms") for other in others},
    }


def compile_difference(batch: int, updates: int, rnn_type: str) -> dict[str, Any]:
    """Compiled against eager from the same filled model on the same batches: the losses of ``updates``
    updates and how far the weights' changes differ."""
    import numpy as np
    import torch as th

    th.set_num_threads(1)
    models = {c: filled_model(batch, {"rnn_type": rnn_type}, {"compile_update": c}) for c in (False, True)}
    start = {k: v.clone() for k, v in models[False].policy.state_dict().items()}
    losses: dict[bool, list[list[float]]] = {}
    for compiled, model in models.items():
        np.random.seed(0)
        losses[compiled] = []
        for _ in range(updates):
            model.train(1, batch)
            logged = model.logger.name_to_value
            losses[compiled].append([logged["train/critic_loss"], logged["train/actor_loss"]])
    moved = {
        c: th.cat([(m.policy.state_dict()[k] - v).flatten() for k, v in start.items()])
        for c, m in models.items()
    }
    difference = (moved[True] - moved[False]).abs()
    eager, compiled_losses = np.array(losses[False]), np.array(losses[True])
    return {
        "losses_eager": losses[False],
        "losses_compiled": losses[True],
        "max_loss_relative_difference": float(np.max(np.abs(compiled_losses - eager) / np.abs(eager))),
        # Adam's first steps are about lr whatever a gradient's size, so a near-zero gradient component whose
        # sign float32 rounding decides moves a weight by up to 2 lr per update: the norm says more
        "max_weight_difference": float(difference.max()),
        "weight_change_relative_difference": float((moved[True] - moved[False]).norm() / moved[False].norm()),
        "weights_differing_over_1e-3": float((difference > 1e-3).float().mean()),
    }


def profile_update(batch: int, rnn_type: str, top: int = 12) -> dict[str, Any]:
    """One eager update under ``torch.profiler``: its milliseconds, the native kernels' share (their forward
    calls' total time; their backward is the autograd of the kernel's ops) and the ``top`` operators by self
    CPU time."""
    import numpy as np
    import torch as th
    from torch.profiler import ProfilerActivity, profile

    th.set_num_threads(1)
    model = filled_model(batch, {"rnn_type": rnn_type})
    np.random.seed(0)
    model.train(1, batch)  # warm-up
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        model.train(1, batch)
    events = prof.key_averages()
    total = sum(e.self_cpu_time_total for e in events)
    kernel = sum(e.cpu_time_total for e in events if e.key in ("aten::lstm", "aten::gru"))
    rows = sorted(events, key=lambda e: e.self_cpu_time_total, reverse=True)[:top]
    return {
        "profiled_ms": total / 1000,
        "native_kernel_forward_share": kernel / total,
        "top_self_cpu": [
            {
                "op": e.key,
                "self_ms": e.self_cpu_time_total / 1000,
                "calls": e.count,
                "share": e.self_cpu_time_total / total,
            }
            for e in rows
        ],
    }
