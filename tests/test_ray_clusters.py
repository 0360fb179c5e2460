"""Ray clusters the tests start themselves, loopback only: `aerialpush sweep --ray HOST:PORT`
against a head node from `ray start --head`, and a sweep spread over both nodes of a simulated
two-node cluster (`ray.cluster_utils.Cluster`) with the local sweep's numbers."""

import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aerialpush.cli import app

sys.path.insert(0, str(Path(__file__).parent))
from ray_support import OBJECT_STORE_BYTES, RAY_ENV, free_port  # noqa: E402

ray = pytest.importorskip("ray")
runner = CliRunner()
RAY_CLI = [sys.executable, "-m", "ray.scripts.scripts"]


# Ray starts clusters with token authentication; a driver given an explicit address uses it
# only with RAY_AUTH_MODE=token (the token: ~/.ray/auth_token, made by `get-auth-token --generate`)
TOKEN_ENV = {**RAY_ENV, "RAY_AUTH_MODE": "token"}


def _run(args, timeout=300):
    env = {**os.environ, **TOKEN_ENV}
    return subprocess.run(
        args, env=env, capture_output=True, text=True, timeout=timeout, check=False
    )


def _ray_cli(*args):
    return _run([*RAY_CLI, *args])


def test_sweep_through_the_cli_on_a_head_node_started_here(tmp_path):
    port = free_port()
    _ray_cli("get-auth-token", "--generate")
    started = _ray_cli(
        "start",
        "--head",
        "--node-ip-address=127.0.0.1",
        f"--port={port}",
        "--num-cpus=2",
        f"--object-store-memory={OBJECT_STORE_BYTES}",
        "--include-dashboard=false",
        "--disable-usage-stats",
    )
    try:
        assert started.returncode == 0, started.stderr
        out = tmp_path / "sweep"
        args = ["sweep", "--friction", "0.3,0.5", "--policy", "scripted", "--envs", "4"]
        args += ["--task", "random", "--seconds", "4", "--out", str(out)]
        cli = [sys.executable, "-m", "aerialpush.cli", *args, "--ray", f"127.0.0.1:{port}"]
        result = _run(cli)
        assert result.returncode == 0, result.stderr[-2000:]
        assert "[2/2]" in result.stdout
        local = runner.invoke(app, [*args[:-1], str(tmp_path / "local")])
        assert local.exit_code == 0, local.output
        for name in ("sweep.csv", "sweep.json"):
            assert (out / name).read_text() == (tmp_path / "local" / name).read_text()
    finally:
        _ray_cli("stop", "--force")


def test_a_sweep_spreads_over_both_nodes_of_a_two_node_cluster():
    from ray.cluster_utils import Cluster

    from aerialpush.evaluate import EvalConfig, evaluate
    from aerialpush.policies import policy_source
    from aerialpush.ray_sweep import sweep_on_ray

    os.environ.update(RAY_ENV)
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
        assert len({r["node"] for r in records}) == 2  # 4 one-CPU tasks on two one-CPU nodes
        expected = evaluate(config, policy_source("random", None, config.seed).make, False)
        assert [{k: v for k, v in r.items() if k != "policy"} for r in rows] == expected["results"]
    finally:
        ray.shutdown()
        cluster.shutdown()
