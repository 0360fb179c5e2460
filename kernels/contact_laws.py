"""Velocity-level contact laws: contact mass, tangent basis, Coulomb cone, normal bias.

Sequential impulses: each contact's normal impulse is accumulated and kept >= 0, its 2-D friction
impulse is solved with the coupled tangent mass and projected onto the disc
|lambda_t| <= mu lambda_n.
Iterating this over all contacts (Gauss-Seidel) holds static friction without creep and removes
exactly mu lambda_n of tangential momentum per substep while sliding (deceleration mu g).
"""

from .backend import ti
from .geometry import cross3, dot3, mat3, mat_vec, vec3

vec2 = ti.math.vec2
mat2 = ti.math.mat2


@ti.func
def angular_row(inv_inertia: mat3, r: vec3, direction: vec3):
    """A contact row's angular part for one body at offset r (m) from its centre: (r x d, the
    change of that body's angular velocity per unit impulse along d, I^-1 (r x d))."""
    rx = cross3(r, direction)
    return rx, mat_vec(inv_inertia, rx)


@ti.func
def row_mass_inverse(inv_mass_sum, rx_a: vec3, ang_a: vec3, rx_b: vec3, ang_b: vec3):
    """d^T K d for a unit direction d: the change of relative velocity along d per unit impulse,
    K = (1/m_a + 1/m_b) 1 - [r_a]x I_a^-1 [r_a]x - [r_b]x I_b^-1 [r_b]x."""
    return inv_mass_sum + dot3(rx_a, ang_a) + dot3(rx_b, ang_b)


@ti.func
def tangent_basis(n: vec3):
    """Two unit vectors orthogonal to the unit normal n and to each other."""
    helper = vec3(1.0, 0.0, 0.0) if ti.abs(n[0]) < 0.57 else vec3(0.0, 1.0, 0.0)
    t1 = cross3(n, helper).normalized()
    return t1, cross3(n, t1)


@ti.func
def tangent_mass(inv_mass_sum, rx1_a, ang1_a, rx1_b, ang1_b, rx2_a, ang2_a, rx2_b, ang2_b) -> mat2:
    """Inverse of the 2x2 tangential block of K for orthonormal tangents t1, t2 (rows 1 and 2)."""
    k11 = row_mass_inverse(inv_mass_sum, rx1_a, ang1_a, rx1_b, ang1_b)
    k22 = row_mass_inverse(inv_mass_sum, rx2_a, ang2_a, rx2_b, ang2_b)
    k12 = dot3(rx1_a, ang2_a) + dot3(rx1_b, ang2_b)
    return mat2([k11, k12], [k12, k22]).inverse()


@ti.func
def normal_bias(depth, dt, baumgarte, slop, max_speed):
    """Target separating velocity (m/s): push out a fraction of the penetration beyond the slop, at
    most max_speed; for a gap (depth < 0, speculative contact) allow closing it within this substep."""
    bias = 0.0
    if depth > slop:
        bias = ti.min(baumgarte * (depth - slop) / dt, max_speed)
    elif depth < 0.0:
        bias = depth / dt
    return bias


@ti.func
def project_to_cone(lambda_t: vec2, mu, lambda_n) -> vec2:
    """Coulomb: clamp the accumulated friction impulse onto the disc of radius mu * lambda_n."""
    limit = mu * lambda_n
    norm = lambda_t.norm()
    out = lambda_t
    if norm > limit:
        out = lambda_t * (limit / ti.max(norm, 1e-12))
    return out
