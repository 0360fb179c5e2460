"""Velocity-level contact laws: contact mass, tangent basis, Coulomb cone, normal bias.

Sequential impulses: each contact's normal impulse is accumulated and kept >= 0, its 2-D friction
impulse is solved with the coupled tangent mass and projected onto the disc
|lambda_t| <= mu lambda_n.
Iterating this over all contacts (Gauss-Seidel) holds static friction without creep and removes
exactly mu lambda_n of tangential momentum per substep while sliding (deceleration mu g).
"""

import taichi as ti

from .geometry import mat3, vec3

vec2 = ti.math.vec2
mat2 = ti.math.mat2


@ti.func
def skew(r: vec3) -> mat3:
    return mat3([0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0])


@ti.func
def contact_mass_matrix(
    inv_mass_a, inv_inertia_a: mat3, r_a: vec3, inv_mass_b, inv_inertia_b: mat3, r_b: vec3
) -> mat3:
    """K such that an impulse P at the contact changes the relative point velocity by K P."""
    sa = skew(r_a)
    sb = skew(r_b)
    return (
        (inv_mass_a + inv_mass_b) * ti.Matrix.identity(float, 3)
        - sa @ inv_inertia_a @ sa
        - sb @ inv_inertia_b @ sb
    )


@ti.func
def tangent_basis(n: vec3):
    """Two unit vectors orthogonal to the unit normal n and to each other."""
    helper = vec3(1.0, 0.0, 0.0) if ti.abs(n[0]) < 0.57 else vec3(0.0, 1.0, 0.0)
    t1 = n.cross(helper).normalized()
    return t1, n.cross(t1)


@ti.func
def tangent_mass(k: mat3, t1: vec3, t2: vec3) -> mat2:
    """Inverse of the 2x2 tangential block of K."""
    kt1 = k @ t1
    kt2 = k @ t2
    return mat2([t1.dot(kt1), t1.dot(kt2)], [t2.dot(kt1), t2.dot(kt2)]).inverse()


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
