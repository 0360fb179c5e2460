"""Where one env step's time goes: contact solver sweeps and the rest of the physics substep (at
hover), then, under random actions, the physics, the depth render and the rest of `PushEnv.step`
(the task logic, in its kernels and, for comparison, in the tests' torch reference,
tests/task/reference_task.py). Writes bench/results/profile.json.

    python bench/profile_step.py [--envs 1024] [--out bench/results/profile.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

import aerialpush as ap

RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(RESULTS.parents[1]))  # the repository root, for the tests' reference
from tests.task.reference_task import TorchTaskLogic  # noqa: E402


def _time(fn, repeats: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def _time_calls(obj, name: str, totals: dict, key: str) -> None:
    """Wrap obj.name so that the seconds spent in it accumulate in totals[key]."""
    inner = getattr(obj, name)

    def timed(*args, **kwargs):
        start = time.perf_counter()
        result = inner(*args, **kwargs)
        totals[key] += time.perf_counter() - start
        return result

    setattr(obj, name, timed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", type=Path, default=RESULTS / "profile.json")
    args = parser.parse_args()
    torch.set_num_threads(2)
    n = args.envs
    out = {"num_envs": n, "physics_ms_per_env_step": {}}
    # physics only (vehicle hovering, cube resting on the table: one 4-point manifold per env)
    for iterations in (1, 2, 4, 8):
        sim = ap.Simulator(n, ap.SimConfig(solver_iterations=iterations))
        sim.command_velocity(torch.zeros(3))
        ms = 1000 * _time(lambda sim=sim: sim.step(20), args.repeats)
        out["physics_ms_per_env_step"][iterations] = ms
        print(f"solver sweeps {iterations}: {ms:.2f} ms per RL step of {n} envs", flush=True)
    t1, t8 = out["physics_ms_per_env_step"][1], out["physics_ms_per_env_step"][8]
    per_sweep = (t8 - t1) / 7
    out["ns_per_env_substep_per_sweep"] = 1e6 * per_sweep / (20 * n)
    out["ns_per_env_substep_without_solver_sweeps"] = 1e6 * (t1 - per_sweep) / (20 * n)
    # the full env step under random actions, split by timing the physics and the render inside it
    cases = {"state": (False, False), "state_torch_task": (False, True), "depth": (True, False)}
    for key, (depth, torch_task) in cases.items():
        env = ap.PushEnv(ap.EnvConfig(num_envs=n, depth=depth, seed=0))
        if torch_task:
            env.task_logic = TorchTaskLogic.of(env)
        parts = {"physics": 0.0, "render": 0.0}
        _time_calls(env.sim, "step", parts, "physics")
        _time_calls(env.sim, "render_depth", parts, "render")
        g = torch.Generator().manual_seed(0)
        env.reset()
        for _ in range(10):  # compile, and leave the start state
            env.step(torch.rand(n, 4, generator=g) * 2 - 1)
        parts["physics"] = parts["render"] = 0.0
        steps = max(5, args.repeats // 2)
        start = time.perf_counter()
        for _ in range(steps):
            env.step(torch.rand(n, 4, generator=g) * 2 - 1)
        total = 1000 * (time.perf_counter() - start) / steps
        out[f"random_actions_{key}"] = {
            "env_step_ms": total,
            "physics_ms": 1000 * parts["physics"] / steps,
            "render_ms": 1000 * parts["render"] / steps,
            "task_logic_ms": total - 1000 * (parts["physics"] + parts["render"]) / steps,
        }
        if depth:
            out["rays_per_s"] = n * 64 * 64 / (parts["render"] / steps)
        print(key, json.dumps(out[f"random_actions_{key}"]), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
