"""warp kernels that traverse the wide layouts of :mod:`bvhlab.wide`: closest hit and any hit.

Read this beside ``bvhlab.wide._traverse``: the same names, the same steps, the same order. The
numpy reference advances all rays one step at a time; here each thread walks one ray to the end.
One generic traversal (:func:`traverse_wide`) serves the three node types; what differs is how a
child is read, :func:`child_of`, one overload per node type:

* :class:`Node4` / :class:`Node8`: the child boxes as structure of arrays (``lo_x[k]`` ...),
  the child reference and the leaf count (128 / 256 bytes);
* :class:`NodeC`: the 80-byte compressed node; a child box is ``p + q * 2**(e - 127)``
  (``exp2`` looks the scale up: warp has no integer-to-float bit cast), an interior child's id
  is ``child_base`` plus the interior slots before it, a leaf's first triangle ``tri_base``
  plus the leaf triangles before it (the caller keeps both running counts).

The box and triangle tests are those of :mod:`bvhlab.kernels.traverse` (imported, not copied):
the robust default is watertight triangles with Ize's conservative slab test.
"""

from typing import Any

import warp as wp

from bvhlab.kernels.traverse import (
    LOCAL_EMPTY,
    MISS,
    NO_HIT,
    Hit,
    Tri,
    Variant,
    hit_record,
    intersect_box,
    inverse_direction,
    ray_start,
    test_leaf,
)

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

#: Entries of the per-thread stack (== bvhlab.wide.STACK_SIZE).
STACK_SIZE = 128
#: Most children of a node (the scratch arrays of one node visit).
MAX_WIDTH = 8

vec4i = wp.types.vector(length=4, dtype=wp.int32)
vec8f = wp.types.vector(length=8, dtype=wp.float32)
vec8i = wp.types.vector(length=8, dtype=wp.int32)
vec2ui = wp.types.vector(length=2, dtype=wp.uint32)
vec6ui = wp.types.vector(length=6, dtype=wp.uint32)


@wp.struct
class Node4:
    """``bvhlab.wide.wide_node_dtype(4)``: 128 bytes."""

    lo_x: wp.vec4
    lo_y: wp.vec4
    lo_z: wp.vec4
    hi_x: wp.vec4
    hi_y: wp.vec4
    hi_z: wp.vec4
    child: vec4i
    count: vec4i


@wp.struct
class Node8:
    """``bvhlab.wide.wide_node_dtype(8)``: 256 bytes."""

    lo_x: vec8f
    lo_y: vec8f
    lo_z: vec8f
    hi_x: vec8f
    hi_y: vec8f
    hi_z: vec8f
    child: vec8i
    count: vec8i


@wp.struct
class NodeC:
    """``bvhlab.wide.CWBVH_DTYPE``: 80 bytes, bytes packed little-endian into words."""

    p: wp.vec3
    e_imask: wp.uint32  # bytes: e_x, e_y, e_z, imask
    child_base: wp.uint32
    tri_base: wp.uint32
    meta: vec2ui  # 8 bytes: leaf triangle count per slot
    q_lo: vec6ui  # 24 bytes: [axis][slot]
    q_hi: vec6ui


@wp.func
def byte_at(word: wp.uint32, i: int):
    return int((word >> wp.uint32(8 * i)) & wp.uint32(255))


@wp.func
def node_scale(node: Node4, exp2: wp.array(dtype=float)):
    """The grid step of a compressed node's three axes, looked up once a node (1 for the
    uncompressed nodes)."""
    return wp.vec3(1.0, 1.0, 1.0)


@wp.func
def node_scale(node: Node8, exp2: wp.array(dtype=float)):  # noqa: F811
    return wp.vec3(1.0, 1.0, 1.0)


@wp.func
def node_scale(node: NodeC, exp2: wp.array(dtype=float)):  # noqa: F811
    return wp.vec3(
        exp2[byte_at(node.e_imask, 0)],
        exp2[byte_at(node.e_imask, 1)],
        exp2[byte_at(node.e_imask, 2)],
    )


@wp.func
def child_of(node: Node4, k: int, inner_before: int, tris_before: int, scale: wp.vec3):
    """(box lo, box hi, reference, leaf count) of slot ``k``; reference -1 for an empty slot."""
    lo = wp.vec3(node.lo_x[k], node.lo_y[k], node.lo_z[k])
    hi = wp.vec3(node.hi_x[k], node.hi_y[k], node.hi_z[k])
    return lo, hi, node.child[k], node.count[k]


