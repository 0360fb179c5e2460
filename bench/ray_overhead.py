"""What running a sweep on Ray costs on one machine, and that a simulated two-node cluster uses
both nodes. Writes bench/results/ray_overhead.json and .md.

    python bench/ray_overhead.py [--envs 16] [--seconds 10] [--cpus 2]

Measured, on a local Ray instance of --cpus CPUs (loopback only, no dashboard, 300 MB store):
- the round trip of an empty Ray task (submit, run, return), warm workers;
- the overhead of a sweep cell as a task: its wall time on the driver minus the evaluation time
  inside the task (scheduling, the result's transfer), and the env build inside the task (first
  cell of a worker process: kernel compilation included; a later cell of the same batch size);
- the wall time of one sweep (scripted, random task, 2 frictions x --envs envs, --seconds s)
  run locally (all frictions in one batched env) and on the local Ray instance (one task per
  friction), each twice (the second with compiled kernels and warm workers), numbers compared;
- on `ray.cluster_utils.Cluster` with two 1-CPU nodes: which nodes the chunks of the sweep ran on.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
STORE = 300 * 1024**2


def _noop():
    return 0


def _env_build(envs: int) -> float:
    """Inside a task: seconds to build an evaluation env of `envs` envs (and its first reset)."""
    from aerialpush.cluster.connection import limit_threads
    from aerialpush.config import SimConfig
    from aerialpush.evaluation.evaluate import EvalConfig, _eval_env

    limit_threads(1)
    start = time.perf_counter()
    config = EvalConfig(
        tasks=("random",), frictions=(0.4,), envs=envs, seconds=1.0, sim=SimConfig(cpu_threads=1)
    )
    env = _eval_env("random", config, 0, None)
    env.reset()
    return time.perf_counter() - start


def measure(args) -> dict:
    import ray

    from aerialpush.cluster.sweep import sweep_on_ray
    from aerialpush.evaluation.evaluate import EvalConfig, evaluate
    from aerialpush.evaluation.policies import policy_source

    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    out: dict = {}
    config = EvalConfig(
        tasks=("random",), frictions=(0.3, 0.5), envs=args.envs, seconds=args.seconds
    )
    make = policy_source("scripted", None, config.seed).make
    for key in ("sweep_local_s", "sweep_local_again_s"):  # the second: kernels cached
        start = time.perf_counter()
        local = evaluate(config, make, False)
        out[key] = time.perf_counter() - start

    ray.init(
        num_cpus=args.cpus,
        include_dashboard=False,
        object_store_memory=STORE,
        _node_ip_address="127.0.0.1",
        logging_level="ERROR",
        log_to_driver=False,
    )
    try:
        noop = ray.remote(_noop).options(num_cpus=1)
        ray.get([noop.remote() for _ in range(args.cpus)])  # workers up
        trips = []
        for _ in range(30):
            t = time.perf_counter()
            ray.get(noop.remote())
            trips.append(time.perf_counter() - t)
        out["empty_task_round_trip_ms"] = 1000 * statistics.median(trips)

        build = ray.remote(_env_build).options(num_cpus=1)
        first = ray.get([build.remote(args.envs) for _ in range(args.cpus)])
        later = ray.get([build.remote(args.envs) for _ in range(args.cpus)])
        out["env_build_first_in_worker_s"] = statistics.median(first)
        out["env_build_later_in_worker_s"] = statistics.median(later)

        for key in ("sweep_ray_s", "sweep_ray_again_s"):  # the second: warm workers
            start = time.perf_counter()
            rows, records = sweep_on_ray([("scripted", None)], config)
            out[key] = time.perf_counter() - start
            out[key[:-2] + "_task_seconds"] = [r["seconds"] for r in records]
        rows_only = [{k: v for k, v in r.items() if k != "policy"} for r in rows]
        out["sweep_equal"] = rows_only == local["results"]
        # per-cell overhead once the workers have compiled this batch size: driver wall time of
        # one cell minus the time the task spent in it
        over = []
        for _ in range(3):
            t = time.perf_counter()
            _, [rec] = sweep_on_ray(
                [("scripted", None)],
                EvalConfig(tasks=("random",), frictions=(0.3,), envs=4, seconds=0.1),
            )
            over.append(time.perf_counter() - t - rec["seconds"])
        out["cell_overhead_s"] = statistics.median(over)
    finally:
        ray.shutdown()

    from ray.cluster_utils import Cluster

    node = {"num_cpus": 1, "object_store_memory": STORE // 2}
    cluster = Cluster(initialize_head=True, head_node_args={**node, "include_dashboard": False})
    try:
        cluster.add_node(**node)
        ray.init(address=cluster.address, logging_level="ERROR", log_to_driver=False)
        start = time.perf_counter()
        rows, records = sweep_on_ray(
            [("scripted", None)], config, chunk_envs=max(4, args.envs // 2)
        )
        out["two_node_sweep_s"] = time.perf_counter() - start
        nodes = [r["node"] for r in records]
        out["two_node_tasks_per_node"] = sorted(nodes.count(n) for n in set(nodes))
        out["two_node_equal"] = [
            {k: v for k, v in r.items() if k != "policy"} for r in rows
        ] == local["results"]
    finally:
        ray.shutdown()
        cluster.shutdown()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=16, help="envs per friction")
    parser.add_argument("--seconds", type=float, default=10.0, help="episode length (s)")
    parser.add_argument("--cpus", type=int, default=2, help="CPUs of the local Ray instance")
    parser.add_argument(
        "--note", default="", help="measurement conditions (e.g. other jobs on the machine)"
    )
    args = parser.parse_args()
    import ray

    result = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores",
        "ray": ray.__version__,
        "sweep": f"scripted, random task, mu 0.3 and 0.5, {args.envs} envs each, {args.seconds:g} s",
        "note": args.note,
        **measure(args),
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "ray_overhead.json").write_text(json.dumps(result, indent=2) + "\n")
    lines = ["| quantity | value |", "|---|---|"]
    for key, value in result.items():
        if isinstance(value, float):
            value = f"{value:.3g}"
        lines.append(f"| {key} | {value} |")
    (RESULTS / "ray_overhead.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
