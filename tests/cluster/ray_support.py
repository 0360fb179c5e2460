"""Helpers for the Ray tests: a small loopback-only Ray instance, a free port, and an untrained
checkpoint to sweep (its numbers only need to be reproducible, not good)."""

from __future__ import annotations

import os
import socket
from pathlib import Path

OBJECT_STORE_BYTES = 200 * 1024**2  # the tests' object store, well under 500 MB
# Ray starts its workers at nice 15: beside anything else busy on this machine (training runs, the
# rest of the test run) they would starve, so the tests' Ray processes run at the usual priority
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0", "RAY_worker_niceness": "0"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def init_local_ray(num_cpus: int = 2):
    """ray.init of a private 2-CPU instance on 127.0.0.1, no dashboard; returns the module."""
    import ray

    os.environ.update(RAY_ENV)
    ray.init(
        num_cpus=num_cpus,
        include_dashboard=False,
        object_store_memory=OBJECT_STORE_BYTES,
        _node_ip_address="127.0.0.1",
        logging_level="ERROR",
        log_to_driver=False,
    )
    return ray


def untrained_checkpoint(path: Path) -> Path:
    """A checkpoint of the debug preset's freshly initialised DreamerV3 agent (seed 0)."""
    import torch

    from aerialpush.agent.dreamer import Dreamer
    from aerialpush.config_io import to_dict
    from aerialpush.runs.checkpoint import save_checkpoint, space_to_json
    from aerialpush.runs.train_config import preset

    config = preset("debug")
    obs_space = {
        "state": ((16,), torch.float32),
        "reward": ((), torch.float32),
        "is_first": ((), torch.bool),
        "is_last": ((), torch.bool),
        "is_terminal": ((), torch.bool),
    }
    torch.manual_seed(0)
    agent = Dreamer(obs_space, 4, 1, config.resolved().agent, "cpu")
    save_checkpoint(
        path,
        config=to_dict(config),
        agent=agent.state_dict(),
        counters={"env_steps": 0, "updates": 0, "seconds": 0.0},
        obs_space=space_to_json(obs_space),
        action_dim=4,
    )
    return path
