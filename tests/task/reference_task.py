"""The push task's per-step logic in torch (docs/spec.md sections 5-7): the reference the task
kernels (kernels/task_logic.py) are checked against, as tests/sim/reference_step.py is for the
physics. `TorchTaskLogic` has the interface of `aerialpush.task.logic.TaskKernels`, so that an
env runs on it in place of the kernels (`env.task_logic = TorchTaskLogic.of(env)`). Its constants
come from the EnvConfig, computed here on their own, not from the kernels' `TaskParams`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from aerialpush.config import EnvConfig, RewardConfig
from aerialpush.sim.body_views import BodyViews
from aerialpush.sim.rotation import quat_to_matrix
from aerialpush.sim.simulator import Touch
from aerialpush.task.logic import END_CAUSES, REWARD_TERMS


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
    """Body states ([N, ...] views) -> Kinematics; manipulator_origin [3] in B."""
    vehicle = bodies.vehicle
    rot = quat_to_matrix(vehicle.quat)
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
    """docs/spec.md section 5 state vector [N, 16]: roll, pitch, v_B, w_B, d_mo, u_mo (M),
    d_og^xy, delta d_og^xy, u_mg^xy (M, normalised in 2-D). goal [N, 3] in W."""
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


class TorchTaskLogic:
    """The task's per-step logic in torch, with `TaskKernels`' methods and results."""

    def __init__(self, config: EnvConfig, manipulator_origin, table_top_z: float, device):
        self.config = config
        self.m_origin = torch.tensor(manipulator_origin, device=device)
        self.table_centre = torch.tensor([0.0, 0.0, table_top_z], device=device)
        self.contact_limit = round(config.contact_timeout / config.control_dt)
        self.off_table_limit = round(config.object_off_table_timeout / config.control_dt)

    @classmethod
    def of(cls, env) -> TorchTaskLogic:
        """The reference for a PushEnv's config and scene."""
        assets = env.sim.assets
        return cls(env.config, assets.manipulator_origin, assets.table_top_z, env.device)

    def rewards_and_endings(self, state, touch, goal_xy, prev_object_xy, live, counters):
        episode_step, contact_steps, off_table_steps = counters.unbind(1)
        kin = kinematics(BodyViews.of(state), self.m_origin.to(state.dtype))
        obj_xy = kin.p_o[:, :2].float()
        d_og = goal_distance(obj_xy, goal_xy)
        delta = goal_distance(prev_object_xy, goal_xy) - d_og
        terms = reward_terms(kin, delta, d_og, self.config.reward, self.config.completion_radius)
        terms = torch.stack([torch.where(live, terms[k].float(), 0.0) for k in REWARD_TERMS], -1)
        done_goal = live & (d_og < self.config.completion_radius)
        episode_step += live.int()
        cause = self._termination_cause(kin, state, touch, contact_steps, off_table_steps)
        cause = torch.where(live, cause, 0)
        time_up = live & (episode_step >= self.config.episode_steps)
        cause = torch.where(time_up & (cause == 0), END_CAUSES.index("time_limit"), cause)
        return terms, obj_xy, done_goal, cause

    def _termination_cause(self, kin, state, touch, contact_steps, off_table_steps):
        """[N] int64: the index in END_CAUSES of the termination that holds, 0 if none
        (updates the contact and off-table counters)."""
        cfg = self.config
        room = touch[:, Touch.VEHICLE_ROOM].bool()
        table = touch[:, Touch.VEHICLE_TABLE].bool() & (not cfg.eval_mode)
        contact_steps.copy_(torch.where(room | table, contact_steps + 1, 0))
        on_table = touch[:, Touch.OBJECT_TABLE].bool()
        off_table_steps.copy_(torch.where(on_table, 0, off_table_steps + 1))
        far = (kin.vehicle_pos.float() - self.table_centre).norm(dim=-1) > cfg.max_distance
        broken = ~torch.isfinite(state).flatten(1).all(-1)
        contact_up = contact_steps >= self.contact_limit
        causes = (  # in the order of END_CAUSES: the first that holds is reported
            ("non_finite", broken),
            ("too_far", far),
            ("object_off_table", off_table_steps >= self.off_table_limit),
            ("vehicle_table_contact", contact_up & table),
            ("vehicle_room_contact", contact_up & ~table),
        )
        cause = torch.zeros(state.shape[0], dtype=torch.int64, device=state.device)
        for name, holds in reversed(causes):
            cause = torch.where(holds, END_CAUSES.index(name), cause)
        return cause

    def observation(self, state, goal_xy, goal_z, prev_object_xy, first):
        kin = kinematics(BodyViews.of(state), self.m_origin.to(state.dtype))
        obj_xy = kin.p_o[:, :2].float()
        d_og = goal_distance(obj_xy, goal_xy)
        delta = torch.where(first, 0.0, goal_distance(prev_object_xy, goal_xy) - d_og)
        height = torch.as_tensor(goal_z, dtype=goal_xy.dtype, device=goal_xy.device)
        goal = torch.cat([goal_xy, height.expand(goal_xy.shape[0])[:, None]], -1)
        goal = goal.to(kin.p_m.dtype)
        state_vector = observation(kin, goal, d_og.to(kin.p_m.dtype), delta.to(kin.p_m.dtype))
        return state_vector.float()
