"""A shaded colour view of one env from any camera (for videos): the depth camera's ray caster,
plus the surface normal and a colour per hit, Lambert shading and a floor checkerboard."""

from . import body_params, camera
from .backend import ti
from .bodies import OBJECT, VEHICLE
from .constants import HIT_CAGE, HIT_CAPSULE, HIT_OBJECT, HIT_ROOM, HIT_TABLE
from .geometry import mat3, vec3

LIGHT = (0.35, -0.45, 0.82)  # direction towards the light, W
AMBIENT = 0.35


@ti.func
def box_normal(p: vec3, centre: vec3, rot: mat3, half: vec3) -> vec3:
    """Outward normal of the box face nearest to a surface point p."""
    q = rot.transpose() @ (p - centre)
    axis = 0
    best = -1.0
    for k in ti.static(range(3)):
        score = ti.abs(q[k]) / half[k]
        if score > best:
            best = score
            axis = k
    local = vec3(0.0, 0.0, 0.0)
    local[axis] = 1.0 if q[axis] >= 0.0 else -1.0
    return rot @ local


@ti.func
def capsule_normal(p: vec3, a: vec3, b: vec3) -> vec3:
    ab = b - a
    t = 0.0
    if ab.norm_sqr() > 1e-12:
        t = ti.min(ti.max((p - a).dot(ab) / ab.norm_sqr(), 0.0), 1.0)
    return (p - (a + t * ab)).normalized()


@ti.func
def room_normal(p: vec3, half_size, ceiling) -> vec3:
    """Inward normal of the room face (floor, wall or ceiling) nearest to p."""
    n = vec3(0.0, 0.0, 1.0)
    best = p[2]
    if ceiling - p[2] < best:
        best, n = ceiling - p[2], vec3(0.0, 0.0, -1.0)
    for k in ti.static(range(2)):
        if half_size - p[k] < best:
            best = half_size - p[k]
            n = vec3(0.0, 0.0, 0.0)
            n[k] = -1.0
        if p[k] + half_size < best:
            best = p[k] + half_size
            n = vec3(0.0, 0.0, 0.0)
            n[k] = 1.0
    return n


@ti.kernel
def render_shaded(
    world: ti.template(),
    out: ti.types.ndarray(),
    poses: ti.types.ndarray(),
    env: ti.i32,
    tan_x: float,
):
    """RGB image out [H, W, 3] in [0, 1] of env `env` seen from poses[env] (position, quaternion w x
    y z; looking along +x, +z up), horizontal field of view 2 atan(tan_x); the whole vehicle drawn."""
    height = out.shape[0]
    width = out.shape[1]
    for _ in range(1):
        camera.cache_camera(world, env, poses, 0)
    light = vec3(LIGHT).normalized()
    pixel_size = camera.pixel_size(height, width, tan_x)
    for iy, ix in ti.ndrange(height, width):
        ray = camera.pixel_ray(iy, ix, pixel_size)
        t, hit = camera.cast(world, env, ray, 1)
        p = world.camera_origin[env] + t * (world.camera_rot[env] @ ray)
        normal = vec3(0.0, 0.0, 1.0)
        colour = vec3(0.75, 0.78, 0.82)  # walls
        if hit == HIT_ROOM:
            normal = room_normal(p, world.p.room_half_size, world.p.ceiling)
            if normal[2] > 0.5:  # floor: 0.5 m checkerboard
                check = (ti.floor(p[0] / 0.5) + ti.floor(p[1] / 0.5)) % 2
                colour = vec3(0.62, 0.62, 0.6) if check == 0 else vec3(0.7, 0.7, 0.68)
        elif hit == HIT_TABLE:
            normal = box_normal(
                p,
                ti.Vector(world.table_centre),
                ti.Matrix.identity(float, 3),
                ti.Vector(world.p.table_half),
            )
            colour = vec3(0.62, 0.45, 0.28)
        elif hit == HIT_OBJECT:
            normal = box_normal(
                p,
                world.pos[env, OBJECT],
                world.rot[env, OBJECT],
                body_params.object_half(world, env),
            )
            colour = vec3(0.95, 0.75, 0.15)
        elif hit == HIT_CAGE:
            normal = box_normal(
                p, world.pos[env, VEHICLE], world.rot[env, VEHICLE], ti.Vector(world.p.cage_half)
            )
            colour = vec3(0.35, 0.38, 0.45)
        else:
            c = hit - HIT_CAPSULE
            normal = capsule_normal(
                p, world.capsule_world[env, c, 0], world.capsule_world[env, c, 1]
            )
            colour = vec3(0.12, 0.12, 0.14) if c == 0 else vec3(0.05, 0.05, 0.05)
        shade = AMBIENT + (1.0 - AMBIENT) * ti.max(normal.dot(light), 0.0)
        for k in ti.static(range(3)):
            out[iy, ix, k] = ti.min(colour[k] * shade, 1.0)
