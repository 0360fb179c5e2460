"""`aerialpush sweep --ray`: on a local 2-CPU Ray instance (loopback only), the same CSV and JSON as a
local sweep for the scripted and random policies and a checkpoint; a worker SIGKILLed in the
middle of a cell is retried with the same results; bad addresses and a missing `ray` are
one-line errors with exit code 2."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aerialpush.cli import app

sys.path.insert(0, str(Path(__file__).parent))
from ray_support import free_port, init_local_ray, untrained_checkpoint  # noqa: E402

pytest.importorskip("ray")
runner = CliRunner()
SWEEP = ["sweep", "--friction", "0.3,0.5", "--task", "random", "--envs", "8", "--seconds", "6"]


@pytest.fixture(scope="module")
def ray_local():
    ray = init_local_ray(num_cpus=2)
    try:
        yield ray
    finally:
        ray.shutdown()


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
    assert "[12/12]" in on_ray.output  # 3 policies x 2 frictions x 2 chunks, progress shown
    for name in ("sweep.csv", "sweep.json"):
        assert (tmp_path / "ray" / name).read_text() == (tmp_path / "local" / name).read_text()
    assert (tmp_path / "ray" / "sweep.png").stat().st_size > 0
    results = json.loads((tmp_path / "ray" / "sweep.json").read_text())["results"]
    assert [r["policy"] for r in results] == [str(checkpoint)] * 2 + ["scripted"] * 2 + [
        "random"
    ] * 2
    assert all(len(r["completions"]) == 8 for r in results)


def test_a_worker_killed_mid_cell_is_retried_with_the_same_results(ray_local, tmp_path):
    from aerialpush.evaluate import EvalConfig, evaluate
    from aerialpush.policies import policy_source
    from aerialpush.ray_sweep import sweep_on_ray

    config = EvalConfig(
        policy="scripted", tasks=("random",), frictions=(0.3, 0.5), envs=4, seconds=6.0
    )
    expected = evaluate(config, policy_source("scripted", None, config.seed).make, False)
    marker = tmp_path / "killed"
    rows, records = sweep_on_ray([("scripted", None)], config, kill_marker=marker)
    assert marker.exists()  # one worker did kill itself
    killed_pid = int(marker.read_text())
    assert killed_pid not in {r["pid"] for r in records}  # its cell finished elsewhere
    assert [{k: v for k, v in r.items() if k != "policy"} for r in rows] == expected["results"]


def test_an_unreachable_address_is_a_one_line_error():
    # a loopback port nobody listens on: refused at once (the check's timeout is 5 s)
    result = runner.invoke(app, [*SWEEP, "--ray", f"127.0.0.1:{free_port()}"])
    assert result.exit_code == 2
    assert result.output.strip().count("\n") == 0 and "no Ray head node answers" in result.output


@pytest.mark.parametrize("address", ["nowhere", "host:port", ":80"])
def test_a_malformed_address_is_a_one_line_error(address):
    result = runner.invoke(app, [*SWEEP, "--ray", address])
    assert result.exit_code == 2 and "expected auto, local, HOST:PORT" in result.output


def test_without_ray_installed_the_error_names_the_extra(tmp_path):
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "from aerialpush.cli import app\n"
        f"app(['sweep', '--ray', 'auto', '--out', {str(tmp_path / 's')!r}])\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if not line.startswith("[Taichi]")]
    assert lines == ["error: --ray needs the ray package: pip install aerialpush[ray]"]