@wp.func
def child_of(  # noqa: F811  (an overload for the 8-wide node)
    node: Node8, k: int, inner_before: int, tris_before: int, scale: wp.vec3
):
    lo = wp.vec3(node.lo_x[k], node.lo_y[k], node.lo_z[k])
    hi = wp.vec3(node.hi_x[k], node.hi_y[k], node.hi_z[k])
    return lo, hi, node.child[k], node.count[k]


@wp.func
def child_of(  # noqa: F811  (an overload for the compressed node)
    node: NodeC, k: int, inner_before: int, tris_before: int, scale: wp.vec3
):
    # byte k of axis a sits at index a * 8 + k: word a * 2 + k / 4, byte k % 4
    w = k // 4
    b = k % 4
    lo = wp.vec3(
        node.p[0] + float(byte_at(node.q_lo[w], b)) * scale[0],
        node.p[1] + float(byte_at(node.q_lo[2 + w], b)) * scale[1],
        node.p[2] + float(byte_at(node.q_lo[4 + w], b)) * scale[2],
    )
    hi = wp.vec3(
        node.p[0] + float(byte_at(node.q_hi[w], b)) * scale[0],
        node.p[1] + float(byte_at(node.q_hi[2 + w], b)) * scale[1],
        node.p[2] + float(byte_at(node.q_hi[4 + w], b)) * scale[2],
    )
    count = byte_at(node.meta[w], b)
    ref = int(-1)
    if (byte_at(node.e_imask, 3) >> k) & 1 != 0:
        ref = int(node.child_base) + inner_before
    elif count > 0:
        ref = int(node.tri_base) + tris_before
    return lo, hi, ref, count


