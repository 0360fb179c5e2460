"""Where one env step's time goes: contact solver sweeps, the rest of the physics substep, the
torch task logic, and the depth render. Writes bench/results/profile.json.

    python bench/profile_step.py [--envs 1024]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

import aerialpush as ap

RESULTS = Path(__file__).resolve().parent / "results"


def _time(fn, repeats: int) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=20)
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
    # the full env step, state only and with depth
    for depth in (False, True):
        env = ap.PushEnv(ap.EnvConfig(num_envs=n, depth=depth, seed=0))
        env.reset()
        action = torch.zeros(n, 4)
        key = "env_step_ms_depth" if depth else "env_step_ms_state"
        out[key] = 1000 * _time(lambda env=env, a=action: env.step(a), max(3, args.repeats // 4))
        if depth:
            out["render_ms"] = 1000 * _time(
                lambda env=env: env.sim.render_depth(64), args.repeats // 4
            )
            out["rays_per_s"] = n * 64 * 64 / (out["render_ms"] / 1000)
        print(f"{key}: {out[key]:.2f} ms", flush=True)
    default = out["physics_ms_per_env_step"][ap.SimConfig().solver_iterations]
    out["task_logic_ms_per_env_step"] = out["env_step_ms_state"] - default
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "profile.json").write_text(json.dumps(out, indent=2))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
