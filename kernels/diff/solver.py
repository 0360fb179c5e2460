"""`ManifoldRows`: one contact manifold's solver rows per substep, its sequential-impulse sweep,
and that sweep's adjoint written by hand.

The rows (what `ContactSet._prepare` computes: each row's direction, lever arms r x d and
I^-1 (r x d), effective masses, the normal bias, the tangent basis and its 2x2 mass, the twist
rows) depend on the poses only, so a substep computes them once (`prepare`, inside a kernel that
Taichi differentiates: the rows' adjoints flow back to the contact geometry, the poses, the mass
and the friction). A sweep (`sweep`) updates the bodies' velocities and the accumulated impulses
with the rows held fixed. Its adjoint (`sweep_adjoint`) is written out: it reruns the sweep
forward from its first state, keeping each row's inputs in registers, then runs back through
the rows, returning the adjoints of the sweep's inputs and adding those of the rows to an
accumulator that lives in registers over all of a substep's sweeps. Taichi's own reverse mode
of the sweep keeps every branch's values on its adstacks and adds every row adjoint to memory
once per sweep, which made it ~4x the forward sweep's cost.

The derivative is that of the forward laws, branch by branch, as Taichi's reverse mode takes
it: max(a, b) passes the adjoint to a where a > b, else to b (min: where a < b), |x| has the
derivative sign(x) (0 at 0). So the normal clamp max(raw, 0) has derivative 1 for raw > 0 and 0
otherwise; the Coulomb disc's projection lambda_t L / |lambda_t| (L = mu lambda_n, where
|lambda_t| > L) has the Jacobian (L / |lambda_t|)(1 - u u^T) in lambda_t and u in L; the twist
clamp passes the adjoint to its limit where it holds. With smoothing (a temperature tau) the
normal clamp is s softplus(raw / s), s = tau m_n g dt, and the disc's projection
lambda_t / smoothmax_tau(r, 1) with r = |lambda_t| / L and smoothmax_tau(a, b) = max(a, b) +
tau log(1 + exp(-|a - b| / tau)), each differentiated in closed form.

Layouts (the process's float, W frame, SI units): body a is pushed along +n, body b along -n;
a static body b has zero inverse mass and inertia. Impulses `lam` [points + 3]: the normal
impulse per point, the tangent impulse (2), the twist impulse (1).
"""

from .. import contact_laws as law
from ..backend import params_arg, ti
from ..geometry import dot3, mat2_vec, mat_vec, vec3
from ..params import SolverParams
from . import topology
from .topology import row

SMOOTHING_GRAVITY = 9.81  # m/s^2, the normal smoothing's impulse unit (with the row mass and dt)


@ti.func
def _add_row(m: ti.template(), k, v):
    """m[k, :] += v for a [*, 3] matrix held by reference."""
    for c in ti.static(range(3)):
        m[k, c] += v[c]


@ti.func
def _set_row(m: ti.template(), k, v):
    for c in ti.static(range(3)):
        m[k, c] = v[c]


