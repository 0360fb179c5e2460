"""Cost of the differentiable rollouts: forward, backward, and `Simulator.step` for comparison.

1 s (200 substeps of 5 ms) of N envs, float32: `--rollout cube`, cubes sliding under an external
push (`rollout_cube`, the push's kernels without the vehicle), or `--rollout push`, the vehicle
pushing the cube with its arm at 0.3 m/s from the identify push's start (`rollout_push`,
checkpointed segments of `--segment` substeps, default the rollout's: its backward pass reruns
every segment but the last, then the reverse pass). Warm (the first call compiles and is
reported on its own). The bytes of the time-indexed state and of every field of the kernels
(adjoints included) are reported, and the process's peak RSS.
Writes bench/results/diff_speed[_push].json.

    python bench/diff_speed.py [--rollout cube|push] [--envs 256] [--substeps 200] [--repeats 5]
                               [--segment K]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import time
from pathlib import Path

import torch

import aerialpush as ap
from aerialpush.diff import rollout_cube, rollout_push
from aerialpush.diff.cube import cube_rollout_kernels
from aerialpush.diff.push import DEFAULT_SEGMENT, push_rollout_kernels
from aerialpush.identify import PushProfile

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--substeps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--rollout", choices=["cube", "push"], default="cube")
    parser.add_argument("--segment", type=int, default=DEFAULT_SEGMENT, help="push: substeps")
    args = parser.parse_args()
    if args.rollout == "push":
        return measure_push(args)
    n, s = args.envs, args.substeps
    sim = ap.Simulator(n)
    start = sim.start_state()[1].repeat(n, 1)
    start[:, 7] = 0.3
    mu = torch.full((n,), 0.3, requires_grad=True)
    force = torch.zeros(s, n, 3)
    force[:, :, 0] = 1.0
    force.requires_grad_(True)
    forward, backward = time_rollout(
        lambda: rollout_cube(start, force, mu), lambda traj: traj[-1, :, 0].sum(), args.repeats
    )
    sim.set_state(object_vel=torch.tensor([0.3, 0.0, 0.0]))
    sim.set_object_force(torch.tensor([1.0, 0.0, 0.0]))
    sim.set_friction(0.3)
    steps = time_simulator(sim, s, args.repeats)
    # the push's packed state (the vehicle parked) per field substep and env, and its adjoints; f32
    field_substeps = min(s, DEFAULT_SEGMENT) + 1
    write(
        args, forward, backward, steps, 2 * field_substeps * n * 30 * 4, "diff_speed.json",
        all_fields=field_bytes(cube_rollout_kernels(n)),
    )  # fmt: skip


def measure_push(args) -> None:
    n, s = args.envs, args.substeps
    sim = ap.Simulator(n)
    sim.set_friction(0.3)
    cube = sim.raw_state()[:, 1].clone()
    vehicle = PushProfile().vehicle_start(sim.params, cube[:, :2], sim.assets.vehicle_start[2])
    sim.set_state(vehicle_pos=vehicle[:, :3])
    start = sim.raw_state().clone()
    thrust = sim.state().rotor_thrust.clone()
    mu = torch.full((n,), 0.3, requires_grad=True)
    command = torch.tensor([0.3, 0.0, 0.0, 0.0]).repeat(s, n, 1).requires_grad_(True)
    forward, backward = time_rollout(
        lambda: rollout_push(start[:, 0], thrust, start[:, 1], command, mu, segment=args.segment),
        lambda traj: traj.object[-1, :, 0].sum(),
        args.repeats,
    )
    sim.command_velocity(command[0, :, :3].detach(), yaw_rate=torch.zeros(n))
    steps = time_simulator(sim, s, args.repeats)
    # two bodies' 13 values and 4 rotor thrusts per field substep and env, and their adjoints; f32
    field_substeps = min(s, args.segment) + 1
    kernels = push_rollout_kernels(n, args.segment)
    write(
        args, forward, backward, steps, 2 * field_substeps * n * 30 * 4, "diff_speed_push.json",
        all_fields=field_bytes(kernels),
    )  # fmt: skip


def field_bytes(owner) -> int:
    """Bytes of every Taichi field an object holds (their adjoints included), through the
    objects it holds (e.g. a PushRollout's solver rows and contact topology)."""
    total = 0
    for value in vars(owner).values():
        if hasattr(value, "to_numpy") and hasattr(value, "snode"):  # a Taichi field
            for f in (value, getattr(value, "grad", None)):
                try:
                    arrays = f.to_numpy()
                except AttributeError:  # None, or a field without an adjoint
                    continue
                total += _nbytes(arrays)
        elif hasattr(value, "__dict__") and type(value).__module__.startswith("aerialpush"):
            total += field_bytes(value)
    return total


def _nbytes(array) -> int:
    if isinstance(array, dict):
        return sum(_nbytes(a) for a in array.values())
    return array.nbytes


def time_rollout(run, loss, repeats: int) -> tuple[list[float], list[float]]:
    """Wall seconds of `repeats + 1` forward passes `run()` and backward passes of `loss(traj)`
    (the first of each includes compiling)."""
    forward, backward = [], []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        traj = run()
        t1 = time.perf_counter()
        loss(traj).backward()
        t2 = time.perf_counter()
        forward.append(t1 - t0)
        backward.append(t2 - t1)
    return forward, backward


def time_simulator(sim: ap.Simulator, substeps: int, repeats: int) -> list[float]:
    """Wall seconds of `repeats` calls of `sim.step(substeps)` (after one warm-up substep)."""
    sim.step(1)
    steps = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.step(substeps)
        sim.raw_state()
        steps.append(time.perf_counter() - t0)
    return steps


def write(args, forward, backward, steps, state_bytes: int, name: str, all_fields=None) -> None:
    n, s = args.envs, args.substeps
    fwd, bwd, step = (statistics.median(x) for x in (forward[1:], backward[1:], steps))
    result = {
        "rollout": args.rollout,
        "envs": n,
        "substeps": s,
        "segment": args.segment if args.rollout == "push" else s,
        "forward_s": fwd,
        "backward_s": bwd,
        "backward_over_forward": bwd / fwd,
        "simulator_step_s": step,
        "backward_over_simulator_step": bwd / step,
        "first_call_s (compiles)": {"forward": forward[0], "backward": backward[0]},
        "state_field_bytes": state_bytes,
        **({} if all_fields is None else {"all_field_bytes": all_fields}),
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
        "load_average": os.getloadavg(),
    }
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / name).write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
