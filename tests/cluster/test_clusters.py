"""Ray clusters the tests start themselves, loopback only: `aerialpush sweep --ray HOST:PORT`
against a head node from `ray start --head`, and a sweep spread over both nodes of a simulated
two-node cluster (`ray.cluster_utils.Cluster`) with the local sweep's numbers."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aerialpush.cli import app
from tests.cluster.ray_support import OBJECT_STORE_BYTES, RAY_ENV, free_port  # noqa: E402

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


@pytest.mark.slow  # ~30 s; tests/cluster/test_sweep.py has a quick HOST:PORT test
def test_sweep_through_the_cli_on_a_head_node_started_here(tmp_path):
    # `ray stop --force` below stops every Ray process on this machine: first disconnect from
    # the session's local instance (conftest.ray_local), which it would take down with this process
    if ray.is_initialized():
        ray.shutdown()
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


@pytest.mark.slow  # ~30 s; the chunked sweep on one node: tests/cluster/test_sweep.py
def test_a_sweep_spreads_over_both_nodes_of_a_two_node_cluster():
    script = Path(__file__).parent / "ray_two_nodes.py"
    env = {**os.environ, **RAY_ENV}
    result = subprocess.run(
        [sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr[-2000:]
    out = json.loads(result.stdout.strip().splitlines()[-1])
    assert len(out["nodes"]) == 2  # 4 one-CPU tasks on two one-CPU nodes
    rows = [{k: v for k, v in r.items() if k != "policy"} for r in out["rows"]]
    assert rows == out["expected"]
    assert len({tuple(r["returns"]) for r in rows}) == 2  # the two frictions' envs differ
