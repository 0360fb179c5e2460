"""The forces of one substep: controller, motors, rotor wrench, gravity, the object's external
force and the gyroscopic terms on the velocities; then semi-implicit position integration."""

from . import quadrotor
from .backend import params_arg, ti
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
    """Env i_b of `world` (a World): controller (per `mode`, a MODE_* code), motors, forces and
    gyroscopic terms on the velocities of `bodies`; refreshes each body's rotation and world
    inverse inertia. Returns (bodies, rotor thrusts N)."""
    out = bodies
    vel_v, omega_v, thrust = vehicle_forces(
        world.p, world.motor_alpha, bodies.vehicle.quat, bodies.vehicle.vel, bodies.vehicle.omega,
        rotor_thrust, cmd, mode,
    )  # fmt: skip
    out.vehicle.vel = vel_v
    out.vehicle.omega = omega_v
    rot_v = quat_to_mat(bodies.vehicle.quat)
    out.vehicle.rot = rot_v
    out.vehicle.inv_inertia = inv_inertia_world(rot_v, 1.0 / ti.Vector(world.p.vehicle_inertia))
    vel_o, omega_o = object_forces(
        world.p, bodies.object.quat, bodies.object.vel, bodies.object.omega, world.object_force[i_b],
        world.p.object_mass,
    )  # fmt: skip
    out.object.vel = vel_o
    out.object.omega = omega_o
    rot_o = quat_to_mat(bodies.object.quat)
    out.object.rot = rot_o
    out.object.inv_inertia = inv_inertia_world(rot_o, 1.0 / ti.Vector(world.p.object_inertia))
    return out, thrust


@ti.func
def vehicle_forces(
    p: params_arg(WorldParams), motor_alpha, quat, vel, omega, rotor_thrust: vec4, cmd: vec4, mode
):
    """The vehicle's part of a substep's forces on plain vectors (W frame): controller (per
    `mode`), motor lag (motor_alpha = 1 - exp(-dt / tau)), rotor wrench, gravity and Euler's
    equations. Returns (velocity m/s, angular velocity rad/s, rotor thrusts N)."""
    dt = p.solver.substep
    g = vec3(0.0, 0.0, -p.gravity)
    inertia_v = ti.Vector(p.vehicle_inertia)
    rot_v = quat_to_mat(quat)
    omega_body = mat_t_vec(rot_v, omega)
    thrust_des = ti.min(ti.max(cmd, p.thrust_min), p.thrust_max)
    if mode != MODE_THRUST:
        vel_cmd = cmd
        if mode == MODE_ACTION:
            vel_cmd = quadrotor.action_to_velocity_command(cmd, p.action)
        vel_des = quadrotor.yaw_frame_to_world(rot_v, vel_cmd.xyz)
        collective, torque = quadrotor.lee_velocity_control(
            rot_v, vel, omega_body, vel_des, vel_cmd[3], p.vehicle_mass, p.gravity, inertia_v,
            p.controller,
        )  # fmt: skip
        thrust_des = quadrotor.allocate(
            collective, torque, ti.Matrix(p.alloc_inv), p.thrust_min, p.thrust_max
        )
    thrust = quadrotor.motor_lag(rotor_thrust, thrust_des, motor_alpha)
    collective, torque_body = quadrotor.rotor_wrench(thrust, ti.Matrix(p.alloc))
    b3 = vec3(rot_v[0, 2], rot_v[1, 2], rot_v[2, 2])
    vel_new = vel + dt * (collective / p.vehicle_mass * b3 + g)
    # Euler's equations in the body frame, then back to W (into a new local, as object_forces)
    omega_next = (
        omega_body + dt * (torque_body - cross3(omega_body, inertia_v * omega_body)) / inertia_v
    )
    return vel_new, mat_vec(rot_v, omega_next), thrust


@ti.func
def object_forces(p: params_arg(WorldParams), quat, vel, omega, force, mass):
    """The object's part of a substep's forces on plain vectors (W frame): gravity, the external
    force (N, at its centre) and the gyroscopic term, for a mass (kg) that scales the inertia
    (its assets' mass: the forward simulator's). Returns (velocity m/s, angular velocity rad/s)."""
    dt = p.solver.substep
    g = vec3(0.0, 0.0, -p.gravity)
    inertia_o = ti.Vector(p.object_inertia) * (mass / p.object_mass)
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
