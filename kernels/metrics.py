"""The warp kernel of the end-point overlap: :func:`bvhlab.metrics.epo_areas`, a thread a reference.

Read this beside ``bvhlab.metrics.epo_areas`` and ``bvhlab.metrics.clipped_areas``: the same
names, the same steps, the same order. The numpy reference advances every (reference, node) pair
of a batch one step at a time; here each thread walks one leaf reference (a slot of the tree's
triangle order) through the tree on its own stack:

1. pop a node; skip it unless its box overlaps the reference's *region* (its triangle's box
   within its leaf's box, closed boxes);
2. a node off the path from the root to the reference's own leaf (``on_leaf_path``) gets the
   area of the triangle clipped to its box and the leaf's (:func:`clipped_area`,
   Sutherland-Hodgman in float64, the planes ``x >= lo``, ``x <= hi``, ``y >= lo`` ... in turn;
   a triangle inside the box keeps its whole area);
3. an interior node pushes its children.

The areas are summed per node with ``atomic_add`` in float64: the order of the additions is the
threads', so the sums equal numpy's to float64 rounding, not bit for bit.
"""

import warp as wp

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

#: Entries of the per-thread stack: a pop pushes at most ``width`` children, so a tree of depth
#: ``d`` needs at most ``1 + d (width - 1)`` (the glue checks it).
STACK_SIZE = 512
#: Most vertices of a triangle clipped by six planes (each adds at most one), plus one spare.
MAX_VERTS = 10

vec10d = wp.types.vector(length=MAX_VERTS, dtype=wp.float64)


@wp.func
def boxes_overlap(lo_a: wp.vec3d, hi_a: wp.vec3d, lo_b: wp.vec3d, hi_b: wp.vec3d) -> bool:
    """Closed boxes: ``lo_a <= hi_b`` and ``lo_b <= hi_a`` on every axis."""
    for k in range(3):
        if lo_a[k] > hi_b[k] or lo_b[k] > hi_a[k]:
            return False
    return True


@wp.func
def on_leaf_path(offset: wp.array(dtype=wp.int64), n_leaves: wp.array(dtype=wp.int64),
                 node: int, leaf: int) -> bool:  # fmt: skip
    """Is ``node`` the row ``leaf`` or one of its ancestors? (``bvhlab.metrics.leaf_ranges``)"""
    return offset[node] <= offset[leaf] and offset[leaf] < offset[node] + n_leaves[node]


@wp.func
def fan_area(px: vec10d, py: vec10d, pz: vec10d, n: int) -> wp.float64:
    """Area of a convex polygon of ``n`` vertices, fanned from its first."""
    a = wp.vec3d(px[0], py[0], pz[0])
    total = wp.float64(0.0)
    for j in range(1, n - 1):
        b = wp.vec3d(px[j], py[j], pz[j]) - a
        c = wp.vec3d(px[j + 1], py[j + 1], pz[j + 1]) - a
        total += wp.float64(0.5) * wp.length(wp.cross(b, c))
    return total


@wp.func
def coord(px: vec10d, py: vec10d, pz: vec10d, i: int, axis: int) -> wp.float64:
    if axis == 0:
        return px[i]
    if axis == 1:
        return py[i]
    return pz[i]


