"""Behaviour is unchanged: golden trajectories (physics, task, depth, a debug training's losses)
recomputed in a fresh process must equal this machine's committed ones bit for bit; on a machine
with no golden file of its own, the early quantities must match every recorded machine's within a
tolerance (see tests/golden.py for why results depend on the CPU)."""

import subprocess
import sys
from pathlib import Path

import torch

HERE = Path(__file__).parent

from tests.golden import EARLY_KEYS, GOLDEN_DIR, golden_path, machine_signature  # noqa: E402


def _compute(tmp_path) -> dict[str, torch.Tensor]:
    out = tmp_path / "golden.pt"
    subprocess.run([sys.executable, str(HERE / "golden.py"), str(out)], check=True, timeout=900)
    return torch.load(out, weights_only=True)


def _max_differences(actual, expected, keys) -> dict[str, float]:
    return {
        key: float((actual[key].double() - expected[key].double()).abs().max())
        for key in keys
        if not torch.equal(actual[key], expected[key])
    }


def test_golden_files_exist():
    assert sorted(GOLDEN_DIR.glob("golden-*.pt")), "no golden file: python tests/golden.py --write"


def test_golden_trajectories_are_unchanged(tmp_path):
    actual = _compute(tmp_path)
    own = golden_path()
    if own.exists():
        expected = torch.load(own, weights_only=True)
        assert sorted(actual) == sorted(expected)
        different = _max_differences(actual, expected, expected)
        assert not different, f"changed on {machine_signature()} (max abs difference): {different}"
        return
    for path in sorted(GOLDEN_DIR.glob("golden-*.pt")):
        expected = torch.load(path, weights_only=True)
        too_far = {
            key: difference
            for key, difference in _max_differences(actual, expected, EARLY_KEYS).items()
            if difference > EARLY_KEYS[key]
        }
        assert not too_far, (
            f"{machine_signature()} (no golden file of its own) differs from {path.name} beyond "
            f"the cross-machine tolerance: {too_far}"
        )
