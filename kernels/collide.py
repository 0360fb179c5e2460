"""Contact point generation between the scene's primitives.

Every function returns a fixed-size set of candidate contacts: a count, points in W, a normal in W
and penetration depths (positive when the shapes overlap, negative for a gap within `margin`). The
normal of each set points from the second shape to the first: an impulse `+lambda * n` acts on the
first shape. Shapes: boxes (centre, rotation matrix whose columns are the box axes, half-extents),
capsules (segment a-b and radius; a sphere is a capsule with a == b) and half-spaces (unit normal n,
offset d: the solid is n . x <= d, the free side n . x >= d).
"""

from .backend import ti
from .geometry import cross3, dot3, mat3, mat_t_vec, mat_vec, norm3, norm_sq3, vec3

MAX_BOX_BOX = 8  # clipped incident face: a quad cut by four planes has at most 8 vertices
FACE_PREFERENCE_REL = 0.98  # an axis must beat the best face axis by 2 % + 0.5 mm to replace it
FACE_PREFERENCE_ABS = 5e-4  # m


@ti.func
def _box_radius_on_axis(rot: mat3, half: vec3, axis: vec3):
    """Half-width of a box's projection on a unit axis."""
    return (
        half[0] * ti.abs(rot[0, 0] * axis[0] + rot[1, 0] * axis[1] + rot[2, 0] * axis[2])
        + half[1] * ti.abs(rot[0, 1] * axis[0] + rot[1, 1] * axis[1] + rot[2, 1] * axis[2])
        + half[2] * ti.abs(rot[0, 2] * axis[0] + rot[1, 2] * axis[1] + rot[2, 2] * axis[2])
    )


@ti.func
def _col(m: mat3, j):
    return vec3(m[0, j], m[1, j], m[2, j])


@ti.func
def _clip_to_rectangle(poly, count, half_u, half_v):
    """Sutherland-Hodgman: clip a polygon (rows x, y, h) to |x| <= half_u, |y| <= half_v."""
    for side in range(4):
        axis = side // 2
        sign = 1.0 if side % 2 == 0 else -1.0
        limit = half_u if axis == 0 else half_v
        out = ti.Matrix.zero(float, MAX_BOX_BOX, 3)
        n_out = 0
        for k in range(count):
            k_next = (k + 1) % count
            a = vec3(poly[k, 0], poly[k, 1], poly[k, 2])
            b = vec3(poly[k_next, 0], poly[k_next, 1], poly[k_next, 2])
            da = sign * a[axis] - limit
            db = sign * b[axis] - limit
            if da <= 0.0 and n_out < MAX_BOX_BOX:
                for c in ti.static(range(3)):
                    out[n_out, c] = a[c]
                n_out += 1
            if da * db < 0.0 and n_out < MAX_BOX_BOX:
                q = a + (b - a) * (da / (da - db))
                for c in ti.static(range(3)):
                    out[n_out, c] = q[c]
                n_out += 1
        poly = out
        count = n_out
    return poly, count


@ti.func
def separating_axis(
    c_a: vec3, rot_a: mat3, half_a: vec3, c_b: vec3, rot_b: mat3, half_b: vec3, margin
):
    """The separating-axis test of two boxes: the axis of least penetration among the 6 face
    normals and 9 edge cross products, with a preference for face axes. Returns (separated: any
    axis separates by more than margin, kind: 0 face of a, 1 face of b, 2 edge-edge, i, j: the
    axes' indices, axis: unit, pointing from a towards b, sep: the separation along it in m).
    Its loops are dynamic: for kernels that are not differentiated."""
    d = c_b - c_a
    best_sep = -1e9
    best_kind = -1  # 0: face of a, 1: face of b, 2: edge-edge
    best_i = 0
    best_j = 0
    best_axis = vec3(0.0, 0.0, 1.0)  # points from a towards b
    separated = False
    # dynamic loops (not unrolled): the test is compiled once per call site, not 15 times
    for i in range(3):
        axis = _col(rot_a, i)
        proj = dot3(d, axis)
        sep = ti.abs(proj) - half_a[i] - _box_radius_on_axis(rot_b, half_b, axis)
        if sep > margin:
            separated = True
        if sep > best_sep:
            best_sep = sep
            best_kind = 0
            best_i = i
            best_axis = axis * (1.0 if proj >= 0.0 else -1.0)
    for j in range(3):
        axis = _col(rot_b, j)
        proj = dot3(d, axis)
        sep = ti.abs(proj) - half_b[j] - _box_radius_on_axis(rot_a, half_a, axis)
        if sep > margin:
            separated = True
        if sep > FACE_PREFERENCE_REL * best_sep + FACE_PREFERENCE_ABS:
            best_sep = sep
            best_kind = 1
            best_i = j
            best_axis = axis * (1.0 if proj >= 0.0 else -1.0)
    best_face_sep = best_sep
    for edges in range(9):
        i = edges // 3
        j = edges % 3
        cross = cross3(_col(rot_a, i), _col(rot_b, j))
        length = norm3(cross)
        if length > 1e-4:
            axis = cross / length
            proj = dot3(d, axis)
            sep = (
                ti.abs(proj)
                - _box_radius_on_axis(rot_a, half_a, axis)
                - _box_radius_on_axis(rot_b, half_b, axis)
            )
            if sep > margin:
                separated = True
            if sep > FACE_PREFERENCE_REL * best_face_sep + FACE_PREFERENCE_ABS and sep > best_sep:
                best_sep = sep
                best_kind = 2
                best_i = i
                best_j = j
                best_axis = axis * (1.0 if proj >= 0.0 else -1.0)
    return separated, best_kind, best_i, best_j, best_axis, best_sep


