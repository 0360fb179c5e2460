"""`VehicleRollout`: the vehicle in free flight as a differentiable, time-indexed rollout.

One substep per kernel launch, `x[t + 1, i_b] = f(x[t, i_b], command[t, i_b])`, through the forward
simulator's own laws: `dynamics.apply_rotors_and_forces` (controller per command mode, motor lag,
rotor wrench, gravity, gyroscopic term) and `dynamics.integrate_positions`. There are no contacts:
`clearance(t)` (not differentiated) runs the forward broad phase of the vehicle against the table,
the floor, the walls and the ceiling and counts in `touching[i_b]` the substeps at which the
forward simulator could have generated a vehicle contact, so a rollout without any is exactly the
forward one. The object is not simulated (a resting placeholder for the shared laws).

Where the Lee controller's horizontal force is exactly zero (hovering with no velocity error) the
square root of its tilt limit has no derivative; the gradient there is not finite.
"""

import math

from .. import dynamics, scene
from ..backend import ti
from ..bodies import Bodies, Body
from ..body_params import BodyParams
from ..constants import NUM_PLANES
from ..geometry import mat3, vec3, vec4
from ..params import WorldParams


@ti.data_oriented
class VehicleRollout:
    """Time-indexed fields and kernels for `num_envs` vehicles over `num_substeps` substeps.

    Fields (W frame, SI units): pos, vel, omega [S + 1, N] vec3 (m, m/s, rad/s), quat [S + 1, N]
    vec4 (w, x, y, z), thrust [S + 1, N] vec4 (rotor thrusts, N), command [S, N] vec4 (per the
    mode, as `World.advance`), all need_grad. touching [N]: substeps with a possible contact.
    """

    def __init__(
        self,
        num_envs: int,
        num_substeps: int,
        params: WorldParams,
    ):
        self.num_envs = num_envs
        self.num_substeps = num_substeps
        self.p = params
        n, s = num_envs, num_substeps
        self.pos = ti.Vector.field(3, float, shape=(s + 1, n), needs_grad=True)
        self.quat = ti.Vector.field(4, float, shape=(s + 1, n), needs_grad=True)
        self.vel = ti.Vector.field(3, float, shape=(s + 1, n), needs_grad=True)
        self.omega = ti.Vector.field(3, float, shape=(s + 1, n), needs_grad=True)
        self.thrust = ti.Vector.field(4, float, shape=(s + 1, n), needs_grad=True)
        self.command = ti.Vector.field(4, float, shape=(s, n), needs_grad=True)
        self.object_force = ti.Vector.field(3, float, shape=n)  # read by the shared laws: zero
        self.touching = ti.field(ti.i32, shape=n)
        self.body_params = BodyParams(n, params)  # read by the shared laws: nominal
        self.vehicle_radius = params.vehicle_radius()  # m, the vehicle's bounding sphere
        self.vehicle_half_bound = self.vehicle_radius / math.sqrt(3.0)  # half-extent, same norm
        self.table_centre = (0.0, 0.0, params.table_half[2])
        self.planes = params.room_planes()
        assert len(self.planes) == NUM_PLANES

    # ------------------------------------------------------------------ in and out
    @ti.kernel
    def load(
        self, state: ti.types.ndarray(), thrust: ti.types.ndarray(), command: ti.types.ndarray()
    ):
        """state [N, 13] (quaternion unit), thrust [N, 4] at t = 0, command [S, N, 4]."""
        for i_b in range(self.num_envs):
            self.pos[0, i_b] = vec3(state[i_b, 0], state[i_b, 1], state[i_b, 2])
            self.quat[0, i_b] = vec4(state[i_b, 3], state[i_b, 4], state[i_b, 5], state[i_b, 6])
            self.vel[0, i_b] = vec3(state[i_b, 7], state[i_b, 8], state[i_b, 9])
            self.omega[0, i_b] = vec3(state[i_b, 10], state[i_b, 11], state[i_b, 12])
            self.thrust[0, i_b] = vec4(
                thrust[i_b, 0], thrust[i_b, 1], thrust[i_b, 2], thrust[i_b, 3]
            )
            self.touching[i_b] = 0
            for t in range(self.num_substeps):
                self.command[t, i_b] = vec4(
                    command[t, i_b, 0], command[t, i_b, 1], command[t, i_b, 2], command[t, i_b, 3]
                )

    @ti.kernel
    def trajectory(self, out: ti.types.ndarray(), thrust_out: ti.types.ndarray(), grad: ti.i32):
        """out [S + 1, N, 13] states and thrust_out [S + 1, N, 4] (grad 0) or their adjoints."""
        for t, i_b in ti.ndrange(self.num_substeps + 1, self.num_envs):
            p, q, v, w = self.pos[t, i_b], self.quat[t, i_b], self.vel[t, i_b], self.omega[t, i_b]
            f = self.thrust[t, i_b]
            if grad != 0:
                p, q = self.pos.grad[t, i_b], self.quat.grad[t, i_b]
                v, w = self.vel.grad[t, i_b], self.omega.grad[t, i_b]
                f = self.thrust.grad[t, i_b]
            for c in ti.static(range(3)):
                out[t, i_b, c] = p[c]
                out[t, i_b, 7 + c] = v[c]
                out[t, i_b, 10 + c] = w[c]
            for c in ti.static(range(4)):
                out[t, i_b, 3 + c] = q[c]
                thrust_out[t, i_b, c] = f[c]

    @ti.kernel
    def seed(self, g: ti.types.ndarray(), g_thrust: ti.types.ndarray()):
        """Adjoints of the states [S + 1, N, 13] and thrusts [S + 1, N, 4]; commands' to zero."""
        for t, i_b in ti.ndrange(self.num_substeps + 1, self.num_envs):
            self.pos.grad[t, i_b] = vec3(g[t, i_b, 0], g[t, i_b, 1], g[t, i_b, 2])
            self.quat.grad[t, i_b] = vec4(g[t, i_b, 3], g[t, i_b, 4], g[t, i_b, 5], g[t, i_b, 6])
            self.vel.grad[t, i_b] = vec3(g[t, i_b, 7], g[t, i_b, 8], g[t, i_b, 9])
            self.omega.grad[t, i_b] = vec3(g[t, i_b, 10], g[t, i_b, 11], g[t, i_b, 12])
            self.thrust.grad[t, i_b] = vec4(
                g_thrust[t, i_b, 0], g_thrust[t, i_b, 1], g_thrust[t, i_b, 2], g_thrust[t, i_b, 3]
            )
            if t < self.num_substeps:
                self.command.grad[t, i_b] = vec4(0.0)

    @ti.kernel
    def command_grads(self, out: ti.types.ndarray()):
        """Adjoints of the commands, out [S, N, 4], after the reverse sweep."""
        for t, i_b in ti.ndrange(self.num_substeps, self.num_envs):
            for c in ti.static(range(4)):
                out[t, i_b, c] = self.command.grad[t, i_b][c]

    # ------------------------------------------------------------------ substeps
    @ti.kernel
    def clearance(self, t: ti.i32):
        """Count a substep whose vehicle pose passes the forward broad phase of any contact."""
        margin = self.p.solver.contact_margin
        for i_b in range(self.num_envs):
            pos = self.pos[t, i_b]
            near = 0
            c_t = ti.Vector(self.table_centre)
            rot_t = ti.Matrix.identity(float, 3)
            half_t = ti.Vector(self.p.table_half)
            if scene.box_gap(pos, vec3(self.vehicle_half_bound), c_t, rot_t, half_t) < margin:
                near = 1
            for k in ti.static(range(NUM_PLANES)):
                plane = ti.Vector(self.planes[k])
                if plane.xyz.dot(pos) - plane[3] < self.vehicle_radius + margin:
                    near = 1
            self.touching[i_b] += near

    @ti.kernel
    def substep(self, t: ti.i32, mode: ti.i32):
        """State t -> t + 1 under command[t] (a MODE_* code), differentiated by substep.grad."""
        for i_b in range(self.num_envs):
            vehicle = Body(
                pos=self.pos[t, i_b],
                quat=self.quat[t, i_b],
                vel=self.vel[t, i_b],
                omega=self.omega[t, i_b],
                rot=mat3(0.0),
                inv_inertia=mat3(0.0),
            )
            placeholder = Body(
                pos=vec3(0.0),
                quat=vec4(1.0, 0.0, 0.0, 0.0),
                vel=vec3(0.0),
                omega=vec3(0.0),
                rot=mat3(0.0),
                inv_inertia=mat3(0.0),
            )
            bodies = Bodies(vehicle=vehicle, object=placeholder)
            bodies, thrust = dynamics.apply_rotors_and_forces(
                self, i_b, bodies, self.thrust[t, i_b], self.command[t, i_b], mode
            )
            bodies = dynamics.integrate_positions(bodies, self.p.solver.substep)
            self.pos[t + 1, i_b] = bodies.vehicle.pos
            self.quat[t + 1, i_b] = bodies.vehicle.quat
            self.vel[t + 1, i_b] = bodies.vehicle.vel
            self.omega[t + 1, i_b] = bodies.vehicle.omega
            self.thrust[t + 1, i_b] = thrust
