"""The forces of one substep: controller, motors, rotor wrench, gravity, the object's external
force and the gyroscopic terms on the velocities; then semi-implicit position integration."""

from . import body_params, quadrotor
from .backend import params_arg, ti
from .bodies import OBJECT, VEHICLE
from .constants import MODE_ACTION, MODE_THRUST
from .geometry import (
    cross3,
    inv_inertia_world,
    mat_t_vec,
    mat_vec,
    quat_integrate,
    quat_to_mat,
    vec3,
    vec4,
)
from .params import WorldParams


@ti.func
def apply_rotors_and_forces(world: ti.template(), i_b, bodies, rotor_thrust: vec4, cmd: vec4, mode):
    """Env i_b of `world` (a World, or anything with its `p`, `body_params` and `object_force`):
    controller (per `mode`, a MODE_* code), motors, forces and gyroscopic terms on the velocities
    of `bodies`, with env i_b's masses, inertias, motor lag and thrust scale; refreshes each body's
    rotation and world inverse inertia. Returns (bodies, rotor thrusts N)."""
    out = bodies
    alpha, mass_ratio, inv_mass_ratio, thrust_scale = body_params.vehicle_factors(world, i_b)
    vel_v, omega_v, thrust = vehicle_forces(
        world.p, alpha, mass_ratio, inv_mass_ratio, thrust_scale, bodies.vehicle.quat,
        bodies.vehicle.vel, bodies.vehicle.omega, rotor_thrust, cmd, mode,
    )  # fmt: skip
    out.vehicle.vel = vel_v
    out.vehicle.omega = omega_v
    rot_v = quat_to_mat(bodies.vehicle.quat)
    out.vehicle.rot = rot_v
    out.vehicle.inv_inertia = inv_inertia_world(rot_v, body_params.inv_inertia(world, i_b, VEHICLE))
    # the object's mass enters as m_0 / m on the external force; its gyroscopic term does not
    # depend on a uniform scale of its inertia (a solid cube's m a^2 / 6), so the nominal serves
    vel_o, omega_o = object_forces(
        world.p, bodies.object.quat, bodies.object.vel, bodies.object.omega,
        world.object_force[i_b] * body_params.object_inv_mass_ratio(world, i_b), world.p.object_mass,
        ti.Vector(world.p.object_inertia),
    )  # fmt: skip
    out.object.vel = vel_o
    out.object.omega = omega_o
    rot_o = quat_to_mat(bodies.object.quat)
    out.object.rot = rot_o
    out.object.inv_inertia = inv_inertia_world(rot_o, body_params.inv_inertia(world, i_b, OBJECT))
    return out, thrust


@ti.func
def vehicle_forces(
    p: params_arg(WorldParams), motor_alpha, mass_ratio, inv_mass_ratio, thrust_scale, quat, vel,
    omega, rotor_thrust: vec4, cmd: vec4, mode,
):  # fmt: skip
    """The vehicle's part of a substep's forces on plain vectors (W frame): controller (per
    `mode`), motor lag (motor_alpha = 1 - exp(-dt / tau)), rotor wrench (thrust_scale times the
    motors' thrusts: the controller does not know it), gravity and Euler's equations.

    The vehicle's mass is mass_ratio times the nominal (inv_mass_ratio = 1 / mass_ratio), and its
    inertia scales with it; the controller is given both. They enter as factors on the nominal
    constants' terms, exactly 1 at the nominal mass (see body_params.py).
    Returns (velocity m/s, angular velocity rad/s, the motors' thrusts N)."""
    dt = p.solver.substep
    g = vec3(0.0, 0.0, -p.gravity)
    inertia_v = ti.Vector(p.vehicle_inertia)  # nominal; the env's is mass_ratio times it
    rot_v = quat_to_mat(quat)
    omega_body = mat_t_vec(rot_v, omega)
    thrust_des = ti.min(ti.max(cmd, p.thrust_min), p.thrust_max)
    if mode != MODE_THRUST:
        vel_cmd = cmd
        if mode == MODE_ACTION:
            vel_cmd = quadrotor.action_to_velocity_command(cmd, p.action)
        vel_des = quadrotor.yaw_frame_to_world(rot_v, vel_cmd.xyz)
        collective, torque = quadrotor.lee_velocity_control(
            rot_v, vel, omega_body, vel_des, vel_cmd[3], p.vehicle_mass * mass_ratio, p.gravity,
            inertia_v, mass_ratio, p.controller,
        )  # fmt: skip
        thrust_des = quadrotor.allocate(
            collective, torque, ti.Matrix(p.alloc_inv), p.thrust_min, p.thrust_max
        )
    thrust = quadrotor.motor_lag(rotor_thrust, thrust_des, motor_alpha)
    # the rotors' wrench over mass_ratio (the env's mass is r m_0, its inertia r J_0): then
    # F / (r m_0) = (F / r) / m_0 and (tau - w x (r J_0) w) / (r J_0) = (tau / r - w x J_0 w) / J_0
    per_nominal = (thrust_scale * inv_mass_ratio) * thrust
    collective, torque_body = quadrotor.rotor_wrench(per_nominal, ti.Matrix(p.alloc))
    b3 = vec3(rot_v[0, 2], rot_v[1, 2], rot_v[2, 2])
    vel_new = vel + dt * (collective / p.vehicle_mass * b3 + g)
    # Euler's equations in the body frame, then back to W (into a new local, as object_forces)
    omega_next = (
        omega_body + dt * (torque_body - cross3(omega_body, inertia_v * omega_body)) / inertia_v
    )
    return vel_new, mat_vec(rot_v, omega_next), thrust


@ti.func
def object_forces(p: params_arg(WorldParams), quat, vel, omega, force, mass, inertia_o: vec3):
    """The object's part of a substep's forces on plain vectors (W frame): gravity, the external
    force (N, at its centre) and the gyroscopic term, for its mass (kg) and principal inertia
    (kg m^2). Returns (velocity m/s, angular velocity rad/s)."""
    dt = p.solver.substep
    g = vec3(0.0, 0.0, -p.gravity)
    rot_o = quat_to_mat(quat)
    vel_new = vel + dt * (force / mass + g)
    omega_o = mat_t_vec(rot_o, omega)
    # a new local, not `omega_o -= ...`: Taichi 1.7.4's reverse mode dropped the adjoint of
    # `omega` in float32 through the reassigned local (float64 was right)
    omega_next = omega_o - dt * cross3(omega_o, inertia_o * omega_o) / inertia_o
    return vel_new, mat_vec(rot_o, omega_next)


@ti.func
def integrate_positions(bodies, dt: ti.template()):
    """Semi-implicit Euler: positions and orientations from the solved velocities (dt in s)."""
    out = bodies
    out.vehicle.pos += dt * bodies.vehicle.vel
    out.vehicle.quat = quat_integrate(bodies.vehicle.quat, bodies.vehicle.omega, dt)
    out.object.pos += dt * bodies.object.vel
    out.object.quat = quat_integrate(bodies.object.quat, bodies.object.omega, dt)
    return out
