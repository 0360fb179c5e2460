"""A classical pushing controller with privileged state, in the agent's 4-D action space.

It pokes the cube with the tip of the arm. The force runs along the arm, near the body's centre:
a quadrotor's yaw authority is far too weak to hold a sideways push at the arm's 0.3 m lever. The
controller reads the true vehicle, cube and goal states and outputs actions that go through the
same action mapping and Lee velocity controller as an agent's (docs/spec.md section 4). Per env, a state machine:

1. `approach`: fly the tip, above the cube's top, to a pre-push point `standoff` behind the contact
   point while yawing onto the push direction. A tip below the cube's top next to the cube climbs
   before it moves sideways (it never sweeps through the cube).
2. `descend`: once there and aligned, lower the tip to `push_height` (a little below the cube's
   mid-height), slowly enough not to overshoot into the table; the push starts once the tip is
   within `at_height_tol` of that height and nearly still (it need not creep back exactly).
3. `push`: move along the push direction u at a speed that tapers near the goal and near a table
   edge ahead, ramped (a sudden speed-up pitches the vehicle and dips the tip), plus a sideways
   correction that keeps the tip on its push line.
4. `backoff`: when the cube leaves the tip, the cube tips, or a completion puts the next goal off
   the pushed face, retreat straight away from the cube and climb once clear, then approach again.
   A completion whose next goal lies ahead of the same face just goes on pushing.

Push geometry (the key to goals at any angle to the cube's faces): the pushed face is the one
whose inward normal n is nearest the goal direction, followed by continuity while the cube turns;
phi is the goal direction measured from n (|phi| <= 45 deg at the start). A tip cannot push a face
beyond its friction cone (vehicle-object mu 0.5: 27 deg) without sliding off, so u is n turned
towards the goal by at most `max_push_angle`, and the contact point is offset along the face by
`-half_edge tan(alpha) - turn_gain * phi`: the first term puts the force line through the cube's
centre (pure translation along u), the second turns the cube so that n swings onto the goal
direction. Goals far off a face normal thus cost a short turning push instead of an endless
slide-off-and-retry loop.

Force: the velocity controller's force is proportional to the speed error, so an integral
`boost` on the commanded speed supplies the friction force (~0.6 m/s at mu 0.6). It grows only
while the tip touches the face, shrinks when the cube outruns the target, and is kept between
pushes (an estimate of the unknown friction). At high friction the contact's friction drags the
vehicle nose-down when the height loop climbs against it; the height error is therefore ignored
in a band around `push_height` while touching, and a vehicle pitching past `max_pitch` releases:
it pulls back without climbing and its boost is cut, instead of breaking the cube free at a
large tilt and throwing it off the table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from aerialpush.sim.body_views import BodyViews
from aerialpush.sim.rotation import quat_to_matrix

APPROACH, DESCEND, PUSH, BACKOFF = 0, 1, 2, 3
PHASES = ("approach", "descend", "push", "backoff")


@dataclass(frozen=True)
class ScriptedConfig:
    """Gains and heights of the scripted pusher (SI units); the scene's own numbers (table
    height, cube size, table top) come from the assets (`ScriptedPusher.for_env`)."""

    # arm tip heights above the table top (the cube spans 0-0.1 m above it, tip radius 0.012)
    push_height_above_table: float = 0.065  # m, while pushing
    travel_height_above_table: float = 0.20  # m, while repositioning
    clear_height_above_table: float = 0.15  # m, above this the tip clears the cube top
    standoff: float = 0.04  # m, gap between the tip and the face before descending
    position_gain: float = 2.0  # 1/s, tip position error -> velocity command
    max_speed: float = 0.5  # m/s, repositioning speed
    push_speed: float = 0.35  # m/s, pushing speed far from the goal
    push_slowdown: float = 1.5  # 1/s, pushing speed = clip(slowdown * d_og, min, push_speed)
    min_push_speed: float = 0.12  # m/s
    push_accel: float = 1.0  # m/s^2, ramp of the commanded pushing speed (limits the pitch)
    lateral_gain: float = 3.0  # 1/s, sideways correction of the tip onto its push line
    max_push_angle: float = 0.3  # rad, push direction off the face normal (friction cone 0.46)
    turn_gain: float = 0.04  # m/rad, contact offset along the face per rad of phi (turns the cube)
    max_offset: float = 0.035  # m, contact offset from the face centre
    boost_gain: float = 1.0  # 1/s, integral action on the pushing speed (friction is unknown)
    boost_drop: float = 0.2  # 1 per step, fraction of a speed excess removed from the boost
    max_boost: float = 0.8  # m/s
    edge_slowdown: float = 1.5  # 1/s, pushing speed <= slowdown * (distance to the edge - margin)
    edge_margin: float = 0.03  # m, cube centre to the table edge ahead
    max_pitch: float = 0.33  # rad, nose-down pitch above which the boost is cut while pushing
    release_speed: float = 0.2  # m/s, pull back (no climb) while the vehicle pitches past max_pitch
    pitch_drop: float = 0.8  # per step, factor on the boost above max_pitch (no force command)
    height_band_low: float = 0.03  # m, tip height error below push_height ignored while touching
    height_band_high: float = 0.01  # m, and above it
    height_gain: float = 3.0  # 1/s, tip height error -> climb rate
    max_climb: float = 0.5  # m/s
    max_descent: float = 0.3  # m/s
    # a descent overshoots push_height by ~0.025 m and creeps back: accepting the push within a
    # tolerance below (the touching band ignores such errors) saves ~1 s per push
    settled_climb: float = 0.1  # m/s, vertical speed below which a descent counts as finished
    at_height_tol: float = 0.025  # m, tip height error to push_height that finishes a descent
    yaw_gain: float = 2.0  # 1/s, yaw error -> yaw rate
    aligned_position: float = 0.03  # m, xy error to accept the pre-push point
    aligned_yaw: float = 0.12  # rad
    contact_gap: float = 0.015  # m, tip within this of the face plane counts as touching
    lost_gap: float = 0.10  # m, cube further ahead of the tip than this -> back off
    lost_angle: float = 0.7  # rad, heading this far off the face normal -> back off
    lost_goal_angle: float = 1.2  # rad, goal this far off the pushed face's normal -> back off
    clear_distance: float = 0.05  # m, tip this far from the cube's footprint is clear of it
    backoff_speed: float = 0.25  # m/s, retreat from the cube, then climb
    backoff_gap: float = 0.02  # m, tip to the cube's footprint before climbing
    max_cube_tilt: float = 0.1  # rad, a cube tipping further is released (back off)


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
        table_half: tuple[float, float] = (0.4, 0.25),
        table_top_z: float = 0.75,
        half_edge: float = 0.05,
    ):
        """table_half: m, half extents of the table top; table_top_z: m, its height; half_edge:
        m, cube centre to a face (the scene's numbers, from the assets in `for_env`)."""
        self.table_half = torch.tensor(table_half)
        self.config = c = config or ScriptedConfig()
        self.half_edge = half_edge
        self.push_height = table_top_z + c.push_height_above_table  # m, absolute
        self.travel_height = table_top_z + c.travel_height_above_table
        self.clear_height = table_top_z + c.clear_height_above_table
        self.dt = control_dt
        self.tip = torch.tensor(arm_tip)
        self.limits = (speed_xy, speed_z, heading_max, yaw_rate_max)
        n = num_envs
        self.phase = torch.full((n,), APPROACH, dtype=torch.long)
        self.normal = torch.zeros(n)  # rad, inward normal of the pushed face (push along it)
        # extra commanded speed (m/s) learned while pushing: the velocity controller's force is
        # proportional to the speed error, so a stuck push needs a larger command. Kept between
        # pushes of an episode: it is an estimate of the table's friction.
        self.boost = torch.zeros(n)
        self.v_push = torch.zeros(n)  # m/s, commanded speed along the push direction (ramped)
        self.last_goal = torch.full((n, 2), float("nan"))

    @classmethod
    def for_env(cls, env, config: ScriptedConfig | None = None) -> ScriptedPusher:
        act = env.sim.params
        tip = (act.arm_end[0] + act.arm_radius, act.arm_end[1], act.arm_end[2])
        return cls(
            env.num_envs,
            tip,
            act.action.speed_xy,
            act.action.speed_z,
            act.action.heading_max,
            act.action.yaw_rate_max,
            config,
            env.config.control_dt,
            tuple(v / 2 for v in env.sim.assets.table_top_size),
            env.sim.assets.table_top_z,
            act.object_half[0],
        )

    def reset(self, mask: torch.Tensor) -> None:
        mask = mask.cpu()
        self.phase[mask] = APPROACH
        self.boost[mask] = 0.0
        self.v_push[mask] = 0.0
        self.last_goal[mask] = float("nan")

    def act(self, bodies: BodyViews, goal_xy: torch.Tensor) -> torch.Tensor:
        """True body states ([N, ...], e.g. `env.privileged_bodies(obs)`), goal_xy [N, 2] ->
        action [N, 4] in [-1, 1]."""
        c = self.config
        vehicle, cube_body = bodies.vehicle, bodies.object
        goal = goal_xy.float().cpu()
        rot = quat_to_matrix(vehicle.quat.float().cpu())
        p_v, p_o = vehicle.pos.float().cpu(), cube_body.pos.float().cpu()
        v_v = vehicle.vel.float().cpu()
        tip = p_v + rot @ self.tip
        yaw = torch.atan2(rot[:, 1, 0], rot[:, 0, 0])
        pitch = torch.asin((-rot[:, 2, 0]).clamp(-1.0, 1.0))  # nose-down positive
        rot_o = quat_to_matrix(cube_body.quat.float().cpu())
        cube_yaw = _cube_yaw(rot_o)
        # cube tilt (rad): how far its most vertical axis is from the vertical
        cube_tilt = torch.acos(rot_o[:, 2, :].abs().max(-1).values.clamp(max=1.0))
        cube = p_o[:, :2]

        to_goal = goal - cube
        d_og = to_goal.norm(dim=-1)
        goal_dir = torch.atan2(to_goal[:, 1], to_goal[:, 0])

        # the face to push: the one whose inward normal is nearest the goal direction (kept while
        # pushing); phi is the goal direction measured from that normal
        quarter = math.pi / 2
        phase = self.phase
        best_normal = cube_yaw + quarter * torch.round(_wrap(goal_dir - cube_yaw) / quarter)
        # the pushed face, followed by continuity (the cube turns while pushed)
        kept_normal = cube_yaw + quarter * torch.round(_wrap(self.normal - cube_yaw) / quarter)
        new_goal = (goal - self.last_goal).abs().sum(-1) > 1e-6
        new_goal |= self.last_goal.isnan().any(-1)
        self.last_goal = goal.clone()
        pushing = phase == PUSH
        # after a completion, a push goes on only if the new goal lies ahead of the same face
        keep = pushing & (_wrap(best_normal - kept_normal).abs() < 0.1)
        phase = torch.where(pushing & new_goal & ~keep, BACKOFF, phase)
        normal_dir = torch.where(phase == PUSH, kept_normal, best_normal)
        self.normal = normal_dir
        phi = _wrap(goal_dir - normal_dir)

        # push geometry: direction u within the friction cone of the face, contact point on the
        # face offset so the push turns the cube's normal towards the goal
        alpha = phi.clamp(-c.max_push_angle, c.max_push_angle)
        push_dir = normal_dir + alpha
        u = torch.stack([torch.cos(push_dir), torch.sin(push_dir)], -1)
        u_perp = torch.stack([-u[:, 1], u[:, 0]], -1)
        n = torch.stack([torch.cos(normal_dir), torch.sin(normal_dir)], -1)
        t = torch.stack([-n[:, 1], n[:, 0]], -1)
        offset = -self.half_edge * torch.tan(alpha) - c.turn_gain * phi
        offset = offset.clamp(-c.max_offset, c.max_offset)
        contact = cube - self.half_edge * n + offset[:, None] * t  # on the face
        pre_push = contact - c.standoff * u

        rel = tip[:, :2] - cube
        gap = -(rel * n).sum(-1) - self.half_edge  # tip to the face plane, along the normal
        along_face = (rel * t).sum(-1)
        # tip to the cube's footprint (xy), in the cube's frame
        cos_c, sin_c = torch.cos(cube_yaw), torch.sin(cube_yaw)
        local = torch.stack(
            [cos_c * rel[:, 0] + sin_c * rel[:, 1], -sin_c * rel[:, 0] + cos_c * rel[:, 1]], -1
        )
        box_dist = (local.abs() - self.half_edge).clamp_min(0.0).norm(dim=-1)
        yaw_err = _wrap(push_dir - yaw)
        xy_err = (pre_push - tip[:, :2]).norm(dim=-1)

        # transitions
        lost = (
            (gap > c.lost_gap)
            | (gap < -0.02)
            | (along_face.abs() > self.half_edge + 0.01)
            | (_wrap(yaw - normal_dir).abs() > c.lost_angle)
            | (phi.abs() > c.lost_goal_angle)
        )
        lost |= cube_tilt > c.max_cube_tilt
        phase = torch.where((phase == PUSH) & lost, BACKOFF, phase)
        cleared = (tip[:, 2] > self.clear_height) | (box_dist > c.clear_distance)
        phase = torch.where((phase == BACKOFF) & cleared, APPROACH, phase)
        phase = torch.where((phase == DESCEND) & (xy_err > 2 * c.aligned_position), APPROACH, phase)
        aligned = (xy_err < c.aligned_position) & (yaw_err.abs() < c.aligned_yaw)
        phase = torch.where((phase == APPROACH) & aligned, DESCEND, phase)
        settled = v_v[:, 2].abs() < c.settled_climb  # the descent has stopped
        at_height = ((tip[:, 2] - self.push_height).abs() < c.at_height_tol) & settled
        phase = torch.where((phase == DESCEND) & at_height, PUSH, phase)
        self.phase = phase
        pushing = phase == PUSH

        # repositioning: P-control of the tip, slower while the heading is still turning
        v_xy = c.position_gain * (pre_push - tip[:, :2])
        speed = v_xy.norm(dim=-1, keepdim=True)
        v_xy = v_xy * (c.max_speed / speed.clamp_min(c.max_speed))
        v_xy = v_xy * (1.0 - yaw_err.abs().clamp(max=0.8))[:, None]
        # never sweep a low tip across the cube: climb first
        blocked = (
            (tip[:, 2] < self.clear_height)
            & (box_dist < c.clear_distance)
            & (xy_err > c.aligned_position)
        )
        v_xy = torch.where(blocked[:, None], 0.0, v_xy)
        # backing off: straight away from the cube
        away = rel / rel.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        v_xy = torch.where((phase == BACKOFF)[:, None], c.backoff_speed * away, v_xy)

        # pushing: along u at a speed that tapers near the goal, ramped, plus the friction boost
        target = (c.push_slowdown * d_og).clamp(c.min_push_speed, c.push_speed)
        # and slower still when the cube nears a table edge ahead of it (it must not fall off)
        edge_room = _distance_to_edge(cube, u, self.table_half)
        target = torch.minimum(
            target, (c.edge_slowdown * (edge_room - c.edge_margin)).clamp_min(0.0)
        )
        speed_along = (v_v[:, :2] * u).sum(-1)
        touching = pushing & (gap < c.contact_gap)
        shortfall = target - speed_along
        boost = torch.where(
            shortfall > 0,
            self.boost + self.dt * c.boost_gain * shortfall,
            self.boost + c.boost_drop * shortfall,
        )
        # a vehicle tipping far nose-down is about to break the cube free with too much force
        tipping = pitch > c.max_pitch
        boost = torch.where(tipping, self.boost * c.pitch_drop, boost)
        self.boost = torch.where(touching, boost.clamp(0.0, c.max_boost), self.boost)
        wanted = target + torch.where(touching, self.boost, 0.0)
        v_push = torch.minimum(wanted, self.v_push + c.push_accel * self.dt)
        # release: a vehicle pitching far nose-down (contact friction is tipping it over) pulls
        # back instead of pushing on, without climbing
        release = pushing & tipping
        v_push = torch.where(release, -c.release_speed, v_push)
        self.v_push = torch.where(pushing, v_push, 0.0)
        lateral = ((tip[:, :2] - contact) * u_perp).sum(-1)
        v_push_xy = u * v_push[:, None] - c.lateral_gain * lateral[:, None] * u_perp
        v_xy = torch.where(pushing[:, None], v_push_xy, v_xy)

        # backing off: climb only once the tip has left the cube (a low tip may be under its edge)
        low = (
            (phase == PUSH) | (phase == DESCEND) | ((phase == BACKOFF) & (box_dist < c.backoff_gap))
        )
        target_z = torch.where(low, self.push_height, self.travel_height)
        z_err = target_z - tip[:, 2]
        # in contact, a climb command drags the tip along the face: friction pitches the vehicle
        band = torch.where(
            tip[:, 2] < self.push_height,
            (tip[:, 2] - (self.push_height - c.height_band_low)).clamp(max=0.0),
            (tip[:, 2] - (self.push_height + c.height_band_high)).clamp(min=0.0),
        )
        z_err = torch.where(touching, -band, z_err)
        z_err = torch.where(
            release & (tip[:, 2] > self.push_height - c.height_band_low), 0.0, z_err
        )
        v_z = (c.height_gain * z_err).clamp(-c.max_descent, c.max_climb)
        return self._to_action(v_xy, v_z, c.yaw_gain * yaw_err, yaw)

    def _to_action(self, v_xy, v_z, yaw_rate, yaw) -> torch.Tensor:
        """Invert the action mapping (docs/spec.md section 4) for W-frame velocity set points."""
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


def _distance_to_edge(p: torch.Tensor, u: torch.Tensor, half: torch.Tensor) -> torch.Tensor:
    """Distance (m) from points p [N, 2] on the table along unit directions u [N, 2] to its edge."""
    room = torch.where(u > 0, half - p, p + half) / u.abs().clamp_min(1e-6)
    return room.min(-1).values


def _cube_yaw(rot: torch.Tensor) -> torch.Tensor:
    """Yaw (rad, modulo pi/2) of a cube resting on any face: that of its most horizontal axis."""
    axis = rot[:, 2, :].abs().argmin(-1)  # [N], the body axis with the least vertical component
    col = rot.gather(2, axis[:, None, None].expand(-1, 3, 1))[:, :, 0]
    return torch.atan2(col[:, 1], col[:, 0])


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi
