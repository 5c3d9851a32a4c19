"""warp kernels that traverse bvhlab's 32-byte node array: closest hit and any hit.

Read this beside :mod:`bvhlab.traverse`: the same names, the same steps, the same order. The numpy
reference advances all rays one step at a time; here each thread walks one ray to the end.

* a ray's interval is its own ``t_min <= t <= t_max`` (arrays beside the origins), the start
  raised to the variant's ``min_start`` (``core.intersection.Intersection.start``);
  :func:`improves` is ``traverse.improves`` (inclusive ``t_max``, then strictly nearer);
* :func:`intersect_box` is the slab test of ``traverse.intersect_boxes`` (sign-selected planes,
  NaN skipped, ``far_scale``, the interval's two ends), on reciprocals from
  :func:`inverse_direction`;
* :func:`intersect_triangle` is ``traverse.intersect_triangles`` (Möller–Trumbore, same
  ``det_epsilon`` rule) and :func:`intersect_triangle_watertight` is
  ``traverse.intersect_triangles_watertight``;
* :func:`test_leaf` is ``traverse.test_leaf``, :func:`visit_children` the interior step, and
  :func:`traverse_one` is ``traverse.traverse_rays``: root box first, then per node either test the
  leaf's triangles and pop, or test both children, go to the near (or left) one, push the other.

The constants come from :mod:`bvhlab.core.intersection`, :mod:`bvhlab.core.bvh` and
:mod:`bvhlab.core.rays`, the one place they are defined. The stack is a fixed array of
:data:`STACK_SIZE` (``MAX_TREE_DEPTH``) entries; the builders cap the depth so it cannot
overflow, and the kernel still counts any push that would (``overflow[0]``), so an overflow is
reported, never a silent miss. One source serves CPU and CUDA.
"""

import warp as wp

from bvhlab.core.bvh import MAX_TREE_DEPTH
from bvhlab.core.intersection import DEFAULT_INTERSECTION, INTERSECTIONS
from bvhlab.core.intersection import NO_HIT as _NO_HIT
from bvhlab.core.rays import MISS as _MISS

# no gradients through traversal: skip generating the adjoint code (half the compile time)
wp.set_module_options({"enable_backward": False, "optimization_level": 3})

#: Entries of the per-thread traversal stack.
STACK_SIZE = MAX_TREE_DEPTH
#: Whether this warp has ``wp.empty`` for arrays inside kernels (a stack left uninitialised:
#: every entry is written before it is read, and a per-ray ``wp.zeros`` stack costs a store a
#: word); older warps zero the stack instead.
try:
    from warp._src.context import builtin_functions as _builtins
except ImportError:  # a warp without that layout: the portable choice
    _builtins = {}
LOCAL_EMPTY = "empty" in _builtins
#: The "no hit" distance.
NO_HIT = wp.constant(float(_NO_HIT))
#: ``inst_prim`` of a miss.
MISS = wp.constant(wp.uint32(int(_MISS)))
_DEFAULT = INTERSECTIONS[DEFAULT_INTERSECTION]
DEFAULT_WATERTIGHT = wp.constant(int(_DEFAULT.watertight))
DEFAULT_DET_EPSILON = wp.constant(float(_DEFAULT.det_epsilon))
DEFAULT_FAR_SCALE = wp.constant(float(_DEFAULT.far_scale))
DEFAULT_MIN_START = wp.constant(float(_DEFAULT.min_start))


@wp.struct
class Node:
    """The 32-byte node: two float4, ``aabb_min`` + ``left_first`` and ``aabb_max`` + ``tri_count``."""

    aabb_min: wp.vec3
    left_first: wp.uint32
    aabb_max: wp.vec3
    tri_count: wp.uint32


@wp.struct
class Tri:
    """Article 7's 48-byte ``Tri``: what intersection reads, nothing else."""

    vertex0: wp.vec3
    vertex1: wp.vec3
    vertex2: wp.vec3
    centroid: wp.vec3


@wp.struct
class Hit:
    """Article 7's 16-byte hit record."""

    t: wp.float32
    u: wp.float32
    v: wp.float32
    inst_prim: wp.uint32


