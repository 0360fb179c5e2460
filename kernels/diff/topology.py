"""The object-table contact of the differentiable rollouts: its topology recorded from the forward
`collide.box_box`, its geometry recomputed from the pose with that topology held fixed.

`ObjectTableTopology.record` (not differentiated) runs the forward box_box on a pose and keeps
which points it produced, in its order: the kind of face contact (0: a face of the object is the
reference and the table top is clipped to it; 1: the table top is the reference and the object's
incident face is unclipped), the reference face's normal in the object frame and, per point, the
object corner it belongs to (signs times half extents). `geometry` recomputes every point and
depth from a pose with that topology (the same formulas as box_box for these cases), so positions
and orientation receive gradients through the contact geometry. Other kinds (edge-edge, a clipped
incident face at the table's edge, more than 4 points) are reported as unsupported.

Also here: the NaN-free norm and Coulomb projection that the differentiated sweeps use.
"""

from .. import collide
from ..backend import ti
from ..geometry import mat_t_vec, mat_vec, norm3, vec3

MAX_POINTS = 4  # a box face on a face: at most 4 points in the supported kinds
KIND_OBJECT_FACE = 0
KIND_TABLE_FACE = 1
MATCH_TOLERANCE = 1e-5  # m, recomputed vs box_box points and depths
SAFE_NORM_SQ = 1e-30  # below this a norm's gradient is taken as zero (no 0/0)

mat43 = ti.types.matrix(MAX_POINTS, 3, float)


@ti.func
def safe_norm(v):
    """|v|, with a zero (not NaN) gradient at v = 0; equal to v.norm() for |v|^2 >= 1e-30."""
    return ti.sqrt(ti.max(v.dot(v), SAFE_NORM_SQ))


@ti.func
def project_to_cone(lambda_t, mu, lambda_n):
    """contact_laws.project_to_cone with a NaN-free gradient at lambda_t = 0 (same values)."""
    limit = mu * lambda_n
    norm = safe_norm(lambda_t)
    out = lambda_t
    if norm > limit:
        out = lambda_t * (limit / ti.max(norm, 1e-12))
    return out


@ti.func
def face_point(kind, pos: vec3, rot, anchor: vec3, face_local: vec3, top):
    """One point of an object-table face contact: (point in W, depth m, normal table -> object).

    anchor: the object corner (object frame, m); face_local: the object's reference face normal
    (object frame, towards the table; kind 0 only); top: the table top's height (m).
    Kind 1: the corner, pushed half its depth up. Kind 0: the reference face's corner, with the
    depth measured along the face normal to the table plane (as box_box's clipped vertices)."""
    corner = pos + mat_vec(rot, anchor)
    normal = vec3(0.0, 0.0, 1.0)
    depth = top - corner[2]
    point = corner + 0.5 * depth * normal
    if kind == KIND_OBJECT_FACE:
        n_ref = mat_vec(rot, face_local)
        h = (top - corner[2]) / n_ref[2]
        depth = -h
        point = corner + 0.5 * h * n_ref
        normal = -n_ref
    return point, depth, normal


@ti.func
def row(m, k):
    """Row k (static or dynamic) of a [*, 3] matrix as a vec3."""
    return vec3(m[k, 0], m[k, 1], m[k, 2])


@ti.data_oriented
class ObjectTableTopology:
    """Per substep and env [S, N]: num_points, kind, face (vec3, object frame), anchors [4, 3]."""

    def __init__(self, num_substeps: int, num_envs: int):
        shape = (num_substeps, num_envs)
        self.num_points = ti.field(ti.i32, shape=shape)
        self.kind = ti.field(ti.i32, shape=shape)
        self.face = ti.Vector.field(3, float, shape=shape)
        self.anchors = ti.Matrix.field(MAX_POINTS, 3, float, shape=shape)

    @ti.func
    def clear(self, t, i_b):
        self.num_points[t, i_b] = 0
        self.kind[t, i_b] = KIND_TABLE_FACE

    @ti.func
    def record(self, t, i_b, pos, rot, half, c_table, half_table, top, margin):
        """Record the forward box_box(object, table) at this pose for substep t; returns False
        (and records no point) when its points are outside the supported kinds."""
        rot_t = ti.Matrix.identity(float, 3)
        _separated, kind, axis_i, _j, axis, _sep = collide.separating_axis(
            pos, rot, half, c_table, rot_t, half_table, margin
        )
        count, points, _normal, depths = collide.box_box(
            pos, rot, half, c_table, rot_t, half_table, margin
        )
        ok = kind < 2 and count <= MAX_POINTS
        face = vec3(0.0)
        axis_local = mat_t_vec(rot, axis)
        for c in ti.static(range(3)):
            if c == axis_i:
                face[c] = 1.0 if axis_local[c] >= 0.0 else -1.0
        anchors = ti.Matrix.zero(float, MAX_POINTS, 3)
        for k in ti.static(range(MAX_POINTS)):
            if k < count and ok:
                p = vec3(points[k, 0], points[k, 1], points[k, 2])
                local = mat_t_vec(rot, p - pos)
                anchor = vec3(0.0)
                for c in ti.static(range(3)):
                    anchor[c] = half[c] if local[c] >= 0.0 else -half[c]
                    anchors[k, c] = anchor[c]
                q, depth, _n = face_point(kind, pos, rot, anchor, face, top)
                if norm3(q - p) > MATCH_TOLERANCE or ti.abs(depth - depths[k]) > MATCH_TOLERANCE:
                    ok = False
        if ok:
            self.num_points[t, i_b] = count
            self.kind[t, i_b] = kind
            self.face[t, i_b] = face
            self.anchors[t, i_b] = anchors
        return ok

    @ti.func
    def geometry(self, t, i_b, pos, rot, top):
        """The manifold of substep t at this pose: (count, points [4, 3] W, depths [4] m, normal
        table -> object)."""
        count = self.num_points[t, i_b]
        kind = self.kind[t, i_b]
        face = self.face[t, i_b]
        anchors = self.anchors[t, i_b]
        points = ti.Matrix.zero(float, MAX_POINTS, 3)
        depths = ti.Vector.zero(float, MAX_POINTS)
        normal = vec3(0.0, 0.0, 1.0)
        for k in ti.static(range(MAX_POINTS)):
            if k < count:
                p, depth, n_k = face_point(kind, pos, rot, row(anchors, k), face, top)
                for c in ti.static(range(3)):
                    points[k, c] = p[c]
                depths[k] = depth
                normal = n_k
        return count, points, depths, normal
