"""The push task's per-step logic in two kernels over the exported state (docs/spec.md sections 5-7):
reward terms, goal completion and the termination tests (`rewards_and_endings`), and the
observation vector (`observation`), one launch each, one thread per env. This is the task's one
implementation (aerialpush/task/logic.py launches it for PushEnv); tests/task/reference_task.py
is the torch reference it is checked against.

Inputs and outputs are ndarrays (torch tensors passed without copies): `state` [N, 2, 13] (vehicle,
object; pos, quat, vel, omega, as Simulator.raw_state()), `touch` [N, 5] int32 flags, goals and
object positions [N, 2] float32, flags and counters int32.
"""

from dataclasses import dataclass

from .backend import params_arg, ti
from .bodies import OBJECT, VEHICLE
from .constants import (
    STATE_FIELDS,
    TOUCH_OBJECT_TABLE,
    TOUCH_VEHICLE_ROOM,
    TOUCH_VEHICLE_TABLE,
)
from .geometry import quat_to_mat, vec3

# The reward terms, in the order of the `terms` columns; their sum is the reward.
REWARD_TERMS = ("approach_xy", "approach_z", "progress", "completion")
NUM_TERMS = len(REWARD_TERMS)
# How an episode ended, logged as `log/end_cause` (the index; 0 while it runs). When several hold
# at the same step, the first in this order (after "running") is reported: a non-finite state,
# the vehicle too far, the cube off the table, vehicle contact with the table, with the room, and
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
CAUSE_NON_FINITE = END_CAUSES.index("non_finite")
CAUSE_TOO_FAR = END_CAUSES.index("too_far")
CAUSE_OFF_TABLE = END_CAUSES.index("object_off_table")
CAUSE_TABLE = END_CAUSES.index("vehicle_table_contact")
CAUSE_ROOM = END_CAUSES.index("vehicle_room_contact")
CAUSE_TIME_LIMIT = END_CAUSES.index("time_limit")
STATE_DIM = 16  # the observation vector (docs/spec.md section 5)
# columns of the counters ndarray
COUNTERS = ("episode_step", "contact_steps", "off_table_steps")
EPISODE_STEP, CONTACT_STEPS, OFF_TABLE_STEPS = range(len(COUNTERS))
# first columns of the packed body state's fields
POS, QUAT, VEL, OMEGA = (STATE_FIELDS[name][0] for name in ("pos", "quat", "vel", "omega"))


@dataclass(frozen=True)
class TaskParams:
    """The task's constants (SI units), compiled into the kernels."""

    manipulator_origin: tuple[float, float, float]  # m, in the vehicle's frame B
    approach_xy_gain: float
    approach_xy_threshold: float  # m
    tilt_gain: float
    approach_z_gain: float
    approach_z_threshold: float  # m
    progress_gain: float  # per m
    completion_gain: float
    completion_radius: float  # m
    contact_limit: int  # env steps of vehicle contact that end an episode
    off_table_limit: int  # env steps of the cube off the table that end an episode
    max_distance: float  # m, vehicle from the table centre
    table_centre: tuple[float, float, float]  # m, in W
    table_contact_ends: bool  # False in evaluation mode
    episode_steps: int


@ti.func
def f_plus(d, gain):
    return gain / (1.0 + d * d)


@ti.func
def f_minus(d, gain, threshold):
    out = -1.0
    if d > threshold:
        out = f_plus(d, gain) - gain - 1.0
    return out


@ti.func
def _body(state: ti.template(), i_b, k):
    """(pos, quat, vel, omega) of body k of env i_b in the exported state (STATE_FIELDS)."""
    pos = vec3(state[i_b, k, POS], state[i_b, k, POS + 1], state[i_b, k, POS + 2])
    quat = ti.Vector(
        [
            state[i_b, k, QUAT],
            state[i_b, k, QUAT + 1],
            state[i_b, k, QUAT + 2],
            state[i_b, k, QUAT + 3],
        ]
    )
    vel = vec3(state[i_b, k, VEL], state[i_b, k, VEL + 1], state[i_b, k, VEL + 2])
    omega = vec3(state[i_b, k, OMEGA], state[i_b, k, OMEGA + 1], state[i_b, k, OMEGA + 2])
    return pos, quat, vel, omega


