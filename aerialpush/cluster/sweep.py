"""A friction sweep as Ray tasks: one task per (policy, task, friction) cell, or per chunk of its
envs, each building its own env; the driver gathers the goal counts into the rows a local sweep
writes.

The numbers equal the local sweep's because an env's episode depends only on (seed, task,
friction, its index among the friction's envs) (aerialpush.random_streams), not on the batch it
runs in. For a trained agent this also needs its matrix products to round the same in both
batches: on CPU they do when every thread's share of a batch is at least a few rows (oneDNN and
MKL switch kernels for slivers of 1-3 rows), so chunks are at least MIN_CHUNK envs and a task runs
torch on as many threads as it declared CPUs (1 by default).

A checkpoint travels to the workers through Ray's object store (no shared filesystem needed). A
task whose worker dies (a node lost, a process killed) is retried (`MAX_RETRIES`).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from aerialpush.evaluation.evaluate import EvalConfig, completion_row

MIN_CHUNK = 4  # envs; see the module docstring
MAX_RETRIES = 3  # per task, on a lost worker


@dataclass(frozen=True)
class PolicySpec:
    """A policy a worker can rebuild: a built-in by name, or a checkpoint file's bytes (an
    object-store reference). `label` names it in the results, as in a local sweep."""

    label: str
    builtin: str | None = None
    checkpoint: object = None  # ray.ObjectRef of the checkpoint file's bytes


@dataclass(frozen=True)
class Cell:
    """Envs first_env .. first_env + envs - 1 of one (policy, task, friction)."""

    policy: int  # index into the sweep's PolicySpecs
    task: str
    friction: float
    first_env: int
    envs: int


def env_chunks(envs: int, chunk_envs: int) -> list[tuple[int, int]]:
    """(first env, count) of nearly equal chunks of at most chunk_envs envs (0: one chunk), none
    smaller than MIN_CHUNK unless the cell itself is."""
    if chunk_envs < 0:
        raise ValueError(f"--chunk-envs must be >= 0, got {chunk_envs}")
    if chunk_envs == 0 or chunk_envs >= envs:
        return [(0, envs)]
    count = min(math.ceil(envs / max(chunk_envs, MIN_CHUNK)), max(1, envs // MIN_CHUNK))
    base, extra = divmod(envs, count)
    chunks, first = [], 0
    for k in range(count):
        size = base + (k < extra)
        chunks.append((first, size))
        first += size
    return chunks


def plan_cells(num_policies: int, config: EvalConfig, chunk_envs: int) -> list[Cell]:
    """Every (policy, task, friction, chunk) of a sweep, in the order of a local sweep's rows."""
    return [
        Cell(p, task, float(mu), first, count)
        for p in range(num_policies)
        for task in config.tasks
        for mu in config.frictions
        for first, count in env_chunks(config.envs, chunk_envs)
    ]


def run_cell(spec: PolicySpec, cell: Cell, config: EvalConfig, threads: int) -> dict:
    """Inside a Ray task: evaluate one cell; returns its goal counts (env order) and where it ran."""
    import ray

    from aerialpush.cluster.connection import limit_threads
    from aerialpush.evaluation.evaluate import evaluate
    from aerialpush.evaluation.policies import policy_source

    start = time.perf_counter()
    limit_threads(threads)
    sub = dataclasses.replace(
        config,
        tasks=(cell.task,),
        frictions=(cell.friction,),
        envs=cell.envs,
        first_env=cell.first_env,
        sim=dataclasses.replace(config.sim, cpu_threads=threads),
    )
    with tempfile.TemporaryDirectory() as tmp:
        if spec.checkpoint is not None:
            path = Path(tmp) / "checkpoint.pt"
            path.write_bytes(ray.get(spec.checkpoint))
            source = policy_source(None, path, config.seed)
        else:
            source = policy_source(spec.builtin, None, config.seed)
    result = evaluate(sub, source.make, show_progress=False, depth_size=source.depth_size)
    return {
        "completions": result["results"][0]["completions"],
        "returns": result["results"][0]["returns"],
        "node": ray.get_runtime_context().get_node_id(),
        "pid": os.getpid(),
        "seconds": time.perf_counter() - start,
    }


def sweep_on_ray(
    policies: list[tuple[str, Path | None]],
    config: EvalConfig,
    chunk_envs: int = 0,
    cpus_per_task: int = 1,
    echo: Callable[[str], None] | None = None,
    task: Callable[..., dict] = run_cell,
) -> tuple[list[dict], list[dict]]:
    """Run a sweep on the connected Ray cluster. policies: (label, checkpoint file) for a
    trained agent, (built-in name, None) otherwise. task: what each Ray task runs, with
    `run_cell`'s arguments and result (a wrapper of it, e.g. to inject faults). Returns (the rows
    a local sweep writes, one record per task: its cell, node, pid and seconds)."""
    import ray

    from aerialpush.runs.checkpoint import LATEST

    specs = []
    for label, checkpoint in policies:
        if checkpoint is None:
            specs.append(PolicySpec(label, builtin=label))
        else:
            file = checkpoint / LATEST if checkpoint.is_dir() else checkpoint
            specs.append(PolicySpec(label, checkpoint=ray.put(file.read_bytes())))
    cells = plan_cells(len(specs), config, chunk_envs)
    remote = ray.remote(task).options(
        num_cpus=cpus_per_task,
        max_retries=MAX_RETRIES,
        retry_exceptions=False,
        scheduling_strategy="SPREAD",  # over the nodes, not packed onto the first
    )
    pending = {
        remote.remote(specs[c.policy], c, config, cpus_per_task): k for k, c in enumerate(cells)
    }
    outputs: dict[int, dict] = {}
    while pending:
        done, _ = ray.wait(list(pending), num_returns=1)
        k = pending.pop(done[0])
        outputs[k] = ray.get(done[0])
        if echo is not None:
            c = cells[k]
            echo(
                f"[{len(outputs)}/{len(cells)}] {specs[c.policy].label} {c.task} "
                f"mu={c.friction:g} envs {c.first_env}..{c.first_env + c.envs - 1}: "
                f"{outputs[k]['seconds']:.1f} s"
            )
    rows, gathered = [], {}
    for k, c in enumerate(cells):
        goals, returns = gathered.setdefault((c.policy, c.task, c.friction), ([], []))
        goals.extend(outputs[k]["completions"])
        returns.extend(outputs[k]["returns"])
    for (p, task, mu), (goals, returns) in gathered.items():
        rows.append({"policy": specs[p].label, **completion_row(task, mu, goals, returns)})
    per_env = ("completions", "returns")
    records = [
        {**dataclasses.asdict(c), **{k: v for k, v in outputs[i].items() if k not in per_env}}
        for i, c in enumerate(cells)
    ]
    return rows, records
