"""The benchmark's jobs as Ray tasks: on a local Ray instance, or on a cluster.

Ray is an optional extra (``pip install 'psl-gym[ray]'``); every node of a cluster needs
psl-gym installed (the same version), since a task imports it to run a job.
"""

from __future__ import annotations

import os
import signal
import socket
from collections.abc import Callable, Sequence
from typing import Any
from urllib.parse import urlparse

from psl_gym.errors import InputError

CONNECT_TIMEOUT_S = 10.0  # a cluster address that does not answer within this is an error


def check_address(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse, within ``timeout_s``, a ``ray://host:port`` or ``host:port`` address that does not
    accept a connection (Ray itself may retry for minutes)."""
    if address == "auto":
        return
    parsed = urlparse(address if "://" in address else f"tcp://{address}")
    if not parsed.hostname or parsed.port is None:
        raise InputError(f"a Ray address is ray://host:port, host:port or auto, got {address!r}")
    try:
        with socket.create_connection((parsed.hostname, parsed.port), timeout=timeout_s):
            pass
    except OSError as exc:
        raise InputError(f"no Ray cluster answers at {address!r}: {exc}") from None


def run_on_ray(
    jobs: Sequence[Any],
    run_job: Callable[[Any], Any],
    finished: Callable[[int, Any], None],
    *,
    cost: Callable[[Any], int] = lambda job: 0,
    address: str | None = None,
) -> None:
    """Run every job as a Ray task and hand each result to ``finished(index, result)`` as it
    comes, the costliest (``cost(job)``) first. Ctrl-C cancels the tasks still running."""
    try:
        import ray
    except ImportError:
        raise InputError("--ray needs Ray: pip install 'psl-gym[ray]'") from None
    if address:
        check_address(address)
    # ray.init installs its own SIGTERM/SIGINT handlers (sys.exit) and leaves them behind
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM, signal.SIGINT)}
    started_here = not ray.is_initialized()
    try:
        if started_here:
            _start(ray, address)
        for sig, handler in handlers.items():  # Ctrl-C and SIGTERM stay ours while tasks run
            signal.signal(sig, handler)
        _run(ray, jobs, run_job, finished, cost)
    finally:
        if started_here and ray.is_initialized():
            ray.shutdown()
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def _start(ray: Any, address: str | None) -> None:
    options: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
    try:
        if address:
            ray.init(address=address, **options)
        else:
            ray.init(num_cpus=os.cpu_count() or 1, **options)
    except (ValueError, ConnectionError, RuntimeError) as exc:  # e.g. no ray[client]
        where = address or "a local instance"
        # Ray's own advice names its CLI's --address flag; say what psl-gym takes instead
        hint = ""
        if address == "auto":
            hint = " (none runs here: start one with `ray start --head`, or give --ray alone)"
        raise InputError(f"cannot start or reach Ray at {where}: {exc}{hint}") from None


def _run(
    ray: Any,
    jobs: Sequence[Any],
    run_job: Callable[[Any], Any],
    finished: Callable[[int, Any], None],
    cost: Callable[[Any], int],
) -> None:
    remote = ray.remote(num_cpus=1)(run_job)
    order = sorted(range(len(jobs)), key=lambda i: -cost(jobs[i]))
    pending = {remote.remote(jobs[index]): index for index in order}
    try:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                finished(pending.pop(ref), ray.get(ref))
    except BaseException:
        for ref in pending:
            ray.cancel(ref, force=True)
        raise