@wp.struct
class Variant:
    """``core.intersection.Intersection`` as the kernels read it (``far_scale`` for
    ``conservative``, ``min_start`` for ``t_floor``)."""

    watertight: int
    det_epsilon: float
    far_scale: float
    two_sided: int
    min_start: float


@wp.func
def default_variant():
    """The default variant (``core.intersection.DEFAULT_INTERSECTION``)."""
    variant = Variant()
    variant.watertight = DEFAULT_WATERTIGHT
    variant.det_epsilon = DEFAULT_DET_EPSILON
    variant.far_scale = DEFAULT_FAR_SCALE
    variant.two_sided = 0
    variant.min_start = DEFAULT_MIN_START
    return variant


@wp.func
def ray_start(t_min: float, variant: Variant):
    """The start of a ray's interval under ``variant``: ``max(t_min, min_start)``
    (``Intersection.start``)."""
    return wp.max(t_min, variant.min_start)


@wp.func
def improves(t: float, t_best: float, found: int):
    """``traverse.improves``: a candidate at ``t`` replaces the best so far. Before the first
    hit (``found == 0``, ``t_best`` still ``t_max``) ``t <= t_best`` counts, after it only a
    strictly nearer ``t``; NO_HIT never counts."""
    return t < NO_HIT and (t < t_best or (found == 0 and t <= t_best))


@wp.func
def inverse_direction(direction: wp.vec3):
    """``traverse.inverse_directions``: 1/d, +-inf for a zero component by the zero's sign."""
    return wp.vec3(1.0 / direction[0], 1.0 / direction[1], 1.0 / direction[2])


@wp.func
def intersect_box(
    origin: wp.vec3,
    inv_direction: wp.vec3,
    t_best: float,
    box_min: wp.vec3,
    box_max: wp.vec3,
    far_scale: float,
    t_min: float,
):
    """Entry distance or NO_HIT: the box counts where ``[t_min, t_best]`` reaches it (entry
    ``<= t_best``, exit ``>= t_min``). ``t > t_near`` and ``t < t_far`` skip a NaN (a ray in a
    face plane), as numpy's ``fmax``/``fmin`` do: such a ray counts as inside."""
    t_near = -NO_HIT
    t_far = NO_HIT
    for k in range(3):  # the three slabs
        near_plane = box_min[k]
        far_plane = box_max[k]
        if inv_direction[k] < 0.0:
            near_plane = box_max[k]
            far_plane = box_min[k]
        t = (near_plane - origin[k]) * inv_direction[k]
        if t > t_near:
            t_near = t
        t = (far_plane - origin[k]) * inv_direction[k]
        if t < t_far:
            t_far = t
    t_far = t_far * far_scale
    # far_scale widens the comparison with t_best too (traverse.intersect_boxes says why)
    if t_far >= t_near and t_near <= t_best * far_scale and t_far >= t_min:
        return t_near
    return NO_HIT


@wp.func
def intersect_triangle(
    origin: wp.vec3,
    direction: wp.vec3,
    a: wp.vec3,
    b: wp.vec3,
    c: wp.vec3,
    t_min: float,
    det_epsilon: float,
    two_sided: int,
):
    """(t, u, v); t = NO_HIT on a miss. ``two_sided`` writes the parallel test as article 1 does,
    ``det > -eps and det < eps``, instead of the single branch ``abs(det) < eps``: the same
    predicate, a different branch structure (a reader of article 7 found the latter faster)."""
    edge1 = b - a
    edge2 = c - a
    h = wp.cross(direction, edge2)
    det = wp.dot(edge1, h)
    if two_sided != 0:
        if (det > -det_epsilon and det < det_epsilon) or det == 0.0:
            return wp.vec3(NO_HIT, 0.0, 0.0)
    elif wp.abs(det) < det_epsilon or det == 0.0:
        return wp.vec3(NO_HIT, 0.0, 0.0)
    f = 1.0 / det
    s = origin - a
    u = f * wp.dot(s, h)
    q = wp.cross(s, edge1)
    v = f * wp.dot(direction, q)
    t = f * wp.dot(edge2, q)
    if u < 0.0 or u > 1.0 or v < 0.0 or u + v > 1.0 or not (t >= t_min):
        return wp.vec3(NO_HIT, u, v)
    return wp.vec3(t, u, v)


