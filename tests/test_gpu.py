"""The CUDA path: the simulator, the env and a debug training with `arch="cuda"` and
`--device cuda`. Marked `gpu` and skipped without CUDA; run on a GPU machine with

    python -m pytest -m gpu tests/test_gpu.py

Taichi's backend is fixed per process, so every check runs in a fresh subprocess (the rest of the
test run may already hold a CPU runtime). Float32 on a GPU rounds differently from the CPU, so the
golden trajectories are compared at the early step (before contact chaos amplifies rounding) within
the cross-machine tolerance of tests/golden.py, and the rest for shapes and finiteness.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

HERE = Path(__file__).parent

from tests.golden import EARLY_KEYS, GOLDEN_DIR  # noqa: E402

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA (torch and Taichi)"),
]


def _run(args: list[str], cwd: Path | None = None, timeout: int = 900) -> str:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    result = subprocess.run(args, capture_output=True, text=True, timeout=timeout, cwd=cwd, env=env)
    assert result.returncode == 0, f"{' '.join(args)} failed:\n{result.stderr[-4000:]}"
    return result.stdout


def test_taichi_runs_on_cuda():
    code = (
        "import aerialpush as ap, taichi as ti;"
        "sim = ap.Simulator(8, ap.SimConfig(arch='cuda'));"
        "sim.step(10);"
        "print(ti.lang.impl.current_cfg().arch, sim.raw_state().device)"
    )
    out = _run([sys.executable, "-c", code]).split()
    assert out[-2].endswith("cuda") and out[-1] == "cuda:0", out  # no silent fallback to the CPU


def test_golden_trajectories_on_cuda(tmp_path):
    out = tmp_path / "golden_cuda.pt"
    _run([sys.executable, str(HERE / "golden.py"), "--arch", "cuda", str(out)])
    actual = torch.load(out, weights_only=True)
    files = sorted(GOLDEN_DIR.glob("golden-*.pt"))
    assert files
    for path in files:
        expected = torch.load(path, weights_only=True)
        assert sorted(actual) == sorted(expected)
        for key, value in expected.items():
            assert actual[key].shape == value.shape, key
            assert torch.isfinite(actual[key].double()).all(), key
        for key, tolerance in EARLY_KEYS.items():
            difference = float((actual[key].double() - expected[key].double()).abs().max())
            assert difference <= tolerance, f"{key}: {difference:.3g} vs {path.name}"


def test_debug_training_and_eval_on_cuda(tmp_path):
    run = tmp_path / "run"
    cli = [sys.executable, "-m", "aerialpush.cli"]
    _run([*cli, "train", "--preset", "debug", "--device", "cuda", "--logdir", str(run)])
    out = tmp_path / "eval.json"
    _run(
        [*cli, "eval", "--checkpoint", str(run), "--envs", "2", "--seconds", "5"]
        + ["--friction", "0.3", "--out", str(out)]
    )
    result = json.loads(out.read_text())
    assert result["results"], result
    config = json.loads((run / "config.json").read_text())
    assert config["device"] == "cuda" and config["env"]["sim"]["arch"] == "cuda"


def test_replay_on_the_gpu_samples_the_cpu_replays_batches():
    from aerialpush.agent.replay import SequenceReplay

    spec = {"state": ((3,), torch.float32), "depth": ((1, 4, 4), torch.float16)}
    replays = [SequenceReplay(spec, 2, num_envs=4, capacity=16, device=d) for d in ("cpu", "cuda")]
    for _ in range(20):
        step = {
            "state": torch.randn(4, 3),
            "depth": torch.rand(4, 1, 4, 4),
            "action": torch.randn(4, 2),
        }
        for replay in replays:
            replay.add(step)
    cpu, gpu = (r.sample(8, 5, torch.Generator().manual_seed(3)) for r in replays)
    for key in cpu:
        assert gpu[key].device.type == "cuda"
        assert torch.equal(gpu[key].cpu(), cpu[key]), key


def test_debug_training_resumes_with_replay_on_the_gpu(tmp_path):
    run = tmp_path / "run"
    cli = [sys.executable, "-m", "aerialpush.cli", "train", "--preset", "debug", "--device", "cuda"]
    cli += ["--set", "replay_on_device=true", "--logdir", str(run)]
    _run(cli)
    _run([*cli, "--resume", "--steps", "768"])
    config = json.loads((run / "config.json").read_text())
    assert config["replay_on_device"] is True
