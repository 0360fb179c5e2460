"""`aerialpush render`: an episode as an MP4, the paper's Fig. 1 look.

Third-person shaded view (table, cube, cage, arm, feet, floor), the goal region in red, the cube's
trajectory in purple and the vehicle's in blue, the vehicle camera's depth image as an inset, and a
heads-up line (time, friction, goals completed, reward). One frame per 0.1 s env step (10 fps).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from rich.progress import Progress

from aerialpush.config import EnvConfig, RandomizationConfig
from aerialpush.evaluation.policies import Policy
from aerialpush.evaluation.rollout import rollout
from aerialpush.sim.rotation import quat_to_matrix
from aerialpush.task.env import PushEnv

PURPLE = (200, 40, 160)  # BGR
BLUE = (230, 120, 20)
RED = (40, 40, 230)


@dataclass(frozen=True)
class ViewConfig:
    """The third-person camera and the frame layout."""

    width: int = 640  # px
    height: int = 360  # px
    camera_position: tuple[float, float, float] = (0.35, -1.35, 1.45)  # m, W
    look_at: tuple[float, float, float] = (-0.15, 0.0, 0.78)  # m, W
    hfov_deg: float = 70.0
    inset_scale: int = 2  # depth inset = depth_size * scale px
    # "follow" (the default): it looks at the midpoint of vehicle and cube from the fixed
    # camera's direction, backing off so that both stay in view; "fixed": the camera above the
    # table stays put (a vehicle that flies off leaves the frame)
    camera: str = "follow"
    follow_smoothing: float = 0.2  # fraction of the way to the new camera pose per frame

    def __post_init__(self):
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {self.camera!r}")


CAMERAS = ("fixed", "follow")


class FollowCamera:
    """A camera that keeps the vehicle and the cube in view: it looks at their midpoint along the
    fixed camera's viewing direction, from a distance that fits their separation into the field
    of view (at least the fixed camera's distance), smoothed over frames."""

    def __init__(self, view: ViewConfig):
        position, target = np.asarray(view.camera_position), np.asarray(view.look_at)
        offset = position - target
        self.min_distance = float(np.linalg.norm(offset))
        self.direction = offset / self.min_distance
        self.tan_half = math.tan(math.radians(view.hfov_deg) / 2) * min(
            1.0, view.height / view.width
        )
        self.smoothing = view.follow_smoothing
        self.target, self.distance = target, self.min_distance

    def pose(self, vehicle_pos: np.ndarray, object_pos: np.ndarray) -> np.ndarray:
        """[7] camera pose for this frame."""
        target = (vehicle_pos + object_pos) / 2
        half_span = np.linalg.norm(vehicle_pos - object_pos) / 2 + 0.3  # m, plus a margin
        distance = max(self.min_distance, half_span / self.tan_half)
        a = self.smoothing
        self.target = (1 - a) * self.target + a * target
        self.distance = (1 - a) * self.distance + a * distance
        return look_at_pose(self.target + self.distance * self.direction, self.target)


def look_at_pose(position, target) -> np.ndarray:
    """[7] pose (position, quaternion w x y z) of a camera at `position` looking at `target`."""
    forward = np.asarray(target, float) - np.asarray(position, float)
    forward /= np.linalg.norm(forward)
    left = np.cross([0.0, 0.0, 1.0], forward)
    left /= np.linalg.norm(left)
    up = np.cross(forward, left)
    rot = np.stack([forward, left, up], 1)
    w = math.sqrt(max(1e-12, 1.0 + np.trace(rot))) / 2
    quat = [
        w,
        (rot[2, 1] - rot[1, 2]) / (4 * w),
        (rot[0, 2] - rot[2, 0]) / (4 * w),
        (rot[1, 0] - rot[0, 1]) / (4 * w),
    ]
    return np.array([*position, *quat])


class Projector:
    """World points -> pixel coordinates of the third-person camera (same pinhole as the kernel)."""

    def __init__(self, pose: np.ndarray, width: int, height: int, hfov_deg: float):
        self.rot = quat_to_matrix(torch.tensor(pose[3:], dtype=torch.float64)).numpy()
        self.origin = pose[:3]
        self.size = (width, height)
        self.tan_x = math.tan(math.radians(hfov_deg) / 2)
        self.tan_y = self.tan_x * height / width

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """[K, 3] -> [K, 2] int pixel coordinates (points behind the camera are dropped)."""
        local = (points - self.origin) @ self.rot
        local = local[local[:, 0] > 1e-3]
        u = (-local[:, 1] / local[:, 0] / self.tan_x + 1) * self.size[0] / 2
        v = (-local[:, 2] / local[:, 0] / self.tan_y + 1) * self.size[1] / 2
        return np.stack([u, v], 1).round().astype(np.int32)


def render_episode(
    out: Path,
    make_policy: Callable[[PushEnv], Policy],
    task: str = "alternating",
    friction: float = 0.4,
    seconds: float = 30.0,
    seed: int = 12345,
    view: ViewConfig | None = None,
    show_progress: bool = True,
    depth_size: int = 64,
    randomization: RandomizationConfig | None = None,
) -> dict:
    """Run one episode of the policy `make_policy(env)` and write it to `out` (MP4, written
    atomically). depth_size: px of the depth image (the inset, and the agent's input);
    randomization: the env's domain randomisation (None: none)."""
    view = view or ViewConfig()
    env = PushEnv(
        EnvConfig(
            num_envs=1,
            task=task,
            friction=friction,
            depth=True,
            depth_size=depth_size,
            eval_mode=True,
            seed=seed,
            episode_seconds=seconds,
            randomization=randomization or RandomizationConfig(),
        )
    )
    policy = make_policy(env)
    pose = look_at_pose(view.camera_position, view.look_at)
    follow = FollowCamera(view) if view.camera == "follow" else None
    project = Projector(pose, view.width, view.height, view.hfov_deg)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    writer = cv2.VideoWriter(
        str(tmp),
        cv2.VideoWriter_fourcc(*"mp4v"),
        round(1 / env.config.control_dt),
        (view.width, view.height),
    )
    if not writer.isOpened():
        raise ValueError(f"cannot write a video to {out}")
    obj_trail, veh_trail = [], []
    steps = env.config.episode_steps
    try:
        with Progress(transient=True, disable=not show_progress) as progress:
            bar = progress.add_task("rendering", total=steps)

            def draw(k: int, obs: dict[str, torch.Tensor]) -> bool:
                nonlocal pose, project
                vehicle_pos = obs["priv/vehicle_pos"][0].double().numpy()
                object_pos = obs["priv/object_pos"][0].double().numpy()
                obj_trail.append(object_pos)
                veh_trail.append(vehicle_pos)
                if follow is not None:
                    pose = follow.pose(vehicle_pos, object_pos)
                    project = Projector(pose, view.width, view.height, view.hfov_deg)
                rgb = env.sim.render_rgb(pose, (view.height, view.width), view.hfov_deg)
                frame = np.ascontiguousarray((rgb.numpy()[..., ::-1] * 255).astype(np.uint8))
                goal_xy = obs["priv/goal_xy"][0].double().numpy()
                _draw_goal(frame, project, env, goal_xy, obj_z=float(object_pos[2]))
                for trail, colour in ((obj_trail, PURPLE), (veh_trail, BLUE)):
                    pts = project(np.array(trail))
                    if len(pts) > 1:
                        cv2.polylines(frame, [pts], False, colour, 2, cv2.LINE_AA)
                _draw_inset(frame, obs["depth"][0, 0].numpy(), view.inset_scale)
                hud = (
                    f"t {(k + 1) * env.config.control_dt:5.1f} s   mu {friction:.2f}   "
                    f"goals {int(obs['log/goals_completed'][0])}   reward {float(obs['reward'][0]):8.1f}"
                )
                cv2.putText(
                    frame,
                    hud,
                    (10, view.height - 12),
                    cv2.FONT_HERSHEY_SIMPLEX,
                    0.5,
                    (255, 255, 255),
                    1,
                    cv2.LINE_AA,
                )
                writer.write(frame)
                progress.advance(bar)
                return bool(obs["is_last"][0])

            result = rollout(env, policy, steps, draw)
        writer.release()
        os.replace(tmp, out)
    except BaseException:
        writer.release()
        tmp.unlink(missing_ok=True)
        raise
    return {
        "frames": len(obj_trail),
        "goals": int(result.goals[0]),
        "return": float(result.returns[0]),
    }


def _draw_goal(
    frame: np.ndarray, project: Projector, env: PushEnv, goal: np.ndarray, obj_z: float
) -> None:
    radius = env.config.completion_radius
    ring = [
        (
            goal[0] + radius * math.cos(a),
            goal[1] + radius * math.sin(a),
            env.sim.assets.table_top_z + 1e-3,
        )
        for a in np.linspace(0, 2 * math.pi, 32)
    ]
    pts = project(np.array(ring))
    if len(pts) > 2:
        overlay = frame.copy()
        cv2.fillPoly(overlay, [pts], RED, cv2.LINE_AA)
        cv2.addWeighted(overlay, 0.6, frame, 0.4, 0, dst=frame)
    marker = project(np.array([[goal[0], goal[1], obj_z]]))
    if len(marker):
        cv2.drawMarker(frame, tuple(int(v) for v in marker[0]), RED, cv2.MARKER_CROSS, 12, 2)


def _draw_inset(frame: np.ndarray, depth: np.ndarray, scale: int) -> None:
    img = (np.clip(depth, 0, 1) * 255).astype(np.uint8)
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    h, w = img.shape
    x0 = frame.shape[1] - w - 8
    frame[8 : 8 + h, x0 : x0 + w] = img[..., None]
    cv2.rectangle(frame, (x0 - 1, 7), (x0 + w, 8 + h), (255, 255, 255), 1)
    cv2.putText(
        frame,
        "depth",
        (x0, 8 + h + 14),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.4,
        (255, 255, 255),
        1,
        cv2.LINE_AA,
    )
