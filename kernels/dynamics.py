"""The forces of one substep: controller, motors, rotor wrench, gravity, the object's external
force and the gyroscopic terms on the velocities; then semi-implicit position integration."""

import taichi as ti

from . import quadrotor
from .constants import MODE_ACTION, MODE_THRUST
from .geometry import inv_inertia_world, quat_integrate, quat_to_mat, vec3, vec4


@ti.func
def apply_rotors_and_forces(world: ti.template(), i_b, bodies, rotor_thrust: vec4, cmd: vec4, mode):
    """Env i_b of `world` (a World): controller (per `mode`, a MODE_* code), motors, forces and
    gyroscopic terms on the velocities of `bodies`; refreshes each body's rotation and world
    inverse inertia. Returns (bodies, rotor thrusts N)."""
    out = bodies
    dt = world.p.solver.substep
    g = vec3(0.0, 0.0, -world.p.gravity)
    inertia_v = ti.Vector(world.p.vehicle_inertia)
    rot_v = quat_to_mat(bodies.vehicle.quat)
    omega_body = rot_v.transpose() @ bodies.vehicle.omega
    thrust_des = ti.min(ti.max(cmd, world.p.thrust_min), world.p.thrust_max)
    if mode != MODE_THRUST:
        vel_cmd = cmd
        if mode == MODE_ACTION:
            vel_cmd = quadrotor.action_to_velocity_command(cmd, world.p.action)
        vel_des = quadrotor.yaw_frame_to_world(rot_v, vel_cmd.xyz)
        collective, torque = quadrotor.lee_velocity_control(
            rot_v,
            bodies.vehicle.vel,
            omega_body,
            vel_des,
            vel_cmd[3],
            world.p.vehicle_mass,
            world.p.gravity,
            inertia_v,
            world.p.controller,
        )
        thrust_des = quadrotor.allocate(
            collective, torque, ti.Matrix(world.p.alloc_inv), world.p.thrust_min, world.p.thrust_max
        )
    thrust = quadrotor.motor_lag(rotor_thrust, thrust_des, world.motor_alpha)
    collective, torque_body = quadrotor.rotor_wrench(thrust, ti.Matrix(world.p.alloc))
    b3 = vec3(rot_v[0, 2], rot_v[1, 2], rot_v[2, 2])
    out.vehicle.vel += dt * (collective / world.p.vehicle_mass * b3 + g)
    # Euler's equations in the body frame, then back to W.
    omega_body += dt * (torque_body - omega_body.cross(inertia_v * omega_body)) / inertia_v
    out.vehicle.omega = rot_v @ omega_body
    out.vehicle.rot = rot_v
    out.vehicle.inv_inertia = inv_inertia_world(rot_v, 1.0 / inertia_v)
    # object: gravity and the external force; its inertia may be anisotropic in general
    inertia_o = ti.Vector(world.p.object_inertia)
    rot_o = quat_to_mat(bodies.object.quat)
    out.object.vel += dt * (world.object_force[i_b] / world.p.object_mass + g)
    omega_o = rot_o.transpose() @ bodies.object.omega
    omega_o -= dt * omega_o.cross(inertia_o * omega_o) / inertia_o
    out.object.omega = rot_o @ omega_o
    out.object.rot = rot_o
    out.object.inv_inertia = inv_inertia_world(rot_o, 1.0 / inertia_o)
    return out, thrust


@ti.func
def integrate_positions(bodies, dt: ti.template()):
    """Semi-implicit Euler: positions and orientations from the solved velocities (dt in s)."""
    out = bodies
    out.vehicle.pos += dt * bodies.vehicle.vel
    out.vehicle.quat = quat_integrate(bodies.vehicle.quat, bodies.vehicle.omega, dt)
    out.object.pos += dt * bodies.object.vel
    out.object.quat = quat_integrate(bodies.object.quat, bodies.object.omega, dt)
    return out