@ti.data_oriented
class ManifoldRows:
    """The rows of one manifold of up to `points` points, per substep and env [S, N].

    `rows` is a struct field (needs_grad): the Taichi reverse mode of the kernel that calls
    `prepare` reads `rows.grad`, which the adjoint kernel writes. `count` holds each substep's
    number of points (0: no contact, the sweep leaves the bodies alone).
    """

    def __init__(
        self,
        points: int,
        num_substeps: int,
        num_envs: int,
        solver: SolverParams,
        smoothing: float = 0.0,
    ):
        self.points = points
        self.solver = solver
        self.smoothing = float(smoothing)
        point_rows = ti.types.matrix(points, 3, float)
        point_values = ti.types.vector(points, float)
        tangent_rows = ti.types.matrix(2, 3, float)
        v3 = ti.types.vector(3, float)
        # created here, after ti.init, so that `float` is the process's precision
        self.Rows = ti.types.struct(
            n=v3,  # unit normal, b -> a
            rx_a=point_rows,  # per point: r_a x n
            ang_a=point_rows,  # I_a^-1 (r_a x n), 1 / (kg m)
            rx_b=point_rows,
            ang_b=point_rows,
            mass_n=point_values,  # kg, 1 / (n^T K n)
            bias=point_values,  # m/s, the target separating velocity
            t=tangent_rows,  # tangents t1, t2 (rows)
            rxt_a=tangent_rows,  # at the points' centre: r_a x t_j
            angt_a=tangent_rows,
            rxt_b=tangent_rows,
            angt_b=tangent_rows,
            mass_t=ti.types.matrix(2, 2, float),  # kg, inverse of K's tangent block
            twist_a=v3,  # I_a^-1 n
            twist_b=v3,
            mass_twist=float,  # kg m^2
            twist_radius=float,  # m
            im_a=float,  # 1 / kg
            im_b=float,
            mu=float,  # the pair's friction coefficient
        )
        shape = (num_substeps, num_envs)
        self.rows = self.Rows.field(shape=shape, needs_grad=True)
        self.count = ti.field(ti.i32, shape=shape)

    @ti.func
    def zero(self):
        """A Rows value of zeros (an adjoint accumulator)."""
        return self.Rows(
            n=vec3(0.0),
            rx_a=ti.Matrix.zero(float, self.points, 3),
            ang_a=ti.Matrix.zero(float, self.points, 3),
            rx_b=ti.Matrix.zero(float, self.points, 3),
            ang_b=ti.Matrix.zero(float, self.points, 3),
            mass_n=ti.Vector.zero(float, self.points),
            bias=ti.Vector.zero(float, self.points),
            t=ti.Matrix.zero(float, 2, 3),
            rxt_a=ti.Matrix.zero(float, 2, 3),
            angt_a=ti.Matrix.zero(float, 2, 3),
            rxt_b=ti.Matrix.zero(float, 2, 3),
            angt_b=ti.Matrix.zero(float, 2, 3),
            mass_t=ti.Matrix.zero(float, 2, 2),
            twist_a=vec3(0.0),
            twist_b=vec3(0.0),
            mass_twist=0.0,
            twist_radius=0.0,
            im_a=0.0,
            im_b=0.0,
            mu=0.0,
        )

    # ------------------------------------------------------------------ rows
    @ti.func
    def prepare(self, t, i_b, count, points, depths, n, pos_a, pos_b, im_a, im_b, ii_a, ii_b, mu):
        """Write substep t's rows of env i_b from its manifold: `count` points (rows of
        points [points, 3], W, m) with depths (m), normal n (b -> a), the bodies' centres (m),
        inverse masses (1/kg) and world inverse inertias, and the friction mu. The formulas of
        ContactSet._prepare; differentiable (Taichi's reverse mode)."""
        self.count[t, i_b] = count
        r = self.zero()
        if count > 0:
            num = ti.static(self.points)
            inv_mass_sum = im_a + im_b
            centre = vec3(0.0)
            for k in ti.static(range(num)):
                if k < count:
                    centre += row(points, k)
            centre /= count
            spread = 0.0
            for k in ti.static(range(num)):
                if k < count:
                    spread += topology.safe_norm(row(points, k) - centre)
            t1, t2 = law.tangent_basis(n)
            rx1_a, ang1_a = law.angular_row(ii_a, centre - pos_a, t1)
            rx1_b, ang1_b = law.angular_row(ii_b, centre - pos_b, t1)
            rx2_a, ang2_a = law.angular_row(ii_a, centre - pos_a, t2)
            rx2_b, ang2_b = law.angular_row(ii_b, centre - pos_b, t2)
            twist_a = mat_vec(ii_a, n)
            twist_b = mat_vec(ii_b, n)
            r.n = n
            r.mass_t = law.tangent_mass(
                inv_mass_sum, rx1_a, ang1_a, rx1_b, ang1_b, rx2_a, ang2_a, rx2_b, ang2_b
            )
            r.twist_a = twist_a
            r.twist_b = twist_b
            r.mass_twist = 1.0 / ti.max(dot3(n, twist_a + twist_b), 1e-12)
            r.twist_radius = (2.0 / 3.0) * spread / count
            r.im_a = im_a
            r.im_b = im_b
            r.mu = mu
            _set_row(r.t, 0, t1)
            _set_row(r.t, 1, t2)
            _set_row(r.rxt_a, 0, rx1_a)
            _set_row(r.rxt_a, 1, rx2_a)
            _set_row(r.angt_a, 0, ang1_a)
            _set_row(r.angt_a, 1, ang2_a)
            _set_row(r.rxt_b, 0, rx1_b)
            _set_row(r.rxt_b, 1, rx2_b)
            _set_row(r.angt_b, 0, ang1_b)
            _set_row(r.angt_b, 1, ang2_b)
            for k in ti.static(range(num)):
                if k < count:
                    p = row(points, k)
                    rx_a, ang_a = law.angular_row(ii_a, p - pos_a, n)
                    rx_b, ang_b = law.angular_row(ii_b, p - pos_b, n)
                    _set_row(r.rx_a, k, rx_a)
                    _set_row(r.ang_a, k, ang_a)
                    _set_row(r.rx_b, k, rx_b)
                    _set_row(r.ang_b, k, ang_b)
                    r.mass_n[k] = 1.0 / law.row_mass_inverse(inv_mass_sum, rx_a, ang_a, rx_b, ang_b)
                    r.bias[k] = _bias(depths[k], self.solver)
        self.rows[t, i_b] = r

    # ------------------------------------------------------------------ the sweep
    @ti.func
    def sweep(self, r: ti.template(), count, v_a, w_a, v_b, w_b, lam):
        """One sweep of ContactSet.solve over the manifold with rows r (`count` > 0 points):
        the velocities (m/s, rad/s) and impulses `lam` after it."""
        num = ti.static(self.points)
        total = 0.0
        for k in range(count):  # a dynamic loop: its body is built once, not once per point
            v_a, w_a, v_b, w_b, lam_k, _raw, _v_n, _d = self._normal_row(
                r, k, v_a, w_a, v_b, w_b, lam[k]
            )
            lam[k] = lam_k
            total += lam_k
        lam_t = law.vec2(lam[num], lam[num + 1])
        y = lam_t - mat2_vec(r.mass_t, _tangent_velocity(r, v_a, w_a, v_b, w_b))
        lam_t_new = self._project(y, r.mu * total)
        d_t = lam_t_new - lam_t
        for j in ti.static(range(2)):
            v_a = v_a + (d_t[j] * r.im_a) * row(r.t, j)
            w_a = w_a + d_t[j] * row(r.angt_a, j)
            v_b = v_b - (d_t[j] * r.im_b) * row(r.t, j)
            w_b = w_b - d_t[j] * row(r.angt_b, j)
        spin = dot3(r.n, w_a) - dot3(r.n, w_b)
        limit = r.mu * total * r.twist_radius
        lam_twist = lam[num + 2]
        lam_twist_new = ti.min(ti.max(lam_twist - r.mass_twist * spin, -limit), limit)
        w_a = w_a + (lam_twist_new - lam_twist) * r.twist_a
        w_b = w_b - (lam_twist_new - lam_twist) * r.twist_b
        lam[num] = lam_t_new[0]
        lam[num + 1] = lam_t_new[1]
        lam[num + 2] = lam_twist_new
        return v_a, w_a, v_b, w_b, lam

    @ti.func
    def sweep_adjoint(
        self, r: ti.template(), count, v_a, w_a, v_b, w_b, lam,
        g_va, g_wa, g_vb, g_wb, g_lam, acc: ti.template(),
    ):  # fmt: skip
        """The adjoint of `sweep` from the state before it (v_a .. lam) and the adjoints of its
        outputs (g_*): returns the adjoints of its inputs (g_va, g_wa, g_vb, g_wb, g_lam) and
        adds the rows' to acc (a Rows value)."""
        num = ti.static(self.points)
        # forward, keeping each normal row's inputs
        before_va = ti.Matrix.zero(float, num, 3)
        before_wa = ti.Matrix.zero(float, num, 3)
        before_vb = ti.Matrix.zero(float, num, 3)
        before_wb = ti.Matrix.zero(float, num, 3)
        raws = ti.Vector.zero(float, num)
        v_ns = ti.Vector.zero(float, num)
        steps = ti.Vector.zero(float, num)
        total = 0.0
        for k in range(count):
            _set_row(before_va, k, v_a)
            _set_row(before_wa, k, w_a)
            _set_row(before_vb, k, v_b)
            _set_row(before_wb, k, w_b)
            v_a, w_a, v_b, w_b, lam_k, raw, v_n, d = self._normal_row(
                r, k, v_a, w_a, v_b, w_b, lam[k]
            )
            raws[k] = raw
            v_ns[k] = v_n
            steps[k] = d
            total += lam_k
        tv_a, tw_a, tv_b, tw_b = v_a, w_a, v_b, w_b  # before the tangent rows
        lam_t = law.vec2(lam[num], lam[num + 1])
        v_t = _tangent_velocity(r, v_a, w_a, v_b, w_b)
        y = lam_t - mat2_vec(r.mass_t, v_t)
        limit_t = r.mu * total
        d_t = self._project(y, limit_t) - lam_t
        for j in ti.static(range(2)):
            w_a = w_a + d_t[j] * row(r.angt_a, j)
            w_b = w_b - d_t[j] * row(r.angt_b, j)
        spin = dot3(r.n, w_a) - dot3(r.n, w_b)
        limit = r.mu * total * r.twist_radius
        arg = lam[num + 2] - r.mass_twist * spin
        lower = ti.max(arg, -limit)
        d_twist = ti.min(lower, limit) - lam[num + 2]

        g_in = g_lam
        # the twist row
        g_d = dot3(r.twist_a, g_wa) - dot3(r.twist_b, g_wb)
        acc.twist_a += d_twist * g_wa
        acc.twist_b -= d_twist * g_wb
        g_new = g_d + g_lam[num + 2]
        g_limit, g_lower, g_arg = 0.0, 0.0, 0.0
        if lower < limit:
            g_lower = g_new
        else:
            g_limit += g_new
        if arg > -limit:
            g_arg = g_lower
        else:
            g_limit -= g_lower
        g_in[num + 2] = g_arg - g_d
        acc.mass_twist -= g_arg * spin
        g_spin = -g_arg * r.mass_twist
        g_total = g_limit * r.mu * r.twist_radius
        acc.mu += g_limit * total * r.twist_radius
        acc.twist_radius += g_limit * r.mu * total
        acc.n += g_spin * (w_a - w_b)
        g_wa = g_wa + g_spin * r.n
        g_wb = g_wb - g_spin * r.n
        # the tangent rows
        g_dt = law.vec2(0.0, 0.0)
        moved = vec3(0.0)  # sum_j d_t[j] t_j
        for j in ti.static(range(2)):
            t_j = row(r.t, j)
            g_dt[j] = (
                r.im_a * dot3(t_j, g_va)
                + dot3(row(r.angt_a, j), g_wa)
                - r.im_b * dot3(t_j, g_vb)
                - dot3(row(r.angt_b, j), g_wb)
            )
            _add_row(acc.t, j, d_t[j] * (r.im_a * g_va - r.im_b * g_vb))
            _add_row(acc.angt_a, j, d_t[j] * g_wa)
            _add_row(acc.angt_b, j, -d_t[j] * g_wb)
            moved += d_t[j] * t_j
        acc.im_a += dot3(moved, g_va)
        acc.im_b -= dot3(moved, g_vb)
        g_y, g_limit_t = self._project_adjoint(
            y, limit_t, g_dt + law.vec2(g_in[num], g_in[num + 1])
        )
        acc.mu += g_limit_t * total
        g_total += g_limit_t * r.mu
        g_lamt = g_y - g_dt
        g_in[num] = g_lamt[0]
        g_in[num + 1] = g_lamt[1]
        for a in ti.static(range(2)):
            for b in ti.static(range(2)):
                acc.mass_t[a, b] -= g_y[a] * v_t[b]
        for j in ti.static(range(2)):
            g_vt = -(r.mass_t[0, j] * g_y[0] + r.mass_t[1, j] * g_y[1])
            t_j = row(r.t, j)
            _add_row(acc.t, j, g_vt * (tv_a - tv_b))
            _add_row(acc.rxt_a, j, g_vt * tw_a)
            _add_row(acc.rxt_b, j, -g_vt * tw_b)
            g_va = g_va + g_vt * t_j
            g_vb = g_vb - g_vt * t_j
            g_wa = g_wa + g_vt * row(r.rxt_a, j)
            g_wb = g_wb - g_vt * row(r.rxt_b, j)
        # the normal rows, last first
        for back in range(count):
            k = count - 1 - back
            d = steps[k]
            g_d = (
                r.im_a * dot3(r.n, g_va)
                + dot3(row(r.ang_a, k), g_wa)
                - r.im_b * dot3(r.n, g_vb)
                - dot3(row(r.ang_b, k), g_wb)
            )
            acc.n += d * (r.im_a * g_va - r.im_b * g_vb)
            _add_row(acc.ang_a, k, d * g_wa)
            _add_row(acc.ang_b, k, -d * g_wb)
            acc.im_a += d * dot3(r.n, g_va)
            acc.im_b -= d * dot3(r.n, g_vb)
            g_raw, g_mass = self._normal_clamp_adjoint(
                raws[k], r.mass_n[k], g_d + g_in[k] + g_total
            )
            g_in[k] = g_raw - g_d
            acc.mass_n[k] += g_raw * (r.bias[k] - v_ns[k]) + g_mass
            acc.bias[k] += g_raw * r.mass_n[k]
            g_vn = -g_raw * r.mass_n[k]
            g_va = g_va + g_vn * r.n
            g_vb = g_vb - g_vn * r.n
            g_wa = g_wa + g_vn * row(r.rx_a, k)
            g_wb = g_wb - g_vn * row(r.rx_b, k)
            acc.n += g_vn * (row(before_va, k) - row(before_vb, k))
            _add_row(acc.rx_a, k, g_vn * row(before_wa, k))
            _add_row(acc.rx_b, k, -g_vn * row(before_wb, k))
        return g_va, g_wa, g_vb, g_wb, g_in

    # ------------------------------------------------------------------ the laws
    @ti.func
    def _normal_row(self, r: ti.template(), k, v_a, w_a, v_b, w_b, lam_k):
        """Normal row k of a sweep from the velocities and its accumulated impulse lam_k before
        it: (v_a, w_a, v_b, w_b, the new impulse, the unclamped impulse, the relative normal
        velocity, the impulse step)."""
        v_n = dot3(r.n, v_a - v_b) + dot3(row(r.rx_a, k), w_a) - dot3(row(r.rx_b, k), w_b)
        raw = lam_k + r.mass_n[k] * (r.bias[k] - v_n)
        new = self._normal_clamp(raw, r.mass_n[k])
        d = new - lam_k
        v_a = v_a + (d * r.im_a) * r.n
        w_a = w_a + d * row(r.ang_a, k)
        v_b = v_b - (d * r.im_b) * r.n
        w_b = w_b - d * row(r.ang_b, k)
        return v_a, w_a, v_b, w_b, new, raw, v_n, d

    @ti.func
    def _normal_clamp(self, raw, mass_n):
        """max(raw, 0), or s softplus(raw / s) with smoothing (s = tau m_n g dt)."""
        out = ti.max(raw, 0.0)
        if ti.static(self.smoothing > 0.0):
            scale = self.smoothing * mass_n * SMOOTHING_GRAVITY * self.solver.substep
            out += scale * ti.log(1.0 + ti.exp(-ti.abs(raw) / scale))
        return out

    @ti.func
    def _normal_clamp_adjoint(self, raw, mass_n, g_out):
        """(adjoint of raw, adjoint of mass_n) of `_normal_clamp` for the output's g_out."""
        g_raw = g_out if raw > 0.0 else 0.0
        g_mass = 0.0
        if ti.static(self.smoothing > 0.0):
            unit = self.smoothing * SMOOTHING_GRAVITY * self.solver.substep
            scale = unit * mass_n
            e = ti.exp(-ti.abs(raw) / scale)
            share = e / (1.0 + e)
            g_raw -= g_out * ti.math.sign(raw) * share
            g_mass = g_out * unit * (ti.log(1.0 + e) + share * ti.abs(raw) / scale)
        return g_raw, g_mass

    @ti.func
    def _project(self, y, limit):
        """The friction impulse on the disc of radius `limit` (topology.project_to_cone,
        or its rounded form with smoothing)."""
        out = y
        if ti.static(self.smoothing > 0.0):
            tau = ti.static(self.smoothing)
            ratio = topology.safe_norm(y) / ti.max(limit, 1e-12)
            soft = ti.max(ratio, 1.0) + tau * ti.log(1.0 + ti.exp(-ti.abs(ratio - 1.0) / tau))
            out = y / soft
        else:
            norm = topology.safe_norm(y)
            if norm > limit:
                out = y * (limit / ti.max(norm, 1e-12))
        return out

    @ti.func
    def _project_adjoint(self, y, limit, g_out):
        """(adjoint of y, adjoint of limit) of `_project` for the output's g_out."""
        g_y = g_out
        g_limit = 0.0
        squared = _dot2(y, y)
        norm = ti.sqrt(ti.max(squared, topology.SAFE_NORM_SQ))
        g_norm = 0.0
        if ti.static(self.smoothing > 0.0):
            tau = ti.static(self.smoothing)
            clamped = ti.max(limit, 1e-12)
            ratio = norm / clamped
            e = ti.exp(-ti.abs(ratio - 1.0) / tau)
            soft = ti.max(ratio, 1.0) + tau * ti.log(1.0 + e)
            g_y = g_out / soft
            g_soft = -_dot2(g_out, y) / (soft * soft)
            step = 1.0 if ratio > 1.0 else 0.0
            g_ratio = g_soft * (step - ti.math.sign(ratio - 1.0) * e / (1.0 + e))
            g_norm = g_ratio / clamped
            if limit > 1e-12:
                g_limit = -g_ratio * norm / (clamped * clamped)
        elif norm > limit:
            clamped = ti.max(norm, 1e-12)
            g_y = g_out * (limit / clamped)
            g_scale = _dot2(g_out, y)
            g_limit = g_scale / clamped
            if norm > 1e-12:
                g_norm = -g_scale * limit / (clamped * clamped)
        if squared > topology.SAFE_NORM_SQ:
            g_y += (g_norm / norm) * y
        return g_y, g_limit


@ti.func
def _dot2(a, b):
    """a . b for 2-vectors."""
    return a[0] * b[0] + a[1] * b[1]


@ti.func
def _tangent_velocity(r: ti.template(), v_a, w_a, v_b, w_b):
    """The relative velocity along the rows' two tangents (m/s)."""
    rel = v_a - v_b
    return law.vec2(
        dot3(row(r.t, 0), rel) + dot3(row(r.rxt_a, 0), w_a) - dot3(row(r.rxt_b, 0), w_b),
        dot3(row(r.t, 1), rel) + dot3(row(r.rxt_a, 1), w_a) - dot3(row(r.rxt_b, 1), w_b),
    )


@ti.func
def _bias(depth, solver: params_arg(SolverParams)):
    return law.normal_bias(
        depth,
        solver.substep,
        solver.baumgarte,
        solver.penetration_slop,
        solver.max_depenetration_speed,
    )
