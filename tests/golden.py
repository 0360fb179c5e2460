"""Golden trajectories: what the simulator, the env and a fixed-seed debug training produce.

Run as a script in its own process (Taichi and torch each on one thread, so the numbers do not
depend on the machine's core count):

    python tests/golden.py OUT.pt            # compute and save
    python tests/golden.py --write           # write tests/golden/golden-<this machine's model>.pt
    python tests/golden.py --arch cuda OUT.pt  # the same on the CUDA backend (tests/test_gpu.py)

Floating point results depend on the CPU: Taichi compiles for the host's instruction set and torch
dispatches its kernels by it (an AVX2 and an AVX-512 machine round differently, so did two AVX-512
CPU models of one vendor, and 200 steps of contact dynamics amplify one rounding step into
millimetres). So goldens are kept per machine signature (`machine_signature()`, with the CPU
model; a file named without the model serves the machines of its instruction set that have
none of their own). `tests/test_golden.py` recomputes them and compares bit for bit
with this machine's file; on a machine without one it compares the early, not yet chaotic,
quantities (`EARLY_KEYS`) with every recorded file within a tolerance. A change that alters
behaviour on purpose rewrites the files in the same commit and says why.
"""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import torch

GOLDEN_DIR = Path(__file__).parent / "golden"
FRICTIONS = (0.2, 0.4, 0.6, 0.8)
ENV_STEPS = 200
EARLY_STEP = 10  # env steps: the states here are compared across machines
TRAIN_UPDATES = 12
# keys compared across machines, with their absolute tolerance
EARLY_KEYS = {
    "alternating/raw_state_early": 1e-4,
    "random/raw_state_early": 1e-4,
    "train/first_losses": 1e-3,
}


def machine_signature(model: bool = True) -> str:
    """What the floating-point results depend on: CPU architecture, vendor, and the instruction
    set torch dispatches to (which follows the one Taichi's LLVM compiles for), e.g.
    'x86_64-AuthenticAMD-AVX2', and with `model` the CPU's family and model as well (two
    AVX-512 machines of one vendor were seen to round differently), e.g.
    'x86_64-AuthenticAMD-AVX512-f25m17'."""
    info = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            info.setdefault(key.strip(), value.strip())
    except OSError:
        pass
    vendor = info.get("vendor_id") or info.get("CPU implementer") or "unknown"
    capability = torch.backends.cpu.get_cpu_capability()
    signature = f"{platform.machine()}-{vendor}-{capability}"
    if model and "cpu family" in info and "model" in info:
        signature += f"-f{info['cpu family']}m{info['model']}"
    return signature.replace(" ", "_")


def golden_path(signature: str | None = None) -> Path:
    """This machine's golden file: the one of its CPU model if recorded, else the one of its
    architecture, vendor and instruction set (a file recorded before models were told apart);
    with `signature`, that signature's file."""
    if signature is not None:
        return GOLDEN_DIR / f"golden-{signature}.pt"
    own = GOLDEN_DIR / f"golden-{machine_signature()}.pt"
    coarse = GOLDEN_DIR / f"golden-{machine_signature(model=False)}.pt"
    return own if own.exists() or not coarse.exists() else coarse


def env_goldens(arch: str = "cpu") -> dict[str, torch.Tensor]:
    """States after 200 env steps of the scripted pusher with fixed action noise (both tasks,
    four frictions: the cube is pushed, so friction matters), the rewards along the way, and
    depth images from the vehicle camera and from a posed camera."""
    import aerialpush as ap
    from aerialpush.evaluation.policies import ScriptedPolicy

    out: dict[str, torch.Tensor] = {}
    for task in ("alternating", "random"):
        cfg = ap.EnvConfig(
            num_envs=len(FRICTIONS),
            task=task,
            friction=FRICTIONS,
            depth=True,
            depth_size=32,
            seed=5,
            eval_mode=True,
            sim=ap.SimConfig(cpu_threads=1, arch=arch),
        )
        env = ap.PushEnv(cfg)
        g = torch.Generator().manual_seed(11)
        obs = env.reset()
        policy = ScriptedPolicy(env)
        rewards, depths = [], []
        for t in range(ENV_STEPS):
            noise = (0.2 * torch.randn(env.num_envs, 4, generator=g)).to(env.device)
            obs = env.step((policy.act(obs) + noise).clamp(-1.0, 1.0))
            rewards.append(obs["reward"].clone())
            if t % 50 == 49:
                depths.append(obs["depth"].clone())
            if t == EARLY_STEP - 1:
                out[f"{task}/raw_state_early"] = env.sim.raw_state().clone()
        out[f"{task}/raw_state"] = env.sim.raw_state().clone()
        out[f"{task}/state_obs"] = obs["state"].clone()
        out[f"{task}/rewards"] = torch.stack(rewards)
        out[f"{task}/depth"] = torch.stack(depths)
        pose = torch.tensor([-1.5, -1.0, 1.6, 0.95, -0.05, 0.12, 0.28])
        pose[3:] /= pose[3:].norm()
        out[f"{task}/depth_posed"] = env.sim.render_depth(48, camera_pose=pose.to(env.device))
    return {key: value.cpu().clone() for key, value in out.items()}


def train_goldens(arch: str = "cpu") -> dict[str, torch.Tensor]:
    """Per-update losses of the debug preset (seed 0): prefill, then TRAIN_UPDATES updates."""
    import dataclasses

    from aerialpush.config import SimConfig
    from aerialpush.runs.train_config import preset
    from aerialpush.training.build import build_run

    config = preset("debug")
    sim = SimConfig(cpu_threads=1, arch=arch)
    config = dataclasses.replace(config, env=config.env.replace(sim=sim), device=arch)
    run = build_run(config)
    env, agent, trainer, generator = run.env, run.agent, run.trainer, run.generator
    trainer.prefill(
        config.prefill_steps,
        lambda obs: (torch.rand(env.num_envs, env.action_dim, generator=generator) * 2 - 1).to(
            env.device
        ),
    )
    keys = ("wm/loss", "wm/kl", "wm/reward", "wm/vector", "ac/return", "ac/value")
    rows = []
    while trainer.counters.updates < TRAIN_UPDATES:
        trainer.collect()
        trainer.update_credit += env.num_envs / trainer.train_every
        while trainer.update_credit >= 1.0:
            metrics = trainer.update()
            rows.append([float(metrics[k]) for k in keys])
            trainer.update_credit -= 1.0
    return {
        "train/losses": torch.tensor(rows[:TRAIN_UPDATES], dtype=torch.float64),
        "train/first_losses": torch.tensor(rows[0], dtype=torch.float64),
        "train/actions": agent.act(trainer.obs, explore=False).cpu().clone(),
    }


def compute(arch: str = "cpu") -> dict[str, torch.Tensor]:
    import aerialpush as ap

    torch.set_num_threads(1)
    ap.Simulator(1, ap.SimConfig(cpu_threads=1, arch=arch))  # one Taichi runtime for the process
    return {**env_goldens(arch), **train_goldens(arch)}


def main(argv: list[str]) -> None:
    arch = "cpu"
    if argv[:1] == ["--arch"] and len(argv) >= 2:
        arch, argv = argv[1], argv[2:]
    if argv == ["--write"] and arch == "cpu":
        target = golden_path(machine_signature())
        target.parent.mkdir(exist_ok=True)
    elif len(argv) == 1:
        target = Path(argv[0])
    else:
        raise SystemExit("usage: python tests/golden.py [--arch cpu|cuda] OUT.pt | --write")
    torch.save(compute(arch), target)


if __name__ == "__main__":
    main(sys.argv[1:])
