"""`PushRollout`: the vehicle, its arm and the object on the table as a differentiable rollout.

One segment of K substeps at a time, state stored per substep (`x[t + 1] = f(x[t], u[t])`), so
the reverse pass gives exact adjoints of the discrete dynamics; longer rollouts chain segments
from checkpoints (aerialpush/diff/segments.py). The laws are those of `World.advance`:
`dynamics.vehicle_forces` and `object_forces` (what `apply_rotors_and_forces` computes, with the
object's mass a per-env parameter here), the contact manifolds of `scene.collide_env` and the
sequential-impulse sweeps of `ContactSet.solve`, then semi-implicit Euler. A segment runs
forward as one launch (`run`, not differentiated), whose parts write every intermediate the
reverse pass reads. The reverse pass runs four kernels per substep: Taichi's reverse mode of
`integrate`, the sweeps' adjoint written by hand (`solve_grad`, solver.py), Taichi's
reverse mode of `contacts` (the contact geometry and the solver's rows, once per substep) and of
`forces`, each small enough to compile quickly.

Contacts. Two manifolds are simulated, in the forward solver's order: the object on the table top
and the arm (capsule 0) on the object. Their topology is split from their geometry:
`_classify` (not differentiated) runs the forward narrow phase on the state of substep t and
records its discrete choices (which points, of which kind, from which features); `contacts`
recomputes every point and depth from the state with those choices held fixed, with the forward
formulas (`topology.py`, `collide.capsule_box_topology`), so the poses receive gradients
through the contact geometry. Every other pair of shapes (the cage, the feet, the arm on the
table, the floor and walls) and the object-table kinds outside `topology` are counted per env
in `unsupported` when the forward narrow phase gives them a point.

Packed layouts (per env, float of the process's precision, W frame, SI units):
    state [STATE_SIZE] (`STATE_COLUMNS`): vehicle (pos 3, quat 4, vel 3, omega 3, as
        `STATE_FIELDS`), rotor thrusts 4 (N), object (as the vehicle);
    inputs [INPUT_SIZE] per substep: vehicle command 4 (per `mode`, as `World.advance`), external
        force on the object 3 (N, at its centre);
    params [PARAM_SIZE]: object-table friction mu, object mass (kg; the inertia scales with it).
"""

import math

from .. import collide, dynamics, scene
from ..backend import ti
from ..constants import NUM_PLANES, STATE_FIELDS, STATE_WIDTH
from ..geometry import (
    dot3,
    inv_inertia_world,
    mat3,
    mat_t_vec,
    mat_vec,
    norm3,
    quat_integrate,
    quat_to_mat,
    vec3,
    vec4,
)
from ..params import WorldParams
from . import solver, topology

# the packed state's parts in column order: the vehicle's body state (STATE_FIELDS), its rotor
# thrusts, the object's body state; name -> (first, end) column
SEGMENT_PARTS = (("vehicle", STATE_WIDTH), ("rotor_thrust", 4), ("object", STATE_WIDTH))


def _columns(parts: tuple[tuple[str, int], ...]) -> dict[str, tuple[int, int]]:
    columns, first = {}, 0
    for name, width in parts:
        columns[name] = (first, first + width)
        first += width
    return columns


STATE_COLUMNS = _columns(SEGMENT_PARTS)
STATE_SIZE = STATE_COLUMNS["object"][1]
VEHICLE_STATE, THRUST, OBJECT_STATE = (STATE_COLUMNS[name][0] for name, _ in SEGMENT_PARTS)
INPUT_SIZE = 7
PARAM_SIZE = 2
ARM_POINTS = 2
SAFE_NORM_SQ = topology.SAFE_NORM_SQ
LAM_TABLE = topology.MAX_POINTS + 3  # impulses: normal per point, tangent 2, twist 1
LAM_ARM = ARM_POINTS + 3


