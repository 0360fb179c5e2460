"""Quadrotor laws: the paper's action mapping, Lee velocity controller, allocation, motor lag."""

from .backend import params_arg, ti
from .geometry import (
    cross3,
    dot3,
    mat3,
    mat4_vec,
    mat_t_mat,
    mat_vec,
    norm3,
    vec3,
    vec4,
    vee,
    yaw_of,
)
from .params import ActionScale, ControllerGains


@ti.func
def action_to_velocity_command(action: vec4, scale: params_arg(ActionScale)) -> vec4:
    """Paper eq. 1-4: a in [-1, 1]^4 (clipped) -> yaw-frame (v_x, v_y, v_z, w_z) (m/s, rad/s);
    scale: a params.ActionScale."""
    a = ti.min(ti.max(action, -1.0), 1.0)
    speed = scale.speed_xy * 0.5 * (a[0] + 1.0)
    heading = scale.heading_max * a[1]
    return vec4(
        speed * ti.cos(heading),
        speed * ti.sin(heading),
        scale.speed_z * a[2],
        scale.yaw_rate_max * a[3],
    )


@ti.func
def yaw_frame_to_world(rot: mat3, v_yaw: vec3) -> vec3:
    """Rotate a yaw-frame vector by the vehicle's current heading."""
    psi = yaw_of(rot)
    c = ti.cos(psi)
    s = ti.sin(psi)
    return vec3(c * v_yaw[0] - s * v_yaw[1], s * v_yaw[0] + c * v_yaw[1], v_yaw[2])


@ti.func
def lee_velocity_control(
    rot: mat3,
    vel: vec3,
    omega_body: vec3,
    vel_des: vec3,
    yaw_rate_des,
    mass,
    gravity,
    inertia: vec3,
    inertia_scale,
    gains: params_arg(ControllerGains),
):
    """Geometric velocity controller on SE(3) (Lee et al.; Aerial Gym's velocity controller).

    vel, vel_des in W (m/s); omega_body in B (rad/s); yaw_rate_des (rad/s); mass (kg), gravity
    (m/s^2) and the principal inertia (kg m^2, inertia_scale times `inertia`) of the vehicle;
    gains: a params.ControllerGains.
    The desired acceleration k_vel (v_d - v) plus gravity gives the force F = m (a_d + g e3),
    whose tilt is limited; the collective thrust is F . b3 and the desired attitude has
    b3_d = F / |F| and the current heading.
    Returns (collective thrust N, body torque N m).
    """
    k_vel, k_rot, k_omega = ti.Vector(gains.k_vel), ti.Vector(gains.k_rot), ti.Vector(gains.k_omega)
    tan_max_tilt = gains.tan_max_tilt
    force = mass * (k_vel * (vel_des - vel) + vec3(0.0, 0.0, gravity))
    force[2] = ti.max(force[2], 0.2 * mass * gravity)
    # (the floor under the square keeps its reverse-mode derivative finite when the horizontal
    # force is exactly 0; it does not change the limit's outcome: limit >= 0.2 m g tan > 0)
    horizontal = ti.sqrt(ti.max(force[0] * force[0] + force[1] * force[1], 1e-30))
    limit = force[2] * tan_max_tilt
    if horizontal > limit:
        force[0] *= limit / horizontal
        force[1] *= limit / horizontal
    b3 = vec3(rot[0, 2], rot[1, 2], rot[2, 2])
    thrust = ti.max(dot3(force, b3), 0.0)
    b3_des = force / norm3(force)
    psi = yaw_of(rot)
    heading = vec3(ti.cos(psi), ti.sin(psi), 0.0)
    b2_des = cross3(b3_des, heading)
    b2_des = b2_des / norm3(b2_des)
    b1_des = cross3(b2_des, b3_des)
    rot_des = mat3(
        [b1_des[0], b2_des[0], b3_des[0]],
        [b1_des[1], b2_des[1], b3_des[1]],
        [b1_des[2], b2_des[2], b3_des[2]],
    )
    err_rot = 0.5 * vee(mat_t_mat(rot_des, rot) - mat_t_mat(rot, rot_des))
    omega_des = mat_vec(mat_t_mat(rot, rot_des), vec3(0.0, 0.0, yaw_rate_des))
    err_omega = omega_body - omega_des
    gyroscopic = cross3(omega_body, inertia * omega_body)
    torque = -k_rot * err_rot - k_omega * err_omega + inertia_scale * gyroscopic
    return thrust, torque


@ti.func
def allocate(thrust, torque: vec3, alloc_inv: ti.template(), thrust_min, thrust_max) -> vec4:
    """Rotor thrusts (N) for a desired (collective thrust, body torque), clamped to the limits."""
    wrench = vec4(thrust, torque[0], torque[1], torque[2])
    return ti.min(ti.max(mat4_vec(alloc_inv, wrench), thrust_min), thrust_max)


@ti.func
def motor_lag(thrust: vec4, thrust_des: vec4, alpha) -> vec4:
    """Exact first-order lag over one substep: alpha = 1 - exp(-dt / tau)."""
    return thrust + alpha * (thrust_des - thrust)


@ti.func
def rotor_wrench(thrust: vec4, alloc: ti.template()):
    """Collective thrust (N, along z_B) and body torque (N m) of the rotor thrusts."""
    wrench = mat4_vec(alloc, thrust)
    return wrench[0], vec3(wrench[1], wrench[2], wrench[3])
