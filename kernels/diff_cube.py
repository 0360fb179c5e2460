"""`CubeRollout`: the object alone on the table as a differentiable, time-indexed rollout.

State is stored per substep, `pos[t + 1, i_b] = f(pos[t, i_b], ...)`, one kernel launch per
substep, so Taichi's reverse-mode kernels (`substep.grad`) give exact adjoints of the discrete
dynamics. The laws are those of the forward `World.advance` for the object: gravity and the
external force, the gyroscopic term (dynamics.py), the object-table manifold of `collide.box_box`,
the sequential-impulse sweeps of `ContactSet.solve` (normal rows per point, friction per patch at
the points' centroid inside the Coulomb disc, torsion about the normal) and semi-implicit Euler.

Contact topology and geometry are split (diff_topology.ObjectTableTopology, shared with the push
rollout). `classify(t)` (not differentiated) runs the forward `collide.box_box` on the state of
substep t and records which points it produced, in its order: the kind of face contact (0: a
face of the object is the reference and the table top is clipped to it; 1: the table top is the
reference and the object's incident face is unclipped), the reference face's normal in the object
frame and, per point, the object corner it belongs to (signs times half extents). `substep(t)`
recomputes every point and depth from the state with that topology held fixed (the same formulas
as box_box for these cases), so positions and orientation receive gradients through the contact
geometry. Cases outside these two (edge-edge, a clipped incident face at the table's edge, more
than 4 points) are counted in `unsupported[i_b]`.

No global field is read after it is written in a differentiated kernel, no atomics, no `while`;
the solver's impulses live in local variables, its sweeps and points are unrolled (`ti.static`).
"""

from . import contact_laws as law
from . import diff_topology, scene
from .backend import ti
from .geometry import inv_inertia_world, quat_integrate, quat_to_mat, vec3, vec4
from .params import WorldParams

MAX_POINTS = diff_topology.MAX_POINTS  # a box face on a face: at most 4 points


