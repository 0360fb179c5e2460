"""What `SimConfig(optimize_kernels=True)` (Taichi's advanced IR optimisation) buys: env-steps/s
of PushEnv under random actions, with and without it, each setting in its own process (Taichi is
initialised once per process), alternating over repeats; plus the time to the first step
(compilation). Writes bench/results/optimize_kernels.json.

    python bench/optimize_kernels.py [--envs 1024] [--seconds 5] [--repeats 2] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def measure(optimize: bool, num_envs: int, seconds: float, threads: int) -> dict:
    start = time.perf_counter()
    import torch
    from throughput import measure_env

    import aerialpush as ap

    sim = ap.SimConfig(cpu_threads=threads, optimize_kernels=optimize)
    env = ap.PushEnv(ap.EnvConfig(num_envs=1, depth=False, sim=sim))
    env.reset()
    env.step(torch.zeros(1, 4))
    first_step_s = time.perf_counter() - start
    row = measure_env(num_envs, False, seconds, sim)
    return {"optimize_kernels": optimize, "first_step_s": first_step_s, **row}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=1024)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--one", choices=("on", "off"), help="measure one setting in this process")
    args = parser.parse_args()
    if args.one:
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        print(json.dumps(measure(args.one == "on", args.envs, args.seconds, args.threads)))
        return
    rows = []
    for _ in range(args.repeats):
        for setting in ("off", "on"):
            cmd = [sys.executable, __file__, "--one", setting, "--envs", str(args.envs)]
            cmd += ["--seconds", str(args.seconds), "--threads", str(args.threads)]
            out = subprocess.run(cmd, check=True, capture_output=True, text=True)
            rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(rows[-1], flush=True)
    RESULTS.mkdir(exist_ok=True)
    machine = f"{platform.machine()}, {args.threads} Taichi threads"
    (RESULTS / "optimize_kernels.json").write_text(
        json.dumps({"machine": machine, "rows": rows}, indent=2)
    )


if __name__ == "__main__":
    main()
