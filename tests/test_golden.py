"""Behaviour is unchanged: golden trajectories (physics, task, depth, a debug training's losses)
recomputed in a fresh process must equal the committed ones bit for bit (see tests/golden.py)."""

import subprocess
import sys
from pathlib import Path

import torch

HERE = Path(__file__).parent


def test_golden_trajectories_are_bit_identical(tmp_path):
    out = tmp_path / "golden.pt"
    subprocess.run([sys.executable, str(HERE / "golden.py"), str(out)], check=True, timeout=900)
    expected = torch.load(HERE / "golden" / "golden.pt", weights_only=True)
    actual = torch.load(out, weights_only=True)
    assert sorted(actual) == sorted(expected)
    different = {
        key: float((actual[key].double() - expected[key].double()).abs().max())
        for key in expected
        if not torch.equal(actual[key], expected[key])
    }
    assert not different, f"changed (max abs difference): {different}"
