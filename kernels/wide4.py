"""A warp kernel for the 4-wide layout (``bvh4`` of :mod:`bvhlab.wide`) that tests a node's four
child boxes at once, as 4-lane vector arithmetic.

The generic wide kernel (:mod:`bvhlab.kernels.wide`) reads a child's box, slab-tests it and
inserts it into the visit order, one child after the other: a visit is four scalar box tests in
a row. The :class:`~bvhlab.kernels.wide.Node4` record is already structure of arrays (its first
16 bytes are the four children's low x planes, then low y ...), so here each step of the slab
test is one 4-lane operation for all four children: ``(plane - origin_x) * inv_x`` is one
packed subtract and one packed multiply on the host.

The steps, their order and their arithmetic are those of the generic kernel and of the numpy
reference (``bvhlab.wide._traverse``), so the hits, the nodes visited and the triangles tested
are the same bit for bit (``tests/test_wide4.py``):

* :func:`enter_children` is ``intersect_box`` in four lanes: the near and far planes picked by
  the ray's signs (``inv < 0``: the high plane is the near one), the entry the running maximum
  ``near > t_near ? near : t_near`` from ``-inf`` and the exit the running minimum, slab x,
  then y, then z: a NaN distance (a ray in a face plane) is skipped as there, and the select is
  exactly the host's packed max/min (``wp.max`` follows C's ``fmax``, whose NaN rule costs
  extra compares); Ize's ``far_scale``, the interval's two ends and the empty slots (reference
  -1) are one mask per lane, a lane that misses gets ``NO_HIT``. It is a short native C++
  function (clang's vector types on the host, the same steps lane by lane on CUDA): warp's own
  array reads compute each word's address on its own (runtime strides, negative-index wrap),
  which keeps the host compiler from seeing four neighbouring words;
* the children are ordered by (distance, slot), the stable order of ``np.argsort`` (misses
  last), by a five-step sorting network without branches; a visit that hits one child needs no
  order, one that hits two one comparison;
* leaf children's triangles are tested in that order while each is still nearer than the
  closest hit; interior children are pushed in reverse order, except the nearest, which is
  taken next if the interval still reaches it (what pushing it and popping it would do).

With ``SLAB="bounded"`` (:func:`closest_hit_kernel`, made on demand) the lanes run the two-box
kernels' bounded slab test instead: one multiply-add a plane from the ray's two offsets
(:func:`bvhlab.kernels.twobox.bounded_offsets`), the interval folded into the min and max, which
never culls a box the ray enters within ``[t_min, t_best]``; everything else is the same walk. A
ray whose offsets are not finite (a direction component 0) keeps the exact test.

The triangles are stored in wide leaf order in the record the test reads
(:class:`~bvhlab.kernels.twobox.TriCorners` for the watertight test,
:class:`~bvhlab.kernels.twobox.TriEdges` for Möller–Trumbore: 36 bytes, no centroid; the two-box
layout's records), and the kernel is compiled once per triangle test (``wp.static``), so
neither test is a branch in the loop. A leaf child's triangles are tested four at a time in
packed lanes on the host (:func:`bvhlab.kernels.twobox.leaf_moller_packed`,
:func:`bvhlab.kernels.twobox.leaf_watertight_packed`: the scalar tests' operations lane by
lane, bit for bit, the early exits as masks); ``PACKED=False`` keeps the one-by-one tests for
benchmarks, and a CUDA thread runs the one-by-one tests.
"""

import warp as wp

from bvhlab.kernels.traverse import LOCAL_EMPTY, MISS, NO_HIT, Hit, hit_record, intersect_box
from bvhlab.kernels.twobox import (
    TriCorners,
    TriEdges,
    bounded_offsets,
    leaf_moller,
    leaf_moller_packed,
    leaf_watertight,
    leaf_watertight_packed,
)

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

#: Entries of the per-thread stack: half the generic kernel's, since the series' 4-wide trees
#: need about 26 (``WideBVH.stack_bound``) and a ray clears its stack before it starts; the
#: backend sends a deeper tree to the generic kernel.
STACK_SIZE = 64

