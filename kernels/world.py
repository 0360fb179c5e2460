"""`World`: N independent copies of the scene in Taichi fields, their state I/O, and `advance`.

Bodies per env: 0 = vehicle, 1 = object; the table, floor, walls and ceiling are static. Their
masses, inertias, the object's size, the motors' lag and the thrust scale are per env
(`body_params`, body_params.py), the other numbers compile-time constants (`p`). One call of
`advance` runs n substeps for every env (one thread per env, no atomics shared between envs, so a
run is deterministic for the same inputs). Per substep: controller and motor lag, forces and
gyroscopic terms (dynamics.py), contact generation (scene.py), sequential-impulse contact solve
(contact_solver.py), then positions. The cameras that read these fields are in camera.py.
"""

import math

from . import dynamics, scene
from .backend import ti
from .bodies import OBJECT, VEHICLE, Bodies, Body
from .body_params import BodyParams
from .constants import NUM_PLANES, NUM_TOUCH_FLAGS
from .contact_solver import ContactSet
from .geometry import mat3, vec3, vec4
from .params import WorldParams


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
        # masses, inertias, the object's size, motor lag, thrust scale: per env, nominal at first
        self.body_params = BodyParams(n, params)
        self.contacts = ContactSet(
            n, params.solver.max_contacts, params.solver.max_contacts // 2, self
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
        ends = params.vehicle_capsules()
        for k, (a, b, r) in enumerate(ends):
            self.capsule_a[k], self.capsule_b[k], self.capsule_r[k] = a, b, r
        for k, plane in enumerate(params.room_planes()):
            self.planes[k] = plane
        self.vehicle_radius = params.vehicle_radius()  # m, the vehicle's bounding sphere
        self.vehicle_half_bound = self.vehicle_radius / math.sqrt(3.0)  # half-extent, same norm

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
    def load_state(
        self, src: ti.types.ndarray(), thrust: ti.types.ndarray(), touch: ti.types.ndarray()
    ):
        """Every env's body states [N, 2, 13], rotor thrusts [N, 4] and contact flags [N, 5] as
        `get_state` wrote them, bit for bit (no normalisation): a saved state restored."""
        for i_b in range(self.num_envs):
            for k in ti.static(range(2)):
                self.pos[i_b, k] = vec3(src[i_b, k, 0], src[i_b, k, 1], src[i_b, k, 2])
                self.quat[i_b, k] = vec4(
                    src[i_b, k, 3], src[i_b, k, 4], src[i_b, k, 5], src[i_b, k, 6]
                )
                self.vel[i_b, k] = vec3(src[i_b, k, 7], src[i_b, k, 8], src[i_b, k, 9])
                self.omega[i_b, k] = vec3(src[i_b, k, 10], src[i_b, k, 11], src[i_b, k, 12])
            self.rotor_thrust[i_b] = vec4(
                thrust[i_b, 0], thrust[i_b, 1], thrust[i_b, 2], thrust[i_b, 3]
            )
            for c in ti.static(range(NUM_TOUCH_FLAGS)):
                self.touch[i_b, c] = touch[i_b, c]

    @ti.kernel
    def set_env_params(self, mu: ti.types.ndarray(), force: ti.types.ndarray()):
        """Object-table friction mu [N] and external force on the object [N, 3] (N, in W)."""
        for i_b in range(self.num_envs):
            self.mu_table[i_b] = mu[i_b]
            self.object_force[i_b] = vec3(force[i_b, 0], force[i_b, 1], force[i_b, 2])

    # ------------------------------------------------------------------ dynamics
    @ti.kernel
    def advance(self, command: ti.types.ndarray(), mode: ti.i32, n_substeps: ti.i32):
        """Run n_substeps of `params.solver.substep` s for every env; command [N, 4] as given by mode."""
        for i_b in range(self.num_envs):
            cmd = vec4(command[i_b, 0], command[i_b, 1], command[i_b, 2], command[i_b, 3])
            bodies = self._load_bodies(i_b)
            thrust = self.rotor_thrust[i_b]
            touched = 0
            for _ in range(n_substeps):
                bodies, thrust = dynamics.apply_rotors_and_forces(
                    self, i_b, bodies, thrust, cmd, mode
                )
                scene.collide_env(self, i_b, bodies)
                bodies = self.contacts.solve(i_b, bodies, self.p.solver)
                touched |= self.contacts.touched(i_b)
                bodies = dynamics.integrate_positions(bodies, self.p.solver.substep)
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