@ti.func
def box_box(c_a: vec3, rot_a: mat3, half_a: vec3, c_b: vec3, rot_b: mat3, half_b: vec3, margin):
    """Contacts between two boxes by the separating-axis test and face clipping.

    The axis of least penetration among the 6 face normals and 9 edge cross products decides the
    contact type. Face axis: the incident face of the other box is clipped against the reference
    face's side planes, giving up to 8 points (4 for a box resting on a face). Edge axis: one point
    between the two closest edges. Returns (count, points [8, 3], normal (b -> a), depths [8]).
    """
    points = ti.Matrix.zero(float, MAX_BOX_BOX, 3)
    depths = ti.Vector.zero(float, MAX_BOX_BOX)
    count = 0
    separated, best_kind, best_i, best_j, best_axis, best_sep = separating_axis(
        c_a, rot_a, half_a, c_b, rot_b, half_b, margin
    )
    normal = -best_axis
    if not separated:
        if best_kind < 2:
            # The reference box owns the axis; n_ref is its outward face normal towards the other.
            c_r, rot_r, half_r = c_a, rot_a, half_a
            c_i, rot_i, half_i = c_b, rot_b, half_b
            n_ref = best_axis
            if best_kind == 1:
                c_r, rot_r, half_r = c_b, rot_b, half_b
                c_i, rot_i, half_i = c_a, rot_a, half_a
                n_ref = -best_axis
            ref_axis = best_i
            u_axis = (ref_axis + 1) % 3
            v_axis = (ref_axis + 2) % 3
            ref_u = _col(rot_r, u_axis)
            ref_v = _col(rot_r, v_axis)
            ref_centre = c_r + n_ref * half_r[ref_axis]
            # Incident face: the face of the other box most anti-parallel to n_ref.
            inc_axis = 0
            inc_dot = 0.0
            for j in ti.static(range(3)):
                dj = dot3(_col(rot_i, j), n_ref)
                if ti.abs(dj) > ti.abs(inc_dot):
                    inc_axis = j
                    inc_dot = dj
            inc_normal = _col(rot_i, inc_axis) * (-1.0 if inc_dot > 0.0 else 1.0)
            inc_centre = c_i + inc_normal * half_i[inc_axis]
            e1 = _col(rot_i, (inc_axis + 1) % 3) * half_i[(inc_axis + 1) % 3]
            e2 = _col(rot_i, (inc_axis + 2) % 3) * half_i[(inc_axis + 2) % 3]
            poly = ti.Matrix.zero(float, MAX_BOX_BOX, 3)
            for k in ti.static(range(4)):
                s1 = 1.0 if k == 0 or k == 3 else -1.0
                s2 = 1.0 if k < 2 else -1.0
                rel = inc_centre + s1 * e1 + s2 * e2 - ref_centre
                poly[k, 0] = dot3(rel, ref_u)
                poly[k, 1] = dot3(rel, ref_v)
                poly[k, 2] = dot3(rel, n_ref)
            n_poly = 4
            hu = half_r[u_axis]
            hv = half_r[v_axis]
            poly, n_poly = _clip_to_rectangle(poly, n_poly, hu, hv)
            normal = n_ref if best_kind == 1 else -n_ref
            for k in range(n_poly):
                depth = -poly[k, 2]
                if depth > -margin:
                    p = (
                        ref_centre
                        + poly[k, 0] * ref_u
                        + poly[k, 1] * ref_v
                        + 0.5 * poly[k, 2] * n_ref
                    )
                    for c in ti.static(range(3)):
                        points[count, c] = p[c]
                    depths[count] = depth
                    count += 1
        else:
            # Edge-edge: the edge of a furthest along the axis, the edge of b furthest against it.
            p_a = c_a
            p_b = c_b
            for k in ti.static(range(3)):
                ak = _col(rot_a, k)
                bk = _col(rot_b, k)
                if k != best_i:
                    p_a += ak * half_a[k] * (1.0 if dot3(ak, best_axis) > 0.0 else -1.0)
                if k != best_j:
                    p_b += bk * half_b[k] * (-1.0 if dot3(bk, best_axis) > 0.0 else 1.0)
            dir_a = _col(rot_a, best_i)
            dir_b = _col(rot_b, best_j)
            w = p_a - p_b
            b_ab = dot3(dir_a, dir_b)
            denom = 1.0 - b_ab * b_ab
            s = 0.0
            t = 0.0
            if denom > 1e-8:
                s = (b_ab * dot3(dir_b, w) - dot3(dir_a, w)) / denom
                t = (dot3(dir_b, w) - b_ab * dot3(dir_a, w)) / denom
            s = ti.min(ti.max(s, -half_a[best_i]), half_a[best_i])
            t = ti.min(ti.max(t, -half_b[best_j]), half_b[best_j])
            p = 0.5 * (p_a + s * dir_a + p_b + t * dir_b)
            for c in ti.static(range(3)):
                points[0, c] = p[c]
            depths[0] = -best_sep
            count = 1
    return count, points, normal, depths


@ti.func
def _point_box_distance_sq(p_local: vec3, half: vec3):
    q = ti.min(ti.max(p_local, -half), half)
    return norm_sq3(p_local - q)


# capsule_box's kinds of contact and the sources of a face contact's segment parameters t
CAPSULE_NONE = 0  # farther than the margin
CAPSULE_FACE = 1  # on a face: the segment clipped to the face's extent, up to 2 points
CAPSULE_CLOSEST = 2  # on an edge or a corner: the closest point, 1 point
T_ABSENT = -1
T_ZERO = 0  # the segment's end a
T_ONE = 1  # its end b
T_BEST = 2  # the closest point found by the search
T_CLIP = 3  # + 2 k + side: where the segment crosses the plane x_k = -half_k (side 0) or +half_k


@ti.func
def segment_t(source, t_best, a_l: vec3, ab: vec3, half: vec3):
    """The segment parameter a `T_*` source stands for (box frame: a_l the end a, ab = b - a)."""
    t = t_best
    if source == T_ZERO:
        t = 0.0
    elif source == T_ONE:
        t = 1.0
    else:
        for k in ti.static(range(3)):
            for side in ti.static(range(2)):
                if source == T_CLIP + 2 * k + side:
                    t = ((1.0 if side == 1 else -1.0) * half[k] - a_l[k]) / ab[k]
    return t


