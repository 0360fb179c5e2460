"""A classical pushing controller with privileged state, in the agent's 4-D action space.

It pokes the cube with the tip of the arm, heading along the line from the cube to the goal, so the
push force runs along the arm, near the body's centre: a quadrotor's yaw authority is far too weak
to hold a sideways push at the arm's 0.3 m lever. Pushing pitches the vehicle nose-down and the tip
dips; the controller regulates the tip's own height, which includes that pitch, so the tip stays
at the cube's mid-height and clear of the table top. Per env, a small state machine:

1. `approach`: fly the tip, above the cube's top, to a point behind the cube on the goal line while
   yawing onto the line.
2. `descend`: once there and aligned, lower the tip to the cube's mid-height.
3. `push`: move along the line at a speed that tapers near the goal, steering sideways so the tip
   stays behind the cube on the (recomputed every step) line: the vehicle re-aligns as the cube
   drifts.
4. When the cube leaves the tip, or a completion moves the goal, climb and approach again.

Outputs go through the same action mapping and Lee velocity controller as an agent's (SPEC 4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from aerialpush.task import quat_to_matrix

APPROACH, DESCEND, PUSH = 0, 1, 2


@dataclass(frozen=True)
class ScriptedConfig:
    """Gains and geometry of the scripted pusher (SI units)."""

    push_height: float = 0.815  # m, arm tip height while pushing (cube 0.75-0.85, tip radius 0.012)
    travel_height: float = 0.95  # m, arm tip height while repositioning (cube top 0.85)
    standoff: float = 0.06  # m, extra gap behind the cube before descending
    contact_gap: float = (
        0.062  # m, cube centre to the tip's axis while touching: half edge + radius
    )
    position_gain: float = 2.0  # 1/s, tip position error -> velocity command
    max_speed: float = 0.5  # m/s, repositioning speed
    push_speed: float = 0.35  # m/s, pushing speed far from the goal
    push_slowdown: float = 1.5  # 1/s, pushing speed = clip(slowdown * d_og, min, push_speed)
    min_push_speed: float = 0.12  # m/s
    lateral_gain: float = 3.0  # 1/s, sideways correction while pushing
    boost_gain: float = 1.0  # 1/s, integral action on the pushing speed (friction is unknown)
    max_boost: float = 0.8  # m/s
    height_gain: float = 2.0  # 1/s, tip height error -> climb rate (pushing pitches the tip down)
    yaw_gain: float = 2.0  # 1/s, yaw error -> yaw rate
    aligned_position: float = 0.03  # m, xy error to accept the pre-push point
    aligned_yaw: float = 0.12  # rad
    lost_contact: float = 0.12  # m, cube further ahead of the tip than this -> approach again
    max_lateral: float = 0.04  # m, cube this far off the tip's line -> approach again


class ScriptedPusher:
    """Batched scripted policy over privileged state; call `act(...)` once per env step."""

    def __init__(
        self,
        num_envs: int,
        arm_tip: tuple[float, float, float],
        speed_xy: float,
        speed_z: float,
        heading_max: float,
        yaw_rate_max: float,
        config: ScriptedConfig | None = None,
        control_dt: float = 0.1,
    ):
        self.config = config or ScriptedConfig()
        self.dt = control_dt
        self.tip = torch.tensor(arm_tip)
        self.limits = (speed_xy, speed_z, heading_max, yaw_rate_max)
        self.phase = torch.full((num_envs,), APPROACH, dtype=torch.long)
        # extra commanded speed (m/s) learned while pushing: the velocity controller's force is
        # proportional to the speed error, so a stuck push needs a larger command
        self.boost = torch.zeros(num_envs)

    @classmethod
    def for_env(cls, env, config: ScriptedConfig | None = None) -> ScriptedPusher:
        act = env.sim.params
        tip = (act.arm_end[0] + act.arm_radius, act.arm_end[1], act.arm_end[2])
        return cls(
            env.num_envs,
            tip,
            act.speed_xy,
            act.speed_z,
            act.heading_max,
            act.yaw_rate_max,
            config,
            env.config.control_dt,
        )

    def reset(self, mask: torch.Tensor) -> None:
        mask = mask.cpu()
        self.phase[mask] = APPROACH
        self.boost[mask] = 0.0

    def act(self, raw_state: torch.Tensor, goal_xy: torch.Tensor) -> torch.Tensor:
        """raw_state [N, 2, 13] (Simulator.raw_state), goal_xy [N, 2] -> action [N, 4] in [-1, 1]."""
        c = self.config
        raw = raw_state.float().cpu()
        goal = goal_xy.float().cpu()
        rot = quat_to_matrix(raw[:, 0, 3:7])
        p_v, p_o = raw[:, 0, 0:3], raw[:, 1, 0:3]
        tip = p_v + rot @ self.tip
        yaw = torch.atan2(rot[:, 1, 0], rot[:, 0, 0])

        to_goal = goal - p_o[:, :2]
        d_og = to_goal.norm(dim=-1)
        line = to_goal / d_og.clamp_min(1e-6)[:, None]  # push direction
        normal = torch.stack([-line[:, 1], line[:, 0]], -1)
        yaw_err = _wrap(torch.atan2(line[:, 1], line[:, 0]) - yaw)

        rel = p_o[:, :2] - tip[:, :2]  # cube relative to the tip
        ahead = (rel * line).sum(-1)
        lateral = (rel * normal).sum(-1)  # cube off the push line through the tip
        pre_push = p_o[:, :2] - line * (c.contact_gap + c.standoff)
        xy_err = (pre_push - tip[:, :2]).norm(dim=-1)
        aligned = (xy_err < c.aligned_position) & (yaw_err.abs() < c.aligned_yaw)

        phase = self.phase
        lost = (
            (ahead > c.contact_gap + c.lost_contact)
            | (ahead < 0.0)
            | (lateral.abs() > c.max_lateral)
        )
        phase = torch.where((phase == PUSH) & lost, APPROACH, phase)
        phase = torch.where((phase == DESCEND) & (xy_err > 2 * c.aligned_position), APPROACH, phase)
        phase = torch.where((phase == APPROACH) & aligned, DESCEND, phase)
        at_height = (tip[:, 2] - c.push_height).abs() < 0.015
        phase = torch.where((phase == DESCEND) & at_height, PUSH, phase)
        self.phase = phase

        # repositioning: P-control of the tip, slower while the heading is still turning
        v_xy = c.position_gain * (pre_push - tip[:, :2])
        speed = v_xy.norm(dim=-1, keepdim=True)
        v_xy = v_xy * (c.max_speed / speed.clamp_min(c.max_speed))
        v_xy = v_xy * (1.0 - yaw_err.abs().clamp(max=0.8))[:, None]
        # pushing: along the line, tapering near the goal, plus a sideways correction that keeps
        # the tip behind the cube's centre
        push_speed = (c.push_slowdown * d_og).clamp(c.min_push_speed, c.push_speed)
        pushing = phase == PUSH
        speed_along = (raw[:, 0, 7:9] * line).sum(-1)
        shortfall = push_speed - speed_along
        # rise slowly (the vehicle pitches as it accelerates), fall fast (the cube is sliding)
        boost = self.boost + self.dt * c.boost_gain * torch.where(
            shortfall > 0, shortfall, 3.0 * shortfall
        )
        self.boost = torch.where(pushing, boost.clamp(0.0, c.max_boost), 0.0)
        v_push = (
            line * (push_speed + self.boost)[:, None] + c.lateral_gain * lateral[:, None] * normal
        )
        v_xy = torch.where(pushing[:, None], v_push, v_xy)
        target_z = torch.where(phase == APPROACH, c.travel_height, c.push_height)
        v_z = (c.height_gain * (target_z - tip[:, 2])).clamp(-0.5, 0.5)
        return self._to_action(v_xy, v_z, c.yaw_gain * yaw_err, yaw)

    def _to_action(self, v_xy, v_z, yaw_rate, yaw) -> torch.Tensor:
        """Invert the action mapping (SPEC 4) for W-frame velocity set points."""
        speed_xy, speed_z, heading_max, yaw_rate_max = self.limits
        cos, sin = torch.cos(yaw), torch.sin(yaw)
        vx = cos * v_xy[:, 0] + sin * v_xy[:, 1]  # into the yaw frame
        vy = -sin * v_xy[:, 0] + cos * v_xy[:, 1]
        speed = torch.hypot(vx, vy).clamp(max=speed_xy)
        heading = torch.atan2(vy, vx)
        a1 = 2.0 * speed / speed_xy - 1.0
        a2 = (heading / heading_max).clamp(-1.0, 1.0)
        a3 = (v_z / speed_z).clamp(-1.0, 1.0)
        a4 = (yaw_rate / yaw_rate_max).clamp(-1.0, 1.0)
        return torch.stack([a1, a2, a3, a4], -1)


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi
