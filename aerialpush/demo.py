"""A scripted demonstration: the vehicle climbs to pushing height and pushes the cube toward the
first goal along the table's x axis, through the same action mapping and controller as an agent.
Prints per-friction progress and writes the vehicle camera's depth stream to an MP4 file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch
from rich.console import Console
from rich.progress import track
from rich.table import Table

from aerialpush.config import EnvConfig
from aerialpush.env import PushEnv

PUSH_HEIGHT = 0.82  # m, manipulator frame height: above the cube's centre, clear of the table top


def straight_push_action(env: PushEnv, speed: float = 0.4) -> torch.Tensor:
    """Fly forward (yaw 0) at `speed` m/s while holding the arm at PUSH_HEIGHT; hover in place once
    the episode's first goal is reached."""
    raw = env.sim.raw_state()
    z_m = raw[:, 0, 2] - 0.08  # level flight: the arm is 0.08 m below the body origin
    climb = (2.0 * (PUSH_HEIGHT - z_m)).clamp(-0.5, 0.5) / 0.5
    done = env.goals_completed > 0
    action = torch.zeros(env.num_envs, 4)
    action[:, 0] = torch.where(done, -1.0, 2.0 * speed - 1.0)  # a1 -> speed s_xy (a1 + 1) / 2
    action[:, 2] = climb.float()
    return action


def run_demo(
    num_envs: int = 4, seconds: float = 20.0, video: Path | None = Path("demo_depth.mp4")
) -> dict:
    frictions = tuple(float(v) for v in np.linspace(0.2, 0.6, num_envs))
    env = PushEnv(EnvConfig(num_envs=num_envs, friction=frictions, depth=True, seed=0))
    env.reset()
    writer = None
    if video is not None:
        writer = cv2.VideoWriter(
            str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64 * num_envs, 64)
        )
    start_x = env.sim.raw_state()[:, 1, 0].clone()
    total = torch.zeros(num_envs)
    goals = torch.zeros(num_envs)
    reached_at = torch.full((num_envs,), float("nan"))
    for _ in track(
        range(round(seconds / env.config.control_dt)), description="simulating", transient=True
    ):
        obs = env.step(straight_push_action(env))
        total += obs["reward"]
        completed = obs["log/reward_completion"] > 0
        goals += completed.float()
        reached_at = torch.where(
            completed & reached_at.isnan(), obs["log/episode_step"] * 0.1, reached_at
        )
        if writer is not None:
            frame = (obs["depth"][:, 0].permute(1, 0, 2).reshape(64, -1).numpy() * 255).astype(
                np.uint8
            )
            writer.write(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR))
    if writer is not None:
        writer.release()
    moved = env.sim.raw_state()[:, 1, 0] - start_x
    table = Table(title=f"scripted straight push, {seconds:g} s")
    for col in ("friction", "cube moved (m)", "goals", "first goal at (s)", "return"):
        table.add_column(col, justify="right")
    for k in range(num_envs):
        table.add_row(
            f"{frictions[k]:.2f}",
            f"{moved[k]:.3f}",
            f"{goals[k]:.0f}",
            "-" if reached_at[k].isnan() else f"{reached_at[k]:.1f}",
            f"{total[k]:.0f}",
        )
    Console().print(table)
    if video is not None:
        Console().print(f"depth video: {video}")
    return {
        "moved": moved.tolist(),
        "goals": obs["log/goals_completed"].tolist(),
        "return": total.tolist(),
    }
