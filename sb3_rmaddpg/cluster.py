"""Ray, for the sweeps that outgrow one machine: ``rmaddpg-zoo-tune --ray``,
``python -m benchmarks.paper --ray`` and the studies' ``run --ray``.

Ray is the optional extra ``cluster`` (``pip install "sb3_rmaddpg[cluster]"``). Nothing imports it but
these functions, and they only when ``--ray`` is given, so every other command works without it.
"""

import argparse
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

#: Where an embedded Ray listens: a loopback address, so that nothing off this machine can reach it. Not
#: 127.0.0.1, which Ray replaces with the machine's network address (``resolve_ip_for_localhost``).
EMBEDDED_NODE_IP = "127.0.0.2"
#: How to get Ray, for the error of a command run with ``--ray`` without it.
INSTALL_HINT = 'pip install "sb3_rmaddpg[cluster]" (in a checkout: pip install -e ".[cluster]")'


def address(text: str) -> str:
    """An argparse type for ``--ray ADDRESS``: a head's ``HOST:PORT`` (as ``ray start --head`` prints it),
    ``ray://HOST:PORT`` (Ray Client) or ``auto`` (the cluster started on this machine); ``""`` starts Ray
    in the process."""
    if text in ("", "auto") or re.fullmatch(r"(ray://)?[\w.\-\[\]:]+:\d{1,5}", text):
        return text
    raise argparse.ArgumentTypeError(
        f"{text!r} is not a Ray address; expected HOST:PORT of the cluster's head, ray://HOST:PORT or "
        "'auto' (or no value: Ray started in this process)"
    )


def import_ray() -> ModuleType:
    """:raises SystemExit: naming the ``cluster`` extra when Ray is not installed"""
    try:
        import ray
    except ImportError as error:
        raise SystemExit(f"--ray needs Ray, the optional extra 'cluster': {INSTALL_HINT} ({error})") from None
    return ray


@contextmanager
def connect(address: str | None, num_cpus: int | None = None) -> Iterator[ModuleType]:
    """Join the Ray cluster at ``address`` (``HOST:PORT`` of its head, or ``auto``), or, without one,
    start Ray inside this process with ``num_cpus`` CPUs (default: all); shut it down at the end.

    The embedded Ray starts neither the dashboard nor usage reporting (a sweep on one machine needs
    neither, and both cost CPU on a small shared machine) and listens on loopback only.

    :return: the ``ray`` module, connected
    :raises SystemExit: naming ``--ray`` and the address when no cluster answers there
    """
    ray = import_ray()
    try:
        if address:
            ray.init(address=address)
        else:
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
            # "local": a Ray of its own, never one that ray start left running on this machine
            ray.init(
                address="local",
                num_cpus=num_cpus,
                include_dashboard=False,
                _node_ip_address=EMBEDDED_NODE_IP,
            )
    except (ConnectionError, ValueError) as error:
        raise SystemExit(f"--ray {address or ''}: cannot start or join Ray: {error}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def cluster_slots(ray: ModuleType, gpus_per_task: float = 0.0) -> int:
    """How many tasks of one CPU (and ``gpus_per_task`` GPUs) the connected cluster runs at once."""
    resources = ray.cluster_resources()
    slots = int(resources.get("CPU", 1))
    if gpus_per_task > 0:
        slots = min(slots, int(resources.get("GPU", 0) / gpus_per_task))
    return max(slots, 1)