@ti.func
def _position(state: ti.template(), i_b, k):
    return vec3(state[i_b, k, POS], state[i_b, k, POS + 1], state[i_b, k, POS + 2])


@ti.func
def _xy_distance(ax, ay, bx, by):
    return ti.sqrt((ax - bx) ** 2 + (ay - by) ** 2)


@ti.func
def _against_goal(
    state: ti.template(),
    goal_xy: ti.template(),
    prev_xy: ti.template(),
    i_b,
    p: params_arg(TaskParams),
):
    """What both kernels start from for env i_b: the vehicle's (pos, vel, omega) and rotation,
    the manipulator point p_m and the object's position (W), the object's xy in float32, the
    goal's xy, d_og^xy and its decrease since the previous step (prev_xy)."""
    pos_v, quat_v, vel_v, omega_v = _body(state, i_b, VEHICLE)
    pos_o = _position(state, i_b, OBJECT)
    rot = quat_to_mat(quat_v)
    p_m = pos_v + rot @ ti.Vector(p.manipulator_origin)
    ox = ti.cast(pos_o[0], ti.f32)
    oy = ti.cast(pos_o[1], ti.f32)
    gx, gy = goal_xy[i_b, 0], goal_xy[i_b, 1]
    d_og = _xy_distance(ox, oy, gx, gy)
    delta = _xy_distance(prev_xy[i_b, 0], prev_xy[i_b, 1], gx, gy) - d_og
    return pos_v, vel_v, omega_v, rot, p_m, pos_o, ox, oy, gx, gy, d_og, delta


@ti.kernel
def rewards_and_endings(
    state: ti.types.ndarray(),
    touch: ti.types.ndarray(),
    non_finite: ti.types.ndarray(),
    goal_xy: ti.types.ndarray(),
    prev_object_xy: ti.types.ndarray(),
    live: ti.types.ndarray(),
    counters: ti.types.ndarray(),
    terms: ti.types.ndarray(),
    object_xy: ti.types.ndarray(),
    goal_done: ti.types.ndarray(),
    cause: ti.types.ndarray(),
    p: ti.template(),
):
    """One env step's task logic after the physics: the reward terms [N, 4] (0 where not live),
    the object's xy [N, 2], goal_done [N] (live and within the completion radius of the goal
    before switching), the end cause [N] (index into END_CAUSES, 0 while running) and the
    counters [N, 3] (episode step, vehicle contact steps, cube-off-table steps) updated in place."""
    for i_b in range(state.shape[0]):
        pos_v, _vel, _omega, rot, p_m, pos_o, ox, oy, _gx, _gy, d_og, delta = _against_goal(
            state, goal_xy, prev_object_xy, i_b, p
        )
        object_xy[i_b, 0] = ox
        object_xy[i_b, 1] = oy
        is_live = live[i_b] != 0
        d_mo_xy = _xy_distance(p_m[0], p_m[1], pos_o[0], pos_o[1])
        d_mo_z = ti.abs(p_m[2] - pos_o[2])
        d_q = ti.abs(1.0 - rot[2, 2])
        approach_xy = f_minus(d_mo_xy, p.approach_xy_gain, p.approach_xy_threshold) * (
            1.0 + f_plus(d_q, p.tilt_gain)
        )
        approach_z = f_minus(d_mo_z, p.approach_z_gain, p.approach_z_threshold)
        progress = p.progress_gain * delta
        completion = 0.0
        if d_og < p.completion_radius:
            completion = p.completion_gain
        if not is_live:
            approach_xy, approach_z, progress, completion = 0.0, 0.0, 0.0, 0.0
        terms[i_b, 0] = ti.cast(approach_xy, ti.f32)
        terms[i_b, 1] = ti.cast(approach_z, ti.f32)
        terms[i_b, 2] = ti.cast(progress, ti.f32)
        terms[i_b, 3] = ti.cast(completion, ti.f32)
        goal_done[i_b] = 1 if is_live and d_og < p.completion_radius else 0

        if is_live:
            counters[i_b, EPISODE_STEP] += 1
        room = touch[i_b, TOUCH_VEHICLE_ROOM] != 0
        table = touch[i_b, TOUCH_VEHICLE_TABLE] != 0 and p.table_contact_ends
        if room or table:
            counters[i_b, CONTACT_STEPS] += 1
        else:
            counters[i_b, CONTACT_STEPS] = 0
        if touch[i_b, TOUCH_OBJECT_TABLE] != 0:
            counters[i_b, OFF_TABLE_STEPS] = 0
        else:
            counters[i_b, OFF_TABLE_STEPS] += 1
        centre = ti.Vector(p.table_centre)
        far = (ti.cast(pos_v, ti.f32) - ti.cast(centre, ti.f32)).norm() > p.max_distance
        contact_up = counters[i_b, CONTACT_STEPS] >= p.contact_limit
        ending = 0  # the first that holds, in the order of END_CAUSES
        if non_finite[i_b] != 0:
            ending = CAUSE_NON_FINITE
        elif far:
            ending = CAUSE_TOO_FAR
        elif counters[i_b, OFF_TABLE_STEPS] >= p.off_table_limit:
            ending = CAUSE_OFF_TABLE
        elif contact_up and table:
            ending = CAUSE_TABLE
        elif contact_up:
            ending = CAUSE_ROOM
        if not is_live:
            ending = 0
        if is_live and ending == 0 and counters[i_b, EPISODE_STEP] >= p.episode_steps:
            ending = CAUSE_TIME_LIMIT
        cause[i_b] = ending