@wp.func
def intersect_triangle_watertight(
    origin: wp.vec3,
    kx: int,
    ky: int,
    kz: int,
    dz: float,
    sx: float,
    sy: float,
    a: wp.vec3,
    b: wp.vec3,
    c: wp.vec3,
    t_min: float,
):
    """``traverse.intersect_triangles_watertight``: shear into the ray's frame in float32, edge
    functions in float64 (exact products, exact signs). (t, u, v); t = NO_HIT on a miss."""
    ra = a - origin
    rb = b - origin
    rc = c - origin
    ax = wp.float64(ra[kx] - sx * ra[kz])
    ay = wp.float64(ra[ky] - sy * ra[kz])
    bx = wp.float64(rb[kx] - sx * rb[kz])
    by = wp.float64(rb[ky] - sy * rb[kz])
    cx = wp.float64(rc[kx] - sx * rc[kz])
    cy = wp.float64(rc[ky] - sy * rc[kz])
    U = cx * by - cy * bx
    V = ax * cy - ay * cx
    W = bx * ay - by * ax
    zero = wp.float64(0.0)
    if (U < zero or V < zero or W < zero) and (U > zero or V > zero or W > zero):
        return wp.vec3(NO_HIT, 0.0, 0.0)
    det = U + V + W
    if det == zero:
        return wp.vec3(NO_HIT, 0.0, 0.0)
    za = wp.float64(ra[kz] / dz)
    zb = wp.float64(rb[kz] / dz)
    zc = wp.float64(rc[kz] / dz)
    t = wp.float32((U * za + V * zb + W * zc) / det)
    if not (t >= t_min):
        return wp.vec3(NO_HIT, 0.0, 0.0)
    return wp.vec3(t, wp.float32(V / det), wp.float32(W / det))


@wp.func
def hit_record(found: bool, t: float, u: float, v: float, inst_prim: wp.uint32):
    """The 16-byte record; a miss is t = inf, u = v = 0, inst_prim = MISS."""
    hit = Hit()
    hit.t = NO_HIT
    hit.u = 0.0
    hit.v = 0.0
    hit.inst_prim = MISS
    if found:
        hit.t = t
        hit.u = u
        hit.v = v
        hit.inst_prim = inst_prim
    return hit


@wp.func
def test_leaf(
    tris: wp.array(dtype=Tri),
    tri_base: int,
    first: int,
    count: int,
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    t_best: float,
    found: int,
    variant: Variant,
):
    """Every triangle of a leaf, in slot order; returns (t, u, v, slot) of the first that
    reaches the smallest ``t`` that :func:`improves` on ``t_best`` (slot -1: none). ``found``:
    whether the ray has a hit already (else ``t_best`` is ``t_max``, inclusive)."""
    # the watertight test's ray frame: kz the dominant axis, kx and ky keeping the winding
    kz = int(0)
    if wp.abs(direction[1]) > wp.abs(direction[kz]):
        kz = 1
    if wp.abs(direction[2]) > wp.abs(direction[kz]):
        kz = 2
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    if direction[kz] < 0.0:
        swap = kx
        kx = ky
        ky = swap
    dz = direction[kz]
    sx = direction[kx] / dz
    sy = direction[ky] / dz
    best_u = float(0.0)
    best_v = float(0.0)
    best_slot = int(-1)
    for slot in range(first, first + count):
        tri = tris[tri_base + slot]
        tuv = wp.vec3()
        if variant.watertight != 0:
            tuv = intersect_triangle_watertight(
                origin, kx, ky, kz, dz, sx, sy, tri.vertex0, tri.vertex1, tri.vertex2, t_min
            )
        else:
            tuv = intersect_triangle(
                origin,
                direction,
                tri.vertex0,
                tri.vertex1,
                tri.vertex2,
                t_min,
                variant.det_epsilon,
                variant.two_sided,
            )
        if improves(tuv[0], t_best, found):
            t_best = tuv[0]
            best_u = tuv[1]
            best_v = tuv[2]
            best_slot = slot
            found = 1
    return t_best, best_u, best_v, best_slot


