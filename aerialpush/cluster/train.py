"""Training seeds as Ray tasks: one task per seed with declared CPUs (and GPUs), torch and Taichi
threads set inside the task to match, retried from its last checkpoint when its worker dies.

Checkpoints stay where a run writes them, `<logdir>/seed<k>/latest.pt`, so a retry (possibly on
another node) must see the same directory: `--ray` training requires a shared filesystem (NFS, a
cluster's shared home) mounted at the same path on every node. Each task checks it first: the
driver writes a token file into `<logdir>` and a task that cannot read it fails at once with an
error naming its node, before any training. A retried task finds `latest.pt` and resumes, so a lost
worker costs at most `checkpoint_every` seconds of training (and the replay, which is saved with
each checkpoint, survives too). The driver shows every run's progress from its `metrics.jsonl`.
"""

from __future__ import annotations

import dataclasses
import json
import os
import secrets
from collections.abc import Callable
from pathlib import Path

from aerialpush.config_io import from_dict, to_dict
from aerialpush.runs.checkpoint import LATEST
from aerialpush.training.seed_runs import SeedRun

MAX_RETRIES = 3  # per run, on a lost worker
SHARED_CHECK = ".ray-shared-filesystem"
PROGRESS_EVERY = 30.0  # s between the driver's progress lines


class SharedFilesystemMissing(RuntimeError):
    """A task cannot see the driver's logdir."""


def train_seed(config_dict: dict, logdir: str, resume: bool, threads: int, token: str) -> dict:
    """Inside a Ray task: one seed's training (resuming from its checkpoint when there is one,
    which is how a retry continues). Returns its summary and where it ran."""
    import ray

    from aerialpush.cluster.connection import limit_threads
    from aerialpush.runs.train_config import TrainConfig
    from aerialpush.training.train import train

    logdir_path = Path(logdir)
    check = logdir_path.parent / SHARED_CHECK
    node = ray.get_runtime_context().get_node_id()
    try:
        seen = check.read_text().strip()
    except OSError:
        seen = None
    if seen != token:
        raise SharedFilesystemMissing(
            f"node {node} does not see {check} written by the driver: --ray training needs a "
            "shared filesystem mounted at the same path on every node"
        )
    limit_threads(threads)
    config = from_dict(TrainConfig, config_dict)
    config = config.replace(
        torch_threads=threads,
        env=config.env.replace(sim=dataclasses.replace(config.env.sim, cpu_threads=threads)),
    )
    resumed_at = None
    if (logdir_path / LATEST).is_file():
        from aerialpush.runs.checkpoint import load_checkpoint

        resumed_at = load_checkpoint(logdir_path / LATEST)["counters"]["env_steps"]
        resume = True
    summary = train(config, logdir_path, resume=resume, show_progress=False, echo=lambda _: None)
    return {"summary": summary, "resumed_at": resumed_at, "node": node, "pid": os.getpid()}


def train_on_ray(
    runs: list[SeedRun],
    resume: bool,
    cpus_per_run: int = 1,
    gpus_per_run: float | None = None,
    echo: Callable[[str], None] = print,
    progress_every: float = PROGRESS_EVERY,
    task: Callable[..., dict] = train_seed,
) -> list[dict]:
    """Train every run as a Ray task on the connected cluster; returns their results in the order
    of `runs`. gpus_per_run None: 1 for a run on cuda, else 0. task: what each Ray task runs,
    with `train_seed`'s arguments and result (a wrapper of it, e.g. to inject faults)."""
    import ray

    parent = runs[0].logdir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_hex(8)
    (parent / SHARED_CHECK).write_text(token)
    pending = {}
    for run in runs:
        run.logdir.mkdir(parents=True, exist_ok=True)
        gpus = gpus_per_run if gpus_per_run is not None else float(run.config.device == "cuda")
        remote = ray.remote(task).options(
            num_cpus=cpus_per_run, num_gpus=gpus, max_retries=MAX_RETRIES, retry_exceptions=False
        )
        ref = remote.remote(
            to_dict(run.config),
            str(run.logdir.resolve()),
            resume,
            cpus_per_run,
            token,
        )
        pending[ref] = run
        echo(f"seed {run.seed}: submitted ({cpus_per_run} CPU, {gpus:g} GPU) -> {run.logdir}")
    results: dict[int, dict] = {}
    shown: dict[int, str] = {}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=progress_every)
            for ref in done:
                run = pending.pop(ref)
                try:
                    results[run.seed] = ray.get(ref)
                except SharedFilesystemMissing as e:
                    from aerialpush.cluster.connection import RayUnavailable

                    message = str(e).strip().splitlines()[-1]
                    raise RayUnavailable(message.split(": ", 1)[-1]) from None
                c = results[run.seed]["summary"]["counters"]
                resumed = results[run.seed]["resumed_at"]
                note = f", resumed at {resumed}" if resumed is not None else ""
                echo(
                    f"seed {run.seed}: done, {c['env_steps']} env steps, {c['updates']} updates{note}"
                )
            for run in pending.values():
                line = _progress(run.logdir)
                if line and shown.get(run.seed) != line:
                    shown[run.seed] = line
                    echo(f"seed {run.seed}: {line}")
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)
    return [results[run.seed] for run in runs]


def _progress(logdir: Path) -> str | None:
    """The last metrics record of a run as a short line (read over the shared filesystem)."""
    try:
        lines = (logdir / "metrics.jsonl").read_text().splitlines()
        record = json.loads(lines[-1]) if lines else None
    except (OSError, ValueError):
        return None
    if not record:
        return None
    text = f"{record.get('env_steps', 0)} env steps"
    if "updates" in record:
        text += f", {int(record['updates'])} updates"
    if "train/return" in record:
        text += f", return {record['train/return']:.0f}"
    return text
