"""Training speed per preset: the time of one update (world model, then actor + critic), env
steps per second while training (collection + updates at the preset's train ratio), and the
peak resident memory. Each case runs in its own process (a clean peak-memory reading).

Besides the presets, `size1m-*` cases measure the reference point of the issue: a size1m-like
model (deter 512, hidden 64, 32x4 latents, units 64, CNN depth 4 as the reference's size1m;
`-cnn16`: depth 16), batch 16 x 64, imagination horizon 15 from
all 1024 states, with either actor gradient, state only or with 64x64 depth, in float32; `-bf16`
under bfloat16 autocast, `-256starts` imagining from the last 16 states of each sequence
(`cpu-compile-starts4`: the `cpu` preset compiled, imagining from the last 4).

    python bench/train_speed.py               # every case, writes bench/results/train_speed.{json,md}
    python bench/train_speed.py --case cpu    # one case, prints its JSON line
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from aerialpush.runs.train_config import model_size_block

RESULTS = Path(__file__).resolve().parent / "results"


SIZE1M = [
    # the reference's size1m: deter 512, hidden 64, 32 x 4 latents, units 64, CNN depth 4
    *model_size_block(512, 64, 32, 4, 64, 4),
    "agent.behavior.imagine_starts=0",
    "env.num_envs=16",
    "train_every=16",
]
DYNAMICS = "agent.behavior.actor_grad=dynamics"
REINFORCE = "agent.behavior.actor_grad=reinforce"
BF16 = "agent.precision=bf16"
SCAN_BF16 = "agent.world_model.scan_autocast=true"
STARTS_256 = "agent.behavior.imagine_starts=16"
STARTS_64 = "agent.behavior.imagine_starts=4"
OPTIONS = [
    "agent.world_model.two_hot_space=raw",
    "agent.behavior.two_hot_space=raw",
    "agent.behavior.replay_value_scale=0.3",
    "agent.world_model.vector_scale=running",
    "env.num_envs=64",
    "train_every=64",
]
TRAP_FIX = ["agent.world_model.reward_offset=9", "agent.world_model.learn_terminations=true"]
CASES: dict[str, tuple[str, list[str]]] = {
    "debug": ("debug", []),
    "cpu": ("cpu", []),
    "paper": ("paper", []),
    "paper-compile": ("paper", ["agent.compile=true"]),
    "cpu-bf16": ("cpu", [BF16]),
    # the whole update compiled by torch.compile (agent.compile), at the preset's threads (all
    # cores) and at one torch thread (two runs side by side)
    "cpu-compile": ("cpu", ["agent.compile=true"]),
    "cpu-1thread": ("cpu", ["torch_threads=1"]),
    "cpu-compile-1thread": ("cpu", ["agent.compile=true", "torch_threads=1"]),
    # and under bfloat16 autocast (the world model's scan stays float32)
    "cpu-compile-bf16": ("cpu", ["agent.compile=true", BF16]),
    "cpu-compile-bf16-1thread": ("cpu", ["agent.compile=true", BF16, "torch_threads=1"]),
    # and with the world model's posterior scan under the autocast too
    "cpu-compile-bf16-scan": ("cpu", ["agent.compile=true", BF16, SCAN_BF16]),
    "cpu-compile-bf16-scan-1thread": (
        "cpu",
        ["agent.compile=true", BF16, SCAN_BF16, "torch_threads=1"],
    ),
    # and imagining from the last 4 states of each sequence (64 starts, the preset's 256 / 4)
    "cpu-compile-starts4": ("cpu", ["agent.compile=true", STARTS_64]),
    "cpu-compile-starts4-1thread": ("cpu", ["agent.compile=true", STARTS_64, "torch_threads=1"]),
    "size1m-state-dynamics": ("cpu", [*SIZE1M, DYNAMICS]),
    "size1m-state-reinforce": ("cpu", [*SIZE1M, REINFORCE]),
    "size1m-depth-dynamics": ("cpu", [*SIZE1M, "env.depth=true", DYNAMICS]),
    "size1m-depth-reinforce": ("cpu", [*SIZE1M, "env.depth=true", REINFORCE]),
    # bfloat16 autocast (agent.precision=bf16)
    "size1m-state-reinforce-bf16": ("cpu", [*SIZE1M, REINFORCE, BF16]),
    "size1m-depth-reinforce-bf16": ("cpu", [*SIZE1M, "env.depth=true", REINFORCE, BF16]),
    # with a 4x wider CNN (first layer 16 channels, the `cpu` preset's)
    "size1m-depth-reinforce-bf16-cnn16": (
        "cpu",
        [*SIZE1M, "env.depth=true", REINFORCE, BF16, "agent.world_model.cnn_depth=16"],
    ),
    # the agent options of docs/experiments.md's screening: raw-space two-hot, replay value
    # loss, running vector scale, 64 envs with one update per vector step; with the alive
    # offset and learned terminations ("cpu-options") or without ("cpu-options-notrap")
    "cpu-options-notrap": ("cpu", OPTIONS),
    "cpu-options": ("cpu", [*OPTIONS, *TRAP_FIX]),
    # and imagination from 256 of the 1024 replayed states (the last 16 of each sequence)
    "size1m-state-reinforce-bf16-256starts": ("cpu", [*SIZE1M, REINFORCE, BF16, STARTS_256]),
    "size1m-depth-reinforce-bf16-256starts": (
        "cpu",
        [*SIZE1M, "env.depth=true", REINFORCE, BF16, STARTS_256],
    ),
}


def measure(case: str, updates: int, device: str) -> dict:
    import torch

    from aerialpush.config_io import apply_overrides
    from aerialpush.runs.train_config import preset
    from aerialpush.training.build import build_run

    preset_name, overrides = CASES[case]
    overrides = ["agent.compile=false", *overrides]  # eager unless the case compiles
    config = apply_overrides(preset(preset_name).replace(device=device), overrides)
    # a small replay: the timing needs only a few sequences per env
    config = config.replace(replay_capacity=4 * config.seq_len * config.env.num_envs)
    run = build_run(config)
    env, agent, replay, trainer = run.env, run.agent, run.replay, run.trainer
    trainer.prefill(
        env.num_envs * config.seq_len * 2, lambda obs: torch.rand(env.num_envs, 4) * 2 - 1
    )

    def sync():
        if device == "cuda":
            torch.cuda.synchronize()

    batch = {k: v.to(device) for k, v in replay.sample(config.batch, config.seq_len).items()}
    steal_begin = cpu_times()
    wm_times, ac_times, first_updates = [], [], []
    for k in range(updates + 2):  # two warm-up updates (compilation, with agent.compile)
        sync()
        start = time.perf_counter()
        posts, _ = agent.update_world_model(batch)
        sync()
        mid = time.perf_counter()
        agent.update_behavior(*agent.behavior_inputs(batch, posts))
        sync()
        if k >= 2:
            wm_times.append(mid - start)
            ac_times.append(time.perf_counter() - mid)
        else:
            first_updates.append(time.perf_counter() - start)
    wm, ac = sum(wm_times) / updates, sum(ac_times) / updates

    # collection + updates at the preset's ratio, through the real training loop, with the
    # time of its parts: collection (act, env step, replay add), replay sampling, the update
    parts = {"collect": 0.0, "sample": 0.0, "update": 0.0}

    def timed(name, function):
        def wrapper(*args, **kwargs):
            sync()
            begin = time.perf_counter()
            out = function(*args, **kwargs)
            sync()
            parts[name] += time.perf_counter() - begin
            return out

        return wrapper

    trainer.collect = timed("collect", trainer.collect)
    replay.sample = timed("sample", replay.sample)
    agent.train_step = timed("update", agent.train_step)
    steps = max(config.train_every * updates, env.num_envs * 4)
    start_steps, start_updates = trainer.counters.env_steps, trainer.counters.updates
    start = time.perf_counter()
    trainer.run(start_steps + steps)
    elapsed = time.perf_counter() - start
    parts["other"] = elapsed - sum(parts.values())
    steal = steal_fraction(steal_begin, cpu_times())
    # a checkpoint at the preset's replay capacity (what `checkpoint_every` costs each time)
    full = build_run(apply_overrides(preset(preset_name).replace(device=device), overrides))
    begin = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        full.save(Path(tmp) / "latest.pt")
    checkpoint_s = time.perf_counter() - begin
    flops = update_flops(agent, batch)
    params = sum(p.numel() for p in agent.world_model.parameters()) + sum(
        p.numel() for p in agent.behavior.parameters()
    )
    return {
        "case": case,
        "device": device,
        "envs": env.num_envs,
        "depth": config.env.depth,
        "parameters": params,
        "batch": f"{config.batch}x{config.seq_len}",
        "torch_threads": torch.get_num_threads(),
        "compile": config.agent.compile,
        "first_update_s": first_updates[0],  # compilation included (from the cache, if warm)
        "update_s": wm + ac,
        "world_model_s": wm,
        "actor_critic_s": ac,
        "train_env_steps_per_s": (trainer.counters.env_steps - start_steps) / elapsed,
        "train_updates_per_s": (trainer.counters.updates - start_updates) / elapsed,
        "loop_fractions": {k: round(v / elapsed, 4) for k, v in parts.items()},
        "checkpoint_s": checkpoint_s,
        "checkpoint_every_s": config.checkpoint_every,
        "update_gflop": flops / 1e9,
        "achieved_gflop_per_s": flops / 1e9 * (trainer.counters.updates - start_updates) / elapsed,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        # the share of the machine's CPU time the hypervisor gave to others while the updates
        # and the loop were timed: rows with a large share are not comparable with quiet ones
        "cpu_steal_fraction": steal,
    }


def cpu_times() -> list[int] | None:
    """The machine's CPU time counters (Linux /proc/stat, all CPUs, in ticks), or None."""
    try:
        return [int(x) for x in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    except (OSError, ValueError):
        return None


def steal_fraction(begin: list[int] | None, end: list[int] | None) -> float | None:
    """The steal time's share (field 8 of /proc/stat's cpu line) of all CPU time between two
    `cpu_times` readings, or None where they are unavailable."""
    if begin is None or end is None or len(begin) < 8:
        return None
    delta = [b - a for a, b in zip(begin, end, strict=True)]
    return delta[7] / max(sum(delta[:8]), 1)


def update_flops(agent, batch) -> float:
    """Floating-point operations of one eager update (forward and backward, matrix products and
    convolutions: torch's FLOP counter), on a copy of the agent (the original keeps its state)."""
    import copy

    from torch.utils.flop_counter import FlopCounterMode

    twin = copy.deepcopy(agent)
    twin.world_model_loss, twin.behavior_loss = twin.world_model.loss, twin.behavior.loss
    with FlopCounterMode(display=False) as counter:
        posts, _ = twin.update_world_model(batch)
        twin.update_behavior(*twin.behavior_inputs(batch, posts))
    return float(counter.get_total_flops())


def matmul_peak(threads: int, size: int = 2048, repeats: int = 10) -> float:
    """GFLOP/s of float32 [size x size] matrix products on `threads` torch threads: the
    practical peak the update's rate is compared with."""
    import torch

    torch.set_num_threads(threads)
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    begin = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * size**3 * repeats / (time.perf_counter() - begin) / 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), help="measure one case in this process")
    parser.add_argument("--updates", type=int, default=0, help="timed updates (0: per preset)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--peak", action="store_true", help="the matmul peak on 1 and 2 threads")
    args = parser.parse_args()
    if args.peak:
        print(json.dumps({f"matmul_gflop_per_s_{t}thread": matmul_peak(t) for t in (1, 2)}))
        return
    if args.case:
        print(json.dumps(measure(args.case, args.updates or 10, args.device)))
        return
    rows = []
    for name in CASES:
        updates = args.updates or (3 if name == "paper" else 10)
        out = subprocess.run(
            [sys.executable, __file__, "--case", name, "--updates", str(updates)]
            + ["--device", args.device],
            check=True,
            capture_output=True,
            text=True,
        )
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
        print(rows[-1], flush=True)
    machine = f"{platform.machine()}, {platform.processor() or 'cpu'}, torch threads default"
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "train_speed.json").write_text(
        json.dumps({"machine": machine, "rows": rows}, indent=2)
    )
    lines = [
        "| case | device | envs | depth | parameters | batch | update (s) | world model (s) "
        "| actor+critic (s) | env steps/s training | peak RSS (MiB) |",
        "|---|---|---:|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['device']} | {r['envs']} | {'64x64' if r['depth'] else 'no'} "
            f"| {r['parameters'] / 1e6:.2f} M | {r['batch']} | {r['update_s']:.3f} "
            f"| {r['world_model_s']:.3f} | {r['actor_critic_s']:.3f} "
            f"| {r['train_env_steps_per_s']:.0f} | {r['peak_rss_mib']:.0f} |"
        )
    (RESULTS / "train_speed.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
