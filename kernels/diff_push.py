"""`PushRollout`: the vehicle, its arm and the object on the table as a differentiable rollout.

One segment of K substeps at a time, state stored per substep (`x[t + 1] = f(x[t], u[t])`), so
Taichi's reverse-mode kernels of each substep's laws give exact adjoints of the discrete
dynamics; longer rollouts chain segments from checkpoints (aerialpush/diff/segments.py). The
laws are those of `World.advance`: `dynamics.vehicle_forces` and `object_forces` (what
`apply_rotors_and_forces` computes, with the object's mass a per-env parameter here), the
contact manifolds of `scene.collide_env` and the sequential-impulse sweeps of
`ContactSet.solve`, then semi-implicit Euler. A segment runs forward as one launch (`run`, not differentiated), whose
parts write every intermediate the reverse pass reads; the reverse pass runs four kernels per
substep, the adjoints of `forces`, `contacts` (the contact geometry, once per substep), `sweep`
(once per solver iteration) and `integrate`, each small enough to compile quickly in reverse mode.

Contacts. Two manifolds are simulated, in the forward solver's order: the object on the table top
and the arm (capsule 0) on the object. Their topology is split from their geometry:
`_classify` (not differentiated) runs the forward narrow phase on the state of substep t and
records its discrete choices (which points, of which kind, from which features); `contacts`
recomputes every point and depth from the state with those choices held fixed, with the forward
formulas (`diff_topology.py`, `collide.capsule_box_topology`), so the poses receive gradients
through the contact geometry. Every other pair of shapes (the cage, the feet, the arm on the
table, the floor and walls) and the object-table kinds outside `diff_topology` are counted per env
in `unsupported` when the forward narrow phase gives them a point.

Packed layouts (per env, float of the process's precision, W frame, SI units):
    state [STATE_SIZE]: vehicle (pos 3, quat 4, vel 3, omega 3), rotor thrusts 4 (N), object
        (pos 3, quat 4, vel 3, omega 3);
    inputs [INPUT_SIZE] per substep: vehicle command 4 (per `mode`, as `World.advance`), external
        force on the object 3 (N, at its centre);
    params [PARAM_SIZE]: object-table friction mu, object mass (kg; the inertia scales with it).
"""

import math

from . import collide, diff_topology, dynamics, scene
from . import contact_laws as law
from .backend import params_arg, ti
from .constants import NUM_PLANES
from .geometry import (
    dot3,
    inv_inertia_world,
    mat2_vec,
    mat3,
    mat_t_vec,
    mat_vec,
    norm3,
    quat_integrate,
    quat_to_mat,
    vec3,
    vec4,
)
from .params import SolverParams, WorldParams