@wp.func
def visit_children(
    nodes: wp.array(dtype=Node),
    node_base: int,
    left: int,
    origin: wp.vec3,
    inv_direction: wp.vec3,
    t_min: float,
    t_best: float,
    far_scale: float,
    near_first: int,
    stack: wp.array(dtype=wp.int32),
    depth: int,
    overflow: wp.array(dtype=wp.int32),
):
    """An interior node: test both children, go to the near (or left) one that is hit, push the
    other if it is hit too. Returns (next node, stack depth, pop?)."""
    child0 = nodes[node_base + left]
    child1 = nodes[node_base + left + 1]
    d0 = intersect_box(
        origin, inv_direction, t_best, child0.aabb_min, child0.aabb_max, far_scale, t_min
    )
    d1 = intersect_box(
        origin, inv_direction, t_best, child1.aabb_min, child1.aabb_max, far_scale, t_min
    )
    if d0 < NO_HIT and d1 < NO_HIT:
        near = int(0)
        if near_first != 0 and d1 < d0:
            near = 1
        if depth < STACK_SIZE:
            stack[depth] = left + 1 - near
            depth += 1
        else:
            wp.atomic_add(overflow, 0, 1)
        return left + near, depth, False
    if d0 < NO_HIT:
        return left, depth, False
    if d1 < NO_HIT:
        return left + 1, depth, False
    return -1, depth, True


@wp.func
def pop_node(stack: wp.array(dtype=wp.int32), depth: int):
    """The next node from the stack, or -1 when it is empty (the ray is done)."""
    if depth == 0:
        return -1, depth
    return stack[depth - 1], depth - 1


@wp.func
def traverse_one(
    nodes: wp.array(dtype=Node),
    tris: wp.array(dtype=Tri),
    node_base: int,
    tri_base: int,
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    t_max: float,
    variant: Variant,
    near_first: int,
    any_hit: int,
    overflow: wp.array(dtype=wp.int32),
):
    """Walk one ray through the tree whose root is ``nodes[node_base]`` (its indices are
    relative to ``node_base`` and ``tri_base``: several BLAS share one array) over the interval
    ``t_min <= t <= t_max`` (``t_min`` already the variant's :func:`ray_start`);
    returns (t, u, v, slot, nodes visited, triangles tested), slot relative to ``tri_base``."""
    inv_direction = inverse_direction(direction)
    far_scale = variant.far_scale
    t_best = t_max
    hit_u = float(0.0)
    hit_v = float(0.0)
    hit_slot = int(-1)
    visited = int(0)
    tested = int(0)
    if wp.static(LOCAL_EMPTY):  # written before read: no zeroing
        stack = wp.empty(shape=STACK_SIZE, dtype=wp.int32)
    else:
        stack = wp.zeros(shape=STACK_SIZE, dtype=wp.int32)
    depth = int(0)

    # start at the root, if the ray hits its box
    node = int(-1)
    root = nodes[node_base]
    if (
        intersect_box(origin, inv_direction, t_best, root.aabb_min, root.aabb_max, far_scale, t_min)
        < NO_HIT
    ):
        node = 0
    while node >= 0:  # a loop over traversal steps
        visited += 1
        current = nodes[node_base + node]
        pop = False
        if current.tri_count > wp.uint32(0):
            # a leaf: test every triangle, keep the closest
            count = int(current.tri_count)
            tested += count
            t, u, v, slot = test_leaf(
                tris,
                tri_base,
                int(current.left_first),
                count,
                origin,
                direction,
                t_min,
                t_best,
                int(hit_slot >= 0),
                variant,
            )
            if slot >= 0:
                t_best = t
                hit_u = u
                hit_v = v
                hit_slot = slot
            pop = True
            if any_hit != 0 and hit_slot >= 0:  # a ray with a hit is done
                node = -1
                pop = False
        else:
            # an interior node: test both children, go to the first hit, push the other
            node, depth, pop = visit_children(
                nodes,
                node_base,
                int(current.left_first),
                origin,
                inv_direction,
                t_min,
                t_best,
                far_scale,
                near_first,
                stack,
                depth,
                overflow,
            )
        # pop; a ray with an empty stack is done
        if pop:
            node, depth = pop_node(stack, depth)
    return t_best, hit_u, hit_v, hit_slot, visited, tested


