"""docs/examples/run_exported_policy.py, the deployment example of docs/deploy.md: it imports
nothing but numpy and onnxruntime (and the standard library), and runs a freshly exported file
of either algorithm in its control loop."""

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aerialpush.cli import app

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "docs" / "examples" / "run_exported_policy.py"
ALLOWED = {"__future__", "argparse", "json", "time", "numpy", "onnxruntime"}
ACTION = re.compile(r"^step (\d+): action \[(.*)\]$")


def test_the_example_needs_numpy_and_onnxruntime_only():
    tree = ast.parse(EXAMPLE.read_text())
    imported = {
        alias.name.split(".")[0]
        for n in ast.walk(tree)
        if isinstance(n, ast.Import)
        for alias in n.names
    }
    imported |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert imported <= ALLOWED, imported - ALLOWED


@pytest.mark.parametrize("algo", ["ppo", "dreamer"])
def test_the_example_runs_an_exported_file(algo, request, tmp_path):
    out = tmp_path / f"{algo}.onnx"
    run_dir = request.getfixturevalue(f"{algo}_run")
    result = CliRunner().invoke(app, ["export", "--checkpoint", str(run_dir), "--out", str(out)])
    assert result.exit_code == 0, result.output
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, str(EXAMPLE), str(out), "--steps", "12"],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 12
    for k, line in enumerate(lines):
        match = ACTION.match(line)
        assert match and int(match.group(1)) == k, line
        action = [float(v) for v in match.group(2).split()]
        assert len(action) == 4 and all(-1.0 <= v <= 1.0 for v in action), line
