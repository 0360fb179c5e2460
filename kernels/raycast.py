"""Analytic ray intersections with the scene's primitives.

A ray is origin + t * direction with any non-zero direction (not necessarily unit): each routine
returns the parameter t of the first hit in front of the origin (t > 0), or NO_HIT. With a camera
ray whose component along the optical axis is 1, t is the hit's z-depth (m).
"""

from .backend import ti
from .geometry import vec3

NO_HIT = 1e9


@ti.func
def inverse_direction(direction: vec3) -> vec3:
    """1 / direction per axis, axis-parallel components nudged to +-1e-12 (slab tests stay finite)."""
    inv = vec3(0.0, 0.0, 0.0)
    for k in ti.static(range(3)):
        d = direction[k]
        if ti.abs(d) < 1e-12:
            d = 1e-12 if d >= 0.0 else -1e-12
        inv[k] = 1.0 / d
    return inv


@ti.func
def slab(origin: vec3, inv_direction: vec3, lo: vec3, hi: vec3):
    """(t_near, t_far): where the ray enters and leaves the axis-aligned box [lo, hi]."""
    t1 = (lo - origin) * inv_direction
    t2 = (hi - origin) * inv_direction
    t_near = ti.max(ti.min(t1[0], t2[0]), ti.min(t1[1], t2[1]), ti.min(t1[2], t2[2]))
    t_far = ti.min(ti.max(t1[0], t2[0]), ti.max(t1[1], t2[1]), ti.max(t1[2], t2[2]))
    return t_near, t_far


@ti.func
def ray_box_local(origin: vec3, inv_direction: vec3, half: vec3):
    """Box |x| <= half centred at the origin of the frame the ray is given in. A ray starting
    inside the box reports NO_HIT."""
    t_near, t_far = slab(origin, inv_direction, -half, half)
    t = NO_HIT
    if t_far >= t_near and t_near > 0.0:
        t = t_near
    return t


@ti.func
def ray_box(origin: vec3, direction: vec3, centre: vec3, rot, half: vec3):
    """Box with centre, rotation (box frame to W) and half extents, ray in W."""
    local_origin = rot.transpose() @ (origin - centre)
    local_direction = rot.transpose() @ direction
    return ray_box_local(local_origin, inverse_direction(local_direction), half)


@ti.func
def ray_sphere(origin: vec3, direction: vec3, centre: vec3, radius):
    oc = origin - centre
    a = direction.dot(direction)
    b = oc.dot(direction)
    c = oc.dot(oc) - radius * radius
    disc = b * b - a * c
    t = NO_HIT
    if disc >= 0.0:
        root = (-b - ti.sqrt(disc)) / a
        if root > 0.0:
            t = root
    return t


@ti.func
def ray_meets_sphere(origin: vec3, direction: vec3, centre: vec3, radius):
    """Whether the ray passes through the ball at all (in front of or around the origin): a cheap
    bound before an exact test."""
    oc = origin - centre
    b = oc.dot(direction)
    disc = b * b - direction.dot(direction) * (oc.dot(oc) - radius * radius)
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
    qa = length_sq * direction.dot(direction) - d_axis * d_axis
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
def ray_room_exit(origin: vec3, inv_direction: vec3, half_size, ceiling):
    """Where a ray from inside the room box |x|, |y| <= half_size, 0 <= z <= ceiling leaves it
    (floor, four walls and ceiling in one slab test)."""
    lo = vec3(-half_size, -half_size, 0.0)
    hi = vec3(half_size, half_size, ceiling)
    _, t_far = slab(origin, inv_direction, lo, hi)
    return ti.max(t_far, 0.0)
