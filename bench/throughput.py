"""Env-steps per second of PushEnv vs the number of envs, with and without depth, next to MuJoCo.

Measures, on this machine, `PushEnv.step` under uniform random actions (physics, task logic and,
when enabled, the 64x64 depth render) for N in 64..4096, and the same scene in MuJoCo (rollout
module, same substep, 2 threads). Writes bench/results/throughput.json and .md.

    python bench/throughput.py [--envs 64 256 1024 4096] [--seconds 3]
    python bench/throughput.py --arch cuda --envs 4096 16384 65536 --no-mujoco
        # the CUDA backend: writes bench/results/throughput_cuda.{json,md}
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

import aerialpush as ap  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def measure_env(num_envs: int, depth: bool, seconds: float, sim: ap.SimConfig) -> dict:
    env = ap.PushEnv(ap.EnvConfig(num_envs=num_envs, depth=depth, depth_size=64, seed=0, sim=sim))
    g = torch.Generator(device=env.device).manual_seed(0)
    env.reset()
    for _ in range(3):  # compile and warm up
        env.step(torch.rand(num_envs, 4, generator=g, device=env.device) * 2 - 1)
    _synchronise(env.device)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(torch.rand(num_envs, 4, generator=g, device=env.device) * 2 - 1)
        steps += 1
    _synchronise(env.device)
    wall = time.perf_counter() - start
    env_steps_per_s = num_envs * steps / wall
    return {
        "num_envs": num_envs,
        "depth": depth,
        "env_steps_per_s": env_steps_per_s,
        "sim_seconds_per_wall_s": env_steps_per_s * env.config.control_dt,
        "ms_per_step": 1000 * wall / steps,
    }


def _synchronise(device) -> None:
    """Wait for queued GPU work (Taichi's and torch's) before reading the clock."""
    if torch.device(device).type == "cuda":
        from aerialpush.kernels.backend import ti

        ti.sync()
        torch.cuda.synchronize()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[64, 256, 1024, 4096])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--no-mujoco", action="store_true")
    parser.add_argument("--arch", choices=["cpu", "cuda"], default="cpu", help="Taichi backend")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    sim = ap.SimConfig(cpu_threads=args.threads, arch=args.arch)
    rows = []
    for depth in (False, True):
        for n in args.envs:
            row = measure_env(n, depth, args.seconds, sim)
            rows.append(row)
            print(json.dumps(row), flush=True)
    peers = []
    if not args.no_mujoco:
        from mujoco_peer import measure_mujoco

        for n in args.envs:
            peer = measure_mujoco(n, sim.substep, sim_seconds=2.0, threads=args.threads)
            peers.append(peer)
            print(json.dumps(peer), flush=True)
    result = {
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": os.cpu_count(),
            "threads": args.threads,
            "torch": torch.__version__,
            "arch": args.arch,
            "gpu": torch.cuda.get_device_name() if args.arch == "cuda" else None,
        },
        "substep_s": sim.substep,
        "aerialpush": rows,
        "mujoco": peers,
    }
    ratio = {}
    for peer in peers:
        ours = next(r for r in rows if r["num_envs"] == peer["num_envs"] and not r["depth"])
        ratio[peer["num_envs"]] = ours["sim_seconds_per_wall_s"] / peer["sim_seconds_per_wall_s"]
    result["ratio_to_mujoco_state_only"] = ratio
    RESULTS.mkdir(exist_ok=True)
    stem = "throughput" if args.arch == "cpu" else f"throughput_{args.arch}"
    (RESULTS / f"{stem}.json").write_text(json.dumps(result, indent=2))
    device = result["machine"]["gpu"] or platform.processor() or platform.machine()
    lines = [
        f"Substep {sim.substep * 1000:g} ms, {args.arch}, {args.threads} CPU threads, {device}",
        "",
        "| envs | env-steps/s (state) | env-steps/s (64x64 depth) | MuJoCo env-steps/s | ratio |",
        "|---:|---:|---:|---:|---:|",
    ]
    for n in args.envs:
        state = next(r for r in rows if r["num_envs"] == n and not r["depth"])
        depth = next(r for r in rows if r["num_envs"] == n and r["depth"])
        peer = next((p for p in peers if p["num_envs"] == n), None)
        mj = f"{peer['sim_seconds_per_wall_s'] / 0.1:,.0f}" if peer else "-"
        rt = f"{ratio[n]:.2f}x" if peer else "-"
        lines.append(
            f"| {n} | {state['env_steps_per_s']:,.0f} | {depth['env_steps_per_s']:,.0f} | {mj} | {rt} |"
        )
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