def make_kernel(WIDTH: int):
    """The traversal and its kernel for nodes of ``WIDTH`` children: a Python constant, so warp
    unrolls the loops over a node's slots (the slot scratch then lives in registers)."""

    @wp.func
    def traverse_wide(
        nodes: wp.array(dtype=Any),
        tris: wp.array(dtype=Tri),
        exp2: wp.array(dtype=float),
        root_lo: wp.vec3,
        root_hi: wp.vec3,
        octant_order: int,
        origin: wp.vec3,
        direction: wp.vec3,
        t_min: float,
        t_max: float,
        variant: Variant,
        any_hit: int,
        overflow: wp.array(dtype=wp.int32),
    ):
        """Walk one ray over ``t_min <= t <= t_max`` (``t_min`` already the variant's
        ``ray_start``); returns (t, u, v, slot, nodes visited, triangles tested)."""
        inv_direction = inverse_direction(direction)
        far_scale = variant.far_scale
        ray_octant = int(0)
        if direction[0] < 0.0:
            ray_octant += 1
        if direction[1] < 0.0:
            ray_octant += 2
        if direction[2] < 0.0:
            ray_octant += 4
        t_best = t_max
        hit_u = float(0.0)
        hit_v = float(0.0)
        hit_slot = int(-1)
        visited = int(0)
        tested = int(0)
        if wp.static(LOCAL_EMPTY):  # written before read: no zeroing
            stack_node = wp.empty(shape=STACK_SIZE, dtype=wp.int32)
            stack_t = wp.empty(shape=STACK_SIZE, dtype=wp.float32)
        else:
            stack_node = wp.zeros(shape=STACK_SIZE, dtype=wp.int32)
            stack_t = wp.zeros(shape=STACK_SIZE, dtype=wp.float32)
        depth = int(0)
        dist = wp.zeros(shape=MAX_WIDTH, dtype=wp.float32)
        child_ref = wp.zeros(shape=MAX_WIDTH, dtype=wp.int32)
        count = wp.zeros(shape=MAX_WIDTH, dtype=wp.int32)
        visit = wp.zeros(shape=MAX_WIDTH, dtype=wp.int32)

        node = int(-1)
        if (
            intersect_box(origin, inv_direction, t_best, root_lo, root_hi, far_scale, t_min)
            < NO_HIT
        ):
            node = 0
        while node >= 0:
            visited += 1
            current = nodes[node]
            # all children's boxes against the closest hit so far
            scale = node_scale(current, exp2)
            inner_before = int(0)
            tris_before = int(0)
            # the hit children, in visit order, go to visit[0 .. n_hit): by distance (a stable
            # insertion as they are tested) or by the octant rule
            n_hit = int(0)
            for k in range(WIDTH):
                lo, hi, ref, n_tri = child_of(current, k, inner_before, tris_before, scale)
                d = float(NO_HIT)
                if ref >= 0:
                    d = intersect_box(origin, inv_direction, t_best, lo, hi, far_scale, t_min)
                    if n_tri == 0:
                        inner_before += 1
                tris_before += n_tri
                dist[k] = d
                child_ref[k] = ref
                count[k] = n_tri
                if octant_order == 0 and d < NO_HIT:
                    j = int(n_hit)
                    while j > 0:
                        if dist[visit[j - 1]] > d:
                            visit[j] = visit[j - 1]
                            j -= 1
                        else:
                            break
                    visit[j] = k
                    n_hit += 1
            if octant_order != 0:
                for i in range(WIDTH):
                    s = i ^ ray_octant
                    if dist[s] < NO_HIT:
                        visit[n_hit] = s
                        n_hit += 1
            # leaf children: their triangles, in visit order, each while it is still nearer
            done = bool(False)
            for i in range(n_hit):
                s = visit[i]
                if count[s] > 0 and dist[s] <= t_best and not done:
                    first = child_ref[s]
                    tested += count[s]
                    t, u, v, slot = test_leaf(
                        tris,
                        0,
                        first,
                        count[s],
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
                    if any_hit != 0 and hit_slot >= 0:
                        done = True
            # interior children: push in reverse visit order, so the first pops first
            if not done:
                for i in range(n_hit - 1, -1, -1):
                    s = visit[i]
                    if count[s] == 0:
                        if depth < STACK_SIZE:
                            stack_node[depth] = child_ref[s]
                            stack_t[depth] = dist[s]
                            depth += 1
                        else:
                            wp.atomic_add(overflow, 0, 1)
            elif done:
                depth = 0
            # pop the next entry the interval still reaches; empty stack: the ray is done
            node = int(-1)
            while depth > 0:
                depth -= 1
                if stack_t[depth] <= t_best:
                    node = stack_node[depth]
                    break
        return t_best, hit_u, hit_v, hit_slot, visited, tested

    @wp.kernel
    def closest_hit_wide(
        nodes: wp.array(dtype=Any),
        tris: wp.array(dtype=Tri),
        tri_index: wp.array(dtype=wp.uint32),
        exp2: wp.array(dtype=float),
        root_lo: wp.vec3,
        root_hi: wp.vec3,
        octant_order: int,
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        t_min: wp.array(dtype=float),
        t_max: wp.array(dtype=float),
        variant: Variant,
        any_hit: int,
        count: int,
        hits: wp.array(dtype=Hit),
        visited: wp.array(dtype=wp.int32),
        tested: wp.array(dtype=wp.int32),
        overflow: wp.array(dtype=wp.int32),
    ):
        """One thread per ray; the 16-byte hit record (``tris`` in wide leaf order, ids from
        ``tri_index`` at the end); ``any_hit = 1`` stops at the first hit (shadow rays)."""
        i = wp.tid()
        t, u, v, slot, n_visited, n_tested = traverse_wide(
            nodes,
            tris,
            exp2,
            root_lo,
            root_hi,
            octant_order,
            origins[i],
            directions[i],
            ray_start(t_min[i], variant),
            t_max[i],
            variant,
            any_hit,
            overflow,
        )
        prim = MISS
        if slot >= 0:
            prim = tri_index[slot]
        hits[i] = hit_record(slot >= 0, t, u, v, prim)
        if count != 0:
            visited[i] = n_visited
            tested[i] = n_tested

    return closest_hit_wide


#: One kernel a width; the 8-wide one serves the uncompressed and the compressed node.
closest_hit_4 = make_kernel(4)
closest_hit_8 = make_kernel(8)
wp.overload(closest_hit_4, {"nodes": wp.array(dtype=Node4)})
for _node in (Node8, NodeC):
    wp.overload(closest_hit_8, {"nodes": wp.array(dtype=_node)})
