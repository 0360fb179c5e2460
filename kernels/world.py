"""`World`: N independent copies of the scene in Taichi fields, and the kernels that advance them.

Bodies per env: 0 = vehicle, 1 = object; the table, floor, walls and ceiling are static. One call of
`advance` runs n substeps for every env (one thread per env, no atomics shared between envs, so a
run is deterministic for the same inputs). Per substep: controller and motor lag, forces and
gyroscopic terms, contact generation, sequential-impulse contact solve, then positions.
"""

import math

import taichi as ti

from . import collide, quadrotor, raycast
from .bodies import OBJECT, STATIC, VEHICLE, Bodies, Body
from .contact_solver import ContactSet
from .geometry import inv_inertia_world, mat3, quat_integrate, quat_to_mat, vec3, vec4
from .params import WorldParams

STATE_WIDTH = 13  # position 3, quaternion (w, x, y, z) 4, velocity 3, angular velocity 3 (all in W)
# the packed per-body state [.., 13]: name -> (first, end) column (the one definition of the layout)
STATE_FIELDS = {"pos": (0, 3), "quat": (3, 7), "vel": (7, 10), "omega": (10, 13)}

# contact flags, OR-ed over the substeps of one `advance` call
TOUCH_VEHICLE_OBJECT = 0
TOUCH_VEHICLE_TABLE = 1
TOUCH_VEHICLE_ROOM = 2  # floor, walls, ceiling
TOUCH_OBJECT_TABLE = 3
TOUCH_OBJECT_ROOM = 4
NUM_TOUCH_FLAGS = 5

BOX_TABLE = 0
BOX_OBJECT = 1
BOX_CAGE = 2
ROOM = 3
NUM_PLANES = 6

# what a camera ray hit (render_shaded colours by it)
HIT_ROOM = 0
HIT_TABLE = 1
HIT_OBJECT = 2
HIT_CAGE = 3
HIT_CAPSULE = 4  # + capsule index: 4 arm, 5.. feet

MODE_ACTION = 0  # command = paper action in [-1, 1]^4
MODE_VELOCITY = 1  # command = (v_x, v_y, v_z) in the yaw frame (m/s), yaw rate (rad/s)
MODE_THRUST = 2  # command = rotor thrusts (N)


