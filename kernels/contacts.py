"""`ContactSet`: per-env contact manifolds and the sequential-impulse solver that resolves them.

A manifold is the set of points one pair of shapes touches at, with one normal (from body b to
body a) and one friction coefficient. Normal impulses are solved per point; friction is solved per
manifold at the points' centroid (a 2-D impulse inside the Coulomb disc of radius mu * sum of the
normal impulses) plus a torsional impulse about the normal (limit mu * sum * r_twist). Solving
friction per patch rather than per point makes the tangential impulse exactly mu * N while sliding
and exactly the needed amount while sticking, independent of the point order, so a pushed box
neither creeps nor spins from Gauss-Seidel bias.
"""

import taichi as ti

from . import contact_solver as law
from .geometry import mat3, vec3

STATIC = -1


@ti.data_oriented
class ContactSet:
    """Contact storage for N envs: up to max_points points in up to max_manifolds manifolds each.

    inv_masses: (1/m) of the two dynamic bodies (kg^-1); body index -1 is static.
    """

    def __init__(self, num_envs: int, max_points: int, max_manifolds: int, inv_masses: tuple):
        self.max_points = max_points
        self.max_manifolds = max_manifolds
        self.inv_masses = tuple(float(v) for v in inv_masses)
        self.num_points = ti.field(ti.i32, shape=num_envs)
        self.num_manifolds = ti.field(ti.i32, shape=num_envs)
        self.point = ti.Struct.field(
            {
                "p": vec3,
                "depth": float,
                "r_a": vec3,
                "r_b": vec3,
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
                "r_a": vec3,
                "r_b": vec3,
                "t1": vec3,
                "t2": vec3,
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
    def _inv_mass(self, body):
        inv = 0.0
        if body == 0:
            inv = self.inv_masses[0]
        elif body == 1:
            inv = self.inv_masses[1]
        return inv

    @ti.func
    def _inv_inertia(self, i_b, body, inv_inertia_w: ti.template()):
        out = mat3(0.0)
        if body >= 0:
            out = inv_inertia_w[i_b, body]
        return out

    @ti.func
    def _offset(self, i_b, body, p: vec3, pos: ti.template()):
        r = vec3(0.0, 0.0, 0.0)
        if body >= 0:
            r = p - pos[i_b, body]
        return r

    @ti.func
    def _relative_velocity(
        self, i_b, a, b, r_a: vec3, r_b: vec3, vel: ti.template(), omega: ti.template()
    ):
        v = vel[i_b, a] + omega[i_b, a].cross(r_a)
        if b >= 0:
            v -= vel[i_b, b] + omega[i_b, b].cross(r_b)
        return v

    @ti.func
    def _apply(
        self,
        i_b,
        a,
        b,
        r_a: vec3,
        r_b: vec3,
        impulse: vec3,
        vel: ti.template(),
        omega: ti.template(),
        inv_inertia_w: ti.template(),
    ):
        vel[i_b, a] += self._inv_mass(a) * impulse
        omega[i_b, a] += inv_inertia_w[i_b, a] @ r_a.cross(impulse)
        if b >= 0:
            vel[i_b, b] -= self._inv_mass(b) * impulse
            omega[i_b, b] -= inv_inertia_w[i_b, b] @ r_b.cross(impulse)

    @ti.func
    def _apply_twist(
        self, i_b, a, b, angular: vec3, omega: ti.template(), inv_inertia_w: ti.template()
    ):
        omega[i_b, a] += inv_inertia_w[i_b, a] @ angular
        if b >= 0:
            omega[i_b, b] -= inv_inertia_w[i_b, b] @ angular

    @ti.func
    def _prepare(
        self, i_b, pos: ti.template(), inv_inertia_w: ti.template(), dt, baumgarte, slop, max_speed
    ):
        for j in range(self.num_manifolds[i_b]):
            m = self.manifold[i_b, j]
            ima = self._inv_mass(m.a)
            imb = self._inv_mass(m.b)
            ia = self._inv_inertia(i_b, m.a, inv_inertia_w)
            ib = self._inv_inertia(i_b, m.b, inv_inertia_w)
            centre = vec3(0.0, 0.0, 0.0)
            for k in range(m.start, m.start + m.count):
                pt = self.point[i_b, k]
                pt.r_a = self._offset(i_b, m.a, pt.p, pos)
                pt.r_b = self._offset(i_b, m.b, pt.p, pos)
                k_mat = law.contact_mass_matrix(ima, ia, pt.r_a, imb, ib, pt.r_b)
                pt.mass_n = 1.0 / m.n.dot(k_mat @ m.n)
                pt.bias = law.normal_bias(pt.depth, dt, baumgarte, slop, max_speed)
                pt.lam_n = 0.0
                self.point[i_b, k] = pt
                centre += pt.p
            centre /= m.count
            spread = 0.0
            for k in range(m.start, m.start + m.count):
                spread += (self.point[i_b, k].p - centre).norm()
            # torsion arm: 2/3 of the mean distance of the points from their centroid (a uniform disc)
            m.twist_radius = (2.0 / 3.0) * spread / m.count
            m.r_a = self._offset(i_b, m.a, centre, pos)
            m.r_b = self._offset(i_b, m.b, centre, pos)
            k_mat = law.contact_mass_matrix(ima, ia, m.r_a, imb, ib, m.r_b)
            m.t1, m.t2 = law.tangent_basis(m.n)
            m.mass_t = law.tangent_mass(k_mat, m.t1, m.t2)
            m.mass_twist = 1.0 / ti.max(m.n.dot((ia + ib) @ m.n), 1e-12)
            m.lam_t = law.vec2(0.0, 0.0)
            m.lam_twist = 0.0
            self.manifold[i_b, j] = m

    @ti.func
    def solve(
        self,
        i_b,
        pos: ti.template(),
        vel: ti.template(),
        omega: ti.template(),
        inv_inertia_w: ti.template(),
        dt,
        iterations: ti.template(),
        baumgarte,
        slop,
        max_speed,
    ):
        """Sequential impulses on the bodies' velocities (fields [N, 2] in W), restitution 0."""
        self._prepare(i_b, pos, inv_inertia_w, dt, baumgarte, slop, max_speed)
        for _ in range(iterations):
            for j in range(self.num_manifolds[i_b]):
                m = self.manifold[i_b, j]
                total = 0.0
                for k in range(m.start, m.start + m.count):
                    pt = self.point[i_b, k]
                    v_rel = self._relative_velocity(i_b, m.a, m.b, pt.r_a, pt.r_b, vel, omega)
                    lam_n = ti.max(pt.lam_n + pt.mass_n * (pt.bias - v_rel.dot(m.n)), 0.0)
                    self._apply(
                        i_b,
                        m.a,
                        m.b,
                        pt.r_a,
                        pt.r_b,
                        (lam_n - pt.lam_n) * m.n,
                        vel,
                        omega,
                        inv_inertia_w,
                    )
                    self.point[i_b, k].lam_n = lam_n
                    total += lam_n
                v_rel = self._relative_velocity(i_b, m.a, m.b, m.r_a, m.r_b, vel, omega)
                v_t = law.vec2(v_rel.dot(m.t1), v_rel.dot(m.t2))
                lam_t = law.project_to_cone(m.lam_t - m.mass_t @ v_t, m.mu, total)
                d_t = lam_t - m.lam_t
                self._apply(
                    i_b,
                    m.a,
                    m.b,
                    m.r_a,
                    m.r_b,
                    d_t[0] * m.t1 + d_t[1] * m.t2,
                    vel,
                    omega,
                    inv_inertia_w,
                )
                spin = omega[i_b, m.a].dot(m.n)
                if m.b >= 0:
                    spin -= omega[i_b, m.b].dot(m.n)
                limit = m.mu * total * m.twist_radius
                lam_twist = ti.min(ti.max(m.lam_twist - m.mass_twist * spin, -limit), limit)
                self._apply_twist(
                    i_b, m.a, m.b, (lam_twist - m.lam_twist) * m.n, omega, inv_inertia_w
                )
                m.lam_t = lam_t
                m.lam_twist = lam_twist
                self.manifold[i_b, j].lam_t = lam_t
                self.manifold[i_b, j].lam_twist = lam_twist

    @ti.func
    def mark_touch(self, i_b, touch: ti.template()):
        """touch[i_b, flag] = 1 for every manifold that carried a normal impulse."""
        for j in range(self.num_manifolds[i_b]):
            m = self.manifold[i_b, j]
            carried = 0.0
            for k in range(m.start, m.start + m.count):
                carried += self.point[i_b, k].lam_n
            if carried > 0.0:
                touch[i_b, m.flag] = 1