STATE_SIZE = 30
INPUT_SIZE = 7
PARAM_SIZE = 2
VEHICLE_STATE = 0  # columns 0..12
THRUST = 13  # columns 13..16
OBJECT_STATE = 17  # columns 17..29
ARM_POINTS = 2
SAFE_NORM_SQ = diff_topology.SAFE_NORM_SQ
LAM_TABLE = diff_topology.MAX_POINTS + 3  # impulses: normal per point, tangent 2, twist 1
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
        self.smoothing = float(smoothing)  # the contact laws' temperature (`_manifold_sweep`)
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
        sweeps = dict(shape=(k, params.solver.iterations + 1, n), needs_grad=True)
        self.s_v_vel = ti.Vector.field(3, float, **sweeps)
        self.s_v_omega = ti.Vector.field(3, float, **sweeps)
        self.s_o_vel = ti.Vector.field(3, float, **sweeps)
        self.s_o_omega = ti.Vector.field(3, float, **sweeps)
        self.lam_table = ti.Vector.field(LAM_TABLE, float, **sweeps)
        self.lam_arm = ti.Vector.field(LAM_ARM, float, **sweeps)
        # each substep's contact geometry and world inverse inertias (`contacts`), read by every
        # sweep: computed once per substep, not once per sweep, forward and in reverse
        rows = dict(shape=(k, n), needs_grad=True)
        self.t_points = ti.Matrix.field(diff_topology.MAX_POINTS, 3, float, **rows)  # W, m
        self.t_depths = ti.Vector.field(diff_topology.MAX_POINTS, float, **rows)  # m
        self.t_normal = ti.Vector.field(3, float, **rows)  # table -> object
        self.a_points = ti.Matrix.field(ARM_POINTS, 3, float, **rows)
        self.a_depths = ti.Vector.field(ARM_POINTS, float, **rows)
        self.a_normal = ti.Vector.field(3, float, **rows)  # object -> vehicle
        self.ii_o = ti.Matrix.field(3, 3, float, **rows)  # object, 1 / (kg m^2), W
        self.ii_v = ti.Matrix.field(3, 3, float, **rows)  # vehicle
        self.t_count = ti.field(ti.i32, shape=(k, n))
        self.a_count = ti.field(ti.i32, shape=(k, n))
        # topology of each substep (classify)
        self.table_contact = diff_topology.ObjectTableTopology(k, n)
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
        """The packed state's parts: (field, first column), in column order."""
        parts = (self.v_pos, self.v_quat, self.v_vel, self.v_omega, self.thrust)
        parts += (self.o_pos, self.o_quat, self.o_vel, self.o_omega)
        columns, first = [], 0
        for f in parts:
            columns.append((f, first))
            first += f.n
        assert first == STATE_SIZE
        return tuple(columns)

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
                for it in range(self.p.solver.iterations + 1):
                    self.s_v_vel.grad[t, it, i_b] = vec3(0.0)
                    self.s_v_omega.grad[t, it, i_b] = vec3(0.0)
                    self.s_o_vel.grad[t, it, i_b] = vec3(0.0)
                    self.s_o_omega.grad[t, it, i_b] = vec3(0.0)
                    self.lam_table.grad[t, it, i_b] = ti.Vector.zero(float, LAM_TABLE)
                    self.lam_arm.grad[t, it, i_b] = ti.Vector.zero(float, LAM_ARM)
                self.t_points.grad[t, i_b] = ti.Matrix.zero(float, diff_topology.MAX_POINTS, 3)
                self.t_depths.grad[t, i_b] = ti.Vector.zero(float, diff_topology.MAX_POINTS)
                self.t_normal.grad[t, i_b] = vec3(0.0)
                self.a_points.grad[t, i_b] = ti.Matrix.zero(float, ARM_POINTS, 3)
                self.a_depths.grad[t, i_b] = ti.Vector.zero(float, ARM_POINTS)
                self.a_normal.grad[t, i_b] = vec3(0.0)
                self.ii_o.grad[t, i_b] = mat3(0.0)
                self.ii_v.grad[t, i_b] = mat3(0.0)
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
        (or of an object-table kind outside diff_topology) counts the substep in `unsupported`.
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
        kernels of `integrate`, each `sweep`, `contacts` and `forces`."""
        self.integrate.grad(t)
        for sweep in reversed(range(self.p.solver.iterations)):
            self.sweep.grad(t, sweep)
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
                self.p, self.motor_alpha, self.v_quat[t, i_b], self.v_vel[t, i_b],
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
            o_vel, o_omega = dynamics.object_forces(
                self.p, self.o_quat[t, i_b], self.o_vel[t, i_b], self.o_omega[t, i_b],
                self.force[t, i_b], self.mass[i_b],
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
        pos_o, pos_v = self.o_pos[t, i_b], self.v_pos[t, i_b]
        rot_o = quat_to_mat(self.o_quat[t, i_b])
        inertia_o = ti.Vector(self.p.object_inertia) * (mass / self.p.object_mass)
        self.ii_o[t, i_b] = inv_inertia_world(rot_o, 1.0 / inertia_o)
        count_t, points_t, depths_t, n_t = self.table_contact.geometry(
            t, i_b, pos_o, rot_o, self.table_top
        )
        self.t_count[t, i_b] = count_t
        self.t_points[t, i_b] = points_t
        self.t_depths[t, i_b] = depths_t
        self.t_normal[t, i_b] = n_t
        if ti.static(self.simulate_vehicle):
            rot_v = quat_to_mat(self.v_quat[t, i_b])
            self.ii_v[t, i_b] = inv_inertia_world(rot_v, 1.0 / ti.Vector(self.p.vehicle_inertia))
            count_a, points_a, depths_a, n_a = self._arm_geometry(
                t, i_b, pos_v, rot_v, pos_o, rot_o
            )
            self.a_count[t, i_b] = count_a
            self.a_points[t, i_b] = points_a
            self.a_depths[t, i_b] = depths_a
            self.a_normal[t, i_b] = n_a

    @ti.kernel
    def sweep(self, t: ti.i32, it: ti.i32):
        """Sweep `it` of ContactSet.solve over the object-table and arm-object manifolds."""
        ti.loop_config(serialize=self.serial)
        for i_b in range(self.num_envs):
            self._sweep(t, it, i_b)

    @ti.func
    def _sweep(self, t, it, i_b):
        """Env i_b's part of `sweep`."""
        mass = self.mass[i_b]
        pos_o, pos_v = self.o_pos[t, i_b], self.v_pos[t, i_b]
        inv_inertia_o = self.ii_o[t, i_b]
        v_v, w_v = self.s_v_vel[t, it, i_b], self.s_v_omega[t, it, i_b]
        v_o, w_o = self.s_o_vel[t, it, i_b], self.s_o_omega[t, it, i_b]
        lam_t = self.lam_table[t, it, i_b]
        lam_a = self.lam_arm[t, it, i_b]
        zero = vec3(0.0)
        inv_mass_o = 1.0 / mass
        count_t = self.t_count[t, i_b]
        points_t, depths_t, n_t = (
            self.t_points[t, i_b],
            self.t_depths[t, i_b],
            self.t_normal[t, i_b],
        )
        if count_t > 0:
            v_o, w_o, _v, _w, lam_t = _manifold_sweep(
                v_o, w_o, zero, zero, inv_mass_o, 0.0, inv_inertia_o, mat3(0.0),
                pos_o, zero, count_t, points_t, depths_t, n_t, self.mu[i_b], lam_t,
                self.p.solver, ti.static(self.smoothing),
            )  # fmt: skip
        if ti.static(self.simulate_vehicle):
            count_a = self.a_count[t, i_b]
            points_a, depths_a = self.a_points[t, i_b], self.a_depths[t, i_b]
            n_a, inv_inertia_v = self.a_normal[t, i_b], self.ii_v[t, i_b]
            if count_a > 0:
                v_v, w_v, v_o, w_o, lam_a = _manifold_sweep(
                    v_v, w_v, v_o, w_o, 1.0 / self.p.vehicle_mass, inv_mass_o,
                    inv_inertia_v, inv_inertia_o, pos_v, pos_o, count_a, points_a, depths_a, n_a,
                    self.p.mu_vehicle_object, lam_a, self.p.solver, ti.static(self.smoothing),
                )  # fmt: skip
        self.s_v_vel[t, it + 1, i_b] = v_v
        self.s_v_omega[t, it + 1, i_b] = w_v
        self.s_o_vel[t, it + 1, i_b] = v_o
        self.s_o_omega[t, it + 1, i_b] = w_o
        self.lam_table[t, it + 1, i_b] = lam_t
        self.lam_arm[t, it + 1, i_b] = lam_a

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