@wp.func
def clipped_area(v0: wp.vec3d, v1: wp.vec3d, v2: wp.vec3d, lo: wp.vec3d, hi: wp.vec3d):
    """``A(triangle & box)``, as ``bvhlab.metrics.clipped_areas`` computes it for one pair."""
    inside = bool(True)
    for k in range(3):
        if wp.min(wp.min(v0[k], v1[k]), v2[k]) < lo[k]:
            inside = False
        if wp.max(wp.max(v0[k], v1[k]), v2[k]) > hi[k]:
            inside = False
    if inside:
        return wp.float64(0.5) * wp.length(wp.cross(v1 - v0, v2 - v0))
    px = vec10d()
    py = vec10d()
    pz = vec10d()
    px[0] = v0[0]
    py[0] = v0[1]
    pz[0] = v0[2]
    px[1] = v1[0]
    py[1] = v1[1]
    pz[1] = v1[2]
    px[2] = v2[0]
    py[2] = v2[1]
    pz[2] = v2[2]
    n = int(3)
    for plane_index in range(6):  # x >= lo, x <= hi, y >= lo, y <= hi, z >= lo, z <= hi
        axis = plane_index // 2
        keep_above = plane_index % 2 == 0
        plane = lo[axis]
        if not keep_above:
            plane = hi[axis]
        # only a polygon with a vertex outside changes (numpy clips just those)
        any_out = bool(False)
        for i in range(n):
            x = coord(px, py, pz, i, axis)
            if (keep_above and x < plane) or ((not keep_above) and x > plane):
                any_out = True
        if any_out:
            qx = vec10d()
            qy = vec10d()
            qz = vec10d()
            m = int(0)
            for i in range(n):  # edge i -> i + 1, the last one closing the polygon
                j = i + 1
                if j == n:
                    j = 0
                ax = px[i]
                ay = py[i]
                az = pz[i]
                bx = px[j]
                by = py[j]
                bz = pz[j]
                a_axis = coord(px, py, pz, i, axis)
                b_axis = coord(px, py, pz, j, axis)
                in_a = a_axis <= plane
                in_b = b_axis <= plane
                if keep_above:
                    in_a = a_axis >= plane
                    in_b = b_axis >= plane
                if in_a and m < MAX_VERTS:  # its start, if kept
                    qx[m] = ax
                    qy[m] = ay
                    qz[m] = az
                    m += 1
                if in_a != in_b and m < MAX_VERTS:  # then the crossing point
                    s = (plane - a_axis) / (b_axis - a_axis)
                    cx = ax + s * (bx - ax)
                    cy = ay + s * (by - ay)
                    cz = az + s * (bz - az)
                    if axis == 0:
                        cx = plane  # exactly on the plane
                    elif axis == 1:
                        cy = plane
                    else:
                        cz = plane
                    qx[m] = cx
                    qy[m] = cy
                    qz[m] = cz
                    m += 1
            px = qx
            py = qy
            pz = qz
            n = m
        if n < 3:
            return wp.float64(0.0)
    return fan_area(px, py, pz, n)


@wp.kernel
def epo_areas(
    box_lo: wp.array(dtype=wp.vec3d),
    box_hi: wp.array(dtype=wp.vec3d),
    is_leaf: wp.array(dtype=wp.int32),
    children: wp.array2d(dtype=wp.int32),
    offset: wp.array(dtype=wp.int64),
    n_leaves: wp.array(dtype=wp.int64),
    wanted: wp.array(dtype=wp.int32),
    leaf_of: wp.array(dtype=wp.int32),
    corner0: wp.array(dtype=wp.vec3d),
    corner1: wp.array(dtype=wp.vec3d),
    corner2: wp.array(dtype=wp.vec3d),
    out: wp.array(dtype=wp.float64),
):
    """One thread per reference ``r``: add its end-point overlap areas into ``out`` (M,)."""
    r = wp.tid()
    leaf = leaf_of[r]
    v0 = corner0[r]
    v1 = corner1[r]
    v2 = corner2[r]
    # the part of the triangle its leaf can hold: its box within the leaf's
    region_lo = wp.max(wp.min(wp.min(v0, v1), v2), box_lo[leaf])
    region_hi = wp.min(wp.max(wp.max(v0, v1), v2), box_hi[leaf])
    width = children.shape[1]
    stack = wp.zeros(shape=STACK_SIZE, dtype=wp.int32)
    stack[0] = 0  # the root
    depth = int(1)
    while depth > 0:
        depth -= 1
        node = stack[depth]
        if boxes_overlap(box_lo[node], box_hi[node], region_lo, region_hi):
            # a node on the reference's own leaf path holds it: no end-point overlap there
            if wanted[node] != 0 and not on_leaf_path(offset, n_leaves, node, leaf):
                lo = wp.max(box_lo[node], box_lo[leaf])
                hi = wp.min(box_hi[node], box_hi[leaf])
                wp.atomic_add(out, node, clipped_area(v0, v1, v2, lo, hi))
            if is_leaf[node] == 0:
                for k in range(width):
                    child = children[node, k]
                    if child >= 0 and depth < STACK_SIZE:
                        stack[depth] = child
                        depth += 1
