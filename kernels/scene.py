"""The shapes of one env, which pairs of them touch with which friction, and the contact
generation over all of them (`collide_env`).

Boxes: the table (static), the object, the vehicle's cage. Capsules (vehicle): 0 the arm, then the
feet (spheres). Half-spaces: floor, four walls, ceiling. Each pair list is walked by a dynamic loop
so that every collision routine is compiled once.
"""

from . import body_params, collide
from .backend import ti
from .bodies import OBJECT, STATIC, VEHICLE
from .constants import (
    BOX_CAGE,
    BOX_OBJECT,
    BOX_TABLE,
    NUM_PLANES,
    ROOM,
    TOUCH_OBJECT_ROOM,
    TOUCH_OBJECT_TABLE,
    TOUCH_VEHICLE_OBJECT,
    TOUCH_VEHICLE_ROOM,
    TOUCH_VEHICLE_TABLE,
)
from .geometry import dot3, mat3, mat_t_vec, mat_vec, norm3, vec3


@ti.func
def box(world: ti.template(), i_b, bodies, which):
    """Box `which` (BOX_TABLE, BOX_OBJECT or BOX_CAGE) of env i_b in W: (centre, rotation, half
    extents)."""
    centre = ti.Vector(world.table_centre)
    rot = ti.Matrix.identity(float, 3)
    half = ti.Vector(world.p.table_half)
    if which == BOX_OBJECT:
        centre = bodies.object.pos
        rot = bodies.object.rot
        half = body_params.object_half(world, i_b)
    elif which == BOX_CAGE:
        centre = bodies.vehicle.pos
        rot = bodies.vehicle.rot
        half = ti.Vector(world.p.cage_half)
    return centre, rot, half


@ti.func
def capsule(world: ti.template(), pos_v: vec3, rot_v: mat3, which):
    """Capsule `which` of a vehicle at pos_v with rotation rot_v, in W: (a, b, radius)."""
    a = pos_v + mat_vec(rot_v, world.capsule_a[which])
    b = pos_v + mat_vec(rot_v, world.capsule_b[which])
    return a, b, world.capsule_r[which]


@ti.func
def pair_rule(world: ti.template(), i_b, target, vehicle_part):
    """(body a, body b, mu, flag) for the object or a vehicle part (a) touching a target (b):
    BOX_TABLE, BOX_OBJECT or ROOM. The object-table mu is env i_b's."""
    a = OBJECT
    b = STATIC
    mu = world.p.mu_object_static
    flag = TOUCH_OBJECT_ROOM
    if vehicle_part:
        a = VEHICLE
        mu = world.p.mu_vehicle_static
        flag = TOUCH_VEHICLE_ROOM
        if target == BOX_OBJECT:
            b = OBJECT
            mu = world.p.mu_vehicle_object
            flag = TOUCH_VEHICLE_OBJECT
        elif target == BOX_TABLE:
            flag = TOUCH_VEHICLE_TABLE
    elif target == BOX_TABLE:
        mu = world.mu_table[i_b]
        flag = TOUCH_OBJECT_TABLE
    return a, b, mu, flag


@ti.func
def collide_env(world: ti.template(), i_b, bodies):
    """Contact manifolds of env i_b's shapes at the bodies' poses into `world.contacts`."""
    margin = world.p.solver.contact_margin
    n_caps = world.num_capsules
    world.contacts.clear(i_b)
    pos_v, rot_v = bodies.vehicle.pos, bodies.vehicle.rot
    # box-box: (object, table), (cage, object), (cage, table); normal from the second box
    for pair in range(3):
        first = BOX_OBJECT if pair == 0 else BOX_CAGE
        second = BOX_OBJECT if pair == 1 else BOX_TABLE
        c1, r1, h1 = box(world, i_b, bodies, first)
        c2, r2, h2 = box(world, i_b, bodies, second)
        if box_gap(c1, h1, c2, r2, h2) < margin:
            n, pts, nrm, dep = collide.box_box(c1, r1, h1, c2, r2, h2, margin)
            a, b, mu, flag = pair_rule(world, i_b, second, first == BOX_CAGE)
            world.contacts.push(i_b, n, pts, nrm, dep, a, b, mu, flag)
    # vehicle capsules (arm, feet) vs the object and the table
    for target in range(BOX_TABLE, BOX_OBJECT + 1):
        c2, r2, h2 = box(world, i_b, bodies, target)
        if box_gap(pos_v, vec3(world.vehicle_half_bound), c2, r2, h2) < margin:
            for cap in range(n_caps):
                cap_a, cap_b, radius = capsule(world, pos_v, rot_v, cap)
                reach = (0.5 * norm3(cap_b - cap_a) + radius) / ti.sqrt(3.0)
                if box_gap(0.5 * (cap_a + cap_b), vec3(reach), c2, r2, h2) < margin:
                    n, pts, nrm, dep = collide.capsule_box(cap_a, cap_b, radius, c2, r2, h2, margin)
                    a, b, mu, flag = pair_rule(world, i_b, target, True)
                    world.contacts.push(i_b, n, pts, nrm, dep, a, b, mu, flag)
    # the object and the vehicle (cage corners, capsules) vs the floor, walls and ceiling
    pos_o, rot_o, half_o = box(world, i_b, bodies, BOX_OBJECT)
    object_radius = norm3(half_o)
    for k in range(NUM_PLANES):
        plane = world.planes[k]
        normal = plane.xyz
        if dot3(normal, pos_o) - plane[3] < object_radius + margin:
            n, pts, nrm, dep = collide.box_halfspace(pos_o, rot_o, half_o, normal, plane[3], margin)
            a, b, mu, flag = pair_rule(world, i_b, ROOM, False)
            world.contacts.push(i_b, n, pts, nrm, dep, a, b, mu, flag)
        if dot3(normal, pos_v) - plane[3] < world.vehicle_radius + margin:
            c1, r1, h1 = box(world, i_b, bodies, BOX_CAGE)
            a, b, mu, flag = pair_rule(world, i_b, ROOM, True)
            nv, pts_v, nrm_v, dep_v = collide.box_halfspace(c1, r1, h1, normal, plane[3], margin)
            world.contacts.push(i_b, nv, pts_v, nrm_v, dep_v, a, b, mu, flag)
            for cap in range(n_caps):
                cap_a, cap_b, radius = capsule(world, pos_v, rot_v, cap)
                nc, pts_c, nrm_c, dep_c = collide.capsule_halfspace(
                    cap_a, cap_b, radius, normal, plane[3], margin
                )
                world.contacts.push(i_b, nc, pts_c, nrm_c, dep_c, a, b, mu, flag)


@ti.func
def box_gap(c1: vec3, h1: vec3, c2: vec3, rot2: mat3, h2: vec3):
    """Lower bound of the gap (m) between box 1 (bounding sphere) and box 2 (exact extent)."""
    local = mat_t_vec(rot2, c1 - c2)
    return norm3(ti.max(ti.abs(local) - h2, 0.0)) - norm3(h1)
