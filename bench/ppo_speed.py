"""PPO's training loop speed on the `cpu` preset (1,024 envs, rollouts of 32 steps, 5 epochs of 4
minibatches): env steps per second trained, and where an iteration goes (the env's step, the
update, the rest: acting, normalisers, rollout bookkeeping), eager against the compiled update
(`ppo.compile`), on one thread (torch and Taichi; two runs side by side) or on two. The update's
FLOPs (torch's counter) and its rate. Each case runs in its own process.

    python bench/ppo_speed.py                      # every case -> bench/results/ppo_speed_<date>.jsonl
    python bench/ppo_speed.py --case compile-1thread --rollouts 6   # one case, its JSON line
"""

from __future__ import annotations

import argparse
import datetime
import json
import platform
import resource
import subprocess
import sys
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
BF16 = "ppo.precision=bf16"
CASES: dict[str, list[str]] = {
    "eager-1thread": ["torch_threads=1", "env.sim.cpu_threads=1"],
    "compile-1thread": ["torch_threads=1", "env.sim.cpu_threads=1", "ppo.compile=true"],
    "eager-2threads": ["torch_threads=2", "env.sim.cpu_threads=2"],
    "compile-2threads": ["torch_threads=2", "env.sim.cpu_threads=2", "ppo.compile=true"],
    # and the networks' matrix products in bfloat16 (ppo.precision)
    "compile-bf16-1thread": ["torch_threads=1", "env.sim.cpu_threads=1", "ppo.compile=true", BF16],
    "compile-bf16-2threads": ["torch_threads=2", "env.sim.cpu_threads=2", "ppo.compile=true", BF16],
}


def measure(case: str, rollouts: int) -> dict:
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from aerialpush.config_io import apply_overrides
    from aerialpush.runs.train_config import preset
    from aerialpush.training.build import build_run

    # eager float32 unless the case says otherwise (the preset's PPO block compiles, and its
    # precision "auto" is bfloat16 where the processor has it)
    overrides = ["ppo.compile=false", "ppo.precision=fp32", *CASES[case]]
    config = apply_overrides(preset("cpu", algo="ppo"), overrides)
    run = build_run(config)
    env, learner, trainer = run.env, run.agent, run.trainer
    parts = {"env_step": 0.0, "update": 0.0}
    first_update: list[float] = []

    def timed(name, function, record_first=False):
        def wrapper(*args, **kwargs):
            begin = time.perf_counter()
            out = function(*args, **kwargs)
            spent = time.perf_counter() - begin
            if record_first and not first_update:
                first_update.append(spent)  # compilation included (from the cache, if warm)
            else:
                parts[name] += spent
            return out

        return wrapper

    env.step = timed("env_step", env.step)
    learner.update = timed("update", learner.update, record_first=True)
    per_rollout = env.num_envs * config.ppo.rollout_steps
    trainer.run(per_rollout + env.num_envs)  # one rollout and its (untimed) first update
    parts = dict.fromkeys(parts, 0.0)
    start_steps, start_updates = trainer.counters.env_steps, trainer.counters.updates
    start = time.perf_counter()
    trainer.run(start_steps + rollouts * per_rollout)
    elapsed = time.perf_counter() - start
    updates = trainer.counters.updates - start_updates
    parts["other"] = elapsed - sum(parts.values())

    # FLOPs of one update (forward and backward of every minibatch), eager, on a copy: the
    # class's own methods, not the timing wrappers on the original
    import copy

    from aerialpush.ppo.learner import PPO

    fractions = {k: round(v / elapsed, 4) for k, v in parts.items()}
    twin = copy.deepcopy(learner)
    twin.minibatch_loss = twin._minibatch_loss
    twin.rollout.position = twin.rollout.steps  # a full rollout's shape (its values are stale)
    with FlopCounterMode(display=False) as counter:
        PPO.update(twin, torch.zeros(env.num_envs))
    flops = float(counter.get_total_flops())
    update_s = parts["update"] / max(updates, 1)
    return {
        "case": case,
        "envs": env.num_envs,
        "rollout_steps": config.ppo.rollout_steps,
        "torch_threads": torch.get_num_threads(),
        "sim_threads": config.env.sim.cpu_threads,
        "compile": config.ppo.compile,
        "rollouts_timed": rollouts,
        "first_update_s": first_update[0] if first_update else None,
        "update_s": update_s,
        "env_step_s": parts["env_step"] / (rollouts * config.ppo.rollout_steps),
        "train_env_steps_per_s": (trainer.counters.env_steps - start_steps) / elapsed,
        "loop_fractions": fractions,
        "update_gflop": flops / 1e9,
        "update_gflop_per_s": flops / 1e9 / update_s if updates else None,
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", choices=sorted(CASES), help="measure one case in this process")
    parser.add_argument("--rollouts", type=int, default=6, help="timed rollouts (and updates)")
    parser.add_argument("--cases", nargs="*", default=list(CASES), help="the cases of a full run")
    parser.add_argument("--note", default="", help="load and conditions, kept with the rows")
    args = parser.parse_args()
    if args.case:
        print(json.dumps(measure(args.case, args.rollouts)))
        return
    RESULTS.mkdir(exist_ok=True)
    out_file = RESULTS / f"ppo_speed_{datetime.date.today().isoformat()}.jsonl"
    machine = f"{platform.machine()}, {platform.processor() or 'cpu'}"
    for name in args.cases:
        done = subprocess.run(
            [sys.executable, __file__, "--case", name, "--rollouts", str(args.rollouts)],
            check=True,
            capture_output=True,
            text=True,
        )
        row = json.loads(done.stdout.strip().splitlines()[-1])
        row.update({"machine": machine, "note": args.note, "load_after": _load()})
        with out_file.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(json.dumps(row), flush=True)


def _load() -> float:
    try:
        return float(Path("/proc/loadavg").read_text().split()[0])
    except OSError:
        return float("nan")


if __name__ == "__main__":
    main()
