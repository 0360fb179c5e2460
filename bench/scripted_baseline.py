"""Goals per 100 s episode of the scripted pusher, per task and friction (evaluation mode, one
episode per env). Writes bench/results/scripted.json.

    python bench/scripted_baseline.py [--envs 16] [--seed 7] [--tasks alternating,random]

Only the full run (both tasks) writes the JSON; `--tasks random` just prints.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

import aerialpush as ap
from aerialpush.evaluation.policies import ScriptedPolicy
from aerialpush.evaluation.rollout import rollout

RESULTS = Path(__file__).resolve().parent / "results"


def episode_goals(
    task: str, frictions: list[float], envs: int, seed: int, threads: int = 0
) -> torch.Tensor:
    """Goals completed in the first episode of each env, [frictions, envs]."""
    mu = tuple(m for m in frictions for _ in range(envs))
    env = ap.PushEnv(
        ap.EnvConfig(
            num_envs=len(mu),
            task=task,
            friction=mu,
            depth=False,
            eval_mode=True,
            seed=seed,
            sim=ap.SimConfig(cpu_threads=threads),
        )
    )
    result = rollout(env, ScriptedPolicy(env), env.config.episode_steps)
    return result.goals.double().view(len(frictions), envs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--tasks", default="alternating,random", help="comma-separated")
    parser.add_argument("--threads", type=int, default=0, help="CPU threads (0: all cores)")
    args = parser.parse_args()
    tasks = args.tasks.split(",")
    if args.threads:
        torch.set_num_threads(args.threads)
    frictions = [0.2, 0.4, 0.6]
    rows = []
    for task in tasks:
        goals = episode_goals(task, frictions, args.envs, args.seed, args.threads)
        for k, mu in enumerate(frictions):
            row = {
                "task": task,
                "friction": mu,
                "envs": args.envs,
                "mean": goals[k].mean().item(),
                "std": goals[k].std().item(),
            }
            rows.append(row)
            print(json.dumps(row), flush=True)
    if sorted(tasks) != ["alternating", "random"]:
        return
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "scripted.json").write_text(
        json.dumps({"seed": args.seed, "results": rows}, indent=2)
    )


if __name__ == "__main__":
    main()
