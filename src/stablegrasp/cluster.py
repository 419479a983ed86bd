"""Ray, the engine behind every parallel command (``train --workers``, ``evaluate --workers``, ``benchmark``).

With no address, Ray starts inside the command on this machine and stops with it: nothing to start
by hand. ``--ray-address HOST:PORT`` joins a running cluster instead (``ray start --head`` on one
machine, ``ray start --address HOST:PORT`` on the others, the same stablegrasp version installed on
each; see the README's "Training at scale"). Every task and actor asks for one CPU, so Ray never
runs more of them at once than the cluster has cores.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager

from stablegrasp.errors import UserError

CONNECT_TIMEOUT_S = 3.0
MAX_WORKERS = 1024  # more than any cluster this runs on: a larger number is a typing mistake


def check_workers(workers: int | None, address: str | None) -> None:
    """Refuse (UserError) a ``--workers`` outside 0..MAX_WORKERS, ``--ray-address`` with ``--workers 0``
    (0 runs in this process, None lets the command choose) or an address where no Ray head answers.
    Call it before any work."""
    if workers is not None and not 0 <= workers <= MAX_WORKERS:
        raise UserError(f"--workers must be between 0 and {MAX_WORKERS}, not {workers}")
    if address is not None:
        if workers == 0:
            raise UserError("--ray-address needs --workers >= 1 (--workers 0 runs in this process)")
        check_address(address)


def check_address(address: str) -> None:
    """Refuse (UserError) an address that is malformed or where nothing listens, before Ray tries
    (Ray itself retries for a minute and then raises a long traceback)."""
    if address == "auto":
        return
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536 or len(address) > 255:
        raise UserError(f"--ray-address must be HOST:PORT (e.g. 10.0.0.5:6379) or auto, not {address[:80]!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        raise UserError(f"--ray-address {address}: no Ray head answers there ({exc.strerror or exc})") from None


def start(address: str | None = None, *, num_cpus: int | None = None) -> None:
    """Connect to the cluster at ``address``, or start a local Ray with ``num_cpus`` CPUs (default: all)."""
    import ray

    if ray.is_initialized():
        return
    # Ray's own per-worker log lines and its dashboard are noise for a command-line tool.
    os.environ.setdefault("RAY_DEDUP_LOGS", "1")
    if address is not None:
        check_address(address)
        ray.init(address=address, include_dashboard=False, log_to_driver=True, configure_logging=False)
    else:
        # "local", not None: without an address ray.init joins RAY_ADDRESS or the newest `ray start`
        # cluster on this machine, and a command without --ray-address promises a Ray of its own.
        ray.init(address="local", num_cpus=num_cpus, include_dashboard=False, log_to_driver=True,
                 configure_logging=False)


@contextmanager
def ray_session(address: str | None, num_cpus: int | None) -> Iterator[int]:
    """Ray for the duration of a command: join ``address`` or start a local Ray with ``num_cpus`` CPUs
    (None: all); yields the CPUs the cluster has. Stops Ray at the end only if it started it here,
    so a caller that already runs Ray (a test session, a notebook) keeps it."""
    import ray

    started_here = not ray.is_initialized()
    start(address, num_cpus=num_cpus)
    try:
        yield int(ray.cluster_resources().get("CPU", 1))
    finally:
        if started_here:
            stop()


def stop() -> None:
    import ray

    if ray.is_initialized():
        ray.shutdown()