@ti.func
def capsule_box_topology(a_l: vec3, b_l: vec3, radius, half: vec3, margin):
    """The discrete choices of `capsule_box` in the box frame (a_l, b_l: the segment's ends, m).

    The segment point closest to the box is found by golden-section search on the convex distance
    (plus both ends). Returns (kind CAPSULE_*, face axis (-1 unless CAPSULE_FACE), face sign,
    t_best, the distance from the segment point at t_best to the box (m), sources [2] of the face
    contact's two segment parameters (T_*; T_ABSENT for none)).
    """
    ab = b_l - a_l
    lo = 0.0
    hi = 1.0
    golden = 0.6180339887
    for _ in range(14):
        m1 = hi - golden * (hi - lo)
        m2 = lo + golden * (hi - lo)
        if _point_box_distance_sq(a_l + m1 * ab, half) < _point_box_distance_sq(
            a_l + m2 * ab, half
        ):
            hi = m2
        else:
            lo = m1
    t_best = 0.5 * (lo + hi)
    d_best = _point_box_distance_sq(a_l + t_best * ab, half)
    d0 = _point_box_distance_sq(a_l, half)
    d1 = _point_box_distance_sq(b_l, half)
    if d0 < d_best:
        t_best, d_best = 0.0, d0
    if d1 < d_best:
        t_best, d_best = 1.0, d1
    p = a_l + t_best * ab
    q = ti.min(ti.max(p, -half), half)
    dist = ti.sqrt(d_best)
    face_axis = -1
    sgn = 1.0
    if dist < 1e-7:
        # Segment point inside the box: push out through the nearest face.
        best = 1e9
        for k in ti.static(range(3)):
            gap = half[k] - ti.abs(p[k])
            if gap < best:
                best = gap
                face_axis = k
        sgn = 1.0 if p[face_axis] >= 0.0 else -1.0
    else:
        normal_l = (p - q) / dist
        for k in ti.static(range(3)):
            if ti.abs(normal_l[k]) > 0.999:
                face_axis = k
                sgn = 1.0 if normal_l[k] > 0.0 else -1.0
    kind = CAPSULE_NONE
    sources = ti.Vector([T_ABSENT, T_ABSENT])
    if dist - radius < margin:
        kind = CAPSULE_CLOSEST
        if face_axis >= 0:
            kind = CAPSULE_FACE
            t0 = 0.0
            t1 = 1.0
            src0 = T_ZERO
            src1 = T_ONE
            for k in ti.static(range(3)):
                if k != face_axis:
                    if ti.abs(ab[k]) > 1e-9:
                        ta = (-half[k] - a_l[k]) / ab[k]
                        tb = (half[k] - a_l[k]) / ab[k]
                        low = T_CLIP + 2 * k  # the source of min(ta, tb)
                        if tb < ta:
                            low = T_CLIP + 2 * k + 1
                        high = 2 * T_CLIP + 4 * k + 1 - low
                        if ti.min(ta, tb) > t0:
                            t0, src0 = ti.min(ta, tb), low
                        if ti.max(ta, tb) < t1:
                            t1, src1 = ti.max(ta, tb), high
            if t0 > t1 or norm3(ab) < 1e-7:
                t0, t1 = t_best, t_best
                src0, src1 = T_BEST, T_BEST
            sources[0] = src0
            sources[1] = src1 if t1 - t0 > 1e-6 else T_ABSENT
    return kind, face_axis, sgn, t_best, dist, sources


@ti.func
def capsule_face_point(source, t_best, a_l: vec3, ab: vec3, radius, axis, sgn, half: vec3):
    """A face contact's point (box frame, on the face) and depth (m) at the segment parameter of
    `source`; the normal is sgn times the box's axis `axis`."""
    pe = a_l + segment_t(source, t_best, a_l, ab, half) * ab
    depth = 0.0
    for k in ti.static(range(3)):
        if k == axis:
            depth = radius + half[k] - sgn * pe[k]
            pe[k] = sgn * half[k]
    return pe, depth