@wp.kernel
def closest_hit(
    nodes: wp.array(dtype=Node),
    tris: wp.array(dtype=Tri),
    tri_index: wp.array(dtype=wp.uint32),
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    t_min: wp.array(dtype=float),
    t_max: wp.array(dtype=float),
    variant: Variant,
    near_first: int,
    any_hit: int,
    counters: int,
    hits: wp.array(dtype=Hit),
    visited: wp.array(dtype=wp.int32),
    tested: wp.array(dtype=wp.int32),
    overflow: wp.array(dtype=wp.int32),
):
    """One thread per ray; writes the 16-byte hit record (inst_prim = triangle id, or MISS).

    ``tris`` holds the 48-byte ``Tri`` records in leaf order (``mesh.tri[tri_index]``), so a
    leaf's triangles are read in sequence; the triangle id comes from ``tri_index`` at the end.
    ``any_hit = 1`` stops at the first hit found (shadow rays).
    """
    i = wp.tid()
    t, u, v, slot, n_visited, n_tested = traverse_one(
        nodes,
        tris,
        0,
        0,
        origins[i],
        directions[i],
        ray_start(t_min[i], variant),
        t_max[i],
        variant,
        near_first,
        any_hit,
        overflow,
    )
    prim = MISS
    if slot >= 0:
        prim = tri_index[slot]
    hits[i] = hit_record(slot >= 0, t, u, v, prim)
    if counters != 0:
        visited[i] = n_visited
        tested[i] = n_tested


@wp.func
def trace_instanced_counted(
    tlas: wp.array(dtype=Node),
    inst_index: wp.array(dtype=wp.uint32),
    inst_blas: wp.array(dtype=wp.int32),
    inverses: wp.array(dtype=wp.mat44),
    blas_nodes: wp.array(dtype=Node),
    blas_tris: wp.array(dtype=Tri),
    node_base: wp.array(dtype=wp.int32),
    tri_base: wp.array(dtype=wp.int32),
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    t_max: float,
    variant: Variant,
    any_hit: int,
    overflow: wp.array(dtype=wp.int32),
):
    """TLAS + BLAS (stage 6) for one ray over ``t_min <= t <= t_max``: the TLAS is walked
    nearest box first; at a leaf every instance gets the ray in its object space
    (``wp.transform_point`` / ``wp.transform_vector`` with the inverse; the direction not
    renormalised, so ``t``, ``t_min`` and ``t_max`` keep their world meaning) and its BLAS is
    walked over ``[t_min, closest hit so far]``; its hit replaces the best by :func:`improves`
    (the first may equal ``t_max``, later ones only strictly nearer). The BLAS of all
    instances sit in ``blas_nodes``/``blas_tris`` at offsets ``node_base[b]``, ``tri_base[b]``.
    Mirrors ``bvhlab.tlas.intersect``. Returns (t, u, v, instance, slot, found, nodes visited,
    triangles tested); slot is relative to the BLAS's ``tri_base``."""
    inv_direction = inverse_direction(direction)
    far_scale = variant.far_scale
    t_start = ray_start(t_min, variant)
    t_best = t_max
    hit_u = float(0.0)
    hit_v = float(0.0)
    hit_inst = int(-1)
    hit_slot = int(-1)
    found = int(0)
    visited = int(0)
    tested = int(0)
    if wp.static(LOCAL_EMPTY):  # written before read: no zeroing
        stack = wp.empty(shape=STACK_SIZE, dtype=wp.int32)
    else:
        stack = wp.zeros(shape=STACK_SIZE, dtype=wp.int32)
    depth = int(0)
    node = int(-1)
    root = tlas[0]
    if (
        intersect_box(
            origin, inv_direction, t_best, root.aabb_min, root.aabb_max, far_scale, t_start
        )
        < NO_HIT
    ):
        node = 0
    while node >= 0:
        visited += 1
        current = tlas[node]
        pop = False
        if current.tri_count > wp.uint32(0):
            first = int(current.left_first)
            for slot in range(first, first + int(current.tri_count)):
                inst = int(inst_index[slot])
                m = inverses[inst]
                b = inst_blas[inst]
                t, u, v, blas_slot, n_visited, n_tested = traverse_one(
                    blas_nodes,
                    blas_tris,
                    node_base[b],
                    tri_base[b],
                    wp.transform_point(m, origin),
                    wp.transform_vector(m, direction),
                    t_start,
                    t_best,
                    variant,
                    1,
                    any_hit,
                    overflow,
                )
                visited += n_visited
                tested += n_tested
                if blas_slot >= 0 and improves(t, t_best, found):
                    t_best = t
                    hit_u = u
                    hit_v = v
                    hit_inst = inst
                    hit_slot = blas_slot
                    found = 1
            pop = True
            if any_hit != 0 and found != 0:
                node = -1
                pop = False
        else:
            node, depth, pop = visit_children(
                tlas,
                0,
                int(current.left_first),
                origin,
                inv_direction,
                t_start,
                t_best,
                far_scale,
                1,
                stack,
                depth,
                overflow,
            )
        if pop:
            node, depth = pop_node(stack, depth)
    return t_best, hit_u, hit_v, hit_inst, hit_slot, found, visited, tested


