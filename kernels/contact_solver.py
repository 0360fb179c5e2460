"""`ContactSet`: per-env contact manifolds and the sequential-impulse solver that resolves them.

A manifold is the set of points one pair of shapes touches at, with one normal (from body b to
body a) and one friction coefficient. Normal impulses are solved per point; friction is solved per
manifold at the points' centroid (a 2-D impulse inside the Coulomb disc of radius mu * sum of the
normal impulses) plus a torsional impulse about the normal (limit mu * sum * r_twist). Solving
friction per patch rather than per point makes the tangential impulse exactly mu * N while sliding
and exactly the needed amount while sticking, independent of the point order, so a pushed box
neither creeps nor spins from Gauss-Seidel bias.

Each constraint row (a point's normal, a manifold's two tangents and its twist axis) keeps its
Jacobian's angular parts and the bodies' angular responses from `_prepare`, so a solver sweep is
dot products and vector updates only.
"""

from . import bodies as bd
from . import body_params
from . import contact_laws as law
from .backend import params_arg, ti
from .geometry import mat3, vec3
from .params import SolverParams


@ti.data_oriented
class ContactSet:
    """Contact storage for N envs: up to max_points points in up to max_manifolds manifolds each.

    world: the World whose bodies these are (body_params.inv_mass gives each env's 1/m of its
    two dynamic bodies); body index -1 is static.
    """

    def __init__(self, num_envs: int, max_points: int, max_manifolds: int, world):
        self.max_points = max_points
        self.max_manifolds = max_manifolds
        self.world = world
        self.num_points = ti.field(ti.i32, shape=num_envs)
        self.num_manifolds = ti.field(ti.i32, shape=num_envs)
        self.point = ti.Struct.field(
            {
                "p": vec3,
                "depth": float,
                "rx_a": vec3,  # r_a x n
                "rx_b": vec3,
                "ang_a": vec3,  # I_a^-1 (r_a x n)
                "ang_b": vec3,
                "mass_n": float,
                "bias": float,
                "lam_n": float,
            },
            shape=(num_envs, max_points),
        )
        self.manifold = ti.Struct.field(
            {
                "n": vec3,
                "a": ti.i32,
                "b": ti.i32,
                "mu": float,
                "flag": ti.i32,
                "start": ti.i32,
                "count": ti.i32,
                "t1": vec3,
                "t2": vec3,
                "rx1_a": vec3,  # r_a x t1 at the centroid, and so on
                "rx1_b": vec3,
                "ang1_a": vec3,
                "ang1_b": vec3,
                "rx2_a": vec3,
                "rx2_b": vec3,
                "ang2_a": vec3,
                "ang2_b": vec3,
                "twist_a": vec3,  # I_a^-1 n
                "twist_b": vec3,
                "mass_t": law.mat2,
                "mass_twist": float,
                "twist_radius": float,
                "lam_t": law.vec2,
                "lam_twist": float,
            },
            shape=(num_envs, max_manifolds),
        )

    @ti.func
    def clear(self, i_b):
        self.num_points[i_b] = 0
        self.num_manifolds[i_b] = 0

    @ti.func
    def push(self, i_b, count, points, normal: vec3, depths, a, b, mu, flag):
        """Add the `count` points (rows of `points`, depths in m) of one pair as a manifold."""
        slot = self.num_manifolds[i_b]
        start = self.num_points[i_b]
        n = ti.min(count, self.max_points - start)
        if n > 0 and slot < self.max_manifolds:
            m = self.manifold[i_b, slot]
            m.n = normal
            m.a = a
            m.b = b
            m.mu = mu
            m.flag = flag
            m.start = start
            m.count = n
            self.manifold[i_b, slot] = m
            for k in range(n):
                self.point[i_b, start + k].p = vec3(points[k, 0], points[k, 1], points[k, 2])
                self.point[i_b, start + k].depth = depths[k]
            self.num_points[i_b] = start + n
            self.num_manifolds[i_b] = slot + 1

    @ti.func
    def _inv_mass(self, i_b, body):
        inv = 0.0
        if body == bd.VEHICLE:
            inv = body_params.inv_mass(self.world, i_b, bd.VEHICLE)
        elif body == bd.OBJECT:
            inv = body_params.inv_mass(self.world, i_b, bd.OBJECT)
        return inv

    @ti.func
    def _inertia_and_offset(self, bodies, k, p: vec3):
        """(inverse inertia in W, offset of point p from the centre) of body k; zero for STATIC."""
        inv_inertia = mat3(0.0)
        r = vec3(0.0, 0.0, 0.0)
        if k >= 0:
            body = bd.body(bodies, k)
            inv_inertia = body.inv_inertia
            r = p - body.pos
        return inv_inertia, r

    @ti.func
    def _prepare(self, i_b, bodies, solver: params_arg(SolverParams)):
        for j in range(self.num_manifolds[i_b]):
            m = self.manifold[i_b, j]
            inv_mass_sum = self._inv_mass(i_b, m.a) + self._inv_mass(i_b, m.b)
            centre = vec3(0.0, 0.0, 0.0)
            for k in range(m.start, m.start + m.count):
                pt = self.point[i_b, k]
                ia, r_a = self._inertia_and_offset(bodies, m.a, pt.p)
                ib, r_b = self._inertia_and_offset(bodies, m.b, pt.p)
                pt.rx_a, pt.ang_a = law.angular_row(ia, r_a, m.n)
                pt.rx_b, pt.ang_b = law.angular_row(ib, r_b, m.n)
                pt.mass_n = 1.0 / law.row_mass_inverse(
                    inv_mass_sum, pt.rx_a, pt.ang_a, pt.rx_b, pt.ang_b
                )
                pt.bias = law.normal_bias(
                    pt.depth,
                    solver.substep,
                    solver.baumgarte,
                    solver.penetration_slop,
                    solver.max_depenetration_speed,
                )
                pt.lam_n = 0.0
                self.point[i_b, k] = pt
                centre += pt.p
            centre /= m.count
            spread = 0.0
            for k in range(m.start, m.start + m.count):
                spread += (self.point[i_b, k].p - centre).norm()
            # torsion arm: 2/3 of the mean distance of the points from their centroid (a uniform disc)
            m.twist_radius = (2.0 / 3.0) * spread / m.count
            ia, r_a = self._inertia_and_offset(bodies, m.a, centre)
            ib, r_b = self._inertia_and_offset(bodies, m.b, centre)
            m.t1, m.t2 = law.tangent_basis(m.n)
            m.rx1_a, m.ang1_a = law.angular_row(ia, r_a, m.t1)
            m.rx1_b, m.ang1_b = law.angular_row(ib, r_b, m.t1)
            m.rx2_a, m.ang2_a = law.angular_row(ia, r_a, m.t2)
            m.rx2_b, m.ang2_b = law.angular_row(ib, r_b, m.t2)
            m.mass_t = law.tangent_mass(
                inv_mass_sum,
                m.rx1_a, m.ang1_a, m.rx1_b, m.ang1_b,
                m.rx2_a, m.ang2_a, m.rx2_b, m.ang2_b,
            )  # fmt: skip
            m.twist_a = ia @ m.n
            m.twist_b = ib @ m.n
            m.mass_twist = 1.0 / ti.max(m.n.dot(m.twist_a + m.twist_b), 1e-12)
            m.lam_t = law.vec2(0.0, 0.0)
            m.lam_twist = 0.0
            self.manifold[i_b, j] = m

    @ti.func
    def solve(self, i_b, bodies, solver: params_arg(SolverParams)):
        """Sequential impulses on the velocities of `bodies` (a bodies.Bodies value; returned
        updated), restitution 0; solver: a params.SolverParams (substep, sweeps, bias)."""
        self._prepare(i_b, bodies, solver)
        zero = vec3(0.0, 0.0, 0.0)
        out = bodies
        for _ in range(solver.iterations):
            for j in range(self.num_manifolds[i_b]):
                m = self.manifold[i_b, j]
                a, b = m.a, m.b
                im_a, im_b = self._inv_mass(i_b, a), self._inv_mass(i_b, b)
                total = 0.0
                for k in range(m.start, m.start + m.count):
                    pt = self.point[i_b, k]
                    v_n = _row_velocity(out, a, b, m.n, pt.rx_a, pt.rx_b)
                    lam_n = ti.max(pt.lam_n + pt.mass_n * (pt.bias - v_n), 0.0)
                    out = _apply_row(
                        out, a, b, lam_n - pt.lam_n, m.n, im_a, im_b, pt.ang_a, pt.ang_b
                    )
                    self.point[i_b, k].lam_n = lam_n
                    total += lam_n
                v_t = law.vec2(
                    _row_velocity(out, a, b, m.t1, m.rx1_a, m.rx1_b),
                    _row_velocity(out, a, b, m.t2, m.rx2_a, m.rx2_b),
                )
                lam_t = law.project_to_cone(m.lam_t - m.mass_t @ v_t, m.mu, total)
                d_t = lam_t - m.lam_t
                out = _apply_row(out, a, b, d_t[0], m.t1, im_a, im_b, m.ang1_a, m.ang1_b)
                out = _apply_row(out, a, b, d_t[1], m.t2, im_a, im_b, m.ang2_a, m.ang2_b)
                spin = _row_velocity(out, a, b, zero, m.n, m.n)
                limit = m.mu * total * m.twist_radius
                lam_twist = ti.min(ti.max(m.lam_twist - m.mass_twist * spin, -limit), limit)
                out = _apply_row(
                    out, a, b, lam_twist - m.lam_twist, zero, 0.0, 0.0, m.twist_a, m.twist_b
                )
                self.manifold[i_b, j].lam_t = lam_t
                self.manifold[i_b, j].lam_twist = lam_twist
        return out

    @ti.func
    def touched(self, i_b):
        """Bit mask (1 << flag) of the flags of every manifold that carried a normal impulse."""
        mask = 0
        for j in range(self.num_manifolds[i_b]):
            m = self.manifold[i_b, j]
            carried = 0.0
            for k in range(m.start, m.start + m.count):
                carried += self.point[i_b, k].lam_n
            if carried > 0.0:
                mask |= 1 << m.flag
        return mask


@ti.func
def _row_velocity(bodies, a, b, linear: vec3, rx_a: vec3, rx_b: vec3):
    """Relative velocity of body a minus body b along a constraint row:
    linear . (v_a - v_b) + rx_a . w_a - rx_b . w_b."""
    v_a, w_a = bd.velocity(bodies, a)
    v_b, w_b = bd.velocity(bodies, b)
    return linear.dot(v_a - v_b) + rx_a.dot(w_a) - rx_b.dot(w_b)


@ti.func
def _apply_row(bodies, a, b, lam, linear: vec3, inv_mass_a, inv_mass_b, ang_a: vec3, ang_b: vec3):
    """`bodies` after an impulse lam along a row: +lam on body a, -lam on body b."""
    out = bd.add_velocity(bodies, a, (lam * inv_mass_a) * linear, lam * ang_a)
    return bd.add_velocity(out, b, -(lam * inv_mass_b) * linear, -lam * ang_b)
