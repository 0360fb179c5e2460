"""Cost of running the env's forward physics on the differentiable rollout's kernels.

The same scene, envs and substeps through (a) `Simulator.step` (the forward step: one fused
kernel launch for all substeps, every contact pair of the scene) and (b) the differentiable
push rollout's forward pass (`rollout_push` under `torch.no_grad()`: time-indexed fields,
checkpointed segments of K substeps, one `PushRollout.run` launch per segment), at the segment
lengths a forward-only use would pick. Two scenes, float32, the default 5 ms substep: `hover`
(the vehicle hovering at its start, the cube resting on the table) and `push` (the vehicle
pushing the cube with its arm at 0.3 m/s from the identify push's start, as
bench/diff_speed.py --rollout push). One Taichi thread and one torch thread throughout.

Speed: one process per scene and number of envs holds both paths; each is warmed up once (the
first call compiles and is reported on its own), then `--repeats` rounds time every path in
turn from the same start state, so that a drift of the machine's speed reaches all paths of a
round alike (the ratios to `Simulator.step` are taken per round). Before each round the process
waits until the 1-minute load average is below `--load-below` (at most `--max-wait` s) and
records it. Each path is timed as one call of S substeps ("whole") and as the env calls it, S /
20 calls of 20 substeps (one 0.1 s env step each, the rollout chained from the previous call's
last state; `Simulator.step(20)` and `raw_state()` per env step). Also reported: the time inside
the segments' `PushRollout.run` launches, the unsupported-contact count and the final state's
difference from `Simulator.step`.

Memory: one fresh process per number of envs and path (the push scene, both call patterns run
once) reports its peak RSS and the bytes of its fields: the forward step's `World`, the
rollout's time-indexed fields with and without their adjoints (every field of the kernels
object, counted as bench/diff_speed.py does).

Contacts: how often the RL env (PushEnv under uniform random actions, as bench/throughput.py)
meets contact pairs that the differentiable rollout does not simulate.

Writes bench/results/solver_merge.json.

    python bench/solver_merge.py [--envs 256 1024] [--substeps 200] [--segments 1 10 20 200]
                                 [--repeats 5] [--scenes hover push] [--load-below 1.3]
                                 [--max-wait 1800] [--env-contacts 256 500]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from diff_speed import _nbytes, field_bytes  # noqa: E402  (diff_speed.py's field counts)

import aerialpush as ap  # noqa: E402
from aerialpush.diff import rollout_push  # noqa: E402
from aerialpush.diff.push import push_rollout_kernels  # noqa: E402
from aerialpush.identify import PushProfile  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"
ENV_STEP = 20  # substeps per env step (0.1 s at 5 ms)
FRICTION = 0.3
PUSH_SPEED = 0.3  # m/s, the push scene's velocity command along x
STATE_COLUMNS = {"pos": (0, 3), "quat": (3, 7), "vel": (7, 10), "omega": (10, 13)}


def peak_rss() -> int:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def scene_start(sim: ap.Simulator, scene: str, n: int, s: int):
    """The scene's start for n envs: (state [N, 2, 13], rotor thrusts [N, 4], commands
    [S, N, 4] velocity mode), from the simulator `sim` (of any number of envs)."""
    sim.reset()
    state = sim.raw_state()[:1].clone().repeat(n, 1, 1)
    thrust = sim.state().rotor_thrust[:1].clone().repeat(n, 1)
    speed = 0.0
    if scene == "push":
        vehicle = PushProfile().vehicle_start(
            sim.params, state[:, 1, :2], sim.assets.vehicle_start[2]
        )
        state[:, 0, :3] = vehicle[:, :3]
        speed = PUSH_SPEED
    command = torch.tensor([speed, 0.0, 0.0, 0.0]).repeat(s, n, 1)
    return state, thrust, command


def field_bytes_primal(owner) -> int:
    """Bytes of every Taichi field an object holds, without their adjoints (what a forward-only
    use of the same kernels would allocate)."""
    total = 0
    for value in vars(owner).values():
        if hasattr(value, "to_numpy") and hasattr(value, "snode"):
            total += _nbytes(value.to_numpy())
        elif hasattr(value, "__dict__") and type(value).__module__.startswith("aerialpush"):
            total += field_bytes_primal(value)
    return total


# ------------------------------------------------------------------ the two paths
class StepPath:
    """`Simulator.step` from the scene's start."""

    name = "step"
    segment = None

    def __init__(self, sim: ap.Simulator, state, thrust, command):
        self.sim, self.state, self.thrust, self.command = sim, state, thrust, command
        self.substeps = command.shape[0]

    def setup(self) -> None:
        values = {
            f"{body}_{name}": self.state[:, k, a:b]
            for k, body in enumerate(("vehicle", "object"))
            for name, (a, b) in STATE_COLUMNS.items()
        }
        self.sim.set_state(rotor_thrust=self.thrust, **values)
        self.sim.command_velocity(self.command[0, :, :3], yaw_rate=self.command[0, :, 3])

    def whole(self) -> None:
        self.sim.step(self.substeps)
        self.sim.raw_state()

    def env_steps(self) -> None:
        for _ in range(self.substeps // ENV_STEP):
            self.sim.step(ENV_STEP)
            self.sim.raw_state()

    def final(self) -> torch.Tensor:
        """[N, 2, 13] after `whole` from the start."""
        self.setup()
        self.whole()
        return self.sim.raw_state().clone()


class DiffPath:
    """`rollout_push` under torch.no_grad() with segments of `segment` substeps; the time inside
    `PushRollout.run` is summed in `in_run`."""

    name = "diff"

    def __init__(self, sim: ap.Simulator, cfg, segment: int, state, thrust, command):
        self.sim, self.cfg, self.segment = sim, cfg, segment
        self.state, self.thrust, self.command = state, thrust, command
        n = state.shape[0]
        self.mu = torch.full((n,), FRICTION)
        self.kernels = push_rollout_kernels(n, segment, cfg, sim.assets)
        self.in_run = 0.0
        self.unsupported = 0
        inner = self.kernels.run

        def run(*args):
            t0 = time.perf_counter()
            inner(*args)
            self.in_run += time.perf_counter() - t0

        self.kernels.run = run

    def setup(self) -> None:
        self.in_run = 0.0
        self.unsupported = 0

    def _roll(self, vehicle, rotors, cube, command):
        with torch.no_grad():
            traj = rollout_push(
                vehicle, rotors, cube, command, self.mu, sim=self.cfg, assets=self.sim.assets,
                segment=self.segment, on_unsupported="report",
            )  # fmt: skip
        self.unsupported += int(traj.unsupported.sum())
        return traj

    def whole(self):
        return self._roll(self.state[:, 0], self.thrust, self.state[:, 1], self.command)

    def env_steps(self) -> None:
        vehicle, rotors, cube = self.state[:, 0], self.thrust, self.state[:, 1]
        for j in range(self.command.shape[0] // ENV_STEP):
            command = self.command[j * ENV_STEP : (j + 1) * ENV_STEP]
            traj = self._roll(vehicle, rotors, cube, command)
            vehicle, rotors, cube = traj.vehicle[-1], traj.rotor_thrust[-1], traj.object[-1]

    def final(self) -> torch.Tensor:
        self.setup()
        traj = self.whole()
        return torch.stack([traj.vehicle[-1], traj.object[-1]], 1)


def make_paths(scene: str, n: int, s: int, segments: list[int], step_envs: int | None = None):
    cfg = ap.SimConfig(cpu_threads=1)
    sim = ap.Simulator(n if step_envs is None else step_envs, cfg)
    sim.set_friction(FRICTION)
    state, thrust, command = scene_start(sim, scene, n, s)
    paths = [StepPath(sim, state, thrust, command)] if step_envs is None else []
    return paths + [DiffPath(sim, cfg, k, state, thrust, command) for k in segments]


# ------------------------------------------------------------------ the child processes
def wait_for_load(limit: float, max_wait: float) -> dict:
    """Sleep until the 1-minute load average is below `limit` (at most `max_wait` s)."""
    t0 = time.monotonic()
    while os.getloadavg()[0] >= limit and time.monotonic() - t0 < max_wait:
        time.sleep(5)
    return {
        "waited_s": round(time.monotonic() - t0, 1),
        "below_limit": os.getloadavg()[0] < limit,
        "load_average_at_start": os.getloadavg(),
    }


def measure_speed(args) -> dict:
    """Every path of one scene and number of envs, in rounds (see the module's docstring)."""
    paths = make_paths(args.scene, args.n, args.substeps, args.segments)
    out = {}
    for path in paths:  # compile and warm up
        key = f"{path.name}-{path.segment}"
        path.setup()
        t0 = time.perf_counter()
        path.whole()
        t1 = time.perf_counter()
        path.setup()
        path.env_steps()
        out[key] = {
            "path": path.name,
            "segment": path.segment,
            "first_call_s (compiles)": t1 - t0,
            "env_steps_first_call_s": time.perf_counter() - t1,
            "whole_s": [],
            "env_steps_s": [],
        }
        if path.name == "diff":
            out[key].update(in_run_whole_s=[], in_run_env_steps_s=[], unsupported_substeps=0)
    reference = paths[0].final()
    for path in paths[1:]:
        diff = (path.final() - reference).abs()
        row = out[f"{path.name}-{path.segment}"]
        row["final_position_max_diff_m"] = float(diff[..., :3].max())
        row["final_state_max_diff"] = float(diff.max())
    rounds = []
    for _ in range(args.repeats):
        load = wait_for_load(args.load_below, args.max_wait)
        for path in paths:
            row = out[f"{path.name}-{path.segment}"]
            for kind, call in (("whole", path.whole), ("env_steps", path.env_steps)):
                path.setup()
                t0 = time.perf_counter()
                call()
                row[f"{kind}_s"].append(time.perf_counter() - t0)
                if path.name == "diff":
                    row[f"in_run_{kind}_s"].append(path.in_run)
                    row["unsupported_substeps"] += path.unsupported
        rounds.append({**load, "load_average_at_end": os.getloadavg()})
    return {"paths": list(out.values()), "rounds": rounds}


def measure_memory(args) -> dict:
    """Peak RSS and field bytes of one path (the push scene, each call pattern run once)."""
    segments = [] if args.k == 0 else [args.k]
    paths = make_paths("push", args.n, args.substeps, segments, None if args.k == 0 else 1)
    (path,) = paths
    rss_before = peak_rss()
    path.setup()
    path.whole()
    path.setup()
    path.env_steps()
    result = {"peak_rss_bytes": peak_rss(), "peak_rss_before_run_bytes": rss_before}
    if path.name == "step":
        result["world_field_bytes"] = field_bytes(path.sim.world)
    else:
        n, k = args.n, args.k
        result["time_indexed_field_bytes (with adjoints)"] = field_bytes(path.kernels)
        result["time_indexed_field_bytes (without adjoints)"] = field_bytes_primal(path.kernels)
        result["state_field_bytes (without adjoints)"] = (k + 1) * n * 30 * 4
        result["returned_trajectory_bytes"] = (args.substeps + 1) * n * 30 * 4
    return result


def measure_env_contacts(n: int, steps: int) -> dict:
    """How often the RL env meets contacts the differentiable rollout does not simulate: PushEnv
    (alternating task) under uniform random actions (as bench/throughput.py) for `steps` env
    steps of n envs, its episodes reset as they end; the share of env steps whose contact flags
    (a manifold that carried a normal impulse at any of the step's substeps) include each pair."""
    from aerialpush.sim.simulator import Touch

    cfg = ap.EnvConfig(num_envs=n, depth=False, seed=0, sim=ap.SimConfig(cpu_threads=1))
    env = ap.PushEnv(cfg)
    g = torch.Generator().manual_seed(0)
    env.reset()
    counts = torch.zeros(len(Touch), dtype=torch.int64)
    unsupported = 0
    for _ in range(steps):
        env.step(torch.rand(n, 4, generator=g) * 2 - 1)
        touch = env.sim.state_touch().bool()
        counts += touch.sum(0)
        other = touch[:, [Touch.VEHICLE_TABLE, Touch.VEHICLE_ROOM, Touch.OBJECT_ROOM]]
        unsupported += int(other.any(1).sum())
    total = n * steps
    return {
        "envs": n,
        "env_steps": total,
        "share_with_flag": {t.name.lower(): int(counts[t]) / total for t in Touch},
        "share_with_unsupported_pair": unsupported / total,
        "note": "vehicle-table, vehicle-room and object-room flags are pairs the differentiable "
        "rollout does not simulate; the feet on the cube and the cube on the table's edge are "
        "not told apart by the flags (a lower bound)",
    }


def child(args) -> None:
    torch.set_num_threads(1)
    if args.mode == "speed":
        result = measure_speed(args)
    elif args.mode == "memory":
        result = measure_memory(args)
    else:
        result = measure_env_contacts(args.n, args.k)
    Path(args.child_out).write_text(json.dumps(result))


# ------------------------------------------------------------------ the parent
def summary(seconds: list[float]) -> dict:
    return {"min_s": min(seconds), "median_s": statistics.median(seconds)}


def model_name() -> str:
    try:
        text = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return platform.processor() or platform.machine()
    for line in text.splitlines():
        if line.startswith("Model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def run_child(tmp: str, name: str, options: list[str]) -> dict:
    out = Path(tmp) / f"{name}.json"
    subprocess.run([sys.executable, __file__, "--child-out", str(out), *options], check=True)
    return json.loads(out.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[256, 1024])
    parser.add_argument("--substeps", type=int, default=200)
    parser.add_argument("--segments", type=int, nargs="+", default=[1, 10, 20, 200])
    parser.add_argument("--repeats", type=int, default=5, help="rounds")
    parser.add_argument("--scenes", nargs="+", choices=["hover", "push"], default=["hover", "push"])
    parser.add_argument("--load-below", type=float, default=1.3)
    parser.add_argument("--max-wait", type=float, default=1800.0, help="s per round")
    parser.add_argument("--env-contacts", type=int, nargs=2, default=[256, 500],
                        metavar=("ENVS", "STEPS"), help="0 0: skip that measurement")  # fmt: skip
    parser.add_argument("--out", type=Path, default=RESULTS / "solver_merge.json")
    # one measurement (run by the parent in a fresh process)
    parser.add_argument("--child-out", help=argparse.SUPPRESS)
    parser.add_argument("--mode", choices=["speed", "memory", "env"], help=argparse.SUPPRESS)
    parser.add_argument("--scene", help=argparse.SUPPRESS)
    parser.add_argument("--n", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--k", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_out:
        return child(args)
    if args.substeps % ENV_STEP:
        parser.error(f"--substeps must be a multiple of {ENV_STEP}")
    common = ["--substeps", str(args.substeps), "--repeats", str(args.repeats)]
    common += ["--load-below", str(args.load_below), "--max-wait", str(args.max_wait)]
    memory, speed, contacts = [], [], None
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.envs:
            for k in [0, *args.segments]:
                options = ["--mode", "memory", "--n", str(n), "--k", str(k), *common]
                row = {"envs": n, "path": "step" if k == 0 else "diff", "segment": k or None}
                row.update(run_child(tmp, f"memory-{n}-{k}", options))
                memory.append(row)
                print(json.dumps(row), flush=True)
        for scene in args.scenes:
            for n in args.envs:
                options = ["--mode", "speed", "--scene", scene, "--n", str(n), *common]
                options += ["--segments", *map(str, args.segments)]
                result = run_child(tmp, f"speed-{scene}-{n}", options)
                step = result["paths"][0]
                for row in result["paths"]:
                    for kind in ("whole", "env_steps"):
                        row[kind] = summary(row[f"{kind}_s"])
                        ratios = [
                            a / b for a, b in zip(row[f"{kind}_s"], step[f"{kind}_s"], strict=True)
                        ]
                        row[kind]["over_step_per_round"] = {
                            "median": statistics.median(ratios),
                            "min": min(ratios),
                            "max": max(ratios),
                        }
                speed.append({"scene": scene, "envs": n, **result})
                print(json.dumps({"scene": scene, "envs": n, "rounds": result["rounds"]}))
                for row in result["paths"]:
                    print(
                        json.dumps({k: row[k] for k in ("path", "segment", "whole", "env_steps")})
                    )
        envs, steps = args.env_contacts
        if envs > 0 and steps > 0:
            options = ["--mode", "env", "--n", str(envs), "--k", str(steps)]
            contacts = run_child(tmp, "env", options)
            print(json.dumps(contacts), flush=True)
    result = {
        "machine": {
            "model_name": model_name(),
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "taichi_threads": 1,
            "torch_threads": 1,
            "torch": torch.__version__,
        },
        "substeps": args.substeps,
        "substep_s": ap.SimConfig().substep,
        "env_step_substeps": ENV_STEP,
        "friction": FRICTION,
        "push_speed_m_s": PUSH_SPEED,
        "rounds": args.repeats,
        "load_below": args.load_below,
        "speed": speed,
        "memory": memory,
        "env_contacts": contacts,
    }
    args.out.parent.mkdir(exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