@ti.data_oriented
class CubeRollout:
    """Time-indexed fields and kernels for `num_envs` cubes over `num_substeps` substeps.

    Fields (float of the process's precision; W frame, SI units):
        pos, vel, omega [S + 1, N] vec3 (m, m/s, rad/s), quat [S + 1, N] vec4 (w, x, y, z);
        force [S, N] vec3 (N, at the object's centre), mu [N] object-table friction,
        mass [N] (kg; the inertia scales with it, uniform density). All need_grad.
        topology: the contact topology per substep (diff_topology.ObjectTableTopology).
        unsupported [N]: substeps whose contact box_box produced outside the supported kinds.
    """

    def __init__(self, num_envs: int, num_substeps: int, params: WorldParams):
        self.num_envs = num_envs
        self.num_substeps = num_substeps
        self.p = params
        n, s = num_envs, num_substeps
        self.pos = ti.Vector.field(3, float, shape=(s + 1, n), needs_grad=True)
        self.quat = ti.Vector.field(4, float, shape=(s + 1, n), needs_grad=True)
        self.vel = ti.Vector.field(3, float, shape=(s + 1, n), needs_grad=True)
        self.omega = ti.Vector.field(3, float, shape=(s + 1, n), needs_grad=True)
        self.force = ti.Vector.field(3, float, shape=(s, n), needs_grad=True)
        self.mu = ti.field(float, shape=n, needs_grad=True)
        self.mass = ti.field(float, shape=n, needs_grad=True)
        self.topology = diff_topology.ObjectTableTopology(s, n)
        self.unsupported = ti.field(ti.i32, shape=n)
        self.table_centre = (0.0, 0.0, params.table_half[2])
        self.table_top = 2.0 * params.table_half[2]

    # ------------------------------------------------------------------ in and out
    @ti.kernel
    def load(
        self,
        state: ti.types.ndarray(),
        force: ti.types.ndarray(),
        mu: ti.types.ndarray(),
        mass: ti.types.ndarray(),
    ):
        """state [N, 13] at t = 0 (quaternion unit), force [S, N, 3], mu [N], mass [N]."""
        for i_b in range(self.num_envs):
            self.pos[0, i_b] = vec3(state[i_b, 0], state[i_b, 1], state[i_b, 2])
            self.quat[0, i_b] = vec4(state[i_b, 3], state[i_b, 4], state[i_b, 5], state[i_b, 6])
            self.vel[0, i_b] = vec3(state[i_b, 7], state[i_b, 8], state[i_b, 9])
            self.omega[0, i_b] = vec3(state[i_b, 10], state[i_b, 11], state[i_b, 12])
            self.mu[i_b] = mu[i_b]
            self.mass[i_b] = mass[i_b]
            self.unsupported[i_b] = 0
            for t in range(self.num_substeps):
                self.force[t, i_b] = vec3(force[t, i_b, 0], force[t, i_b, 1], force[t, i_b, 2])

    @ti.kernel
    def trajectory(self, out: ti.types.ndarray(), grad: ti.i32):
        """out [S + 1, N, 13]: the states (grad 0) or their adjoints (grad 1)."""
        for t, i_b in ti.ndrange(self.num_substeps + 1, self.num_envs):
            p, q, v, w = self.pos[t, i_b], self.quat[t, i_b], self.vel[t, i_b], self.omega[t, i_b]
            if grad != 0:
                p, q = self.pos.grad[t, i_b], self.quat.grad[t, i_b]
                v, w = self.vel.grad[t, i_b], self.omega.grad[t, i_b]
            for c in ti.static(range(3)):
                out[t, i_b, c] = p[c]
                out[t, i_b, 7 + c] = v[c]
                out[t, i_b, 10 + c] = w[c]
            for c in ti.static(range(4)):
                out[t, i_b, 3 + c] = q[c]

    @ti.kernel
    def seed(self, g: ti.types.ndarray()):
        """Adjoints of the states from g [S + 1, N, 13]; the parameters' set to zero."""
        for t, i_b in ti.ndrange(self.num_substeps + 1, self.num_envs):
            self.pos.grad[t, i_b] = vec3(g[t, i_b, 0], g[t, i_b, 1], g[t, i_b, 2])
            self.quat.grad[t, i_b] = vec4(g[t, i_b, 3], g[t, i_b, 4], g[t, i_b, 5], g[t, i_b, 6])
            self.vel.grad[t, i_b] = vec3(g[t, i_b, 7], g[t, i_b, 8], g[t, i_b, 9])
            self.omega.grad[t, i_b] = vec3(g[t, i_b, 10], g[t, i_b, 11], g[t, i_b, 12])
            if t < self.num_substeps:
                self.force.grad[t, i_b] = vec3(0.0)
            if t == 0:
                self.mu.grad[i_b] = 0.0
                self.mass.grad[i_b] = 0.0

    @ti.kernel
    def parameter_grads(
        self,
        force_grad: ti.types.ndarray(),
        mu_grad: ti.types.ndarray(),
        mass_grad: ti.types.ndarray(),
    ):
        """Adjoints of force [S, N, 3], mu [N] and mass [N] after the reverse sweep."""
        for t, i_b in ti.ndrange(self.num_substeps, self.num_envs):
            for c in ti.static(range(3)):
                force_grad[t, i_b, c] = self.force.grad[t, i_b][c]
            if t == 0:
                mu_grad[i_b] = self.mu.grad[i_b]
                mass_grad[i_b] = self.mass.grad[i_b]

    # ------------------------------------------------------------------ contact topology
    @ti.kernel
    def classify(self, t: ti.i32):
        """Contact topology of substep t from the forward box_box (object a, table b)."""
        margin = self.p.solver.contact_margin
        for i_b in range(self.num_envs):
            pos = self.pos[t, i_b]
            rot = quat_to_mat(self.quat[t, i_b])
            half = ti.Vector(self.p.object_half)
            c_t = ti.Vector(self.table_centre)
            rot_t = ti.Matrix.identity(float, 3)
            half_t = ti.Vector(self.p.table_half)
            self.topology.clear(t, i_b)
            if scene.box_gap(pos, half, c_t, rot_t, half_t) < margin:
                if not self.topology.record(
                    t, i_b, pos, rot, half, c_t, half_t, self.table_top, margin
                ):
                    self.unsupported[i_b] += 1

    # ------------------------------------------------------------------ one substep
    @ti.kernel
    def substep(self, t: ti.i32):
        """State t -> t + 1 for every env (differentiated by `substep.grad(t)`)."""
        for i_b in range(self.num_envs):
            self._advance_env(t, i_b)

    @ti.func
    def _advance_env(self, t, i_b):
        dt = self.p.solver.substep
        pos = self.pos[t, i_b]
        quat = self.quat[t, i_b]
        vel = self.vel[t, i_b]
        omega = self.omega[t, i_b]
        mass = self.mass[i_b]
        mu = self.mu[i_b]
        inv_mass = 1.0 / mass
        # forces (dynamics.apply_rotors_and_forces, the object's part)
        g = vec3(0.0, 0.0, -self.p.gravity)
        inertia = ti.Vector(self.p.object_inertia) * (mass / self.p.object_mass)
        rot = quat_to_mat(quat)
        vel = vel + dt * (self.force[t, i_b] * inv_mass + g)
        omega_b = rot.transpose() @ omega
        omega_b = omega_b - dt * omega_b.cross(inertia * omega_b) / inertia
        omega = rot @ omega_b
        inv_inertia = inv_inertia_world(rot, 1.0 / inertia)
        # contact geometry with the topology of classify(t)
        count, points, depths, normal = self.topology.geometry(t, i_b, pos, rot, self.table_top)
        centre = vec3(0.0)
        for k in ti.static(range(MAX_POINTS)):
            if k < count:
                centre += diff_topology.row(points, k)
        if count > 0:
            vel, omega = self._solve(
                vel, omega, pos, inv_mass, inv_inertia, mu, count, points, depths, normal, centre
            )
        self.pos[t + 1, i_b] = pos + dt * vel
        self.quat[t + 1, i_b] = quat_integrate(quat, omega, dt)
        self.vel[t + 1, i_b] = vel
        self.omega[t + 1, i_b] = omega

    @ti.func
    def _solve(self, vel, omega, pos, inv_mass, inv_inertia, mu, count, points, depths, n, centre):
        """ContactSet._prepare and solve for the one object-table manifold (the table static):
        returns the object's (velocity, angular velocity) after `SolverParams.iterations` sweeps."""
        centre = centre / count
        spread = 0.0
        for k in ti.static(range(MAX_POINTS)):
            if k < count:
                spread += diff_topology.safe_norm(diff_topology.row(points, k) - centre)
        twist_radius = (2.0 / 3.0) * spread / count
        zero = vec3(0.0)
        t1, t2 = law.tangent_basis(n)
        r_c = centre - pos
        rx1, ang1 = law.angular_row(inv_inertia, r_c, t1)
        rx2, ang2 = law.angular_row(inv_inertia, r_c, t2)
        mass_t = law.tangent_mass(inv_mass, rx1, ang1, zero, zero, rx2, ang2, zero, zero)
        twist = inv_inertia @ n
        mass_twist = 1.0 / ti.max(n.dot(twist), 1e-12)
        # the normal rows of every point slot, once for all sweeps (as ContactSet._prepare; the
        # slots past `count` are computed and unused): their adjoints are then taken once, not
        # once per sweep
        rows = [
            law.angular_row(inv_inertia, diff_topology.row(points, k) - pos, n)
            for k in ti.static(range(MAX_POINTS))
        ]
        masses_n = [
            1.0 / law.row_mass_inverse(inv_mass, rows[k][0], rows[k][1], zero, zero)
            for k in ti.static(range(MAX_POINTS))
        ]
        biases = [
            law.normal_bias(
                depths[k],
                self.p.solver.substep,
                self.p.solver.baumgarte,
                self.p.solver.penetration_slop,
                self.p.solver.max_depenetration_speed,
            )
            for k in ti.static(range(MAX_POINTS))
        ]
        lam_n = ti.Vector.zero(float, MAX_POINTS)
        lam_t = law.vec2(0.0, 0.0)
        lam_twist = 0.0
        for _ in ti.static(range(self.p.solver.iterations)):
            total = 0.0
            for k in ti.static(range(MAX_POINTS)):
                if k < count:
                    rx, ang = rows[k]
                    mass_n, bias = masses_n[k], biases[k]
                    v_n = n.dot(vel) + rx.dot(omega)
                    lam = ti.max(lam_n[k] + mass_n * (bias - v_n), 0.0)
                    d = lam - lam_n[k]
                    vel = vel + (d * inv_mass) * n
                    omega = omega + d * ang
                    lam_n[k] = lam
                    total += lam
            v_t = law.vec2(t1.dot(vel) + rx1.dot(omega), t2.dot(vel) + rx2.dot(omega))
            lam_t_new = diff_topology.project_to_cone(lam_t - mass_t @ v_t, mu, total)
            d_t = lam_t_new - lam_t
            vel = vel + (d_t[0] * inv_mass) * t1 + (d_t[1] * inv_mass) * t2
            omega = omega + d_t[0] * ang1 + d_t[1] * ang2
            lam_t = lam_t_new
            spin = n.dot(omega)
            limit = mu * total * twist_radius
            lam_twist_new = ti.min(ti.max(lam_twist - mass_twist * spin, -limit), limit)
            omega = omega + (lam_twist_new - lam_twist) * twist
            lam_twist = lam_twist_new
        return vel, omega
