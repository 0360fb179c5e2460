"""Cameras over a `World`: pixel rays, the per-image camera cache, the ray caster (`cast`), and the
depth kernels (`render_depth`, `render_self_view`). `shaded.py` draws colour images with the same
caster. Camera frame: x the optical axis, y left, z up."""

from . import body_params, raycast
from .backend import ti
from .bodies import OBJECT, VEHICLE
from .constants import HIT_CAGE, HIT_CAPSULE, HIT_OBJECT, HIT_ROOM, HIT_TABLE
from .geometry import mat3, quat_to_mat, vec3, vec4
from .scene import capsule


@ti.func
def vehicle_camera(world: ti.template(), i_b):
    """Vehicle camera centre (W) and rotation (columns: optical axis, left, up) of env i_b (uses
    the rotations cached by `cache_camera`)."""
    rot_v = world.rot[i_b, VEHICLE]
    cp = ti.cos(world.p.camera_pitch_down)
    sp = ti.sin(world.p.camera_pitch_down)
    pitch = mat3([cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp])
    return world.pos[i_b, VEHICLE] + rot_v @ ti.Vector(world.p.camera_position), rot_v @ pitch


@ti.func
def cast(world: ti.template(), i_b, ray_camera: vec3, include_vehicle):
    """First surface of env i_b along a ray from the cached camera (see `cache_camera`) with
    direction ray_camera in the camera frame (optical axis component 1): (t, hit). The hit is
    at camera_origin + t * camera_rot @ ray_camera, so t is its z-depth (m); hit is a HIT_*
    code. The vehicle's own shapes are tested only if include_vehicle."""
    origin = world.camera_origin[i_b]
    direction = world.camera_rot[i_b] @ ray_camera
    inv_direction = raycast.inverse_direction(direction)
    t = raycast.ray_room_exit(origin, inv_direction, world.p.room_half_size, world.p.ceiling)
    hit = HIT_ROOM
    t_table = raycast.ray_box_local(
        origin - ti.Vector(world.table_centre), inv_direction, ti.Vector(world.p.table_half)
    )
    if t_table < t:
        t, hit = t_table, HIT_TABLE
    origin_o = world.object_camera_origin[i_b]
    half_o = body_params.object_half(world, i_b)
    direction_o = world.object_from_camera[i_b] @ ray_camera
    if raycast.ray_meets_sphere(origin_o, direction_o, vec3(0.0), half_o.norm()):
        t_obj = raycast.ray_box_local(origin_o, raycast.inverse_direction(direction_o), half_o)
        if t_obj < t:
            t, hit = t_obj, HIT_OBJECT
    if include_vehicle != 0:
        for c in range(world.num_capsules):
            if world.capsule_visible[i_b, c] != 0:
                cap_a = world.capsule_world[i_b, c, 0]
                cap_b = world.capsule_world[i_b, c, 1]
                radius = world.capsule_r[c]
                t_cap = raycast.ray_capsule(origin, direction, cap_a, cap_b, radius)
                if t_cap < t:
                    t, hit = t_cap, HIT_CAPSULE + c
        pos_v = world.pos[i_b, VEHICLE]
        half_v = ti.Vector(world.p.cage_half)
        t_cage = raycast.ray_box(origin, direction, pos_v, world.rot[i_b, VEHICLE], half_v)
        if t_cage < t:
            t, hit = t_cage, HIT_CAGE
    return t, hit


@ti.func
def pixel_ray(iy, ix, pixel_size) -> vec3:
    """Direction of pixel (iy, ix) in the camera frame (x optical axis, y left, z up), scaled to
    unit length along the axis; pixel_size = pixel_size(...)."""
    step_x, step_y, tan_x, tan_y = pixel_size[0], pixel_size[1], pixel_size[2], pixel_size[3]
    return vec3(1.0, tan_x - (ix + 0.5) * step_x, tan_y - (iy + 0.5) * step_y)


@ti.func
def pixel_size(height, width, tan_x) -> vec4:
    """(pixel width, pixel height, tan of half the horizontal and vertical field of view) on
    the image plane at unit depth, for square pixels and tan(hfov / 2) = tan_x."""
    tan_y = tan_x * height / width
    return vec4(2.0 * tan_x / width, 2.0 * tan_y / height, tan_x, tan_y)