@ti.data_oriented
class PushRollout:
    """Time-indexed fields and kernels for `num_envs` envs over segments of `segment` substeps.

    simulate_vehicle / simulate_object: False leaves that body where it is (its state is carried
    through unchanged and it takes part in no contact): a cube alone on the table, or a vehicle in
    free flight. serial: every substep kernel runs its loop over envs on the calling thread, in
    order (on the CPU, for a few envs, the thread pool's dispatch costs more than their work).
    """

    def __init__(
        self,
        num_envs: int,
        segment: int,
        params: WorldParams,
        simulate_vehicle: bool = True,
        simulate_object: bool = True,
        smoothing: float = 0.0,
        serial: bool = False,
    ):
        self.num_envs = num_envs
        self.smoothing = float(smoothing)  # the contact laws' temperature (solver.py)
        self.segment = segment
        self.p = params
        self.simulate_vehicle = simulate_vehicle
        self.simulate_object = simulate_object
        self.vehicle_targets = 1 + int(simulate_object)  # the table, and the object if simulated
        self.serial = serial
        n, k = num_envs, segment
        big = dict(shape=(k + 1, n), needs_grad=True)
        self.v_pos = ti.Vector.field(3, float, **big)
        self.v_quat = ti.Vector.field(4, float, **big)
        self.v_vel = ti.Vector.field(3, float, **big)
        self.v_omega = ti.Vector.field(3, float, **big)
        self.thrust = ti.Vector.field(4, float, **big)
        self.o_pos = ti.Vector.field(3, float, **big)
        self.o_quat = ti.Vector.field(4, float, **big)
        self.o_vel = ti.Vector.field(3, float, **big)
        self.o_omega = ti.Vector.field(3, float, **big)
        self.command = ti.Vector.field(4, float, shape=(k, n), needs_grad=True)
        self.force = ti.Vector.field(3, float, shape=(k, n), needs_grad=True)
        self.mu = ti.field(float, shape=n, needs_grad=True)
        self.mass = ti.field(float, shape=n, needs_grad=True)
        # velocities and accumulated impulses before each solver sweep: [K, sweeps + 1, N]
        # (the adjoints of the first and last are those of `forces` and `integrate`)
        sweeps = dict(shape=(k, params.solver.iterations + 1, n))
        self.s_v_vel = ti.Vector.field(3, float, needs_grad=True, **sweeps)
        self.s_v_omega = ti.Vector.field(3, float, needs_grad=True, **sweeps)
        self.s_o_vel = ti.Vector.field(3, float, needs_grad=True, **sweeps)
        self.s_o_omega = ti.Vector.field(3, float, needs_grad=True, **sweeps)
        self.lam_table = ti.Vector.field(LAM_TABLE, float, **sweeps)
        self.lam_arm = ti.Vector.field(LAM_ARM, float, **sweeps)
        # each substep's solver rows (`contacts`), read by every sweep: the object on the table
        # (a: the object, b: the table, static), the arm on the object (a: the vehicle, b: the
        # object)
        self.table_rows = solver.ManifoldRows(topology.MAX_POINTS, k, n, params.solver, smoothing)
        self.arm_rows = solver.ManifoldRows(ARM_POINTS, k, n, params.solver, smoothing)
        # topology of each substep (classify)
        self.table_contact = topology.ObjectTableTopology(k, n)
        self.arm_kind = ti.field(ti.i32, shape=(k, n))
        self.arm_axis = ti.field(ti.i32, shape=(k, n))
        self.arm_sign = ti.field(float, shape=(k, n))
        self.arm_sources = ti.Vector.field(ARM_POINTS, ti.i32, shape=(k, n))
        self.arm_clamp = ti.Vector.field(3, float, shape=(k, n))  # -1, 0, +1 per box axis
        self.arm_t = ti.field(float, shape=(k, n))  # the search's segment parameter t
        self.arm_offset = ti.field(float, shape=(k, n))  # closest: t minus its closed form
        self.arm_interior = ti.field(ti.i32, shape=(k, n))  # closest: t inside (0, 1)
        self.unsupported = ti.field(ti.i32, shape=n)
        self.motor_alpha = params.motor_alpha()
        self.table_centre = (0.0, 0.0, params.table_half[2])
        self.table_top = 2.0 * params.table_half[2]
        # the room's planes and the vehicle's capsules as fields (named as World's, for
        # scene.capsule): classify loops over them
        self.room = ti.Vector.field(4, float, shape=NUM_PLANES)  # (normal, offset)
        self.capsules = params.vehicle_capsules()  # the arm (0), then the feet
        self.num_capsules = len(self.capsules)
        self.capsule_a = ti.Vector.field(3, float, shape=self.num_capsules)  # m, in B
        self.capsule_b = ti.Vector.field(3, float, shape=self.num_capsules)
        self.capsule_r = ti.field(float, shape=self.num_capsules)
        for k, plane in enumerate(params.room_planes()):
            self.room[k] = plane
        for k, (a, b, r) in enumerate(self.capsules):
            self.capsule_a[k], self.capsule_b[k], self.capsule_r[k] = a, b, r
        self.vehicle_radius = params.vehicle_radius()  # m, the vehicle's bounding sphere
        self.vehicle_half_bound = self.vehicle_radius / math.sqrt(3.0)  # half-extent, same norm

    # ------------------------------------------------------------------ in and out
    def _layout(self):
        """The packed state's fields: (field, first column), in column order (STATE_COLUMNS,
        each body's fields at their STATE_FIELDS columns)."""
        columns = []
        for prefix, body in (("v_", "vehicle"), ("o_", "object")):
            start = STATE_COLUMNS[body][0]
            for name, (first, end) in STATE_FIELDS.items():
                field = getattr(self, prefix + name)
                assert field.n == end - first
                columns.append((field, start + first))
        assert self.thrust.n == STATE_COLUMNS["rotor_thrust"][1] - THRUST
        columns.append((self.thrust, THRUST))
        return tuple(sorted(columns, key=lambda part: part[1]))

    @ti.kernel
    def load(
        self,
        state: ti.types.ndarray(),
        inputs: ti.types.ndarray(),
        params: ti.types.ndarray(),
        steps: ti.i32,
    ):
        """state [N, STATE_SIZE] at the segment's start (unit quaternions), inputs
        [steps, N, INPUT_SIZE] for its `steps` <= segment substeps, params [N, PARAM_SIZE]."""
        for i_b in range(self.num_envs):
            for j in ti.static(range(len(self._layout()))):
                f, first = ti.static(self._layout()[j])
                for c in ti.static(range(f.n)):
                    f[0, i_b][c] = state[i_b, first + c]
            self.mu[i_b] = params[i_b, 0]
            self.mass[i_b] = params[i_b, 1]
            self.unsupported[i_b] = 0
            for t in range(steps):
                self.command[t, i_b] = vec4(
                    inputs[t, i_b, 0], inputs[t, i_b, 1], inputs[t, i_b, 2], inputs[t, i_b, 3]
                )
                self.force[t, i_b] = vec3(inputs[t, i_b, 4], inputs[t, i_b, 5], inputs[t, i_b, 6])

    @ti.kernel
    def trajectory(self, out: ti.types.ndarray(), steps: ti.i32, grad: ti.i32):
        """out [steps + 1, N, STATE_SIZE]: the segment's states (grad 0) or their adjoints."""
        for t, i_b in ti.ndrange(steps + 1, self.num_envs):
            for j in ti.static(range(len(self._layout()))):
                f, first = ti.static(self._layout()[j])
                for c in ti.static(range(f.n)):
                    if grad == 0:
                        out[t, i_b, first + c] = f[t, i_b][c]
                    else:
                        out[t, i_b, first + c] = f.grad[t, i_b][c]

    @ti.kernel
    def seed(self, g: ti.types.ndarray(), steps: ti.i32):
        """Adjoints of the segment's states from g [steps + 1, N, STATE_SIZE]; the inputs' and
        parameters' set to zero."""
        for t, i_b in ti.ndrange(steps + 1, self.num_envs):
            for j in ti.static(range(len(self._layout()))):
                f, first = ti.static(self._layout()[j])
                for c in ti.static(range(f.n)):
                    f.grad[t, i_b][c] = g[t, i_b, first + c]
            if t < steps:
                self.command.grad[t, i_b] = vec4(0.0)
                self.force.grad[t, i_b] = vec3(0.0)
                last = ti.static(self.p.solver.iterations)  # integrate's adjoints add up here
                self.s_v_vel.grad[t, last, i_b] = vec3(0.0)
                self.s_v_omega.grad[t, last, i_b] = vec3(0.0)
                self.s_o_vel.grad[t, last, i_b] = vec3(0.0)
                self.s_o_omega.grad[t, last, i_b] = vec3(0.0)
            if t == 0:
                self.mu.grad[i_b] = 0.0
                self.mass.grad[i_b] = 0.0

    @ti.kernel
    def input_grads(self, inputs: ti.types.ndarray(), params: ti.types.ndarray(), steps: ti.i32):
        """Adjoints of the segment's inputs [steps, N, INPUT_SIZE] and of params [N, PARAM_SIZE]
        after its reverse sweep."""
        for t, i_b in ti.ndrange(steps, self.num_envs):
            for c in ti.static(range(4)):
                inputs[t, i_b, c] = self.command.grad[t, i_b][c]
            for c in ti.static(range(3)):
                inputs[t, i_b, 4 + c] = self.force.grad[t, i_b][c]
            if t == 0:
                params[i_b, 0] = self.mu.grad[i_b]
                params[i_b, 1] = self.mass.grad[i_b]

    # ------------------------------------------------------------------ contact topology
    @ti.func
    def _classify(self, t, i_b):
        """Env i_b's contact topology of substep t from the forward narrow phase (not
        differentiated).

        Every pair the forward simulator tests (`scene.collide_env`), behind the same broad
        phase: the object-table and arm-object topology is recorded, any point of another pair
        (or of an object-table kind outside topology) counts the substep in `unsupported`.
        The loops over room planes and capsules are dynamic, as in collide_env: each narrow
        phase is compiled once."""
        margin = self.p.solver.contact_margin
        half_o = ti.Vector(self.p.object_half)
        half_c = ti.Vector(self.p.cage_half)
        c_t = ti.Vector(self.table_centre)
        rot_t = ti.Matrix.identity(float, 3)
        half_t = ti.Vector(self.p.table_half)
        pos_o = self.o_pos[t, i_b]
        rot_o = quat_to_mat(self.o_quat[t, i_b])
        pos_v = self.v_pos[t, i_b]
        rot_v = quat_to_mat(self.v_quat[t, i_b])
        other = 0  # points of pairs this rollout does not differentiate
        self.arm_kind[t, i_b] = collide.CAPSULE_NONE
        self.table_contact.clear(t, i_b)
        if ti.static(self.simulate_object):
            if scene.box_gap(pos_o, half_o, c_t, rot_t, half_t) < margin:
                ok = self.table_contact.record(
                    t, i_b, pos_o, rot_o, half_o, c_t, half_t, self.table_top, margin
                )
                if not ok:
                    other += 1
        if ti.static(self.simulate_vehicle):
            # the cage and the capsules on the table (target 0) and on the object (1)
            for target in range(self.vehicle_targets):
                c_b, rot_b, half_b = c_t, rot_t, half_t
                if target == 1:
                    c_b, rot_b, half_b = pos_o, rot_o, half_o
                if scene.box_gap(pos_v, half_c, c_b, rot_b, half_b) < margin:
                    other += collide.box_box(pos_v, rot_v, half_c, c_b, rot_b, half_b, margin)[0]
                bound = vec3(self.vehicle_half_bound)
                if scene.box_gap(pos_v, bound, c_b, rot_b, half_b) < margin:
                    for cap in range(self.num_capsules):
                        cap_a, cap_b, radius = scene.capsule(self, pos_v, rot_v, cap)
                        reach = (0.5 * norm3(cap_b - cap_a) + radius) / ti.sqrt(3.0)
                        centre = 0.5 * (cap_a + cap_b)
                        if scene.box_gap(centre, vec3(reach), c_b, rot_b, half_b) < margin:
                            if target == 1 and cap == 0:
                                other += self._record_arm(
                                    t, i_b, cap_a, cap_b, radius, pos_o, rot_o
                                )
                            else:
                                other += collide.capsule_box(
                                    cap_a, cap_b, radius, c_b, rot_b, half_b, margin
                                )[0]
        # the object and the vehicle (cage corners, capsules) on the floor, walls, ceiling
        for k in range(NUM_PLANES):
            plane = self.room[k]
            normal = plane.xyz
            if ti.static(self.simulate_object):
                if dot3(normal, pos_o) - plane[3] < norm3(half_o) + margin:
                    other += collide.box_halfspace(pos_o, rot_o, half_o, normal, plane[3], margin)[
                        0
                    ]
            if ti.static(self.simulate_vehicle):
                if dot3(normal, pos_v) - plane[3] < self.vehicle_radius + margin:
                    other += collide.box_halfspace(pos_v, rot_v, half_c, normal, plane[3], margin)[
                        0
                    ]
                    for cap in range(self.num_capsules):
                        cap_a, cap_b, radius = scene.capsule(self, pos_v, rot_v, cap)
                        other += collide.capsule_halfspace(
                            cap_a, cap_b, radius, normal, plane[3], margin
                        )[0]
        if other > 0:
            self.unsupported[i_b] += 1

    @ti.func
    def _record_arm(self, t, i_b, cap_a, cap_b, radius, pos_o, rot_o):
        """Record the arm-object topology of substep t; returns 1 if it is not differentiable
        here (a face contact from an interior search point, or a capsule inside the box)."""
        half = ti.Vector(self.p.object_half)
        a_l = mat_t_vec(rot_o, cap_a - pos_o)
        b_l = mat_t_vec(rot_o, cap_b - pos_o)
        ab = b_l - a_l
        margin = self.p.solver.contact_margin
        kind, axis, sgn, t_best, _dist, sources = collide.capsule_box_topology(
            a_l, b_l, radius, half, margin
        )
        bad = 0
        self.arm_kind[t, i_b] = kind
        self.arm_axis[t, i_b] = axis
        self.arm_sign[t, i_b] = sgn
        self.arm_t[t, i_b] = t_best
        self.arm_interior[t, i_b] = 0
        if kind == collide.CAPSULE_FACE:
            kept = ti.Vector([collide.T_ABSENT, collide.T_ABSENT])
            for e in ti.static(range(ARM_POINTS)):
                if sources[e] != collide.T_ABSENT:
                    _pe, depth = collide.capsule_face_point(
                        sources[e], t_best, a_l, ab, radius, axis, sgn, half
                    )
                    if depth > -margin:
                        kept[e] = sources[e]
                        interior = t_best > 0.0 and t_best < 1.0 and norm3(ab) >= 1e-7
                        if sources[e] == collide.T_BEST and interior:
                            bad = 1
            self.arm_sources[t, i_b] = kept
        elif kind == collide.CAPSULE_CLOSEST:
            p = a_l + t_best * ab
            clamp = vec3(0.0)
            for c in ti.static(range(3)):
                if p[c] > half[c]:
                    clamp[c] = 1.0
                elif p[c] < -half[c]:
                    clamp[c] = -1.0
            self.arm_clamp[t, i_b] = clamp
            if t_best > 0.0 and t_best < 1.0:
                self.arm_interior[t, i_b] = 1
                self.arm_offset[t, i_b] = t_best - _closest_t(a_l, ab, clamp, half, 0.0)
                if _clamped_length_sq(ab, clamp) < SAFE_NORM_SQ:
                    bad = 1
        return bad

    # ------------------------------------------------------------------ substeps
    @ti.kernel
    def run(self, steps: ti.i32, mode: ti.i32):
        """Substeps 0 .. steps - 1 of the segment forward, in one launch: per env and substep
        `classify`, `forces`, `contacts`, the solver's sweeps and `integrate`, which write every
        field the reverse pass reads (`substep_grad`: their adjoints but classify's, one launch
        each per substep). Not differentiated itself."""
        ti.loop_config(serialize=self.serial)
        for i_b in range(self.num_envs):
            for t in range(steps):
                self._classify(t, i_b)
                self._forces(t, mode, i_b)
                self._contacts(t, i_b)
                for it in range(self.p.solver.iterations):
                    self._sweep(t, it, i_b)
                self._integrate(t, i_b)

    def substep_grad(self, t: int, mode: int) -> None:
        """The adjoint of substep t (after `run` wrote the segment's fields): the reverse-mode
        kernel of `integrate`, the solver's adjoint (`solve_grad`), the reverse-mode kernels of
        `contacts` and `forces`."""
        self.integrate.grad(t)
        self.solve_grad(t)
        self.contacts.grad(t)
        self.forces.grad(t, mode)

    @ti.kernel
    def forces(self, t: ti.i32, mode: ti.i32):
        """Controller, motors, gravity, external force: the velocities before contact
        (dynamics.vehicle_forces and object_forces, the laws of dynamics.apply_rotors_and_forces,
        on plain vectors). No local here is reassigned: in float32, Taichi 1.7.4's reverse mode
        of this kernel gave zero adjoints for the velocities when they were (the Bodies struct,
        or a local loaded from a field and overwritten in a static branch); float64 was right."""
        ti.loop_config(serialize=self.serial)
        for i_b in range(self.num_envs):
            self._forces(t, mode, i_b)

    @ti.func
    def _forces(self, t, mode, i_b):
        """Env i_b's part of `forces`."""
        if ti.static(self.simulate_vehicle):
            v_vel, v_omega, thrust = dynamics.vehicle_forces(
                self.p, self.motor_alpha, 1.0, 1.0, 1.0, self.v_quat[t, i_b], self.v_vel[t, i_b],
                self.v_omega[t, i_b], self.thrust[t, i_b], self.command[t, i_b], mode,
            )  # fmt: skip
            self.thrust[t + 1, i_b] = thrust
            self.s_v_vel[t, 0, i_b] = v_vel
            self.s_v_omega[t, 0, i_b] = v_omega
        else:
            self.thrust[t + 1, i_b] = self.thrust[t, i_b]
            self.s_v_vel[t, 0, i_b] = self.v_vel[t, i_b]
            self.s_v_omega[t, 0, i_b] = self.v_omega[t, i_b]
        if ti.static(self.simulate_object):
            mass = self.mass[i_b]
            o_vel, o_omega = dynamics.object_forces(
                self.p, self.o_quat[t, i_b], self.o_vel[t, i_b], self.o_omega[t, i_b],
                self.force[t, i_b], mass,
                ti.Vector(self.p.object_inertia) * (mass / self.p.object_mass),
            )  # fmt: skip
            self.s_o_vel[t, 0, i_b] = o_vel
            self.s_o_omega[t, 0, i_b] = o_omega
        else:
            self.s_o_vel[t, 0, i_b] = self.o_vel[t, i_b]
            self.s_o_omega[t, 0, i_b] = self.o_omega[t, i_b]
        self.lam_table[t, 0, i_b] = ti.Vector.zero(float, LAM_TABLE)
        self.lam_arm[t, 0, i_b] = ti.Vector.zero(float, LAM_ARM)

    @ti.kernel
    def contacts(self, t: ti.i32):
        """The contact geometry of substep t at its poses (points, depths, normals of the
        object-table and arm-object manifolds, with the topology `_classify` recorded) and the
        bodies' world inverse inertias: what every sweep of the substep reads."""
        ti.loop_config(serialize=self.serial)
        for i_b in range(self.num_envs):
            self._contacts(t, i_b)

    @ti.func
    def _contacts(self, t, i_b):
        """Env i_b's part of `contacts`."""
        mass = self.mass[i_b]
        inv_mass_o = 1.0 / mass
        pos_o, pos_v = self.o_pos[t, i_b], self.v_pos[t, i_b]
        rot_o = quat_to_mat(self.o_quat[t, i_b])
        inertia_o = ti.Vector(self.p.object_inertia) * (mass / self.p.object_mass)
        ii_o = inv_inertia_world(rot_o, 1.0 / inertia_o)  # 1 / (kg m^2), W
        count_t, points_t, depths_t, n_t = self.table_contact.geometry(
            t, i_b, pos_o, rot_o, self.table_top
        )
        self.table_rows.prepare(
            t, i_b, count_t, points_t, depths_t, n_t, pos_o, vec3(0.0), inv_mass_o, 0.0,
            ii_o, mat3(0.0), self.mu[i_b],
        )  # fmt: skip
        if ti.static(self.simulate_vehicle):
            rot_v = quat_to_mat(self.v_quat[t, i_b])
            ii_v = inv_inertia_world(rot_v, 1.0 / ti.Vector(self.p.vehicle_inertia))
            count_a, points_a, depths_a, n_a = self._arm_geometry(
                t, i_b, pos_v, rot_v, pos_o, rot_o
            )
            self.arm_rows.prepare(
                t, i_b, count_a, points_a, depths_a, n_a, pos_v, pos_o,
                1.0 / self.p.vehicle_mass, inv_mass_o, ii_v, ii_o, self.p.mu_vehicle_object,
            )  # fmt: skip

    @ti.func
    def _sweep(self, t, it, i_b):
        """Sweep `it` of ContactSet.solve over the object-table and arm-object manifolds, on
        the substep's rows (env i_b)."""
        v_v, w_v = self.s_v_vel[t, it, i_b], self.s_v_omega[t, it, i_b]
        v_o, w_o = self.s_o_vel[t, it, i_b], self.s_o_omega[t, it, i_b]
        lam_t = self.lam_table[t, it, i_b]
        lam_a = self.lam_arm[t, it, i_b]
        count_t = self.table_rows.count[t, i_b]
        if count_t > 0:
            rows_t = self.table_rows.rows[t, i_b]
            v_o, w_o, _v, _w, lam_t = self.table_rows.sweep(
                rows_t, count_t, v_o, w_o, vec3(0.0), vec3(0.0), lam_t
            )
        if ti.static(self.simulate_vehicle):
            count_a = self.arm_rows.count[t, i_b]
            if count_a > 0:
                rows_a = self.arm_rows.rows[t, i_b]
                v_v, w_v, v_o, w_o, lam_a = self.arm_rows.sweep(
                    rows_a, count_a, v_v, w_v, v_o, w_o, lam_a
                )
        self.s_v_vel[t, it + 1, i_b] = v_v
        self.s_v_omega[t, it + 1, i_b] = w_v
        self.s_o_vel[t, it + 1, i_b] = v_o
        self.s_o_omega[t, it + 1, i_b] = w_o
        self.lam_table[t, it + 1, i_b] = lam_t
        self.lam_arm[t, it + 1, i_b] = lam_a

    @ti.kernel
    def solve_grad(self, t: ti.i32):
        """The adjoint of substep t's solver sweeps (solver.ManifoldRows.sweep_adjoint,
        written by hand), last sweep first: from the adjoints of the solved velocities (what
        `integrate`'s reverse mode left) to those of the velocities before contact and of the
        rows, which `contacts`' reverse mode then reads."""
        ti.loop_config(serialize=self.serial)
        for i_b in range(self.num_envs):
            self._solve_grad(t, i_b)

    @ti.func
    def _solve_grad(self, t, i_b):
        """Env i_b's part of `solve_grad`."""
        last = ti.static(self.p.solver.iterations)
        g_vv, g_wv = self.s_v_vel.grad[t, last, i_b], self.s_v_omega.grad[t, last, i_b]
        g_vo, g_wo = self.s_o_vel.grad[t, last, i_b], self.s_o_omega.grad[t, last, i_b]
        g_lt = ti.Vector.zero(float, LAM_TABLE)  # the last impulses are read by nothing
        g_la = ti.Vector.zero(float, LAM_ARM)
        acc_t = self.table_rows.zero()
        acc_a = self.arm_rows.zero()
        count_t = self.table_rows.count[t, i_b]
        count_a = self.arm_rows.count[t, i_b]
        rows_t = self.table_rows.rows[t, i_b]
        rows_a = self.arm_rows.rows[t, i_b]
        zero = vec3(0.0)
        for back in range(last):
            it = last - 1 - back
            v_o, w_o = self.s_o_vel[t, it, i_b], self.s_o_omega[t, it, i_b]
            lam_t = self.lam_table[t, it, i_b]
            v_o1, w_o1 = v_o, w_o  # the object's velocities between the two manifolds
            if ti.static(self.simulate_vehicle):
                if count_a > 0:
                    if count_t > 0:
                        v_o1, w_o1, _v, _w, _lam = self.table_rows.sweep(
                            rows_t, count_t, v_o, w_o, zero, zero, lam_t
                        )
                    g_vv, g_wv, g_vo, g_wo, g_la = self.arm_rows.sweep_adjoint(
                        rows_a, count_a, self.s_v_vel[t, it, i_b], self.s_v_omega[t, it, i_b],
                        v_o1, w_o1, self.lam_arm[t, it, i_b], g_vv, g_wv, g_vo, g_wo, g_la, acc_a,
                    )  # fmt: skip
            if count_t > 0:
                g_vo, g_wo, _gv, _gw, g_lt = self.table_rows.sweep_adjoint(
                    rows_t, count_t, v_o, w_o, zero, zero, lam_t, g_vo, g_wo, zero, zero, g_lt,
                    acc_t,
                )  # fmt: skip
        self.s_v_vel.grad[t, 0, i_b] = g_vv
        self.s_v_omega.grad[t, 0, i_b] = g_wv
        self.s_o_vel.grad[t, 0, i_b] = g_vo
        self.s_o_omega.grad[t, 0, i_b] = g_wo
        self.table_rows.rows.grad[t, i_b] = acc_t
        self.arm_rows.rows.grad[t, i_b] = acc_a

    @ti.kernel
    def integrate(self, t: ti.i32):
        """Semi-implicit Euler from the solved velocities: the state at t + 1 (as
        dynamics.integrate_positions, on plain vectors: through the Bodies struct, Taichi 1.7.4's
        reverse mode of this kernel gave NaN position adjoints in float32)."""
        ti.loop_config(serialize=self.serial)
        for i_b in range(self.num_envs):
            self._integrate(t, i_b)

    @ti.func
    def _integrate(self, t, i_b):
        """Env i_b's part of `integrate`."""
        last = ti.static(self.p.solver.iterations)
        dt = ti.static(self.p.solver.substep)
        if ti.static(self.simulate_vehicle):
            vel = self.s_v_vel[t, last, i_b]
            omega = self.s_v_omega[t, last, i_b]
            self.v_pos[t + 1, i_b] = self.v_pos[t, i_b] + dt * vel
            self.v_quat[t + 1, i_b] = quat_integrate(self.v_quat[t, i_b], omega, dt)
            self.v_vel[t + 1, i_b] = vel
            self.v_omega[t + 1, i_b] = omega
        else:
            self.v_pos[t + 1, i_b] = self.v_pos[t, i_b]
            self.v_quat[t + 1, i_b] = self.v_quat[t, i_b]
            self.v_vel[t + 1, i_b] = self.v_vel[t, i_b]
            self.v_omega[t + 1, i_b] = self.v_omega[t, i_b]
        if ti.static(self.simulate_object):
            vel = self.s_o_vel[t, last, i_b]
            omega = self.s_o_omega[t, last, i_b]
            self.o_pos[t + 1, i_b] = self.o_pos[t, i_b] + dt * vel
            self.o_quat[t + 1, i_b] = quat_integrate(self.o_quat[t, i_b], omega, dt)
            self.o_vel[t + 1, i_b] = vel
            self.o_omega[t + 1, i_b] = omega
        else:
            self.o_pos[t + 1, i_b] = self.o_pos[t, i_b]
            self.o_quat[t + 1, i_b] = self.o_quat[t, i_b]
            self.o_vel[t + 1, i_b] = self.o_vel[t, i_b]
            self.o_omega[t + 1, i_b] = self.o_omega[t, i_b]

    @ti.func
    def _arm_geometry(self, t, i_b, pos_v, rot_v, pos_o, rot_o):
        """The arm-object manifold of substep t at the bodies' poses: (count, points [2, 3] W,
        depths [2] m, normal object -> vehicle)."""
        half = ti.Vector(self.p.object_half)
        a_b, b_b, radius = self.capsules[0]
        cap_a = pos_v + mat_vec(rot_v, ti.Vector(a_b))
        cap_b = pos_v + mat_vec(rot_v, ti.Vector(b_b))
        a_l = mat_t_vec(rot_o, cap_a - pos_o)
        b_l = mat_t_vec(rot_o, cap_b - pos_o)
        ab = b_l - a_l
        kind = self.arm_kind[t, i_b]
        count = 0
        points = ti.Matrix.zero(float, ARM_POINTS, 3)
        depths = ti.Vector.zero(float, ARM_POINTS)
        normal_l = vec3(0.0, 0.0, 1.0)
        if kind == collide.CAPSULE_FACE:
            axis = self.arm_axis[t, i_b]
            sgn = self.arm_sign[t, i_b]
            sources = self.arm_sources[t, i_b]
            t_best = self.arm_t[t, i_b]
            for c in ti.static(range(3)):
                normal_l[c] = sgn if c == axis else 0.0
            for e in ti.static(range(ARM_POINTS)):
                if sources[e] != collide.T_ABSENT:
                    pe, depth = collide.capsule_face_point(
                        sources[e], t_best, a_l, ab, radius, axis, sgn, half
                    )
                    pw = pos_o + mat_vec(rot_o, pe)
                    for c in ti.static(range(3)):
                        points[count, c] = pw[c]
                    depths[count] = depth
                    count += 1
        elif kind == collide.CAPSULE_CLOSEST:
            clamp = self.arm_clamp[t, i_b]
            t_s = self.arm_t[t, i_b]
            if self.arm_interior[t, i_b] != 0:
                t_s = _closest_t(a_l, ab, clamp, half, self.arm_offset[t, i_b])
            p = a_l + t_s * ab
            q = p
            for c in ti.static(range(3)):
                if clamp[c] != 0.0:
                    q[c] = clamp[c] * half[c]
            d = p - q
            dist = ti.sqrt(ti.max(dot3(d, d), SAFE_NORM_SQ))
            normal_l = d / dist
            pw = pos_o + mat_vec(rot_o, q)
            for c in ti.static(range(3)):
                points[0, c] = pw[c]
            depths[0] = radius - dist
            count = 1
        return count, points, depths, mat_vec(rot_o, normal_l)


@ti.func
def _clamped_length_sq(ab: vec3, clamp: vec3):
    out = 0.0
    for c in ti.static(range(3)):
        if clamp[c] != 0.0:
            out += ab[c] * ab[c]
    return out


@ti.func
def _closest_t(a_l: vec3, ab: vec3, clamp: vec3, half: vec3, offset):
    """The segment parameter closest to the box's edge or corner of `clamp` (the axes where the
    closest box point sits on a face plane, -1/+1; 0 free), in closed form, plus `offset` (which
    makes it the forward search's value while the gradient is the closed form's)."""
    num = 0.0
    for c in ti.static(range(3)):
        if clamp[c] != 0.0:
            num += (a_l[c] - clamp[c] * half[c]) * ab[c]
    den = ti.max(_clamped_length_sq(ab, clamp), SAFE_NORM_SQ)
    return -num / den + offset