#: The box tests (``make_closest_hit``'s ``SLAB``): ``"exact"``, the numpy reference's
#: arithmetic, and ``"bounded"``, the two-box kernels' bounded multiply-add test
#: (:func:`bvhlab.kernels.twobox.bounded_offsets`).
SLAB_TESTS = ("exact", "bounded")


#: A node as 32 words (``bvhlab.wide.wide_node_dtype(4)``): the child boxes' planes (low x, y,
#: z, high x, y, z; four words each), then the four references and the four leaf counts.
NODE_WORDS = wp.constant(32)
CHILD_WORD = wp.constant(24)
COUNT_WORD = wp.constant(28)

# The four lanes of intersect_box in C++ on the node's words. On the host (clang) the lanes are
# the compiler's 4-wide vectors: each line is one packed instruction for all four children
# (``a > b ? a : b`` is exactly x86's max, NaN rule included). A CUDA thread runs the same
# steps lane by lane. With ``bounded`` set, the planes' distances are the bounded test's
# multiply-adds (kernels.twobox.make_fma_enter_box) from the ray's two offsets, the interval
# folded into the min and max: the ray-constant flag is one predictable branch a visit.
_ENTER_CHILDREN = """
const float* w = boxes.data + 32 * (long long)node;
const int* ref = refs.data + 32 * (long long)node + 24;
const float t_best_far = t_best * far_scale;
// a negative direction component enters a slab at its high plane (rows 12-23 hold the high
// planes), so the near and far rows are picked once by the ray's signs: the same values as
// computing both planes' distances and choosing
const int near_x_row = negative[0] ? 12 : 0;
const int near_y_row = negative[1] ? 16 : 4;
const int near_z_row = negative[2] ? 20 : 8;
#if defined(__clang__) && !defined(__CUDA_ARCH__)
typedef float lanes __attribute__((vector_size(16)));
typedef int int_lanes __attribute__((vector_size(16)));
lanes plane_near_x, plane_near_y, plane_near_z, plane_far_x, plane_far_y, plane_far_z;
int_lanes child;
__builtin_memcpy(&plane_near_x, w + near_x_row, 16);
__builtin_memcpy(&plane_near_y, w + near_y_row, 16);
__builtin_memcpy(&plane_near_z, w + near_z_row, 16);
__builtin_memcpy(&plane_far_x, w + (12 - near_x_row), 16);
__builtin_memcpy(&plane_far_y, w + (20 - near_y_row), 16);
__builtin_memcpy(&plane_far_z, w + (28 - near_z_row), 16);
__builtin_memcpy(&child, ref, 16);
const lanes none = {no_hit, no_hit, no_hit, no_hit};
const lanes i_x = {inv_direction[0], inv_direction[0], inv_direction[0], inv_direction[0]};
const lanes i_y = {inv_direction[1], inv_direction[1], inv_direction[1], inv_direction[1]};
const lanes i_z = {inv_direction[2], inv_direction[2], inv_direction[2], inv_direction[2]};
lanes d;
if (bounded) {
    const lanes n_x = {near_offset[0], near_offset[0], near_offset[0], near_offset[0]};
    const lanes n_y = {near_offset[1], near_offset[1], near_offset[1], near_offset[1]};
    const lanes n_z = {near_offset[2], near_offset[2], near_offset[2], near_offset[2]};
    const lanes f_x = {far_offset[0], far_offset[0], far_offset[0], far_offset[0]};
    const lanes f_y = {far_offset[1], far_offset[1], far_offset[1], far_offset[1]};
    const lanes f_z = {far_offset[2], far_offset[2], far_offset[2], far_offset[2]};
    const lanes low = {t_min, t_min, t_min, t_min};
    const lanes high = {t_best, t_best, t_best, t_best};
    const lanes near_x = __builtin_elementwise_fma(plane_near_x, i_x, -n_x);
    const lanes near_y = __builtin_elementwise_fma(plane_near_y, i_y, -n_y);
    const lanes near_z = __builtin_elementwise_fma(plane_near_z, i_z, -n_z);
    const lanes far_x = __builtin_elementwise_fma(plane_far_x, i_x, -f_x);
    const lanes far_y = __builtin_elementwise_fma(plane_far_y, i_y, -f_y);
    const lanes far_z = __builtin_elementwise_fma(plane_far_z, i_z, -f_z);
    const lanes near_xy = near_x > near_y ? near_x : near_y;
    const lanes near_zl = near_z > low ? near_z : low;
    const lanes t_near = near_xy > near_zl ? near_xy : near_zl;
    const lanes far_xy = far_x < far_y ? far_x : far_y;
    const lanes far_zh = far_z < high ? far_z : high;
    const lanes t_far = far_xy < far_zh ? far_xy : far_zh;
    d = t_far >= t_near ? t_near : none;
} else {
    const lanes o_x = {origin[0], origin[0], origin[0], origin[0]};
    const lanes o_y = {origin[1], origin[1], origin[1], origin[1]};
    const lanes o_z = {origin[2], origin[2], origin[2], origin[2]};
    const lanes near_x = (plane_near_x - o_x) * i_x;
    const lanes near_y = (plane_near_y - o_y) * i_y;
    const lanes near_z = (plane_near_z - o_z) * i_z;
    const lanes far_x = (plane_far_x - o_x) * i_x;
    const lanes far_y = (plane_far_y - o_y) * i_y;
    const lanes far_z = (plane_far_z - o_z) * i_z;
    lanes t_near = near_x > -none ? near_x : -none;
    t_near = near_y > t_near ? near_y : t_near;
    t_near = near_z > t_near ? near_z : t_near;
    lanes t_far = far_x < none ? far_x : none;
    t_far = far_y < t_far ? far_y : t_far;
    t_far = far_z < t_far ? far_z : t_far;
    t_far = t_far * far_scale;
    d = t_far >= t_near ? t_near : none;
    d = t_near <= t_best_far ? d : none;
    d = t_far >= t_min ? d : none;
}
d = child >= 0 ? d : none;
return wp::vec_t<4, wp::float32>(d[0], d[1], d[2], d[3]);
#else
float dist[4];
for (int k = 0; k < 4; ++k) {
    const float plane_near_x = w[near_x_row + k];
    const float plane_near_y = w[near_y_row + k];
    const float plane_near_z = w[near_z_row + k];
    const float plane_far_x = w[12 - near_x_row + k];
    const float plane_far_y = w[20 - near_y_row + k];
    const float plane_far_z = w[28 - near_z_row + k];
    float d;
    if (bounded) {
        const float near_x = fmaf(plane_near_x, inv_direction[0], -near_offset[0]);
        const float near_y = fmaf(plane_near_y, inv_direction[1], -near_offset[1]);
        const float near_z = fmaf(plane_near_z, inv_direction[2], -near_offset[2]);
        const float far_x = fmaf(plane_far_x, inv_direction[0], -far_offset[0]);
        const float far_y = fmaf(plane_far_y, inv_direction[1], -far_offset[1]);
        const float far_z = fmaf(plane_far_z, inv_direction[2], -far_offset[2]);
        const float near_xy = near_x > near_y ? near_x : near_y;
        const float near_zl = near_z > t_min ? near_z : t_min;
        const float t_near = near_xy > near_zl ? near_xy : near_zl;
        const float far_xy = far_x < far_y ? far_x : far_y;
        const float far_zh = far_z < t_best ? far_z : t_best;
        const float t_far = far_xy < far_zh ? far_xy : far_zh;
        d = t_far >= t_near ? t_near : no_hit;
    } else {
        const float near_x = (plane_near_x - origin[0]) * inv_direction[0];
        const float near_y = (plane_near_y - origin[1]) * inv_direction[1];
        const float near_z = (plane_near_z - origin[2]) * inv_direction[2];
        const float far_x = (plane_far_x - origin[0]) * inv_direction[0];
        const float far_y = (plane_far_y - origin[1]) * inv_direction[1];
        const float far_z = (plane_far_z - origin[2]) * inv_direction[2];
        float t_near = near_x > -no_hit ? near_x : -no_hit;
        t_near = near_y > t_near ? near_y : t_near;
        t_near = near_z > t_near ? near_z : t_near;
        float t_far = far_x < no_hit ? far_x : no_hit;
        t_far = far_y < t_far ? far_y : t_far;
        t_far = far_z < t_far ? far_z : t_far;
        t_far = t_far * far_scale;
        d = t_far >= t_near ? t_near : no_hit;
        d = t_near <= t_best_far ? d : no_hit;
        d = t_far >= t_min ? d : no_hit;
    }
    dist[k] = ref[k] >= 0 ? d : no_hit;
}
return wp::vec_t<4, wp::float32>(dist[0], dist[1], dist[2], dist[3]);
#endif
"""