@ti.data_oriented
class World:
    """Fields and kernels for `num_envs` worlds compiled with `params` (see WorldParams)."""

    def __init__(self, num_envs: int, params: WorldParams):
        self.num_envs = num_envs
        self.p = params
        n = num_envs
        self.pos = ti.Vector.field(3, float, shape=(n, 2))
        self.quat = ti.Vector.field(4, float, shape=(n, 2))
        self.vel = ti.Vector.field(3, float, shape=(n, 2))
        self.omega = ti.Vector.field(3, float, shape=(n, 2))
        self.rot = ti.Matrix.field(3, 3, float, shape=(n, 2))  # body to W, refreshed by renders
        self.rotor_thrust = ti.Vector.field(4, float, shape=n)
        self.object_force = ti.Vector.field(3, float, shape=n)  # N, external, at the centre, in W
        self.mu_table = ti.field(float, shape=n)
        self.touch = ti.field(ti.i32, shape=(n, NUM_TOUCH_FLAGS))
        self.contacts = ContactSet(
            n,
            params.max_contacts,
            params.max_contacts // 2,
            (1.0 / params.vehicle_mass, 1.0 / params.object_mass),
        )
        self.table_centre = (0.0, 0.0, params.table_half[2])
        self.num_capsules = 1 + len(params.feet)
        self.capsule_a = ti.Vector.field(3, float, shape=self.num_capsules)  # m, in B
        self.capsule_b = ti.Vector.field(3, float, shape=self.num_capsules)
        self.capsule_r = ti.field(float, shape=self.num_capsules)
        self.planes = ti.Vector.field(4, float, shape=NUM_PLANES)  # (normal, offset)
        self.capsule_world = ti.Vector.field(
            3, float, shape=(n, self.num_capsules, 2)
        )  # render cache
        self.capsule_visible = ti.field(ti.i32, shape=(n, self.num_capsules))
        self.camera_origin = ti.Vector.field(3, float, shape=n)
        self.camera_rot = ti.Matrix.field(3, 3, float, shape=n)
        self.object_camera_origin = ti.Vector.field(3, float, shape=n)  # in the object's frame
        self.object_from_camera = ti.Matrix.field(3, 3, float, shape=n)  # camera to object frame
        ends = [(params.arm_start, params.arm_end, params.arm_radius)]
        ends += [(f, f, params.foot_radius) for f in params.feet]
        for k, (a, b, r) in enumerate(ends):
            self.capsule_a[k], self.capsule_b[k], self.capsule_r[k] = a, b, r
        s, top = params.room_half_size, params.ceiling
        room = [(0, 0, 1, 0), (1, 0, 0, -s), (-1, 0, 0, -s), (0, 1, 0, -s), (0, -1, 0, -s)]
        for k, plane in enumerate([*room, (0, 0, -1, -top)]):
            self.planes[k] = plane
        corners = [
            (sx * params.cage_half[0], sy * params.cage_half[1], sz * params.cage_half[2])
            for sx in (-1, 1)
            for sy in (-1, 1)
            for sz in (-1, 1)
        ]
        reach = [math.dist((0, 0, 0), c) for c in corners]
        reach += [math.dist((0, 0, 0), e) + r for a, b, r in ends for e in (a, b)]
        self.vehicle_radius = max(
            reach
        )  # m, bounding sphere of all vehicle shapes about B's origin
        self.vehicle_half_bound = self.vehicle_radius / math.sqrt(3.0)  # half-extent, same norm
        self.motor_alpha = 1.0 - math.exp(-params.substep / params.motor_time_constant)
        self.tan_max_tilt = math.tan(params.max_tilt)

    # ------------------------------------------------------------------ state in and out
    @ti.kernel
    def get_state(
        self, out: ti.types.ndarray(), thrust_out: ti.types.ndarray(), touch_out: ti.types.ndarray()
    ):
        """out [N, 2, 13] body states; thrust_out [N, 4] rotor thrusts; touch_out [N, 5] flags."""
        for i_b in range(self.num_envs):
            for k in ti.static(range(2)):
                for c in ti.static(range(3)):
                    out[i_b, k, c] = self.pos[i_b, k][c]
                    out[i_b, k, 7 + c] = self.vel[i_b, k][c]
                    out[i_b, k, 10 + c] = self.omega[i_b, k][c]
                for c in ti.static(range(4)):
                    out[i_b, k, 3 + c] = self.quat[i_b, k][c]
            for c in ti.static(range(4)):
                thrust_out[i_b, c] = self.rotor_thrust[i_b][c]
            for c in ti.static(range(NUM_TOUCH_FLAGS)):
                touch_out[i_b, c] = self.touch[i_b, c]

    @ti.kernel
    def set_state(
        self, src: ti.types.ndarray(), thrust: ti.types.ndarray(), mask: ti.types.ndarray()
    ):
        """Overwrite body states [N, 2, 13] and rotor thrusts [N, 4] where mask [N] != 0."""
        for i_b in range(self.num_envs):
            if mask[i_b] != 0:
                for k in ti.static(range(2)):
                    q = vec4(src[i_b, k, 3], src[i_b, k, 4], src[i_b, k, 5], src[i_b, k, 6])
                    self.quat[i_b, k] = q / q.norm()
                    self.pos[i_b, k] = vec3(src[i_b, k, 0], src[i_b, k, 1], src[i_b, k, 2])
                    self.vel[i_b, k] = vec3(src[i_b, k, 7], src[i_b, k, 8], src[i_b, k, 9])
                    self.omega[i_b, k] = vec3(src[i_b, k, 10], src[i_b, k, 11], src[i_b, k, 12])
                self.rotor_thrust[i_b] = vec4(
                    thrust[i_b, 0], thrust[i_b, 1], thrust[i_b, 2], thrust[i_b, 3]
                )
                for c in ti.static(range(NUM_TOUCH_FLAGS)):
                    self.touch[i_b, c] = 0

    @ti.kernel
    def set_env_params(self, mu: ti.types.ndarray(), force: ti.types.ndarray()):
        """Object-table friction mu [N] and external force on the object [N, 3] (N, in W)."""
        for i_b in range(self.num_envs):
            self.mu_table[i_b] = mu[i_b]
            self.object_force[i_b] = vec3(force[i_b, 0], force[i_b, 1], force[i_b, 2])

    # ------------------------------------------------------------------ dynamics
    @ti.kernel
    def advance(self, command: ti.types.ndarray(), mode: ti.i32, n_substeps: ti.i32):
        """Run n_substeps of `params.substep` s for every env; command [N, 4] as given by mode."""
        for i_b in range(self.num_envs):
            cmd = vec4(command[i_b, 0], command[i_b, 1], command[i_b, 2], command[i_b, 3])
            bodies = self._load_bodies(i_b)
            thrust = self.rotor_thrust[i_b]
            touched = 0
            for _ in range(n_substeps):
                bodies, thrust = self._apply_rotors_and_forces(i_b, bodies, thrust, cmd, mode)
                self._collide(i_b, bodies)
                bodies = self.contacts.solve(
                    i_b,
                    bodies,
                    self.p.substep,
                    self.p.solver_iterations,
                    self.p.baumgarte,
                    self.p.penetration_slop,
                    self.p.max_depenetration_speed,
                )
                touched |= self.contacts.touched(i_b)
                bodies = _integrate_positions(bodies, self.p.substep)
            self.rotor_thrust[i_b] = thrust
            for c in ti.static(range(NUM_TOUCH_FLAGS)):
                self.touch[i_b, c] = (touched >> c) & 1
            for k in ti.static(range(2)):
                body = bodies.vehicle if k == VEHICLE else bodies.object
                self.pos[i_b, k] = body.pos
                self.quat[i_b, k] = body.quat
                self.vel[i_b, k] = body.vel
                self.omega[i_b, k] = body.omega

    @ti.func
    def _load_bodies(self, i_b):
        """Env i_b's bodies from the fields (rotation and inverse inertia filled in per substep)."""
        return Bodies(vehicle=self._load_body(i_b, VEHICLE), object=self._load_body(i_b, OBJECT))

    @ti.func
    def _load_body(self, i_b, k: ti.template()):
        return Body(
            pos=self.pos[i_b, k],
            quat=self.quat[i_b, k],
            vel=self.vel[i_b, k],
            omega=self.omega[i_b, k],
            rot=mat3(0.0),
            inv_inertia=mat3(0.0),
        )

    @ti.func
    def _apply_rotors_and_forces(self, i_b, bodies, rotor_thrust: vec4, cmd: vec4, mode):
        """Controller, motors, forces and gyroscopic terms on the velocities; refreshes each body's
        rotation and world inverse inertia. Returns (bodies, rotor thrusts)."""
        out = bodies
        dt = self.p.substep
        g = vec3(0.0, 0.0, -self.p.gravity)
        inertia_v = ti.Vector(self.p.vehicle_inertia)
        rot_v = quat_to_mat(bodies.vehicle.quat)
        omega_body = rot_v.transpose() @ bodies.vehicle.omega
        thrust_des = ti.min(ti.max(cmd, self.p.thrust_min), self.p.thrust_max)
        if mode != MODE_THRUST:
            vel_cmd = cmd
            if mode == MODE_ACTION:
                vel_cmd = quadrotor.action_to_velocity_command(
                    cmd, self.p.speed_xy, self.p.speed_z, self.p.heading_max, self.p.yaw_rate_max
                )
            vel_des = quadrotor.yaw_frame_to_world(rot_v, vel_cmd.xyz)
            collective, torque = quadrotor.lee_velocity_control(
                rot_v,
                bodies.vehicle.vel,
                omega_body,
                vel_des,
                vel_cmd[3],
                self.p.vehicle_mass,
                self.p.gravity,
                inertia_v,
                ti.Vector(self.p.k_vel),
                ti.Vector(self.p.k_rot),
                ti.Vector(self.p.k_omega),
                self.tan_max_tilt,
            )
            thrust_des = quadrotor.allocate(
                collective,
                torque,
                ti.Matrix(self.p.alloc_inv),
                self.p.thrust_min,
                self.p.thrust_max,
            )
        thrust = quadrotor.motor_lag(rotor_thrust, thrust_des, self.motor_alpha)
        collective, torque_body = quadrotor.rotor_wrench(thrust, ti.Matrix(self.p.alloc))
        b3 = vec3(rot_v[0, 2], rot_v[1, 2], rot_v[2, 2])
        out.vehicle.vel += dt * (collective / self.p.vehicle_mass * b3 + g)
        # Euler's equations in the body frame, then back to W.
        omega_body += dt * (torque_body - omega_body.cross(inertia_v * omega_body)) / inertia_v
        out.vehicle.omega = rot_v @ omega_body
        out.vehicle.rot = rot_v
        out.vehicle.inv_inertia = inv_inertia_world(rot_v, 1.0 / inertia_v)
        # object: gravity and the external force; its inertia may be anisotropic in general
        inertia_o = ti.Vector(self.p.object_inertia)
        rot_o = quat_to_mat(bodies.object.quat)
        out.object.vel += dt * (self.object_force[i_b] / self.p.object_mass + g)
        omega_o = rot_o.transpose() @ bodies.object.omega
        omega_o -= dt * omega_o.cross(inertia_o * omega_o) / inertia_o
        out.object.omega = rot_o @ omega_o
        out.object.rot = rot_o
        out.object.inv_inertia = inv_inertia_world(rot_o, 1.0 / inertia_o)
        return out, thrust

    # ------------------------------------------------------------------ contacts
    # Shapes of one env. Boxes: table (static), object, cage (vehicle).
    # Capsules (vehicle):
    # 0 arm, then the feet (spheres). Half-spaces: floor, four walls, ceiling. Each pair list is walked by a
    # dynamic loop so that every collision routine is compiled once.
    @ti.func
    def _box(self, bodies, which):
        centre = ti.Vector(self.table_centre)
        rot = ti.Matrix.identity(float, 3)
        half = ti.Vector(self.p.table_half)
        if which == BOX_OBJECT:
            centre = bodies.object.pos
            rot = bodies.object.rot
            half = ti.Vector(self.p.object_half)
        elif which == BOX_CAGE:
            centre = bodies.vehicle.pos
            rot = bodies.vehicle.rot
            half = ti.Vector(self.p.cage_half)
        return centre, rot, half

    @ti.func
    def _capsule(self, pos_v: vec3, rot_v: mat3, which):
        """Capsule `which` of a vehicle at pos_v with rotation rot_v, in W: (a, b, radius)."""
        a = pos_v + rot_v @ self.capsule_a[which]
        b = pos_v + rot_v @ self.capsule_b[which]
        return a, b, self.capsule_r[which]

    @ti.func
    def _pair_rule(self, i_b, target, vehicle_part):
        """(body a, body b, mu, flag) for the object or a vehicle part (a) touching a target (b):
        BOX_TABLE, BOX_OBJECT or ROOM."""
        a = OBJECT
        b = STATIC
        mu = self.p.mu_object_static
        flag = TOUCH_OBJECT_ROOM
        if vehicle_part:
            a = VEHICLE
            mu = self.p.mu_vehicle_static
            flag = TOUCH_VEHICLE_ROOM
            if target == BOX_OBJECT:
                b = OBJECT
                mu = self.p.mu_vehicle_object
                flag = TOUCH_VEHICLE_OBJECT
            elif target == BOX_TABLE:
                flag = TOUCH_VEHICLE_TABLE
        elif target == BOX_TABLE:
            mu = self.mu_table[i_b]
            flag = TOUCH_OBJECT_TABLE
        return a, b, mu, flag

    @ti.func
    def _collide(self, i_b, bodies):
        """Contact manifolds of env i_b's shapes at the bodies' poses into `self.contacts`."""
        margin = self.p.contact_margin
        n_caps = self.num_capsules
        self.contacts.clear(i_b)
        pos_v, rot_v = bodies.vehicle.pos, bodies.vehicle.rot
        # box-box: (object, table), (cage, object), (cage, table); normal from the second box
        for pair in range(3):
            first = BOX_OBJECT if pair == 0 else BOX_CAGE
            second = BOX_OBJECT if pair == 1 else BOX_TABLE
            c1, r1, h1 = self._box(bodies, first)
            c2, r2, h2 = self._box(bodies, second)
            if _box_gap(c1, h1, c2, r2, h2) < margin:
                n, pts, nrm, dep = collide.box_box(c1, r1, h1, c2, r2, h2, margin)
                a, b, mu, flag = self._pair_rule(i_b, second, first == BOX_CAGE)
                self.contacts.push(i_b, n, pts, nrm, dep, a, b, mu, flag)
        # vehicle capsules (arm, feet) vs the object and the table
        for target in range(BOX_TABLE, BOX_OBJECT + 1):
            c2, r2, h2 = self._box(bodies, target)
            if _box_gap(pos_v, vec3(self.vehicle_half_bound), c2, r2, h2) < margin:
                for cap in range(n_caps):
                    cap_a, cap_b, radius = self._capsule(pos_v, rot_v, cap)
                    reach = (0.5 * (cap_b - cap_a).norm() + radius) / ti.sqrt(3.0)
                    if _box_gap(0.5 * (cap_a + cap_b), vec3(reach), c2, r2, h2) < margin:
                        n, pts, nrm, dep = collide.capsule_box(
                            cap_a, cap_b, radius, c2, r2, h2, margin
                        )
                        a, b, mu, flag = self._pair_rule(i_b, target, True)
                        self.contacts.push(i_b, n, pts, nrm, dep, a, b, mu, flag)
        # the object and the vehicle (cage corners, capsules) vs the floor, walls and ceiling
        pos_o, rot_o, half_o = self._box(bodies, BOX_OBJECT)
        object_radius = half_o.norm()
        for k in range(NUM_PLANES):
            plane = self.planes[k]
            normal = plane.xyz
            if normal.dot(pos_o) - plane[3] < object_radius + margin:
                n, pts, nrm, dep = collide.box_halfspace(
                    pos_o, rot_o, half_o, normal, plane[3], margin
                )
                a, b, mu, flag = self._pair_rule(i_b, ROOM, False)
                self.contacts.push(i_b, n, pts, nrm, dep, a, b, mu, flag)
            if normal.dot(pos_v) - plane[3] < self.vehicle_radius + margin:
                c1, r1, h1 = self._box(bodies, BOX_CAGE)
                a, b, mu, flag = self._pair_rule(i_b, ROOM, True)
                nv, pts_v, nrm_v, dep_v = collide.box_halfspace(
                    c1, r1, h1, normal, plane[3], margin
                )
                self.contacts.push(i_b, nv, pts_v, nrm_v, dep_v, a, b, mu, flag)
                for cap in range(n_caps):
                    cap_a, cap_b, radius = self._capsule(pos_v, rot_v, cap)
                    nc, pts_c, nrm_c, dep_c = collide.capsule_halfspace(
                        cap_a, cap_b, radius, normal, plane[3], margin
                    )
                    self.contacts.push(i_b, nc, pts_c, nrm_c, dep_c, a, b, mu, flag)

    # ------------------------------------------------------------------ depth camera
    @ti.func
    def _vehicle_camera(self, i_b):
        """Vehicle camera centre (W) and rotation (columns: optical axis, left, up)."""
        rot_v = self.rot[i_b, VEHICLE]
        cp = ti.cos(self.p.camera_pitch_down)
        sp = ti.sin(self.p.camera_pitch_down)
        pitch = mat3([cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp])
        return self.pos[i_b, VEHICLE] + rot_v @ ti.Vector(self.p.camera_position), rot_v @ pitch

    @ti.func
    def cast(self, i_b, ray_camera: vec3, include_vehicle):
        """First surface of env i_b along a ray from the cached camera (see `cache_camera`) with
        direction ray_camera in the camera frame (optical axis component 1): (t, hit). The hit is
        at camera_origin + t * camera_rot @ ray_camera, so t is its z-depth (m); hit is a HIT_*
        code. The vehicle's own shapes are tested only if include_vehicle."""
        origin = self.camera_origin[i_b]
        direction = self.camera_rot[i_b] @ ray_camera
        inv_direction = raycast.inverse_direction(direction)
        t = raycast.ray_room_exit(origin, inv_direction, self.p.room_half_size, self.p.ceiling)
        hit = HIT_ROOM
        t_table = raycast.ray_box_local(
            origin - ti.Vector(self.table_centre), inv_direction, ti.Vector(self.p.table_half)
        )
        if t_table < t:
            t, hit = t_table, HIT_TABLE
        origin_o = self.object_camera_origin[i_b]
        half_o = ti.Vector(self.p.object_half)
        direction_o = self.object_from_camera[i_b] @ ray_camera
        if raycast.ray_meets_sphere(origin_o, direction_o, vec3(0.0), half_o.norm()):
            t_obj = raycast.ray_box_local(origin_o, raycast.inverse_direction(direction_o), half_o)
            if t_obj < t:
                t, hit = t_obj, HIT_OBJECT
        if include_vehicle != 0:
            for c in range(self.num_capsules):
                if self.capsule_visible[i_b, c] != 0:
                    cap_a = self.capsule_world[i_b, c, 0]
                    cap_b = self.capsule_world[i_b, c, 1]
                    radius = self.capsule_r[c]
                    t_cap = raycast.ray_capsule(origin, direction, cap_a, cap_b, radius)
                    if t_cap < t:
                        t, hit = t_cap, HIT_CAPSULE + c
            pos_v = self.pos[i_b, VEHICLE]
            half_v = ti.Vector(self.p.cage_half)
            t_cage = raycast.ray_box(origin, direction, pos_v, self.rot[i_b, VEHICLE], half_v)
            if t_cage < t:
                t, hit = t_cage, HIT_CAGE
        return t, hit

    @ti.func
    def pixel_ray(self, iy, ix, pixel_size) -> vec3:
        """Direction of pixel (iy, ix) in the camera frame (x optical axis, y left, z up), scaled to
        unit length along the axis; pixel_size = pixel_size(...)."""
        step_x, step_y, tan_x, tan_y = pixel_size[0], pixel_size[1], pixel_size[2], pixel_size[3]
        return vec3(1.0, tan_x - (ix + 0.5) * step_x, tan_y - (iy + 0.5) * step_y)

    @ti.func
    def pixel_size(self, height, width, tan_x) -> vec4:
        """(pixel width, pixel height, tan of half the horizontal and vertical field of view) on
        the image plane at unit depth, for square pixels and tan(hfov / 2) = tan_x."""
        tan_y = tan_x * height / width
        return vec4(2.0 * tan_x / width, 2.0 * tan_y / height, tan_x, tan_y)

    @ti.func
    def cache_camera(self, i_b, poses: ti.template(), use_vehicle_camera):
        """Per env, once per image (not per pixel): rotations, capsule ends, camera pose, culling."""
        for k in ti.static(range(2)):
            self.rot[i_b, k] = quat_to_mat(self.quat[i_b, k])
        for c in range(self.num_capsules):
            cap_a, cap_b, _ = self._capsule(self.pos[i_b, VEHICLE], self.rot[i_b, VEHICLE], c)
            self.capsule_world[i_b, c, 0] = cap_a
            self.capsule_world[i_b, c, 1] = cap_b
        origin = vec3(0.0, 0.0, 0.0)
        rot = ti.Matrix.identity(float, 3)
        if use_vehicle_camera != 0:
            origin, rot = self._vehicle_camera(i_b)
        else:
            origin = vec3(poses[i_b, 0], poses[i_b, 1], poses[i_b, 2])
            rot = quat_to_mat(vec4(poses[i_b, 3], poses[i_b, 4], poses[i_b, 5], poses[i_b, 6]))
        self.camera_origin[i_b] = origin
        self.camera_rot[i_b] = rot
        rot_o_t = self.rot[i_b, OBJECT].transpose()
        self.object_camera_origin[i_b] = rot_o_t @ (origin - self.pos[i_b, OBJECT])
        self.object_from_camera[i_b] = rot_o_t @ rot
        # cull capsules entirely behind the camera (the feet, seen from the vehicle camera)
        forward = vec3(rot[0, 0], rot[1, 0], rot[2, 0])
        for c in range(self.num_capsules):
            ahead_a = forward.dot(self.capsule_world[i_b, c, 0] - origin)
            ahead_b = forward.dot(self.capsule_world[i_b, c, 1] - origin)
            self.capsule_visible[i_b, c] = ti.max(ahead_a, ahead_b) > -self.capsule_r[c]

    @ti.kernel
    def render_self_view(self, out: ti.types.ndarray()):
        """z-depth (m) of the vehicle's own arm and feet in the vehicle camera, out [H, W] (NO_HIT
        where none). They are fixed in the camera's frame, so this image is
        computed once per resolution and reused by `render_depth`."""
        height = out.shape[0]
        width = out.shape[1]
        cp = ti.cos(self.p.camera_pitch_down)
        sp = ti.sin(self.p.camera_pitch_down)
        cam_rot = mat3([cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp])
        cam_pos = ti.Vector(self.p.camera_position)
        for iy, ix in ti.ndrange(height, width):
            pixel_size = self.pixel_size(height, width, ti.tan(0.5 * self.p.camera_hfov))
            direction = cam_rot @ self.pixel_ray(iy, ix, pixel_size)
            t = raycast.NO_HIT
            for c in range(self.num_capsules):
                cap_a = self.capsule_a[c]
                cap_b = self.capsule_b[c]
                t = ti.min(
                    t, raycast.ray_capsule(cam_pos, direction, cap_a, cap_b, self.capsule_r[c])
                )
            out[iy, ix] = t

    @ti.kernel
    def render_depth(
        self,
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
        for i_b in range(self.num_envs):
            self.cache_camera(i_b, poses, use_vehicle_camera)
        pixel_size = self.pixel_size(height, width, ti.tan(0.5 * self.p.camera_hfov))
        inv_far = 1.0 / self.p.camera_far
        # rows in parallel, pixels of a row in sequence: a flat (env, row, column) range would
        # divide by the runtime image size at every pixel, which costs more than the ray
        for i_b, iy in ti.ndrange(self.num_envs, height):
            for ix in range(width):
                z, _ = self.cast(i_b, self.pixel_ray(iy, ix, pixel_size), 1 - use_vehicle_camera)
                if use_vehicle_camera != 0:
                    z = ti.min(z, self_view[iy, ix])
                value = ti.min(z * inv_far, 1.0)
                if z < self.p.camera_near:
                    value = 0.0
                out[i_b, iy, ix] = value


@ti.func
def _box_gap(c1: vec3, h1: vec3, c2: vec3, rot2: mat3, h2: vec3):
    """Lower bound of the gap (m) between box 1 (bounding sphere) and box 2 (exact extent)."""
    local = rot2.transpose() @ (c1 - c2)
    return ti.max(ti.abs(local) - h2, 0.0).norm() - h1.norm()


@ti.func
def _integrate_positions(bodies, dt: ti.template()):
    """Semi-implicit Euler: positions and orientations from the solved velocities."""
    out = bodies
    out.vehicle.pos += dt * bodies.vehicle.vel
    out.vehicle.quat = quat_integrate(bodies.vehicle.quat, bodies.vehicle.omega, dt)
    out.object.pos += dt * bodies.object.vel
    out.object.quat = quat_integrate(bodies.object.quat, bodies.object.omega, dt)
    return out
