"""Rotation and quaternion helpers (unit quaternions stored as (w, x, y, z)), and 3-vector
algebra written out per component.

`dot3`, `cross3`, `norm3`, `norm_sq3`, `mat_vec`, `mat_t_vec`, `mat_t_mat`, `mat2_vec` and
`mat4_vec` give the results of Taichi's `a.dot(b)`, `a.cross(b)`, `a.norm()`, `a.norm_sqr()`,
`m @ v`, `m.transpose() @ v` and `a.transpose() @ b` (3-vectors and 3x3 matrices) and of `m @ v`
for 2x2 and 4x4 matrices, with the same operations in the same order (in float32 under fast math
the compiler may order them differently, so results agree to rounding), but cost a third of the
compile time: Taichi's own are generic Python functions that its frontend
transforms again at every call, with a zero-initialised accumulator per element (measured:
a kernel of 60 matrix-vector products and dot products took 1.17 s against 0.41 s to build
from a warm cache).
"""

from .backend import ti

vec3 = ti.math.vec3
vec4 = ti.math.vec4
mat3 = ti.math.mat3


@ti.func
def dot3(a: vec3, b: vec3):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@ti.func
def norm_sq3(a: vec3):
    return a[0] * a[0] + a[1] * a[1] + a[2] * a[2]


@ti.func
def norm3(a: vec3):
    return ti.sqrt(norm_sq3(a))


@ti.func
def cross3(a: vec3, b: vec3) -> vec3:
    return vec3(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@ti.func
def mat_vec(m: mat3, v: vec3) -> vec3:
    """m @ v."""
    return vec3(
        m[0, 0] * v[0] + m[0, 1] * v[1] + m[0, 2] * v[2],
        m[1, 0] * v[0] + m[1, 1] * v[1] + m[1, 2] * v[2],
        m[2, 0] * v[0] + m[2, 1] * v[1] + m[2, 2] * v[2],
    )


@ti.func
def mat_t_vec(m: mat3, v: vec3) -> vec3:
    """m^T @ v."""
    return vec3(
        m[0, 0] * v[0] + m[1, 0] * v[1] + m[2, 0] * v[2],
        m[0, 1] * v[0] + m[1, 1] * v[1] + m[2, 1] * v[2],
        m[0, 2] * v[0] + m[1, 2] * v[1] + m[2, 2] * v[2],
    )


@ti.func
def _col_dot(a: mat3, i: ti.template(), b: mat3, j: ti.template()):
    return a[0, i] * b[0, j] + a[1, i] * b[1, j] + a[2, i] * b[2, j]


@ti.func
def mat_t_mat(a: mat3, b: mat3) -> mat3:
    """a^T @ b."""
    return mat3(
        [_col_dot(a, 0, b, 0), _col_dot(a, 0, b, 1), _col_dot(a, 0, b, 2)],
        [_col_dot(a, 1, b, 0), _col_dot(a, 1, b, 1), _col_dot(a, 1, b, 2)],
        [_col_dot(a, 2, b, 0), _col_dot(a, 2, b, 1), _col_dot(a, 2, b, 2)],
    )


@ti.func
def mat2_vec(m, v):
    """m @ v for a 2x2 matrix."""
    return ti.math.vec2(m[0, 0] * v[0] + m[0, 1] * v[1], m[1, 0] * v[0] + m[1, 1] * v[1])


@ti.func
def mat4_vec(m, v) -> vec4:
    """m @ v for a 4x4 matrix."""
    return vec4(
        m[0, 0] * v[0] + m[0, 1] * v[1] + m[0, 2] * v[2] + m[0, 3] * v[3],
        m[1, 0] * v[0] + m[1, 1] * v[1] + m[1, 2] * v[2] + m[1, 3] * v[3],
        m[2, 0] * v[0] + m[2, 1] * v[1] + m[2, 2] * v[2] + m[2, 3] * v[3],
        m[3, 0] * v[0] + m[3, 1] * v[1] + m[3, 2] * v[2] + m[3, 3] * v[3],
    )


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
def inv_inertia_world(rot: mat3, d: vec3) -> mat3:
    """R diag(d) R^T (d: the body's inverse principal inertia)."""
    a0 = vec3(rot[0, 0] * d[0], rot[0, 1] * d[1], rot[0, 2] * d[2])  # row i of R diag(d)
    a1 = vec3(rot[1, 0] * d[0], rot[1, 1] * d[1], rot[1, 2] * d[2])
    a2 = vec3(rot[2, 0] * d[0], rot[2, 1] * d[1], rot[2, 2] * d[2])
    r0 = vec3(rot[0, 0], rot[0, 1], rot[0, 2])
    r1 = vec3(rot[1, 0], rot[1, 1], rot[1, 2])
    r2 = vec3(rot[2, 0], rot[2, 1], rot[2, 2])
    return mat3(
        [dot3(a0, r0), dot3(a0, r1), dot3(a0, r2)],
        [dot3(a1, r0), dot3(a1, r1), dot3(a1, r2)],
        [dot3(a2, r0), dot3(a2, r1), dot3(a2, r2)],
    )