@wp.func_native(_ENTER_CHILDREN)
def enter_children_native(
    boxes: wp.array(dtype=float),
    refs: wp.array(dtype=wp.int32),
    node: int,
    origin: wp.vec3,
    near_offset: wp.vec3,
    far_offset: wp.vec3,
    inv_direction: wp.vec3,
    negative: wp.vec3i,
    far_scale: float,
    t_min: float,
    t_best: float,
    bounded: int,
    no_hit: float,
) -> wp.vec4: ...


@wp.func
def enter_children(
    boxes: wp.array(dtype=float),
    refs: wp.array(dtype=wp.int32),
    node: int,
    origin: wp.vec3,
    near_offset: wp.vec3,
    far_offset: wp.vec3,
    inv_direction: wp.vec3,
    negative: wp.vec3i,
    far_scale: float,
    t_min: float,
    t_best: float,
    bounded: int,
):
    """The entry distances of the four children of ``node`` (NO_HIT where the ray misses or the
    slot is empty). ``bounded = 0``: lane ``k`` is ``intersect_box`` on child ``k``, the same
    arithmetic in the same order (see the module docstring). ``bounded = 1``: the bounded slab
    test of the two-box kernels (``kernels.twobox.make_fma_enter_box``) from the offsets of
    ``kernels.twobox.bounded_offsets``, which never culls a box the ray enters within
    ``[t_min, t_best]``. ``boxes`` and ``refs`` are the node array seen as float32 and as int32
    words; ``negative`` the signs of ``inv_direction``."""
    return enter_children_native(
        boxes,
        refs,
        node,
        origin,
        near_offset,
        far_offset,
        inv_direction,
        negative,
        far_scale,
        t_min,
        t_best,
        bounded,
        NO_HIT,
    )