@ti.func
def _manifold_sweep(
    v_a, w_a, v_b, w_b, im_a, im_b, ii_a, ii_b, pos_a, pos_b,
    count, points, depths, n, mu, lam, solver: params_arg(SolverParams), smoothing: ti.template(),
):  # fmt: skip
    """One sweep of ContactSet.solve over one manifold (normal n from body b to body a) with the
    bodies' velocities and the accumulated impulses `lam` (per point normal, then tangent 2,
    twist 1) as values: returns them updated. Body b is static when its inverse mass and inertia
    are zero. The rows' masses and arms are those of ContactSet._prepare, from the same formulas.

    smoothing (a Python float, 0: the forward simulator's laws) is a temperature tau: the normal
    clamp max(x, 0) becomes s softplus(x / s) with s = tau m_n g dt (the row's mass m_n against
    1 g for one substep), and the Coulomb disc's projection lambda_t / max(r, 1) (r = |lambda_t| /
    (mu lambda_n)) becomes lambda_t / smoothmax_tau(r, 1); the twist clamp stays hard."""
    num = ti.static(points.n)
    inv_mass_sum = im_a + im_b
    centre = vec3(0.0)
    for k in ti.static(range(num)):
        if k < count:
            centre += diff_topology.row(points, k)
    centre /= count
    spread = 0.0
    for k in ti.static(range(num)):
        if k < count:
            spread += diff_topology.safe_norm(diff_topology.row(points, k) - centre)
    twist_radius = (2.0 / 3.0) * spread / count
    t1, t2 = law.tangent_basis(n)
    rx1_a, ang1_a = law.angular_row(ii_a, centre - pos_a, t1)
    rx1_b, ang1_b = law.angular_row(ii_b, centre - pos_b, t1)
    rx2_a, ang2_a = law.angular_row(ii_a, centre - pos_a, t2)
    rx2_b, ang2_b = law.angular_row(ii_b, centre - pos_b, t2)
    mass_t = law.tangent_mass(
        inv_mass_sum, rx1_a, ang1_a, rx1_b, ang1_b, rx2_a, ang2_a, rx2_b, ang2_b
    )
    twist_a = mat_vec(ii_a, n)
    twist_b = mat_vec(ii_b, n)
    mass_twist = 1.0 / ti.max(dot3(n, twist_a + twist_b), 1e-12)
    out = lam
    total = 0.0
    for k in ti.static(range(num)):
        if k < count:
            p = diff_topology.row(points, k)
            rx_a, ang_a = law.angular_row(ii_a, p - pos_a, n)
            rx_b, ang_b = law.angular_row(ii_b, p - pos_b, n)
            mass_n = 1.0 / law.row_mass_inverse(inv_mass_sum, rx_a, ang_a, rx_b, ang_b)
            bias = law.normal_bias(
                depths[k],
                solver.substep,
                solver.baumgarte,
                solver.penetration_slop,
                solver.max_depenetration_speed,
            )
            v_n = dot3(n, v_a - v_b) + dot3(rx_a, w_a) - dot3(rx_b, w_b)
            raw = out[k] + mass_n * (bias - v_n)
            lam_k = ti.max(raw, 0.0)
            if ti.static(smoothing > 0.0):
                scale = smoothing * mass_n * SMOOTHING_GRAVITY * solver.substep
                lam_k += scale * ti.log(1.0 + ti.exp(-ti.abs(raw) / scale))
            d = lam_k - out[k]
            v_a = v_a + (d * im_a) * n
            w_a = w_a + d * ang_a
            v_b = v_b - (d * im_b) * n
            w_b = w_b - d * ang_b
            out[k] = lam_k
            total += lam_k
    v_t = law.vec2(
        dot3(t1, v_a - v_b) + dot3(rx1_a, w_a) - dot3(rx1_b, w_b),
        dot3(t2, v_a - v_b) + dot3(rx2_a, w_a) - dot3(rx2_b, w_b),
    )
    lam_t = law.vec2(out[num], out[num + 1])
    lam_t_new = diff_topology.project_to_cone(lam_t - mat2_vec(mass_t, v_t), mu, total)
    if ti.static(smoothing > 0.0):
        lam_t_new = _soft_project_to_cone(lam_t - mat2_vec(mass_t, v_t), mu * total, smoothing)
    d_t = lam_t_new - lam_t
    v_a = v_a + (d_t[0] * im_a) * t1
    w_a = w_a + d_t[0] * ang1_a
    v_b = v_b - (d_t[0] * im_b) * t1
    w_b = w_b - d_t[0] * ang1_b
    v_a = v_a + (d_t[1] * im_a) * t2
    w_a = w_a + d_t[1] * ang2_a
    v_b = v_b - (d_t[1] * im_b) * t2
    w_b = w_b - d_t[1] * ang2_b
    spin = dot3(n, w_a) - dot3(n, w_b)
    limit = mu * total * twist_radius
    lam_twist = out[num + 2]
    lam_twist_new = ti.min(ti.max(lam_twist - mass_twist * spin, -limit), limit)
    w_a = w_a + (lam_twist_new - lam_twist) * twist_a
    w_b = w_b - (lam_twist_new - lam_twist) * twist_b
    out[num] = lam_t_new[0]
    out[num + 1] = lam_t_new[1]
    out[num + 2] = lam_twist_new
    return v_a, w_a, v_b, w_b, out


SMOOTHING_GRAVITY = 9.81  # m/s^2, the normal smoothing's impulse unit (with the row mass and dt)


@ti.func
def _soft_project_to_cone(lambda_t, limit, tau: ti.template()):
    """lambda_t / smoothmax(r, 1), r = |lambda_t| / limit, smoothmax(a, b) = max(a, b) +
    tau log(1 + exp(-|a - b| / tau)): the disc projection with its corner at r = 1 rounded."""
    r = diff_topology.safe_norm(lambda_t) / ti.max(limit, 1e-12)
    soft = ti.max(r, 1.0) + tau * ti.log(1.0 + ti.exp(-ti.abs(r - 1.0) / tau))
    return lambda_t / soft
