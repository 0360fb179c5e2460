"""A random-policy sweep on a simulated two-node Ray cluster (`ray.cluster_utils.Cluster`, two
one-CPU nodes on this machine) and the same sweep run locally; prints both as one JSON line.

Run in its own process by tests/cluster/test_clusters.py: a cluster started in a process that already
ran (and shut down) another Ray instance can take the process down with it."""

import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from ray_support import OBJECT_STORE_BYTES, RAY_ENV  # noqa: E402


def main() -> None:
    os.environ.update(RAY_ENV)
    import ray
    from ray.cluster_utils import Cluster

    from aerialpush.cluster.sweep import sweep_on_ray
    from aerialpush.evaluation.evaluate import EvalConfig, evaluate
    from aerialpush.evaluation.policies import policy_source

    # both nodes on this machine's own address: Ray turns a 127.0.0.1 cluster address into it
    # when a driver connects, so nodes pinned to 127.0.0.1 could not be reached
    node_args = {"num_cpus": 1, "object_store_memory": OBJECT_STORE_BYTES // 2}
    cluster = Cluster(
        initialize_head=True, head_node_args={**node_args, "include_dashboard": False}
    )
    try:
        cluster.add_node(**node_args)
        ray.init(address=cluster.address, logging_level="ERROR", log_to_driver=False)
        config = EvalConfig(tasks=("random",), frictions=(0.3, 0.5), envs=8, seconds=4.0)
        rows, records = sweep_on_ray([("random", None)], config, chunk_envs=4)
        expected = evaluate(config, policy_source("random", None, config.seed).make, False)
    finally:
        ray.shutdown()
        cluster.shutdown()
    nodes = sorted({r["node"] for r in records})
    print(json.dumps({"nodes": nodes, "rows": rows, "expected": expected["results"]}))


if __name__ == "__main__":
    main()
