"""Analytic ray intersections with the scene's primitives (unit ray directions; distances in m).

Each returns the distance along the ray to the first hit in front of the origin, or NO_HIT.
"""

import taichi as ti

from .geometry import mat3, vec3

NO_HIT = 1e9


@ti.func
def ray_box(origin: vec3, direction: vec3, centre: vec3, rot: mat3, half: vec3):
    """Slab test in the box frame. A ray starting inside the box reports NO_HIT."""
    o = rot.transpose() @ (origin - centre)
    d = rot.transpose() @ direction
    t_near = -NO_HIT
    t_far = NO_HIT
    for k in ti.static(range(3)):
        dk = d[k]
        if ti.abs(dk) < 1e-12:
            dk = 1e-12
        t1 = (-half[k] - o[k]) / dk
        t2 = (half[k] - o[k]) / dk
        t_near = ti.max(t_near, ti.min(t1, t2))
        t_far = ti.min(t_far, ti.max(t1, t2))
    t = NO_HIT
    if t_far >= t_near and t_near > 0.0:
        t = t_near
    return t


@ti.func
def ray_sphere(origin: vec3, direction: vec3, centre: vec3, radius):
    oc = origin - centre
    b = oc.dot(direction)
    c = oc.dot(oc) - radius * radius
    disc = b * b - c
    t = NO_HIT
    if disc >= 0.0:
        root = -b - ti.sqrt(disc)
        if root > 0.0:
            t = root
    return t


@ti.func
def ray_meets_sphere(origin: vec3, direction: vec3, centre: vec3, radius):
    """Whether the ray passes through the ball at all (in front of or around the origin): a cheap
    bound before an exact test."""
    oc = origin - centre
    b = oc.dot(direction)
    disc = b * b - (oc.dot(oc) - radius * radius)
    return disc >= 0.0 and -b + ti.sqrt(ti.max(disc, 0.0)) > 0.0


@ti.func
def ray_capsule(origin: vec3, direction: vec3, a: vec3, b: vec3, radius):
    """Cylinder part by the quadratic in the plane normal to the axis, then both end spheres
    (a sphere when a == b)."""
    axis = b - a
    length_sq = axis.dot(axis)
    oa = origin - a
    d_axis = direction.dot(axis)
    oa_axis = oa.dot(axis)
    qa = length_sq - d_axis * d_axis
    qb = length_sq * direction.dot(oa) - oa_axis * d_axis
    qc = length_sq * oa.dot(oa) - oa_axis * oa_axis - radius * radius * length_sq
    t = NO_HIT
    disc = qb * qb - qa * qc
    if length_sq > 1e-12 and qa > 1e-12 and disc >= 0.0:
        root = (-qb - ti.sqrt(disc)) / qa
        along = oa_axis + root * d_axis
        if root > 0.0 and along > 0.0 and along < length_sq:
            t = root
    t = ti.min(t, ray_sphere(origin, direction, a, radius))
    if length_sq > 1e-12:
        t = ti.min(t, ray_sphere(origin, direction, b, radius))
    return t


@ti.func
def ray_room_exit(origin: vec3, direction: vec3, half_size, ceiling):
    """Distance to the inside of the room box |x|, |y| <= half_size, 0 <= z <= ceiling (floor, four
    walls and ceiling in one slab test), for an origin inside it."""
    lo = vec3(-half_size, -half_size, 0.0)
    hi = vec3(half_size, half_size, ceiling)
    t = NO_HIT
    for k in ti.static(range(3)):
        if direction[k] > 1e-12:
            t = ti.min(t, (hi[k] - origin[k]) / direction[k])
        elif direction[k] < -1e-12:
            t = ti.min(t, (lo[k] - origin[k]) / direction[k])
    return ti.max(t, 0.0)
