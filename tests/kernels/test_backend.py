"""The kernel backend shim (kernels/backend.py): Taichi by default; AERIALPUSH_KERNEL_BACKEND picks
Quadrants (when installed: its trajectory matches Taichi's) and rejects anything else by name."""

import importlib.util
import json
import os
import subprocess
import sys

import pytest

STATE_AFTER_STEPS = (
    "import json, torch, aerialpush as ap\n"
    "from aerialpush.kernels import backend\n"
    "env = ap.PushEnv(ap.EnvConfig(num_envs=4, depth=False, seed=0))\n"
    "env.reset(); g = torch.Generator().manual_seed(0)\n"
    "for _ in range(10): env.step(torch.rand(4, 4, generator=g) * 2 - 1)\n"
    "print(backend.NAME); print(json.dumps(env.sim.raw_state().flatten().tolist()))\n"
)


def _run(code: str, backend: str | None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "AERIALPUSH_KERNEL_BACKEND"}
    if backend is not None:
        env["AERIALPUSH_KERNEL_BACKEND"] = backend
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=900
    )


def test_the_default_backend_is_taichi():
    from aerialpush.kernels import backend

    if "AERIALPUSH_KERNEL_BACKEND" not in os.environ:
        assert backend.NAME == "taichi" and backend.ti.__name__ == "taichi"


def test_an_unknown_backend_is_an_error_naming_the_choices():
    result = _run("import aerialpush.kernels.backend", "jax")
    assert result.returncode != 0
    assert "AERIALPUSH_KERNEL_BACKEND must be one of taichi, quadrants, got 'jax'" in result.stderr


@pytest.mark.slow  # compiles every kernel under both backends (a few minutes)
@pytest.mark.skipif(importlib.util.find_spec("quadrants") is None, reason="quadrants not installed")
def test_quadrants_reproduces_the_taichi_trajectory():
    taichi, quadrants = _run(STATE_AFTER_STEPS, "taichi"), _run(STATE_AFTER_STEPS, "quadrants")
    assert taichi.returncode == 0, taichi.stderr[-2000:]
    assert quadrants.returncode == 0, quadrants.stderr[-2000:]
    name_t, state_t = taichi.stdout.strip().splitlines()[-2:]
    name_q, state_q = quadrants.stdout.strip().splitlines()[-2:]
    assert (name_t, name_q) == ("taichi", "quadrants")
    a, b = json.loads(state_t), json.loads(state_q)
    assert (
        max(abs(x - y) for x, y in zip(a, b, strict=True)) < 1e-4
    )  # m, m/s, after 1 s (later, contacts amplify rounding)
