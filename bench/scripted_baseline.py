"""Goals per 100 s episode of the scripted pusher, per task and friction (evaluation mode, one
episode per env). Writes bench/results/scripted.json.

    python bench/scripted_baseline.py [--envs 16] [--seed 7]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

import aerialpush as ap
from aerialpush.scripted import ScriptedPusher

RESULTS = Path(__file__).resolve().parent / "results"


def episode_goals(task: str, frictions: list[float], envs: int, seed: int) -> torch.Tensor:
    """Goals completed in the first episode of each env, [frictions, envs]."""
    mu = tuple(m for m in frictions for _ in range(envs))
    env = ap.PushEnv(
        ap.EnvConfig(
            num_envs=len(mu), task=task, friction=mu, depth=False, eval_mode=True, seed=seed
        )
    )
    policy = ScriptedPusher.for_env(env)
    obs = env.reset()
    goals = torch.zeros(len(mu))
    done = torch.zeros(len(mu), dtype=torch.bool)
    for _ in range(env.config.episode_steps):
        policy.reset(obs["is_first"])
        obs = env.step(policy.act(env.sim.raw_state(), env.goal_xy))
        goals = torch.where(done, goals, obs["log/goals_completed"])
        done |= obs["is_last"]
    return goals.view(len(frictions), envs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    frictions = [0.2, 0.4, 0.6]
    rows = []
    for task in ("alternating", "random"):
        goals = episode_goals(task, frictions, args.envs, args.seed)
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
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "scripted.json").write_text(
        json.dumps({"seed": args.seed, "results": rows}, indent=2)
    )


if __name__ == "__main__":
    main()
