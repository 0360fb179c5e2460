"""Rotation and quaternion helpers (unit quaternions stored as (w, x, y, z))."""

from .backend import ti

vec3 = ti.math.vec3
vec4 = ti.math.vec4
mat3 = ti.math.mat3


@ti.func
def quat_to_mat(q: vec4) -> mat3:
    """Rotation matrix of a unit quaternion (w, x, y, z); columns are the body axes in W."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    return mat3(
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    )


@ti.func
def quat_mul(a: vec4, b: vec4) -> vec4:
    """Hamilton product a * b."""
    return vec4(
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    )


@ti.func
def quat_integrate(q: vec4, omega_world: vec3, dt: ti.template()) -> vec4:
    """First-order update q <- normalise(q + dt/2 [0, omega] * q), omega in W (rad/s)."""
    dq = quat_mul(vec4(0.0, omega_world[0], omega_world[1], omega_world[2]), q)
    q_new = q + 0.5 * dt * dq
    return q_new / q_new.norm()


@ti.func
def vee(m: mat3) -> vec3:
    """Vector of a skew-symmetric matrix."""
    return vec3(m[2, 1], m[0, 2], m[1, 0])


@ti.func
def yaw_of(rot: mat3):
    """Heading angle (rad) of the body x axis projected on the horizontal plane."""
    return ti.atan2(rot[1, 0], rot[0, 0])


@ti.func
def inv_inertia_world(rot: mat3, inv_inertia_body: vec3) -> mat3:
    """R diag(1/J) R^T."""
    return (
        rot
        @ ti.Matrix(
            [
                [inv_inertia_body[0], 0.0, 0.0],
                [0.0, inv_inertia_body[1], 0.0],
                [0.0, 0.0, inv_inertia_body[2]],
            ]
        )
        @ rot.transpose()
    )