@ti.func
def capsule_box(a: vec3, b: vec3, radius, c_box: vec3, rot_box: mat3, half: vec3, margin):
    """Contacts of a capsule (segment a-b, radius; a sphere when a == b) with a box.

    On a face, the segment is clipped to the face's extent and both ends of the clipped part
    become contacts (a capsule lying on a face gets a line contact); on an edge or corner, one
    contact at the closest point (`capsule_box_topology`). Returns (count, points [2, 3], normal
    (box -> capsule), depths [2]).
    """
    points = ti.Matrix.zero(float, 2, 3)
    depths = ti.Vector.zero(float, 2)
    count = 0
    a_l = mat_t_vec(rot_box, a - c_box)
    b_l = mat_t_vec(rot_box, b - c_box)
    ab = b_l - a_l
    kind, axis, sgn, t_best, dist, sources = capsule_box_topology(a_l, b_l, radius, half, margin)
    normal_l = vec3(0.0, 0.0, 1.0)
    if kind == CAPSULE_FACE:
        normal_l = vec3(0.0, 0.0, 0.0)
        normal_l[axis] = sgn
        for e in ti.static(range(2)):
            if sources[e] != T_ABSENT:
                pe, depth = capsule_face_point(sources[e], t_best, a_l, ab, radius, axis, sgn, half)
                if depth > -margin:
                    pw = c_box + mat_vec(rot_box, pe)
                    for c in ti.static(range(3)):
                        points[count, c] = pw[c]
                    depths[count] = depth
                    count += 1
    elif kind == CAPSULE_CLOSEST:
        p = a_l + t_best * ab
        q = ti.min(ti.max(p, -half), half)
        normal_l = (p - q) / dist
        pw = c_box + mat_vec(rot_box, q)
        for c in ti.static(range(3)):
            points[0, c] = pw[c]
        depths[0] = radius - dist
        count = 1
    return count, points, mat_vec(rot_box, normal_l), depths


@ti.func
def capsule_halfspace(a: vec3, b: vec3, radius, n: vec3, offset, margin):
    """Contacts of a capsule (sphere when a == b) with the half-space n . x <= offset.

    Returns (count, points [2, 3], normal n, depths [2]).
    """
    points = ti.Matrix.zero(float, 2, 3)
    depths = ti.Vector.zero(float, 2)
    count = 0
    for e in ti.static(range(2)):
        p = a if e == 0 else b
        if e == 0 or norm3(b - a) > 1e-7:
            depth = radius + offset - dot3(n, p)
            if depth > -margin:
                pc = p - n * (radius - 0.5 * depth)
                for c in ti.static(range(3)):
                    points[count, c] = pc[c]
                depths[count] = depth
                count += 1
    return count, points, n, depths


@ti.func
def box_halfspace(c: vec3, rot: mat3, half: vec3, n: vec3, offset, margin):
    """Contacts of a box's corners with the half-space n . x <= offset.

    Returns (count, points [8, 3], normal n, depths [8]).
    """
    points = ti.Matrix.zero(float, MAX_BOX_BOX, 3)
    depths = ti.Vector.zero(float, MAX_BOX_BOX)
    count = 0
    if dot3(n, c) - offset < _box_radius_on_axis(rot, half, n) + margin:
        for k in ti.static(range(8)):
            corner = c + mat_vec(
                rot,
                vec3(
                    half[0] * (1.0 if k & 1 else -1.0),
                    half[1] * (1.0 if k & 2 else -1.0),
                    half[2] * (1.0 if k & 4 else -1.0),
                ),
            )
            depth = offset - dot3(n, corner)
            if depth > -margin:
                pc = corner + 0.5 * depth * n
                for c3 in ti.static(range(3)):
                    points[count, c3] = pc[c3]
                depths[count] = depth
                count += 1
    return count, points, n, depths
