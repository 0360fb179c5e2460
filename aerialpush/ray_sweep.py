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
import signal
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from aerialpush.evaluate import EvalConfig, completion_row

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


def run_cell(spec: PolicySpec, cell: Cell, config: EvalConfig, threads: int, kill_marker=None):
    """Inside a Ray task: evaluate one cell; returns its goal counts (env order) and where it ran.

    kill_marker: fault injection for tests. When given, the first task to create that file
    SIGKILLs its own worker process in the middle of the cell (after a few env steps)."""
    import ray

    from aerialpush.evaluate import evaluate
    from aerialpush.policies import policy_source
    from aerialpush.ray_cluster import limit_threads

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
    make = source.make
    if kill_marker is not None:
        make = _killing_after(make, Path(kill_marker), steps=3)
    result = evaluate(sub, make, show_progress=False, depth_size=source.depth_size)
    return {
        "completions": result["results"][0]["completions"],
        "returns": result["results"][0]["returns"],
        "node": ray.get_runtime_context().get_node_id(),
        "pid": os.getpid(),
        "seconds": time.perf_counter() - start,
    }


def _killing_after(make, marker: Path, steps: int):
    """A policy factory whose policy SIGKILLs this process at its `steps`-th action, once per
    marker file (the first process to create it)."""
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return make
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)

    def build(env):
        policy = make(env)
        count = [0]

        class Killing:
            def act(self, obs):
                count[0] += 1
                if count[0] == steps:
                    os.kill(os.getpid(), signal.SIGKILL)
                return policy.act(obs)

        return Killing()

    return build


def sweep_on_ray(
    policies: list[tuple[str, Path | None]],
    config: EvalConfig,
    chunk_envs: int = 0,
    cpus_per_task: int = 1,
    echo: Callable[[str], None] | None = None,
    kill_marker: Path | None = None,
) -> tuple[list[dict], list[dict]]:
    """Run a sweep on the connected Ray cluster. policies: (label, checkpoint file) for a
    trained agent, (built-in name, None) otherwise. Returns (the rows a local sweep writes, one
    record per task: its cell, node, pid and seconds)."""
    import ray

    from aerialpush.checkpoint import LATEST

    specs = []
    for label, checkpoint in policies:
        if checkpoint is None:
            specs.append(PolicySpec(label, builtin=label))
        else:
            file = checkpoint / LATEST if checkpoint.is_dir() else checkpoint
            specs.append(PolicySpec(label, checkpoint=ray.put(file.read_bytes())))
    cells = plan_cells(len(specs), config, chunk_envs)
    remote = ray.remote(run_cell).options(
        num_cpus=cpus_per_task,
        max_retries=MAX_RETRIES,
        retry_exceptions=False,
        scheduling_strategy="SPREAD",  # over the nodes, not packed onto the first
    )
    marker = None if kill_marker is None else str(kill_marker)
    pending = {
        remote.remote(specs[c.policy], c, config, cpus_per_task, marker): k
        for k, c in enumerate(cells)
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