@wp.func
def trace_instanced(
    tlas: wp.array(dtype=Node),
    inst_index: wp.array(dtype=wp.uint32),
    inst_blas: wp.array(dtype=wp.int32),
    inverses: wp.array(dtype=wp.mat44),
    blas_nodes: wp.array(dtype=Node),
    blas_tris: wp.array(dtype=Tri),
    node_base: wp.array(dtype=wp.int32),
    tri_base: wp.array(dtype=wp.int32),
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    t_max: float,
    variant: Variant,
    any_hit: int,
    overflow: wp.array(dtype=wp.int32),
):
    """:func:`trace_instanced_counted` without the counters: (t, u, v, instance, slot, found)."""
    t, u, v, inst, slot, found, n_visited, n_tested = trace_instanced_counted(
        tlas,
        inst_index,
        inst_blas,
        inverses,
        blas_nodes,
        blas_tris,
        node_base,
        tri_base,
        origin,
        direction,
        t_min,
        t_max,
        variant,
        any_hit,
        overflow,
    )
    return t, u, v, inst, slot, found


@wp.kernel
def closest_hit_instanced(
    tlas: wp.array(dtype=Node),
    inst_index: wp.array(dtype=wp.uint32),
    inst_blas: wp.array(dtype=wp.int32),
    inverses: wp.array(dtype=wp.mat44),
    blas_nodes: wp.array(dtype=Node),
    blas_tris: wp.array(dtype=Tri),
    blas_tri_index: wp.array(dtype=wp.uint32),
    node_base: wp.array(dtype=wp.int32),
    tri_base: wp.array(dtype=wp.int32),
    prim_bits: int,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    t_min: wp.array(dtype=float),
    t_max: wp.array(dtype=float),
    variant: Variant,
    any_hit: int,
    counters: int,
    hits: wp.array(dtype=Hit),
    visited: wp.array(dtype=wp.int32),
    tested: wp.array(dtype=wp.int32),
    overflow: wp.array(dtype=wp.int32),
):
    """One thread per ray through :func:`trace_instanced_counted`; ``inst_prim`` packs the
    instance id above ``prim_bits`` bits of triangle id."""
    i = wp.tid()
    t, u, v, inst, slot, found, n_visited, n_tested = trace_instanced_counted(
        tlas,
        inst_index,
        inst_blas,
        inverses,
        blas_nodes,
        blas_tris,
        node_base,
        tri_base,
        origins[i],
        directions[i],
        t_min[i],
        t_max[i],
        variant,
        any_hit,
        overflow,
    )
    hit_id = wp.uint32(0)
    if found != 0:
        b = inst_blas[inst]
        hit_id = (wp.uint32(inst) << wp.uint32(prim_bits)) | blas_tri_index[tri_base[b] + slot]
    hits[i] = hit_record(found != 0, t, u, v, hit_id)
    if counters != 0:
        visited[i] = n_visited
        tested[i] = n_tested
