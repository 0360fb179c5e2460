"""The push task: observation vector, reward terms, goals and termination tests (docs/spec.md sections 5-7).

Pure functions of batched body states (torch, [N, ...]); the environment (env.py) owns the episode
bookkeeping and calls these.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from aerialpush.config import EnvConfig, RewardConfig
from aerialpush.random_streams import RandomStreams
from aerialpush.sim.body_views import BodyViews

STATE_DIM = 16
REWARD_TERMS = ("approach_xy", "approach_z", "progress", "completion")
# How an episode ended, logged as `log/end_cause` (the index; 0 while it runs). When several hold
# at the same step, the first in this order (after "running") is logged: a non-finite state, the
# vehicle too far, the cube off the table, vehicle contact with the table, with the room, and
# the time limit last (a termination on the final step counts as the termination).
END_CAUSES = (
    "running",
    "non_finite",
    "too_far",
    "object_off_table",
    "vehicle_table_contact",
    "vehicle_room_contact",
    "time_limit",
)


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """[N, 4] (w, x, y, z) -> [N, 3, 3] body-to-world rotations."""
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        -1,
    ).reshape(*q.shape[:-1], 3, 3)  # fmt: skip


def f_plus(d: torch.Tensor, gain: float) -> torch.Tensor:
    """Paper eq. 5: g / (1 + d^2)."""
    return gain / (1.0 + d * d)


def f_minus(d: torch.Tensor, gain: float, threshold: float) -> torch.Tensor:
    """Paper eq. 6: f+(d, g) - g - 1 beyond the threshold, else -1."""
    return torch.where(d > threshold, f_plus(d, gain) - gain - 1.0, torch.full_like(d, -1.0))


def f_delta(delta: torch.Tensor, gain: float) -> torch.Tensor:
    """Paper eq. 7: g * delta d."""
    return gain * delta


def f_impulse(d: torch.Tensor, gain: float, threshold: float) -> torch.Tensor:
    """Paper eq. 8: g inside the threshold, else 0."""
    return torch.where(d < threshold, torch.full_like(d, gain), torch.zeros_like(d))


@dataclass
class Kinematics:
    """Quantities of the task derived from the body states, all [N, ...] in SI units."""

    rot: torch.Tensor  # [N, 3, 3] vehicle body to world
    p_m: torch.Tensor  # [N, 3] manipulator frame origin in W
    p_o: torch.Tensor  # [N, 3] object centre in W
    vel_body: torch.Tensor  # [N, 3]
    omega_body: torch.Tensor  # [N, 3]
    vehicle_pos: torch.Tensor  # [N, 3]


def kinematics(bodies: BodyViews, manipulator_origin: torch.Tensor) -> Kinematics:
    """Body states ([N, ...] views, Simulator.bodies()) -> Kinematics; manipulator_origin [3] in B."""
    vehicle = bodies.vehicle
    rot = quat_to_matrix(vehicle.quat)
    # elementwise products instead of batched 3x3 matmuls: much cheaper in torch for [N, 3, 3]
    return Kinematics(
        rot=rot,
        p_m=vehicle.pos + (rot * manipulator_origin).sum(-1),
        p_o=bodies.object.pos,
        vel_body=to_body(rot, vehicle.vel),
        omega_body=to_body(rot, vehicle.omega),
        vehicle_pos=vehicle.pos,
    )


def to_body(rot: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """R^T v for rot [N, 3, 3], v [N, 3]."""
    return (rot * v[:, :, None]).sum(1)


def goal_distance(p_o_xy: torch.Tensor, goal_xy: torch.Tensor) -> torch.Tensor:
    return (p_o_xy - goal_xy).norm(dim=-1)


def observation(
    kin: Kinematics, goal: torch.Tensor, d_og: torch.Tensor, delta_d_og: torch.Tensor
) -> torch.Tensor:
    """docs/spec.md section 5 state vector [N, 16]: roll, pitch, v_B, w_B, d_mo, u_mo (M), d_og^xy, delta d_og^xy,
    u_mg^xy (M, normalised in 2-D). goal [N, 3] in W."""
    rot = kin.rot
    roll = torch.atan2(rot[:, 2, 1], rot[:, 2, 2])
    pitch = torch.atan2(-rot[:, 2, 0], torch.hypot(rot[:, 2, 1], rot[:, 2, 2]))
    to_obj = kin.p_o - kin.p_m
    d_mo = to_obj.norm(dim=-1)
    u_mo = to_body(rot, to_obj) / d_mo.clamp_min(1e-9)[:, None]
    to_goal = to_body(rot, goal - kin.p_m)[:, :2]
    u_mg = to_goal / to_goal.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    parts = [roll[:, None], pitch[:, None], kin.vel_body, kin.omega_body, d_mo[:, None], u_mo]
    parts += [d_og[:, None], delta_d_og[:, None], u_mg]
    return torch.cat(parts, dim=-1)


def reward_terms(
    kin: Kinematics,
    delta_d_og: torch.Tensor,
    d_og: torch.Tensor,
    cfg: RewardConfig,
    completion_radius: float,
) -> dict[str, torch.Tensor]:
    """docs/spec.md section 6 reward terms, each [N]; their sum is the reward."""
    d_mo_xy = (kin.p_m[:, :2] - kin.p_o[:, :2]).norm(dim=-1)
    d_mo_z = (kin.p_m[:, 2] - kin.p_o[:, 2]).abs()
    d_q = (1.0 - kin.rot[:, 2, 2]).abs()
    return {
        "approach_xy": f_minus(d_mo_xy, cfg.approach_xy_gain, cfg.approach_xy_threshold)
        * (1.0 + f_plus(d_q, cfg.tilt_gain)),
        "approach_z": f_minus(d_mo_z, cfg.approach_z_gain, cfg.approach_z_threshold),
        "progress": f_delta(delta_d_og, cfg.progress_gain),
        "completion": f_impulse(d_og, cfg.completion_gain, completion_radius),
    }


class GoalSampler:
    """Goals on the table top: the alternating pair, or uniform draws that keep their distance.

    Random goals come from one stream per env (`RandomStreams`), so an env's goal sequence depends
    on its own episode only, not on the other envs of its batch."""

    def __init__(
        self,
        config: EnvConfig,
        table_top_size: tuple[float, float],
        goal_z: float,
        device,
        streams: RandomStreams,
    ):
        self.config = config
        self.device = device
        self.goal_z = goal_z
        self.streams = streams
        margin = config.random_goal_edge_margin
        self.half_range = torch.tensor(
            [table_top_size[0] / 2 - margin, table_top_size[1] / 2 - margin]
        )

    def first(self, object_xy: torch.Tensor, envs: torch.Tensor | None = None) -> torch.Tensor:
        """Goals [n, 2] for new episodes of the envs `envs` (bool mask [N] or n indices; None:
        all): the far end (alternating) or a draw (random)."""
        if self.config.task == "alternating":
            x = self.config.alternating_goal_x
            far = torch.where(object_xy[:, 0] < 0, torch.full_like(object_xy[:, 0], x), -x)
            return torch.stack([far, torch.zeros_like(far)], -1)
        return self._draw(object_xy, object_xy, envs)

    def next(
        self, previous: torch.Tensor, object_xy: torch.Tensor, envs: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Goals [n, 2] after the envs `envs` (as in `first`) completed `previous` [n, 2]."""
        if self.config.task == "alternating":
            return torch.stack([-previous[:, 0], previous[:, 1]], -1)
        return self._draw(previous, object_xy, envs)

    def _draw(
        self, previous: torch.Tensor, object_xy: torch.Tensor, envs: torch.Tensor | None
    ) -> torch.Tensor:
        """Rejection sampling, each env from its own stream until its candidate keeps its
        distance from the previous goal and the object."""
        n = previous.shape[0]
        if envs is None:
            index = torch.arange(self.streams.num_envs)
        else:
            envs = torch.as_tensor(envs).cpu()
            index = envs.nonzero().flatten() if envs.dtype == torch.bool else envs.long()
        if index.shape[0] != n:
            raise ValueError(f"{n} goals to draw for {index.shape[0]} envs")
        out = torch.zeros(n, 2)
        todo = torch.ones(n, dtype=torch.bool)
        prev = previous.detach().cpu().float()
        obj = object_xy.detach().cpu().float()
        sep = self.config.random_goal_min_separation
        while todo.any():
            rows = todo.nonzero().flatten()
            draw = self.streams.uniform((2,), index[rows]).cpu()
            cand = (draw * 2 - 1) * self.half_range
            ok = ((cand - prev[rows]).norm(dim=-1) >= sep) & (
                (cand - obj[rows]).norm(dim=-1) >= sep
            )
            out[rows[ok]] = cand[ok]
            todo[rows[ok]] = False
        return out.to(device=self.device, dtype=previous.dtype)

    def with_height(self, goal_xy: torch.Tensor) -> torch.Tensor:
        return torch.cat([goal_xy, torch.full_like(goal_xy[:, :1], self.goal_z)], -1)
