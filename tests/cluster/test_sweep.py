"""`aerialpush sweep --ray`: on a local 2-CPU Ray instance (loopback only), the same CSV and JSON as a
local sweep for the scripted and random policies and a checkpoint; a worker SIGKILLed in the
middle of a cell is retried with the same results; bad addresses and a missing `ray` are
one-line errors with exit code 2."""

import json
import os
import shutil
import subprocess
import sys
import tempfile

import pytest
from typer.testing import CliRunner

from aerialpush.cli import app
from tests.cluster.ray_support import free_port, untrained_checkpoint

pytest.importorskip("ray")
runner = CliRunner()
# one friction (the sweeps of tests/cluster/test_clusters.py gather two), random goals; the rows hold
# each env's goal count and return, so that they differ between policies and envs
SWEEP = ["sweep", "--friction", "0.4", "--task", "random", "--envs", "8", "--seconds", "4"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return untrained_checkpoint(tmp_path_factory.mktemp("agent") / "agent.pt")


def test_ray_sweep_equals_the_local_sweep(ray_local, checkpoint, tmp_path):
    policies = ["--policy", "scripted", "--policy", "random", "--checkpoint", str(checkpoint)]
    local = runner.invoke(app, [*SWEEP, *policies, "--out", str(tmp_path / "local")])
    assert local.exit_code == 0, local.output
    on_ray = runner.invoke(
        app,
        [*SWEEP, *policies, "--out", str(tmp_path / "ray"), "--ray", "auto", "--chunk-envs", "4"],
    )
    assert on_ray.exit_code == 0, on_ray.output
    assert "[6/6]" in on_ray.output  # 3 policies x 2 chunks of 4 envs, progress shown
    for name in ("sweep.csv", "sweep.json"):
        assert (tmp_path / "ray" / name).read_text() == (tmp_path / "local" / name).read_text()
    assert (tmp_path / "ray" / "sweep.png").stat().st_size > 0
    results = json.loads((tmp_path / "ray" / "sweep.json").read_text())["results"]
    assert [r["policy"] for r in results] == [str(checkpoint), "scripted", "random"]
    assert all(len(r["completions"]) == len(r["returns"]) == 8 for r in results)
    returns = [r["returns"] for r in results]  # what the equality above is made of
    assert len({tuple(r) for r in returns}) == 3 and all(len(set(r)) > 1 for r in returns)


def test_a_host_port_address_of_a_running_instance_is_used(ray_local, tmp_path):
    # the quick form of tests/cluster/test_clusters.py's head-node test (slow): the address is
    # checked against the live GCS port of the session's instance, and the cells run there
    address = ray_local.get_runtime_context().gcs_address
    assert address.rsplit(":", 1)[1].isdigit()
    args = [*SWEEP, "--policy", "scripted", "--chunk-envs", "4"]
    local = runner.invoke(app, [*args, "--out", str(tmp_path / "local")])
    assert local.exit_code == 0, local.output
    on_ray = runner.invoke(app, [*args, "--out", str(tmp_path / "ray"), "--ray", address])
    assert on_ray.exit_code == 0, on_ray.output
    assert "[2/2]" in on_ray.output
    for name in ("sweep.csv", "sweep.json"):
        assert (tmp_path / "ray" / name).read_text() == (tmp_path / "local" / name).read_text()


def test_a_worker_killed_mid_cell_is_retried_with_the_same_results(ray_local, tmp_path):
    from aerialpush.cluster.sweep import sweep_on_ray
    from aerialpush.evaluation.evaluate import EvalConfig, evaluate
    from aerialpush.evaluation.policies import policy_source
    from tests.cluster.faults import cell_killed_mid_way

    config = EvalConfig(policy="scripted", tasks=("random",), frictions=(0.4,), envs=4, seconds=4.0)
    expected = evaluate(config, policy_source("scripted", None, config.seed).make, False)
    marker = tmp_path / "killed"
    task = cell_killed_mid_way(marker)
    rows, records = sweep_on_ray([("scripted", None)], config, task=task)
    assert marker.exists()  # one worker did kill itself
    killed_pid = int(marker.read_text())
    assert killed_pid not in {r["pid"] for r in records}  # its cell finished elsewhere
    assert [{k: v for k, v in r.items() if k != "policy"} for r in rows] == expected["results"]


def test_an_unreachable_address_is_a_one_line_error():
    # a loopback port nobody listens on: refused at once (the check's timeout is 5 s)
    result = runner.invoke(app, [*SWEEP, "--ray", f"127.0.0.1:{free_port()}"])
    assert result.exit_code == 2
    assert result.output.strip().count("\n") == 0 and "no Ray head node answers" in result.output


def _cli_in_a_fresh_process(args: list[str], preamble: str = "") -> subprocess.CompletedProcess:
    """`aerialpush ARGS` in its own process, with Ray's temporary directory (where `auto` looks
    for the cluster last started on this machine) empty and RAY_ADDRESS unset. The directory is
    short-named under /tmp: Ray's sockets live in it (a Unix socket path has at most 107 bytes)."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    ray_tmp = tempfile.mkdtemp(prefix="ray")
    env.update(RAY_TMPDIR=ray_tmp, RAY_USAGE_STATS_ENABLED="0")
    code = f"{preamble}from aerialpush.cli import app\napp({args!r})\n"
    try:
        return subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=600, env=env
        )
    finally:
        shutil.rmtree(ray_tmp, ignore_errors=True)


# `auto` also connects to any Ray instance it finds running on this machine (its GCS process),
# such as the test session's own: the subprocess is made to find none
NO_RUNNING_INSTANCE = (
    "import functools\nimport ray._private.services as s\n"
    "s.find_gcs_addresses = functools.lru_cache(maxsize=1)(lambda: [])\n"  # ray clears its cache
)


def test_auto_without_a_running_cluster_is_a_one_line_error(tmp_path):
    args = [*SWEEP, "--out", str(tmp_path / "s"), "--ray", "auto"]
    result = _cli_in_a_fresh_process(args, preamble=NO_RUNNING_INSTANCE)
    assert result.returncode == 2, result.stderr
    lines = [line for line in result.stderr.splitlines() if not line.startswith("[Taichi]")]
    assert len(lines) == 1 and lines[0].startswith("error: --ray auto:"), lines
    assert "ray start --head" in lines[0]
    assert not (tmp_path / "s").exists()


def test_local_starts_a_private_instance_with_the_local_sweeps_results(tmp_path):
    args = [*SWEEP, "--policy", "scripted"]
    local = runner.invoke(app, [*args, "--out", str(tmp_path / "local")])
    assert local.exit_code == 0, local.output
    result = _cli_in_a_fresh_process([*args, "--out", str(tmp_path / "ray"), "--ray", "local"])
    assert result.returncode == 0, result.stderr
    for name in ("sweep.csv", "sweep.json"):
        assert (tmp_path / "ray" / name).read_text() == (tmp_path / "local" / name).read_text()


@pytest.mark.parametrize("address", ["nowhere", "host:port", ":80"])
def test_a_malformed_address_is_a_one_line_error(address):
    result = runner.invoke(app, [*SWEEP, "--ray", address])
    assert result.exit_code == 2 and "expected auto, local, HOST:PORT" in result.output


@pytest.mark.parametrize(
    "command", [["sweep", "--out", "{tmp}/s"], ["train", "--seeds", "0", "--logdir", "{tmp}/r"]]
)
def test_without_ray_installed_the_error_names_the_extra(command, tmp_path):
    args = [a.format(tmp=tmp_path) for a in command] + ["--ray", "auto"]
    code = f"import sys; sys.modules['ray'] = None\nfrom aerialpush.cli import app\napp({args!r})\n"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if not line.startswith("[Taichi]")]
    assert lines == ["error: --ray needs the ray package: pip install aerialpush[ray]"]
    assert not (tmp_path / "r").exists() and not (tmp_path / "s").exists()


def test_cells_split_into_nearly_equal_chunks_of_at_least_four_envs():
    from aerialpush.cluster.sweep import env_chunks, plan_cells
    from aerialpush.evaluation.evaluate import EvalConfig

    assert env_chunks(100, 0) == [(0, 100)]
    assert env_chunks(100, 25) == [(0, 25), (25, 25), (50, 25), (75, 25)]
    assert env_chunks(10, 3) == [(0, 5), (5, 5)]  # no chunk under 4 envs
    assert env_chunks(3, 1) == [(0, 3)]
    assert env_chunks(7, 100) == [(0, 7)]
    with pytest.raises(ValueError, match="--chunk-envs"):
        env_chunks(10, -1)
    config = EvalConfig(tasks=("alternating", "random"), frictions=(0.2, 0.4), envs=8)
    cells = plan_cells(2, config, 4)
    assert len(cells) == 2 * 2 * 2 * 2
    assert [(c.policy, c.task, c.friction, c.first_env) for c in cells[:3]] == [
        (0, "alternating", 0.2, 0),
        (0, "alternating", 0.2, 4),
        (0, "alternating", 0.4, 0),
    ]