@ti.func
def cache_camera(world: ti.template(), i_b, poses: ti.template(), use_vehicle_camera):
    """Per env, once per image (not per pixel): rotations, capsule ends, camera pose, culling.
    use_vehicle_camera != 0: the vehicle camera; otherwise poses[i_b] (position, quaternion)."""
    for k in ti.static(range(2)):
        world.rot[i_b, k] = quat_to_mat(world.quat[i_b, k])
    for c in range(world.num_capsules):
        cap_a, cap_b, _ = capsule(world, world.pos[i_b, VEHICLE], world.rot[i_b, VEHICLE], c)
        world.capsule_world[i_b, c, 0] = cap_a
        world.capsule_world[i_b, c, 1] = cap_b
    origin = vec3(0.0, 0.0, 0.0)
    rot = ti.Matrix.identity(float, 3)
    if use_vehicle_camera != 0:
        origin, rot = vehicle_camera(world, i_b)
    else:
        origin = vec3(poses[i_b, 0], poses[i_b, 1], poses[i_b, 2])
        rot = quat_to_mat(vec4(poses[i_b, 3], poses[i_b, 4], poses[i_b, 5], poses[i_b, 6]))
    world.camera_origin[i_b] = origin
    world.camera_rot[i_b] = rot
    rot_o_t = world.rot[i_b, OBJECT].transpose()
    world.object_camera_origin[i_b] = rot_o_t @ (origin - world.pos[i_b, OBJECT])
    world.object_from_camera[i_b] = rot_o_t @ rot
    # cull capsules entirely behind the camera (the feet, seen from the vehicle camera)
    forward = vec3(rot[0, 0], rot[1, 0], rot[2, 0])
    for c in range(world.num_capsules):
        ahead_a = forward.dot(world.capsule_world[i_b, c, 0] - origin)
        ahead_b = forward.dot(world.capsule_world[i_b, c, 1] - origin)
        world.capsule_visible[i_b, c] = ti.max(ahead_a, ahead_b) > -world.capsule_r[c]


@ti.kernel
def render_self_view(world: ti.template(), out: ti.types.ndarray()):
    """z-depth (m) of the vehicle's own arm and feet in the vehicle camera, out [H, W] (NO_HIT
    where none). They are fixed in the camera's frame, so this image is computed once per
    resolution and reused by `render_depth`."""
    height = out.shape[0]
    width = out.shape[1]
    cp = ti.cos(world.p.camera_pitch_down)
    sp = ti.sin(world.p.camera_pitch_down)
    cam_rot = mat3([cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp])
    cam_pos = ti.Vector(world.p.camera_position)
    for iy, ix in ti.ndrange(height, width):
        size = pixel_size(height, width, ti.tan(0.5 * world.p.camera_hfov))
        direction = cam_rot @ pixel_ray(iy, ix, size)
        t = raycast.NO_HIT
        for c in range(world.num_capsules):
            cap_a = world.capsule_a[c]
            cap_b = world.capsule_b[c]
            t = ti.min(t, raycast.ray_capsule(cam_pos, direction, cap_a, cap_b, world.capsule_r[c]))
        out[iy, ix] = t


@ti.kernel
def render_depth(
    world: ti.template(),
    out: ti.types.ndarray(),
    poses: ti.types.ndarray(),
    use_vehicle_camera: ti.template(),
    self_view: ti.types.ndarray(),
):
    """Normalised z-depth out [N, H, W] in [0, 1] (z / far; 0 nearer than `near`, 1 beyond far).

    use_vehicle_camera != 0: the vehicle camera, its arm and feet taken from self_view [H, W]
    (see render_self_view; the cage holds the camera and is not drawn). Otherwise poses [N, 7]
    (position, quaternion w x y z) of cameras looking along their +x with +z up, whole vehicle
    drawn.
    """
    height = out.shape[1]
    width = out.shape[2]
    for i_b in range(world.num_envs):
        cache_camera(world, i_b, poses, use_vehicle_camera)
    size = pixel_size(height, width, ti.tan(0.5 * world.p.camera_hfov))
    inv_far = 1.0 / world.p.camera_far
    # rows in parallel, pixels of a row in sequence: a flat (env, row, column) range would
    # divide by the runtime image size at every pixel, which costs more than the ray
    for i_b, iy in ti.ndrange(world.num_envs, height):
        for ix in range(width):
            z, _ = cast(world, i_b, pixel_ray(iy, ix, size), 1 - use_vehicle_camera)
            if use_vehicle_camera != 0:
                z = ti.min(z, self_view[iy, ix])
            value = ti.min(z * inv_far, 1.0)
            if z < world.p.camera_near:
                value = 0.0
            out[i_b, iy, ix] = value