@ti.kernel
def observation(
    state: ti.types.ndarray(),
    goal_xy: ti.types.ndarray(),
    goal_z: ti.types.ndarray(),
    prev_object_xy: ti.types.ndarray(),
    first: ti.types.ndarray(),
    out: ti.types.ndarray(),
    p: ti.template(),
):
    """The state vector [N, 16] float32 (docs/spec.md section 5: roll, pitch, v_B, w_B, d_mo,
    u_mo, d_og^xy, delta d_og^xy (0 where `first`), u_mg^xy) against the goals (goal_xy [N, 2],
    goal_z [N] float32: the height of each env's goal point, its cube's centre at rest)."""
    for i_b in range(state.shape[0]):
        _pos, vel_v, omega_v, rot, p_m, pos_o, _ox, _oy, gx, gy, d_og, moved = _against_goal(
            state, goal_xy, prev_object_xy, i_b, p
        )
        delta = ti.cast(0.0, ti.f32)
        if first[i_b] == 0:
            delta = moved
        roll = ti.atan2(rot[2, 1], rot[2, 2])
        pitch = ti.atan2(-rot[2, 0], ti.sqrt(rot[2, 1] ** 2 + rot[2, 2] ** 2))
        to_obj = pos_o - p_m
        d_mo = to_obj.norm()
        u_mo = rot.transpose() @ to_obj / ti.max(d_mo, 1e-9)
        to_goal = rot.transpose() @ (vec3(gx, gy, goal_z[i_b]) - p_m)
        norm_goal = ti.max(ti.sqrt(to_goal[0] ** 2 + to_goal[1] ** 2), 1e-9)
        v_b = rot.transpose() @ vel_v
        w_b = rot.transpose() @ omega_v
        values = ti.Vector(
            [
                roll, pitch, v_b[0], v_b[1], v_b[2], w_b[0], w_b[1], w_b[2], d_mo,
                u_mo[0], u_mo[1], u_mo[2], d_og, delta, to_goal[0] / norm_goal,
                to_goal[1] / norm_goal,
            ]
        )  # fmt: skip
        for k in ti.static(range(STATE_DIM)):
            out[i_b, k] = ti.cast(values[k], ti.f32)
