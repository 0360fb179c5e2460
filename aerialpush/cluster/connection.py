"""Connecting to Ray for `--ray`: the optional dependency, what an address means, and threads
inside a task.

`--ray` takes one of
- `auto`: connect to the Ray cluster already running (`ray.init(address="auto")`: the address in
  the RAY_ADDRESS environment variable, else the cluster last started on this machine with
  `ray start --head`, e.g. the head node of a cluster made with `ray up`). No running cluster is an
  error (exit 2); nothing is started.
- `local`: start a private Ray instance on this machine for this command (all its cores), shut
  down at the end.
- `HOST:PORT` (a head node's GCS address, as printed by `ray start --head`) or `ray://HOST:PORT`
  (Ray Client). A HOST:PORT that does not answer within a few seconds is an error (exit 2).
"""

from __future__ import annotations

import contextlib
import os
import socket
from collections.abc import Iterator

INSTALL_HINT = "--ray needs the ray package: pip install aerialpush[ray]"
CONNECT_TIMEOUT = 5.0  # s, for a HOST:PORT address to accept a connection


class RayUnavailable(ValueError):
    """Ray is not installed, or the cluster cannot be reached (a one-line message)."""


def require_ray():
    """The `ray` module; RayUnavailable naming the extra when it is not installed."""
    try:
        import ray
    except ImportError:
        raise RayUnavailable(INSTALL_HINT) from None
    return ray


def check_address(address: str) -> str:
    """Validate an address for `--ray` (see the module docstring) before anything connects;
    returns it. RayUnavailable naming the problem."""
    address = address.strip()
    if address in ("auto", "local") or address.startswith("ray://"):
        return address
    host, sep, port = address.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise RayUnavailable(
            f"--ray {address!r}: expected auto, local, HOST:PORT or ray://HOST:PORT"
        )
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT):
            pass
    except OSError as e:
        raise RayUnavailable(
            f"--ray {address}: no Ray head node answers there ({e.strerror or e})"
        ) from None
    return address


@contextlib.contextmanager
def connected(address: str, num_cpus: int | None = None) -> Iterator[object]:
    """Connect to (or, for `local`, start) Ray for the duration of the block; yields the `ray`
    module. The driver disconnects at the end (a cluster it did not start keeps running)."""
    ray = require_ray()
    address = check_address(address)
    if ray.is_initialized():  # a caller (a test, a notebook) connected already
        yield ray
        return
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    kwargs = dict(logging_level="ERROR", log_to_driver=False)
    try:
        if address == "local":
            # a private instance runs this command's work: at the usual priority, not Ray's
            # default nice 15 for workers (behind any other busy process they would starve)
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(num_cpus=num_cpus, include_dashboard=False, **kwargs)
        else:
            ray.init(address=address, **kwargs)
    except ConnectionError as e:
        hint = " (start one with `ray start --head`, or pass its HOST:PORT)"
        first = str(e).strip().splitlines()[0] if str(e).strip() else "no cluster"
        raise RayUnavailable(
            f"--ray {address}: {first}{hint if address == 'auto' else ''}"
        ) from None
    try:
        yield ray
    finally:
        ray.shutdown()


def limit_threads(threads: int) -> None:
    """Inside a Ray task: torch's intra-op threads to the task's CPUs (Taichi's come from the
    SimConfig the task builds its env with), so a task never uses more cores than it declared."""
    import torch

    threads = max(1, int(threads))
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
