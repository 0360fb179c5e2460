"""The kernel runtime: env-steps/s of PushEnv under each kernel backend (Taichi, Quadrants) and
thread count, each setting in its own process (a process holds one kernel runtime), alternating
over repeats so that both see the same load; plus the time to the first step (compilation) and
whether the backend reproduces Taichi's trajectory (the final raw state of a fixed random-action
run, max abs difference). Writes bench/results/kernel_runtime.{json,md}.

    python bench/kernel_runtime.py [--backends taichi quadrants] [--threads 1 2] [--repeats 2]
        [--envs 64 1024] [--depth-envs 256] [--seconds 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
CHECK_ENVS, CHECK_STEPS = 16, 50  # the trajectory compared between backends


def measure(envs: list[int], depth_envs: int, seconds: float, threads: int, state_out: str) -> dict:
    """In this process: first-step time, throughput state-only and with depth, the check state."""
    start = time.perf_counter()
    import torch
    from aerialpush.kernels import backend
    from throughput import measure_env

    import aerialpush as ap

    torch.set_num_threads(threads)
    sim = ap.SimConfig(cpu_threads=threads)
    env = ap.PushEnv(ap.EnvConfig(num_envs=CHECK_ENVS, depth=False, seed=0, sim=sim))
    g = torch.Generator().manual_seed(0)
    env.reset()
    env.step(torch.zeros(CHECK_ENVS, 4))
    first_step_s = time.perf_counter() - start
    for _ in range(CHECK_STEPS):
        env.step(torch.rand(CHECK_ENVS, 4, generator=g) * 2 - 1)
    torch.save(env.sim.raw_state().clone(), state_out)
    state = {n: measure_env(n, False, seconds, sim) for n in envs}
    depth = measure_env(depth_envs, True, seconds, sim) if depth_envs else None
    return {
        "backend": backend.NAME,
        "threads": threads,
        "first_step_s": first_step_s,
        "state": state,
        "depth": depth,
    }


def run_one(backend: str, threads: int, args, state_out: str) -> dict:
    cmd = [sys.executable, __file__, "--one", "--threads", str(threads), "--state-out", state_out]
    cmd += ["--envs", *map(str, args.envs), "--depth-envs", str(args.depth_envs)]
    cmd += ["--seconds", str(args.seconds)]
    env = {**os.environ, "AERIALPUSH_KERNEL_BACKEND": backend, "OMP_NUM_THREADS": str(threads)}
    out = subprocess.run(cmd, check=True, capture_output=True, text=True, env=env)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backends", nargs="+", default=["taichi", "quadrants"])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--envs", type=int, nargs="+", default=[64, 1024])
    parser.add_argument("--depth-envs", type=int, default=256, help="0: no depth measurement")
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--one", action="store_true", help="measure one setting in this process")
    parser.add_argument("--state-out", help="with --one: where the check state is saved")
    args = parser.parse_args()
    if args.one:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        row = measure(args.envs, args.depth_envs, args.seconds, args.threads[0], args.state_out)
        print(json.dumps(row))
        return

    import torch

    rows, reference = [], None
    with tempfile.TemporaryDirectory() as tmp:
        for repeat in range(args.repeats):
            for backend in args.backends:
                for threads in args.threads:
                    path = str(Path(tmp) / f"{backend}-{threads}-{repeat}.pt")
                    row = run_one(backend, threads, args, path)
                    final = torch.load(path)
                    if reference is None:
                        reference = final  # the first setting's trajectory
                    row["max_abs_diff_to_first"] = float((final - reference).abs().max())
                    row["repeat"] = repeat
                    rows.append(row)
                    print(json.dumps(row), flush=True)
    load = os.getloadavg()
    result = {
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs",
        "load_average_at_end": load,
        "check": f"{CHECK_ENVS} envs, {CHECK_STEPS} env steps of seeded random actions",
        "rows": rows,
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "kernel_runtime.json").write_text(json.dumps(result, indent=2))
    lines = [
        f"{result['machine']}; load average at the end {load[0]:.2f}",
        "",
        "| backend | threads | repeat | first step (s) | "
        + "".join(f"env-steps/s, {n} envs (state) | " for n in args.envs)
        + f"env-steps/s, {args.depth_envs} envs (64x64 depth) | max abs diff to the first row |",
        "|---|---:|---:|---:|" + "---:|" * len(args.envs) + "---:|---:|",
    ]
    for r in rows:
        depth = f"{r['depth']['env_steps_per_s']:,.0f}" if r["depth"] else "-"
        state = "".join(f"{r['state'][str(n)]['env_steps_per_s']:,.0f} | " for n in args.envs)
        lines.append(
            f"| {r['backend']} | {r['threads']} | {r['repeat']} | {r['first_step_s']:.1f} | "
            f"{state}{depth} | {r['max_abs_diff_to_first']:.2e} |"
        )
    (RESULTS / "kernel_runtime.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