@wp.func
def order_pair(d_a: float, s_a: int, d_b: float, s_b: int):
    """One step of the sorting network: the pair in (distance, slot) order."""
    swap = int(d_b < d_a) | (int(d_b == d_a) & int(s_b < s_a))
    return (
        wp.where(swap != 0, d_b, d_a),
        wp.where(swap != 0, s_b, s_a),
        wp.where(swap != 0, d_a, d_b),
        wp.where(swap != 0, s_a, s_b),
    )


def make_closest_hit(WATERTIGHT: bool, SLAB: str = "exact", PACKED: bool = True):
    """The kernel for one triangle test and one slab test of :data:`SLAB_TESTS` (Python
    constants: the other tests are not compiled in); ``PACKED`` tests a leaf child's triangles
    four at a time in packed lanes on the host (the same results), ``PACKED=False`` one by one
    (for benchmarks)."""
    if SLAB not in SLAB_TESTS:
        raise ValueError(f"unknown slab test {SLAB!r}; choose from {', '.join(SLAB_TESTS)}")
    Tri = TriCorners if WATERTIGHT else TriEdges
    # the exact kernels are made at import, in this module; the bounded ones on demand, after
    # this module may have been loaded: in a module of their own, so this one is not rebuilt
    module = None
    if SLAB != "exact" or not PACKED:
        module = (
            f"{__name__}.{'watertight' if WATERTIGHT else 'moller'}_{SLAB}"
            f"{'' if PACKED else '_scalar_leaves'}"
        )
        wp.get_module(module).options.update({"enable_backward": False, "optimization_level": 3})

    def visit_leaf(
        tris: wp.array(dtype=Tri),
        first: int,
        count: int,
        origin: wp.vec3,
        direction: wp.vec3,
        t_min: float,
        det_epsilon: float,
        two_sided: int,
        any_hit: int,
        t_best: float,
        hit_u: float,
        hit_v: float,
        hit_slot: int,
    ):
        """A leaf child's ``count`` triangles from ``first`` with this kernel's test: the hit
        state kept or improved, ``(t_best, u, v, slot, done)``; ``done`` when an any-hit query
        found its hit."""
        t = float(0.0)
        u = float(0.0)
        v = float(0.0)
        slot = int(-1)
        found = int(hit_slot >= 0)
        if wp.static(WATERTIGHT):
            t, u, v, slot = wp.static(leaf_watertight_packed if PACKED else leaf_watertight)(
                tris, first, count, origin, direction, t_min, t_best, found
            )
        else:
            t, u, v, slot = wp.static(leaf_moller_packed if PACKED else leaf_moller)(
                tris, first, count, origin, direction, t_min, det_epsilon, two_sided, t_best, found
            )
        if slot >= 0:
            return t, u, v, slot, any_hit != 0
        return t_best, hit_u, hit_v, hit_slot, False

    visit_leaf = wp.func(visit_leaf, module=module)

    def walk(
        boxes: wp.array(dtype=float),
        refs: wp.array(dtype=wp.int32),
        tris: wp.array(dtype=Tri),
        root_lo: wp.vec3,
        root_hi: wp.vec3,
        origin: wp.vec3,
        direction: wp.vec3,
        t_min: float,
        t_max: float,
        det_epsilon: float,
        far_scale: float,
        two_sided: int,
        any_hit: int,
        overflow: wp.array(dtype=wp.int32),
    ):
        """One ray over ``t_min <= t <= t_max``: (t, u, v, slot, nodes visited, triangles
        tested)."""
        inv_direction = wp.vec3(1.0 / direction[0], 1.0 / direction[1], 1.0 / direction[2])
        negative = wp.vec3i(
            int(inv_direction[0] < 0.0), int(inv_direction[1] < 0.0), int(inv_direction[2] < 0.0)
        )
        t_best = t_max
        hit_u = float(0.0)
        hit_v = float(0.0)
        hit_slot = int(-1)
        n_visited = int(0)
        n_tested = int(0)
        # the bounded test's ray constants; a ray whose offsets are not finite (a direction
        # component 0) keeps the exact test
        near_offset = wp.vec3(0.0)
        far_offset = wp.vec3(0.0)
        bounded = int(0)
        if wp.static(SLAB == "bounded"):
            near_offset, far_offset, bounded = bounded_offsets(
                origin, inv_direction, root_lo, root_hi
            )
        if wp.static(LOCAL_EMPTY):  # written before read: no zeroing
            stack_node = wp.empty(shape=STACK_SIZE, dtype=wp.int32)
            stack_t = wp.empty(shape=STACK_SIZE, dtype=wp.float32)
        else:
            stack_node = wp.zeros(shape=STACK_SIZE, dtype=wp.int32)
            stack_t = wp.zeros(shape=STACK_SIZE, dtype=wp.float32)
        depth = int(0)

        node = int(-1)
        if (
            intersect_box(origin, inv_direction, t_best, root_lo, root_hi, far_scale, t_min)
            < NO_HIT
        ):
            node = 0
        while node >= 0:  # a loop over traversal steps
            n_visited += 1
            dist = enter_children(
                boxes,
                refs,
                node,
                origin,
                near_offset,
                far_offset,
                inv_direction,
                negative,
                far_scale,
                t_min,
                t_best,
                bounded,
            )
            n_hit = (
                int(dist[0] < NO_HIT)
                + int(dist[1] < NO_HIT)
                + int(dist[2] < NO_HIT)
                + int(dist[3] < NO_HIT)
            )
            done = bool(False)
            # the interior child to take next (the nearest hit one), as popping it would
            next_node = int(-1)
            next_t = float(0.0)
            if n_hit == 1:
                # one child hit (the commonest visit): nothing to order or push
                s = wp.where(
                    dist[0] < NO_HIT,
                    0,
                    wp.where(dist[1] < NO_HIT, 1, wp.where(dist[2] < NO_HIT, 2, 3)),
                )
                d = wp.where(
                    dist[0] < NO_HIT,
                    dist[0],
                    wp.where(
                        dist[1] < NO_HIT, dist[1], wp.where(dist[2] < NO_HIT, dist[2], dist[3])
                    ),
                )
                n_tri = refs[NODE_WORDS * node + COUNT_WORD + s]
                if n_tri == 0:
                    next_node = refs[NODE_WORDS * node + CHILD_WORD + s]
                    next_t = d
                elif d <= t_best:
                    n_tested += n_tri
                    t_best, hit_u, hit_v, hit_slot, done = visit_leaf(
                        tris, refs[NODE_WORDS * node + CHILD_WORD + s], n_tri, origin, direction,
                        t_min, det_epsilon, two_sided, any_hit, t_best, hit_u, hit_v, hit_slot,
                    )  # fmt: skip
            elif n_hit == 2:
                # two children hit (the next commonest visit): one comparison orders them (a
                # tie keeps slot order, as the network does)
                s_a = wp.where(dist[0] < NO_HIT, 0, wp.where(dist[1] < NO_HIT, 1, 2))
                s_b = wp.where(dist[3] < NO_HIT, 3, wp.where(dist[2] < NO_HIT, 2, 1))
                d_a = wp.where(s_a == 0, dist[0], wp.where(s_a == 1, dist[1], dist[2]))
                d_b = wp.where(s_b == 3, dist[3], wp.where(s_b == 2, dist[2], dist[1]))
                swap = d_b < d_a
                s0 = wp.where(swap, s_b, s_a)
                s1 = wp.where(swap, s_a, s_b)
                d0 = wp.where(swap, d_b, d_a)
                d1 = wp.where(swap, d_a, d_b)
                n0 = refs[NODE_WORDS * node + COUNT_WORD + s0]
                n1 = refs[NODE_WORDS * node + COUNT_WORD + s1]
                if n0 > 0 and d0 <= t_best:
                    n_tested += n0
                    t_best, hit_u, hit_v, hit_slot, done = visit_leaf(
                        tris, refs[NODE_WORDS * node + CHILD_WORD + s0], n0, origin, direction,
                        t_min, det_epsilon, two_sided, any_hit, t_best, hit_u, hit_v, hit_slot,
                    )  # fmt: skip
                if n1 > 0 and d1 <= t_best and not done:
                    n_tested += n1
                    t_best, hit_u, hit_v, hit_slot, done = visit_leaf(
                        tris, refs[NODE_WORDS * node + CHILD_WORD + s1], n1, origin, direction,
                        t_min, det_epsilon, two_sided, any_hit, t_best, hit_u, hit_v, hit_slot,
                    )  # fmt: skip
                if not done:
                    if n1 == 0:
                        next_node = refs[NODE_WORDS * node + CHILD_WORD + s1]
                        next_t = d1
                    if n0 == 0:
                        if next_node >= 0:
                            if depth < STACK_SIZE:
                                stack_node[depth] = next_node
                                stack_t[depth] = next_t
                                depth += 1
                            else:
                                wp.atomic_add(overflow, 0, 1)
                        next_node = refs[NODE_WORDS * node + CHILD_WORD + s0]
                        next_t = d0
            elif n_hit > 2:
                # the visit order: (distance, slot), the misses (NO_HIT) last
                d0, s0, d1, s1 = order_pair(dist[0], 0, dist[1], 1)
                d2, s2, d3, s3 = order_pair(dist[2], 2, dist[3], 3)
                d0, s0, d2, s2 = order_pair(d0, s0, d2, s2)
                d1, s1, d3, s3 = order_pair(d1, s1, d3, s3)
                d1, s1, d2, s2 = order_pair(d1, s1, d2, s2)
                visit_d = wp.vec4(d0, d1, d2, d3)
                visit_s = wp.vec4i(s0, s1, s2, s3)
                # leaf children: their triangles, in visit order, each while it is still nearer
                for i in range(4):
                    d = visit_d[i]
                    s = visit_s[i]
                    n_tri = refs[NODE_WORDS * node + COUNT_WORD + s]
                    if d < NO_HIT and n_tri > 0 and d <= t_best and not done:
                        n_tested += n_tri
                        t_best, hit_u, hit_v, hit_slot, done = visit_leaf(
                            tris, refs[NODE_WORDS * node + CHILD_WORD + s], n_tri, origin,
                            direction, t_min, det_epsilon, two_sided, any_hit, t_best, hit_u,
                            hit_v, hit_slot,
                        )  # fmt: skip
                # interior children: push in reverse visit order, so the first pops first;
                # the first (nearest) one is not pushed but taken next
                if not done:
                    for j in range(4):
                        i = 3 - j
                        s = visit_s[i]
                        if visit_d[i] < NO_HIT and refs[NODE_WORDS * node + COUNT_WORD + s] == 0:
                            if next_node >= 0:
                                if depth < STACK_SIZE:
                                    stack_node[depth] = next_node
                                    stack_t[depth] = next_t
                                    depth += 1
                                else:
                                    wp.atomic_add(overflow, 0, 1)
                            next_node = refs[NODE_WORDS * node + CHILD_WORD + s]
                            next_t = visit_d[i]
            if done:
                depth = 0
            # pop the next entry the interval still reaches; empty stack: the ray is done
            node = int(-1)
            if next_node >= 0 and next_t <= t_best:
                node = next_node
            while node < 0 and depth > 0:
                depth -= 1
                if stack_t[depth] <= t_best:
                    node = stack_node[depth]
                    break
        return t_best, hit_u, hit_v, hit_slot, n_visited, n_tested

    walk = wp.func(walk, module=module)

    def closest_hit4(
        boxes: wp.array(dtype=float),
        refs: wp.array(dtype=wp.int32),
        tris: wp.array(dtype=Tri),
        tri_index: wp.array(dtype=wp.uint32),
        root_lo: wp.vec3,
        root_hi: wp.vec3,
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        t_mins: wp.array(dtype=float),
        t_maxs: wp.array(dtype=float),
        det_epsilon: float,
        far_scale: float,
        two_sided: int,
        min_start: float,
        any_hit: int,
        counters: int,
        hits: wp.array(dtype=Hit),
        visited: wp.array(dtype=wp.int32),
        tested: wp.array(dtype=wp.int32),
        overflow: wp.array(dtype=wp.int32),
    ):
        """One thread per ray over ``max(t_min, min_start) <= t <= t_max``; writes the 16-byte
        hit record (inst_prim = ``tri_index[slot]``, or MISS) and, with ``counters``, the nodes
        visited and triangles tested; ``any_hit = 1`` stops at the first hit (shadow rays)."""
        i = wp.tid()
        t, u, v, slot, n_visited, n_tested = walk(
            boxes,
            refs,
            tris,
            root_lo,
            root_hi,
            origins[i],
            directions[i],
            wp.max(t_mins[i], min_start),
            t_maxs[i],
            det_epsilon,
            far_scale,
            two_sided,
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

    return wp.kernel(closest_hit4, module=module)


#: The kernel with the watertight test, and the one with Möller–Trumbore (the exact slab test).
closest_hit4_watertight = make_closest_hit(True)
closest_hit4_moller = make_closest_hit(False)
_made = {("exact", True): closest_hit4_watertight, ("exact", False): closest_hit4_moller}


def closest_hit_kernel(watertight: bool, slab: str = "exact", packed: bool = True):
    """The 4-wide vector kernel for one triangle test and one slab test of :data:`SLAB_TESTS`,
    made once (the exact ones with packed leaf tests at import); ``packed=False`` tests leaf
    triangles one by one (the same results; for benchmarks)."""
    key = (slab, bool(watertight)) if packed else (slab, bool(watertight), "scalar leaves")
    if key not in _made:
        _made[key] = make_closest_hit(bool(watertight), SLAB=slab, PACKED=packed)
    return _made[key]
