"""A NumPy (float64) re-implementation of one physics substep for one env, to check the kernels.

Covers the velocity-mode controller, motor lag, allocation, rigid integration of both bodies, and the
sequential-impulse solve of a single contact point between the object and a half-space.
"""

from __future__ import annotations

import math

import numpy as np


def quat_to_mat(q):
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_mul(a, b):
    return np.array(
        [
            a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
            a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
            a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
            a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
        ]
    )


def skew(r):
    return np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])


def vee(m):
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def lee_control(p, rot, vel, omega_b, vel_des, yaw_rate):
    m, g = p.vehicle_mass, p.gravity
    force = m * (np.array(p.controller.k_vel) * (vel_des - vel) + np.array([0, 0, g]))
    force[2] = max(force[2], 0.2 * m * g)
    horizontal = math.hypot(force[0], force[1])
    limit = force[2] * math.tan(p.controller.max_tilt)
    if horizontal > limit:
        force[:2] *= limit / horizontal
    thrust = max(force @ rot[:, 2], 0.0)
    b3d = force / np.linalg.norm(force)
    psi = math.atan2(rot[1, 0], rot[0, 0])
    b2d = np.cross(b3d, [math.cos(psi), math.sin(psi), 0.0])
    b2d /= np.linalg.norm(b2d)
    b1d = np.cross(b2d, b3d)
    rot_d = np.stack([b1d, b2d, b3d], 1)
    e_r = 0.5 * vee(rot_d.T @ rot - rot.T @ rot_d)
    e_w = omega_b - rot.T @ rot_d @ np.array([0, 0, yaw_rate])
    inertia = np.array(p.vehicle_inertia)
    torque = (
        -np.array(p.controller.k_rot) * e_r
        - np.array(p.controller.k_omega) * e_w
        + np.cross(omega_b, inertia * omega_b)
    )
    return thrust, torque


def substep(p, state, thrust, command, mu, contact_point, contact_depth):
    """state [2, 13] (vehicle, object), thrust [4], command (v_yaw [3], yaw rate), one object
    contact with the floor (normal +z) at contact_point (W) with contact_depth (m), friction mu.
    Returns the new (state, thrust)."""
    s = np.array(state, dtype=np.float64)
    dt, g = p.solver.substep, np.array([0, 0, -p.gravity])
    # vehicle: controller, motors, forces
    rot = quat_to_mat(s[0, 3:7])
    omega_b = rot.T @ s[0, 10:13]
    psi = math.atan2(rot[1, 0], rot[0, 0])
    c, sn = math.cos(psi), math.sin(psi)
    v_yaw = command[:3]
    vel_des = np.array([c * v_yaw[0] - sn * v_yaw[1], sn * v_yaw[0] + c * v_yaw[1], v_yaw[2]])
    collective, torque = lee_control(p, rot, s[0, 7:10], omega_b, vel_des, command[3])
    alloc, alloc_inv = np.array(p.alloc), np.array(p.alloc_inv)
    f_des = np.clip(alloc_inv @ np.array([collective, *torque]), p.thrust_min, p.thrust_max)
    alpha = 1 - math.exp(-dt / p.motor_time_constant)
    thrust = np.array(thrust) + alpha * (f_des - np.array(thrust))
    wrench = alloc @ thrust
    inertia_v = np.array(p.vehicle_inertia)
    s[0, 7:10] += dt * (wrench[0] / p.vehicle_mass * rot[:, 2] + g)
    omega_b = omega_b + dt * (wrench[1:] - np.cross(omega_b, inertia_v * omega_b)) / inertia_v
    s[0, 10:13] = rot @ omega_b
    # object: gravity and gyroscopic term
    rot_o = quat_to_mat(s[1, 3:7])
    inertia_o = np.array(p.object_inertia)
    s[1, 7:10] += dt * g
    w_o = rot_o.T @ s[1, 10:13]
    w_o = w_o - dt * np.cross(w_o, inertia_o * w_o) / inertia_o
    s[1, 10:13] = rot_o @ w_o
    inv_i = rot_o @ np.diag(1 / inertia_o) @ rot_o.T
    # one contact, object vs static floor
    n = np.array([0.0, 0.0, 1.0])
    r = np.array(contact_point) - s[1, 0:3]
    inv_m = 1 / p.object_mass
    k_mat = inv_m * np.eye(3) - skew(r) @ inv_i @ skew(r)
    mass_n = 1 / (n @ k_mat @ n)
    helper = np.array([1.0, 0, 0]) if abs(n[0]) < 0.57 else np.array([0, 1.0, 0])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    tang = np.stack([t1, t2])
    mass_t = np.linalg.inv(tang @ k_mat @ tang.T)
    bias = 0.0
    if contact_depth > p.solver.penetration_slop:
        bias = min(
            p.solver.baumgarte * (contact_depth - p.solver.penetration_slop) / dt,
            p.solver.max_depenetration_speed,
        )
    elif contact_depth < 0:
        bias = contact_depth / dt
    lam_n, lam_t = 0.0, np.zeros(2)

    def apply(impulse):
        s[1, 7:10] += inv_m * impulse
        s[1, 10:13] += inv_i @ np.cross(r, impulse)

    for _ in range(p.solver.iterations):
        v_rel = s[1, 7:10] + np.cross(s[1, 10:13], r)
        new_n = max(lam_n + mass_n * (bias - v_rel @ n), 0.0)
        apply((new_n - lam_n) * n)
        lam_n = new_n
        v_rel = s[1, 7:10] + np.cross(s[1, 10:13], r)
        new_t = lam_t - mass_t @ (tang @ v_rel)
        norm = np.linalg.norm(new_t)
        if norm > mu * lam_n:
            new_t *= mu * lam_n / max(norm, 1e-12)
        apply(tang.T @ (new_t - lam_t))
        lam_t = new_t
    # positions
    for k in range(2):
        s[k, 0:3] += dt * s[k, 7:10]
        w = s[k, 10:13]
        q = s[k, 3:7] + 0.5 * dt * quat_mul(np.array([0.0, *w]), s[k, 3:7])
        s[k, 3:7] = q / np.linalg.norm(q)
    return s, thrust
