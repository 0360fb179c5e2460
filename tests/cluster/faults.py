"""Faults injected into Ray tasks, for the retry tests: wrappers of the task functions that
`sweep_on_ray(task=...)` and `train_on_ray(task=...)` run, each of which SIGKILLs its own worker
process once per marker file (the first task to create the file writes its pid there).

The module is pickled by value, so the workers need not import the tests.
"""

import os
import signal
import sys
import threading
import time
from pathlib import Path

import ray.cloudpickle

ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


def claim(marker: Path) -> bool:
    """Whether this process is the first to create `marker` (it then holds this pid)."""
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    return True


def kill_self() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def cell_killed_mid_way(marker: Path, steps: int = 3):
    """A `run_cell` whose first task (per marker) kills its worker at the cell's `steps`-th env
    step, in the middle of the cell."""

    def task(spec, cell, config, threads):
        from aerialpush.cluster.sweep import run_cell
        from aerialpush.task.env import PushEnv

        if claim(marker):
            step, count = PushEnv.step, [0]

            def counted(env, action):
                count[0] += 1
                if count[0] == steps:
                    kill_self()
                return step(env, action)

            PushEnv.step = counted  # this worker dies in this task: nothing else sees it
        return run_cell(spec, cell, config, threads)

    return task


def seed_killed_after_first_checkpoint(marker: Path):
    """A `train_seed` whose first task (per marker) kills its worker as soon as the run's first
    checkpoint exists (at the latest when its training returns, if that came first)."""

    def task(config_dict, logdir, resume, threads, token):
        from aerialpush.cluster.train import train_seed
        from aerialpush.runs.checkpoint import LATEST

        checkpoint = Path(logdir) / LATEST
        armed = not checkpoint.exists() and claim(marker)
        if armed:

            def watch():
                while not checkpoint.exists():
                    time.sleep(0.05)
                kill_self()

            threading.Thread(target=watch, daemon=True).start()
        result = train_seed(config_dict, logdir, resume, threads, token)
        if armed:  # the run ended before the watcher saw its first checkpoint (the final one)
            kill_self()
        return result

    return task
