"""warp kernels over the two-box layout of :mod:`bvhlab.twobox`: closest hit and any hit.

The binary tree of :mod:`bvhlab.kernels.traverse`, stored the way Aila and Laine store it for
GPUs ("Understanding the Efficiency of Ray Traversal on GPUs", HPG 2009; tinybvh's ``BVH_GPU``):
a 64-byte :class:`TwoBoxNode` per *interior* node holds the boxes of both its children, each
with a reference (a node, or a leaf's first triangle and count). One visit is one fetch: both
child boxes are tested, the ray goes on to the near one and pushes only the far one; a leaf is
never fetched as a node, its triangles are read straight from the reference.

The steps, their order and their arithmetic are those of ``traverse_one`` and so of the numpy
reference (:mod:`bvhlab.traverse`): the root box first; at an interior node both children are
slab-tested against the closest hit so far (Ize's ``far_scale`` included), the near (or left)
one that is hit is next, the other one pushed; a leaf's triangles are tested in slot order and
a hit replaces the best so far by ``improves``. So the hits are the same bit for bit, and the
counters count the same nodes (a leaf reached counts as a visit, as in the 32-byte layout).

What differs is the cost of a step:

* one 64-byte read per interior node (the 32-byte layout reads the node, then both children);
* the triangles in leaf order in the record the test reads (:class:`TriEdges`, vertex 0 and
  the two edges, for Möller–Trumbore; the three corners, :class:`TriCorners`, for the
  watertight test): 36 bytes, no centroid;
* the kernel is compiled per triangle test and per ray octant (``wp.static``): one kernel per
  test, and in it one traversal per octant, in which each slab's near plane is known while
  warp generates the code (tinybvh specialises its scalar traversal the same way); a ray picks
  its octant's traversal once. The reciprocal direction is computed once a ray; the watertight
  test's axes and shear once a leaf, as in the 32-byte kernel (kept through the whole
  traversal, they would hold registers that the box tests need);
* the slab test computes both planes' distances and takes the near one without branches (the
  same values as choosing the plane first);
* the stack holds (reference, count) pairs, so a popped leaf is tested without a fetch.

A kernel can also be compiled with another slab test (:func:`closest_hit_kernel`): the
*bounded* one (:func:`make_fma_enter_box`, ``slab="bounded"`` in the backend) computes each
plane's distance in one fused multiply-add, as tinybvh does, from per-ray offsets moved by a
bound of every rounding (:func:`bounded_offsets`), so it never culls a box the ray enters; its
walk also keeps each pushed child's entry distance and drops a popped child that the closest
hit found since is nearer than. Its hits agree with the oracle but are not the reference's bit
for bit (ties, counters). The *fused* one is tinybvh's test unchanged, for the benchmark that
measures what the exactness costs.

The constants and the box test's semantics come from :mod:`bvhlab.kernels.traverse`. One source
serves CPU and CUDA.
"""

import warp as wp

from bvhlab.kernels.traverse import LOCAL_EMPTY, MISS, NO_HIT, STACK_SIZE, Hit, hit_record

wp.set_module_options({"enable_backward": False, "optimization_level": 3})

#: The slab tests a kernel can be compiled with: the numpy reference's arithmetic, tinybvh's
#: fused one (the benchmark's experiment), and the fused one bounded (:func:`bounded_offsets`).
SLAB_TESTS = ("exact", "fused", "bounded")
#: The bounded test's pad on ``p = origin * inv`` (:func:`bounded_offsets`), in units of
#: float32's rounding (2**-24): 5 on ``|p|``, 3 on ``extent * |inv|``, and an absolute one below
#: the normal range (where a flushed result can be 2**-126 off).
BOUNDED_PAD_ORIGIN = wp.constant(5.0 * 2.0**-24)
BOUNDED_PAD_EXTENT = wp.constant(3.0 * 2.0**-24)
BOUNDED_PAD_ABSOLUTE = wp.constant(2.0**-124)


@wp.struct
class TwoBoxNode:
    """``bvhlab.twobox.TWOBOX_DTYPE``: 64 bytes, the two children of one interior node.

    ``*_ref`` is a node index when ``*_count`` is 0, else the leaf's first triangle slot."""

    left_min: wp.vec3
    left_ref: wp.int32
    left_max: wp.vec3
    left_count: wp.int32
    right_min: wp.vec3
    right_ref: wp.int32
    right_max: wp.vec3
    right_count: wp.int32


@wp.struct
class TriEdges:
    """Möller–Trumbore's record: vertex 0 and the edges ``v1 - v0``, ``v2 - v0`` (float32, as
    the 32-byte layout's kernel computes them)."""

    vertex0: wp.vec3
    edge1: wp.vec3
    edge2: wp.vec3


@wp.struct
class TriCorners:
    """The watertight test's record: the three corners."""

    vertex0: wp.vec3
    vertex1: wp.vec3
    vertex2: wp.vec3


@wp.func
def pick(v: wp.vec3, k: int):
    """``v[k]`` for a ``k`` fixed per ray, as selects (no indexed load through memory)."""
    return wp.where(k == 0, v[0], wp.where(k == 1, v[1], v[2]))


# fmaf: one rounding for a * b + c (tinybvh's slab test); only the fused experiment uses it
_FMA = """#if defined(__CUDA_ARCH__)
return __fmaf_rn(a, b, c);
#else
return __builtin_fmaf(a, b, c);
#endif
"""


@wp.func_native(_FMA)
def fused_multiply_add(a: float, b: float, c: float) -> float: ...


def make_fma_enter_box(OCTANT: int, module: str | None = None):
    """The slab test with one fused multiply-add a plane, ``plane * inv - offset``, from two
    per-ray offsets (near planes, far planes) and the ray's interval folded into the min and
    max trees, as tinybvh's test is: six multiply-adds and one comparison a box. With both
    offsets ``origin * inv`` (rounded once a ray) it is tinybvh's test (``SLAB="fused"``): far
    from the world's origin that rounding is larger than a distance's own, so it culls boxes
    the ray enters. With the offsets of :func:`bounded_offsets` (``SLAB="bounded"``) the near
    planes' offset is moved up and the far planes' down by more than every rounding of a
    distance, so a box that the ray enters within ``[t_min, t_best]`` is never culled,
    wherever the ray starts. For one octant (``OCTANT`` >= 0) only."""
    flip = (OCTANT & 1, (OCTANT >> 1) & 1, OCTANT >> 2)

    def fma_enter_box(
        near_offset: wp.vec3,
        far_offset: wp.vec3,
        inv_direction: wp.vec3,
        negative: wp.vec3i,
        box_min: wp.vec3,
        box_max: wp.vec3,
        far_scale: float,
        t_min: float,
        t_best: float,
    ):
        near_plane = wp.vec3(
            wp.where(wp.static(flip[0]) != 0, box_max[0], box_min[0]),
            wp.where(wp.static(flip[1]) != 0, box_max[1], box_min[1]),
            wp.where(wp.static(flip[2]) != 0, box_max[2], box_min[2]),
        )
        far_plane = wp.vec3(
            wp.where(wp.static(flip[0]) != 0, box_min[0], box_max[0]),
            wp.where(wp.static(flip[1]) != 0, box_min[1], box_max[1]),
            wp.where(wp.static(flip[2]) != 0, box_min[2], box_max[2]),
        )
        n0 = fused_multiply_add(near_plane[0], inv_direction[0], -near_offset[0])
        n1 = fused_multiply_add(near_plane[1], inv_direction[1], -near_offset[1])
        n2 = fused_multiply_add(near_plane[2], inv_direction[2], -near_offset[2])
        f0 = fused_multiply_add(far_plane[0], inv_direction[0], -far_offset[0])
        f1 = fused_multiply_add(far_plane[1], inv_direction[1], -far_offset[1])
        f2 = fused_multiply_add(far_plane[2], inv_direction[2], -far_offset[2])
        a = wp.where(n0 > n1, n0, n1)
        b = wp.where(n2 > t_min, n2, t_min)
        t_near = wp.where(a > b, a, b)
        c = wp.where(f0 < f1, f0, f1)
        d = wp.where(f2 < t_best, f2, t_best)
        t_far = wp.where(c < d, c, d)
        return wp.where(t_far >= t_near, t_near, NO_HIT)

    return wp.func(fma_enter_box, module=module)


@wp.func
def bounded_offsets(origin: wp.vec3, inv_direction: wp.vec3, root_min: wp.vec3, root_max: wp.vec3):
    """The bounded slab test's ray constants: (near offset, far offset, usable).

    Per axis, with ``p = origin * inv`` (rounded), ``extent`` the root box's largest absolute
    coordinate (every plane of the tree lies within it) and ``u = 2**-24``, float32's rounding:
    ``|p| + extent * |inv|`` bounds every distance ``(plane - origin) * inv`` and the
    multiply-add's result, so the near distance's roundings (``p``'s, ``u |p|``; the
    multiply-add's and the reciprocal's, ``u`` of that bound each; the offset's own sum, ``u
    |p|``) add up to less than ``4 u |p| + 2 u extent |inv|``. The offsets are ``p`` moved by
    ``pad = 5 u |p| + 3 u extent |inv| + 2**-124`` (the last term for results below the normal
    range): up for the near planes, down for the far ones. So the near distance is never above
    the exact ``(plane - origin) / direction`` and the far one never below it, and a box grows
    by up to five units in the last place of the ray's origin and three of the scene's extent.
    ``usable`` is 0 where a reciprocal or an offset is not finite (a direction component 0, or
    too small to invert): such a ray takes the exact walk."""
    product = wp.cw_mul(origin, inv_direction)
    near_offset = wp.vec3(0.0)
    far_offset = wp.vec3(0.0)
    usable = int(1)
    for k in range(3):
        extent = wp.max(wp.abs(root_min[k]), wp.abs(root_max[k]))
        pad = (
            wp.abs(product[k]) * BOUNDED_PAD_ORIGIN
            + extent * wp.abs(inv_direction[k]) * BOUNDED_PAD_EXTENT
            + BOUNDED_PAD_ABSOLUTE
        )
        near_offset[k] = product[k] + pad
        far_offset[k] = product[k] - pad
        if not (wp.abs(near_offset[k]) < NO_HIT and wp.abs(far_offset[k]) < NO_HIT):
            usable = 0
        if not (wp.abs(inv_direction[k]) < NO_HIT):
            usable = 0
    return near_offset, far_offset, usable


def make_enter_box(OCTANT: int, module: str | None = None):
    """The slab test of ``traverse.intersect_box`` for rays of one octant (``OCTANT`` bit k set:
    direction k negative, a Python constant, so the near planes are chosen while warp generates
    the code), or for any ray (``OCTANT = -1``: the planes chosen by ``negative``, per ray).
    Entry distance or NO_HIT, the same arithmetic: both planes' distances are computed and the
    near one taken (the same values as choosing the plane first), without branches;
    ``t_best_far`` is ``t_best * far_scale``, computed once per visit."""

    def enter_box(
        origin: wp.vec3,
        unused: wp.vec3,
        inv_direction: wp.vec3,
        negative: wp.vec3i,
        box_min: wp.vec3,
        box_max: wp.vec3,
        far_scale: float,
        t_min: float,
        t_best_far: float,
    ):
        t_lo = wp.cw_mul(box_min - origin, inv_direction)
        t_hi = wp.cw_mul(box_max - origin, inv_direction)
        flip = negative
        if wp.static(OCTANT >= 0):
            flip = wp.vec3i(
                wp.static(OCTANT & 1), wp.static((OCTANT >> 1) & 1), wp.static(OCTANT >> 2)
            )
        t_near = -NO_HIT
        t_far = NO_HIT
        for k in range(3):  # the three slabs (unrolled); ``t > t_near`` skips a NaN
            near = wp.where(flip[k] != 0, t_hi[k], t_lo[k])
            far = wp.where(flip[k] != 0, t_lo[k], t_hi[k])
            t_near = wp.where(near > t_near, near, t_near)
            t_far = wp.where(far < t_far, far, t_far)
        t_far = t_far * far_scale
        ok = int(t_far >= t_near) & int(t_near <= t_best_far) & int(t_far >= t_min)
        return wp.where(ok != 0, t_near, NO_HIT)

    return wp.func(enter_box, module=module)


@wp.func
def watertight_frame(direction: wp.vec3):
    """The watertight test's ray frame (``traverse.intersect_triangles_watertight``): kz the
    dominant axis, kx and ky keeping the winding, and the shear: (kx, ky, kz, dz, sx, sy)."""
    kz = int(0)
    if wp.abs(direction[1]) > wp.abs(direction[kz]):
        kz = 1
    if wp.abs(direction[2]) > wp.abs(direction[kz]):
        kz = 2
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    if pick(direction, kz) < 0.0:
        kx_was = kx
        kx = ky
        ky = kx_was
    dz = pick(direction, kz)
    return kx, ky, kz, dz, pick(direction, kx) / dz, pick(direction, ky) / dz


@wp.func
def leaf_watertight(
    tris: wp.array(dtype=TriCorners),
    first: int,
    count: int,
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    t_best: float,
    found: int,
):
    """``traverse.test_leaf`` with ``intersect_triangle_watertight``: (t, u, v, slot). The
    ray's frame is worked out here, once a leaf, as the binary kernel does: kept through the
    whole traversal it would hold six registers that the box tests need."""
    kx, ky, kz, dz, sx, sy = watertight_frame(direction)
    best_u = float(0.0)
    best_v = float(0.0)
    best_slot = int(-1)
    zero = wp.float64(0.0)
    for slot in range(first, first + count):
        tri = tris[slot]
        ra = tri.vertex0 - origin
        rb = tri.vertex1 - origin
        rc = tri.vertex2 - origin
        ra_z = pick(ra, kz)
        rb_z = pick(rb, kz)
        rc_z = pick(rc, kz)
        ax = wp.float64(pick(ra, kx) - sx * ra_z)
        ay = wp.float64(pick(ra, ky) - sy * ra_z)
        bx = wp.float64(pick(rb, kx) - sx * rb_z)
        by = wp.float64(pick(rb, ky) - sy * rb_z)
        cx = wp.float64(pick(rc, kx) - sx * rc_z)
        cy = wp.float64(pick(rc, ky) - sy * rc_z)
        U = cx * by - cy * bx
        V = ax * cy - ay * cx
        W = bx * ay - by * ax
        if (U < zero or V < zero or W < zero) and (U > zero or V > zero or W > zero):
            continue
        det = U + V + W
        if det == zero:
            continue
        za = wp.float64(ra_z / dz)
        zb = wp.float64(rb_z / dz)
        zc = wp.float64(rc_z / dz)
        t = wp.float32((U * za + V * zb + W * zc) / det)
        if not (t >= t_min):
            continue
        if t < t_best or (found == 0 and t <= t_best):  # improves (t is finite here)
            t_best = t
            best_u = wp.float32(V / det)
            best_v = wp.float32(W / det)
            best_slot = slot
            found = 1
    return t_best, best_u, best_v, best_slot


@wp.func
def leaf_moller(
    tris: wp.array(dtype=TriEdges),
    first: int,
    count: int,
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    det_epsilon: float,
    two_sided: int,
    t_best: float,
    found: int,
):
    """``traverse.test_leaf`` with ``intersect_triangle`` on precomputed edges: the same
    products in the same order; a test stops at the first bound it fails."""
    best_u = float(0.0)
    best_v = float(0.0)
    best_slot = int(-1)
    for slot in range(first, first + count):
        tri = tris[slot]
        edge1 = tri.edge1
        edge2 = tri.edge2
        h = wp.cross(direction, edge2)
        det = wp.dot(edge1, h)
        if two_sided != 0:
            if (det > -det_epsilon and det < det_epsilon) or det == 0.0:
                continue
        elif wp.abs(det) < det_epsilon or det == 0.0:
            continue
        f = 1.0 / det
        s = origin - tri.vertex0
        u = f * wp.dot(s, h)
        q = wp.cross(s, edge1)
        v = f * wp.dot(direction, q)
        t = f * wp.dot(edge2, q)
        miss = int(u < 0.0) | int(u > 1.0) | int(v < 0.0) | int(u + v > 1.0)
        if miss != 0 or not (t >= t_min):
            continue
        if t < NO_HIT and (t < t_best or (found == 0 and t <= t_best)):  # improves
            t_best = t
            best_u = u
            best_v = v
            best_slot = slot
            found = 1
    return t_best, best_u, best_v, best_slot


#: What a packed leaf test returns in its last lane where it did not run (a CUDA thread): the
#: caller then runs the scalar test.
NOT_PACKED = wp.constant(-2.0)

# Möller–Trumbore on a leaf's triangles four at a time, in the host compiler's 4-wide vectors:
# lane k is triangle ``first + g + k`` (a short group repeats its first triangle in the spare
# lanes, which are masked off). Each line is one packed operation on the products and sums of
# ``leaf_moller``, in the same order, so every lane's det, u, v and t are the scalar test's bit
# for bit; the early exits become masks, and the lanes are then taken in slot order with the
# scalar test's rule for an improving hit. Returns (t_best, u, v, offset of the hit from
# ``first`` or -1); on CUDA it returns NOT_PACKED in the last lane at once. The bvh4 vector
# kernel tests its leaf children with it; the two-box walks keep the scalar tests (their leaf
# is a step of its own, and the packed test inlined into each of the nine walks made them
# slower).
_LEAF_MOLLER_PACKED = """
#if defined(__clang__) && !defined(__CUDA_ARCH__)
typedef float lanes __attribute__((vector_size(16)));
typedef int int_lanes __attribute__((vector_size(16)));
float best_t = t_best, best_u = 0.0f, best_v = 0.0f;
int best_offset = -1;
int have = found;
const lanes d_x = {direction[0], direction[0], direction[0], direction[0]};
const lanes d_y = {direction[1], direction[1], direction[1], direction[1]};
const lanes d_z = {direction[2], direction[2], direction[2], direction[2]};
const lanes o_x = {origin[0], origin[0], origin[0], origin[0]};
const lanes o_y = {origin[1], origin[1], origin[1], origin[1]};
const lanes o_z = {origin[2], origin[2], origin[2], origin[2]};
const lanes eps = {det_epsilon, det_epsilon, det_epsilon, det_epsilon};
const lanes low = {t_min, t_min, t_min, t_min};
const lanes zero = {0.0f, 0.0f, 0.0f, 0.0f};
const lanes one = {1.0f, 1.0f, 1.0f, 1.0f};
for (int g = 0; g < count; g += 4) {
    const int n = count - g < 4 ? count - g : 4;
    lanes v0_x, v0_y, v0_z, e1_x, e1_y, e1_z, e2_x, e2_y, e2_z;
    for (int k = 0; k < 4; ++k) {
        const auto& tri = tris.data[first + g + (k < n ? k : 0)];
        v0_x[k] = tri.vertex0[0]; v0_y[k] = tri.vertex0[1]; v0_z[k] = tri.vertex0[2];
        e1_x[k] = tri.edge1[0]; e1_y[k] = tri.edge1[1]; e1_z[k] = tri.edge1[2];
        e2_x[k] = tri.edge2[0]; e2_y[k] = tri.edge2[1]; e2_z[k] = tri.edge2[2];
    }
    // h = cross(direction, edge2), det = dot(edge1, h)
    const lanes h_x = d_y * e2_z - d_z * e2_y;
    const lanes h_y = d_z * e2_x - d_x * e2_z;
    const lanes h_z = d_x * e2_y - d_y * e2_x;
    const lanes det = e1_x * h_x + e1_y * h_y + e1_z * h_z;
    int_lanes skip;
    if (two_sided != 0) {
        skip = ((det > -eps) & (det < eps)) | (det == zero);
    } else {
        skip = (__builtin_elementwise_abs(det) < eps) | (det == zero);
    }
    const lanes f = one / det;
    // s = origin - vertex0, u = f dot(s, h), q = cross(s, edge1), v = f dot(direction, q),
    // t = f dot(edge2, q)
    const lanes s_x = o_x - v0_x;
    const lanes s_y = o_y - v0_y;
    const lanes s_z = o_z - v0_z;
    const lanes u = f * (s_x * h_x + s_y * h_y + s_z * h_z);
    const lanes q_x = s_y * e1_z - s_z * e1_y;
    const lanes q_y = s_z * e1_x - s_x * e1_z;
    const lanes q_z = s_x * e1_y - s_y * e1_x;
    const lanes v = f * (d_x * q_x + d_y * q_y + d_z * q_z);
    const lanes t = f * (e2_x * q_x + e2_y * q_y + e2_z * q_z);
    const int_lanes miss = (u < zero) | (u > one) | (v < zero) | (u + v > one);
    const int_lanes hit = ~skip & ~miss & (t >= low);
    for (int k = 0; k < n; ++k) {  // slot order, the scalar test's rule
        if (hit[k] && t[k] < no_hit && (t[k] < best_t || (have == 0 && t[k] <= best_t))) {
            best_t = t[k];
            best_u = u[k];
            best_v = v[k];
            best_offset = g + k;
            have = 1;
        }
    }
}
return wp::vec_t<4, wp::float32>(best_t, best_u, best_v, (float)best_offset);
#else
return wp::vec_t<4, wp::float32>(t_best, 0.0f, 0.0f, not_packed);
#endif
"""


@wp.func_native(_LEAF_MOLLER_PACKED)
def leaf_moller_packed_native(
    tris: wp.array(dtype=TriEdges),
    first: int,
    count: int,
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    det_epsilon: float,
    two_sided: int,
    t_best: float,
    found: int,
    no_hit: float,
    not_packed: float,
) -> wp.vec4: ...


@wp.func
def leaf_moller_packed(
    tris: wp.array(dtype=TriEdges),
    first: int,
    count: int,
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    det_epsilon: float,
    two_sided: int,
    t_best: float,
    found: int,
):
    """:func:`leaf_moller`'s (t, u, v, slot), bit for bit, four triangles at a time in packed
    lanes on the host (a leaf's triangles are tested without a branch a triangle); a CUDA
    thread runs :func:`leaf_moller` itself."""
    r = leaf_moller_packed_native(
        tris, first, count, origin, direction, t_min, det_epsilon, two_sided, t_best, found,
        NO_HIT, NOT_PACKED,
    )  # fmt: skip
    if r[3] == NOT_PACKED:
        return leaf_moller(
            tris, first, count, origin, direction, t_min, det_epsilon, two_sided, t_best, found
        )
    slot = int(-1)
    if r[3] >= 0.0:
        slot = first + int(r[3])
    return r[0], r[1], r[2], slot


# The watertight test on a leaf's triangles four at a time, as _LEAF_MOLLER_PACKED does for
# Möller–Trumbore: the float32 shear in 4-wide float lanes, the edge functions, their sum and
# the distance in 4-wide double lanes, each the scalar test's operation in the same order.
_LEAF_WATERTIGHT_PACKED = """
#if defined(__clang__) && !defined(__CUDA_ARCH__)
typedef float lanes __attribute__((vector_size(16)));
typedef int int_lanes __attribute__((vector_size(16)));
typedef double wide_lanes __attribute__((vector_size(32)));
typedef long long wide_int_lanes __attribute__((vector_size(32)));
float best_t = t_best, best_u = 0.0f, best_v = 0.0f;
int best_offset = -1;
int have = found;
const lanes o_x = {origin[0], origin[0], origin[0], origin[0]};
const lanes o_y = {origin[1], origin[1], origin[1], origin[1]};
const lanes o_z = {origin[2], origin[2], origin[2], origin[2]};
const lanes shear_x = {sx, sx, sx, sx};
const lanes shear_y = {sy, sy, sy, sy};
const lanes dir_z = {dz, dz, dz, dz};
const lanes low = {t_min, t_min, t_min, t_min};
const wide_lanes zero = {0.0, 0.0, 0.0, 0.0};
for (int g = 0; g < count; g += 4) {
    const int n = count - g < 4 ? count - g : 4;
    lanes a_x, a_y, a_z, b_x, b_y, b_z, c_x, c_y, c_z;
    for (int k = 0; k < 4; ++k) {
        const auto& tri = tris.data[first + g + (k < n ? k : 0)];
        a_x[k] = tri.vertex0[0]; a_y[k] = tri.vertex0[1]; a_z[k] = tri.vertex0[2];
        b_x[k] = tri.vertex1[0]; b_y[k] = tri.vertex1[1]; b_z[k] = tri.vertex1[2];
        c_x[k] = tri.vertex2[0]; c_y[k] = tri.vertex2[1]; c_z[k] = tri.vertex2[2];
    }
    // the corners relative to the origin, then each picked by the frame's axes
    const lanes ra_x = a_x - o_x, ra_y = a_y - o_y, ra_z = a_z - o_z;
    const lanes rb_x = b_x - o_x, rb_y = b_y - o_y, rb_z = b_z - o_z;
    const lanes rc_x = c_x - o_x, rc_y = c_y - o_y, rc_z = c_z - o_z;
#define PICK(v, k) ((k) == 0 ? v##_x : ((k) == 1 ? v##_y : v##_z))
    const lanes ra_k = PICK(ra, kz), rb_k = PICK(rb, kz), rc_k = PICK(rc, kz);
    const wide_lanes ax = __builtin_convertvector(PICK(ra, kx) - shear_x * ra_k, wide_lanes);
    const wide_lanes ay = __builtin_convertvector(PICK(ra, ky) - shear_y * ra_k, wide_lanes);
    const wide_lanes bx = __builtin_convertvector(PICK(rb, kx) - shear_x * rb_k, wide_lanes);
    const wide_lanes by = __builtin_convertvector(PICK(rb, ky) - shear_y * rb_k, wide_lanes);
    const wide_lanes cx = __builtin_convertvector(PICK(rc, kx) - shear_x * rc_k, wide_lanes);
    const wide_lanes cy = __builtin_convertvector(PICK(rc, ky) - shear_y * rc_k, wide_lanes);
#undef PICK
    const wide_lanes U = cx * by - cy * bx;
    const wide_lanes V = ax * cy - ay * cx;
    const wide_lanes W = bx * ay - by * ax;
    const wide_int_lanes mixed = ((U < zero) | (V < zero) | (W < zero))
        & ((U > zero) | (V > zero) | (W > zero));
    const wide_lanes det = U + V + W;
    const wide_lanes za = __builtin_convertvector(ra_k / dir_z, wide_lanes);
    const wide_lanes zb = __builtin_convertvector(rb_k / dir_z, wide_lanes);
    const wide_lanes zc = __builtin_convertvector(rc_k / dir_z, wide_lanes);
    const lanes t = __builtin_convertvector((U * za + V * zb + W * zc) / det, lanes);
    const lanes u = __builtin_convertvector(V / det, lanes);
    const lanes v = __builtin_convertvector(W / det, lanes);
    const int_lanes hit = ~__builtin_convertvector(mixed | (det == zero), int_lanes) & (t >= low);
    for (int k = 0; k < n; ++k) {  // slot order, the scalar test's rule
        if (hit[k] && (t[k] < best_t || (have == 0 && t[k] <= best_t))) {
            best_t = t[k];
            best_u = u[k];
            best_v = v[k];
            best_offset = g + k;
            have = 1;
        }
    }
}
return wp::vec_t<4, wp::float32>(best_t, best_u, best_v, (float)best_offset);
#else
return wp::vec_t<4, wp::float32>(t_best, 0.0f, 0.0f, not_packed);
#endif
"""


@wp.func_native(_LEAF_WATERTIGHT_PACKED)
def leaf_watertight_packed_native(
    tris: wp.array(dtype=TriCorners),
    first: int,
    count: int,
    origin: wp.vec3,
    t_min: float,
    t_best: float,
    found: int,
    kx: int,
    ky: int,
    kz: int,
    dz: float,
    sx: float,
    sy: float,
    not_packed: float,
) -> wp.vec4: ...


@wp.func
def leaf_watertight_packed(
    tris: wp.array(dtype=TriCorners),
    first: int,
    count: int,
    origin: wp.vec3,
    direction: wp.vec3,
    t_min: float,
    t_best: float,
    found: int,
):
    """:func:`leaf_watertight`'s (t, u, v, slot), bit for bit, four triangles at a time in
    packed lanes on the host; a CUDA thread runs :func:`leaf_watertight` itself."""
    kx, ky, kz, dz, sx, sy = watertight_frame(direction)
    r = leaf_watertight_packed_native(
        tris, first, count, origin, t_min, t_best, found, kx, ky, kz, dz, sx, sy, NOT_PACKED
    )
    if r[3] == NOT_PACKED:
        return leaf_watertight(tris, first, count, origin, direction, t_min, t_best, found)
    slot = int(-1)
    if r[3] >= 0.0:
        slot = first + int(r[3])
    return r[0], r[1], r[2], slot


def make_closest_hit(WATERTIGHT: bool, SPECIALISE: bool = True, SLAB: str = "exact"):
    """The kernel for one triangle test (a Python constant: the other test is not compiled in)
    and one slab test (:data:`SLAB_TESTS`): ``"exact"`` (the numpy reference's arithmetic);
    ``"bounded"`` (:func:`make_fma_enter_box` on :func:`bounded_offsets`, conservative whatever the variant; a ray it
    cannot take, with a direction component 0, takes the exact walk); ``"fused"``
    (:func:`make_fma_enter_box` on ``origin * inv``, for the benchmark's experiment). The fused tests are
    compiled per octant only."""
    if SLAB not in SLAB_TESTS:
        raise ValueError(f"unknown slab test {SLAB!r}; choose from {', '.join(SLAB_TESTS)}")
    if SLAB != "exact" and not SPECIALISE:
        raise ValueError(f"the {SLAB} slab test is compiled per octant only")
    Tri = TriCorners if WATERTIGHT else TriEdges
    # the exact kernels are made at import, in this module; the others on demand, after this
    # module may have been loaded: in a module of their own (with its functions), so this one
    # is not built again
    module = None
    if SLAB != "exact" or not SPECIALISE:
        module = (
            f"{__name__}.{'watertight' if WATERTIGHT else 'moller'}_{SLAB}"
            f"{'' if SPECIALISE else '_any_octant'}"
        )
        wp.get_module(module).options.update({"enable_backward": False, "optimization_level": 3})

    def make_walk(OCTANT: int, WALK_SLAB: str):
        """The traversal of one ray, for one octant (or any, ``OCTANT = -1``): returns
        (t, u, v, slot, nodes visited, triangles tested)."""
        make_enter = make_enter_box if WALK_SLAB == "exact" else make_fma_enter_box
        enter = make_enter(OCTANT, module)

        def walk(
            nodes: wp.array(dtype=TwoBoxNode),
            tris: wp.array(dtype=Tri),
            root_min: wp.vec3,
            root_max: wp.vec3,
            root_ref: int,
            root_count: int,
            origin: wp.vec3,
            direction: wp.vec3,
            box_a: wp.vec3,
            box_b: wp.vec3,
            inv_direction: wp.vec3,
            negative: wp.vec3i,
            t_min: float,
            t_max: float,
            det_epsilon: float,
            far_scale: float,
            two_sided: int,
            near_first: int,
            any_hit: int,
            overflow: wp.array(dtype=wp.int32),
        ):
            hit_u = float(0.0)
            hit_v = float(0.0)
            hit_slot = int(-1)
            n_visited = int(0)
            n_tested = int(0)
            # the bounded walk keeps each pushed child's entry distance: popped after a nearer
            # hit, a child entered beyond it is dropped unread (the box test's own predicate,
            # entry <= t_best, with the t_best of the pop)
            if wp.static(LOCAL_EMPTY):
                stack_ref = wp.empty(shape=STACK_SIZE, dtype=wp.int32)
                stack_count = wp.empty(shape=STACK_SIZE, dtype=wp.int32)
                if wp.static(WALK_SLAB == "bounded"):
                    stack_entry = wp.empty(shape=STACK_SIZE, dtype=float)
            else:
                stack_ref = wp.zeros(shape=STACK_SIZE, dtype=wp.int32)
                stack_count = wp.zeros(shape=STACK_SIZE, dtype=wp.int32)
                if wp.static(WALK_SLAB == "bounded"):
                    stack_entry = wp.zeros(shape=STACK_SIZE, dtype=float)
            depth = int(0)
            # box_a, box_b: the slab test's ray constants (exact: the origin; fused: origin *
            # inv; bounded: its two offsets)
            scale = far_scale
            if wp.static(WALK_SLAB != "exact"):
                scale = 1.0  # the fused tests take the interval's end as it is

            ref = int(-1)  # the next node (count 0) or leaf (count > 0); -1: done
            count = int(0)
            t_best = t_max
            if (
                enter(
                    box_a,
                    box_b,
                    inv_direction,
                    negative,
                    root_min,
                    root_max,
                    scale,
                    t_min,
                    t_best * scale,
                )
                < NO_HIT
            ):
                ref = root_ref
                count = root_count
            while ref >= 0:  # a loop over traversal steps
                n_visited += 1
                if count > 0:
                    # a leaf: its triangles, in slot order; then pop
                    n_tested += count
                    slot = int(-1)
                    t = float(0.0)
                    u = float(0.0)
                    v = float(0.0)
                    if wp.static(WATERTIGHT):
                        t, u, v, slot = leaf_watertight(
                            tris,
                            ref,
                            count,
                            origin,
                            direction,
                            t_min,
                            t_best,
                            int(hit_slot >= 0),
                        )
                    else:
                        t, u, v, slot = leaf_moller(
                            tris,
                            ref,
                            count,
                            origin,
                            direction,
                            t_min,
                            det_epsilon,
                            two_sided,
                            t_best,
                            int(hit_slot >= 0),
                        )
                    if slot >= 0:
                        t_best = t
                        hit_u = u
                        hit_v = v
                        hit_slot = slot
                        if any_hit != 0:  # a ray with a hit is done
                            break
                    if wp.static(WALK_SLAB == "bounded"):
                        ref = int(-1)
                        while depth > 0:
                            depth -= 1
                            if stack_entry[depth] <= t_best:
                                ref = stack_ref[depth]
                                count = stack_count[depth]
                                break
                        continue
                    if depth == 0:
                        break
                    depth -= 1
                    ref = stack_ref[depth]
                    count = stack_count[depth]
                    continue
                # an interior node: one fetch, both child boxes
                node = nodes[ref]
                t_best_far = t_best * scale
                d0 = enter(
                    box_a,
                    box_b,
                    inv_direction,
                    negative,
                    node.left_min,
                    node.left_max,
                    scale,
                    t_min,
                    t_best_far,
                )
                d1 = enter(
                    box_a,
                    box_b,
                    inv_direction,
                    negative,
                    node.right_min,
                    node.right_max,
                    scale,
                    t_min,
                    t_best_far,
                )
                if d0 < NO_HIT:
                    if d1 < NO_HIT:
                        # both: the near (or left) one next, the other pushed
                        far_ref = node.right_ref
                        far_count = node.right_count
                        far_entry = d1
                        ref = node.left_ref
                        count = node.left_count
                        if near_first != 0 and d1 < d0:
                            far_ref = node.left_ref
                            far_count = node.left_count
                            far_entry = d0
                            ref = node.right_ref
                            count = node.right_count
                        if depth < STACK_SIZE:
                            stack_ref[depth] = far_ref
                            stack_count[depth] = far_count
                            if wp.static(WALK_SLAB == "bounded"):
                                stack_entry[depth] = far_entry
                            depth += 1
                        else:
                            wp.atomic_add(overflow, 0, 1)
                    else:
                        ref = node.left_ref
                        count = node.left_count
                elif d1 < NO_HIT:
                    ref = node.right_ref
                    count = node.right_count
                elif wp.static(WALK_SLAB == "bounded"):
                    ref = int(-1)
                    while depth > 0:
                        depth -= 1
                        if stack_entry[depth] <= t_best:
                            ref = stack_ref[depth]
                            count = stack_count[depth]
                            break
                elif depth == 0:
                    ref = -1
                else:
                    depth -= 1
                    ref = stack_ref[depth]
                    count = stack_count[depth]
            return t_best, hit_u, hit_v, hit_slot, n_visited, n_tested

        walk.__name__ = walk.__qualname__ = (
            f"walk_{'watertight' if WATERTIGHT else 'moller'}_{WALK_SLAB}_{OCTANT + 1}"
        )
        return wp.func(walk, module=module)

    if not SPECIALISE:
        walks = [make_walk(-1, "exact")]
    else:
        walks = [make_walk(octant, SLAB) for octant in range(8)]
        if SLAB == "bounded":  # the rays the bounded test cannot take
            walks.append(make_walk(-1, "exact"))

    def closest_hit(
        nodes: wp.array(dtype=TwoBoxNode),
        tris: wp.array(dtype=Tri),
        tri_index: wp.array(dtype=wp.uint32),
        root_min: wp.vec3,
        root_max: wp.vec3,
        root_ref: int,
        root_count: int,
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        t_mins: wp.array(dtype=float),
        t_maxs: wp.array(dtype=float),
        det_epsilon: float,
        far_scale: float,
        two_sided: int,
        min_start: float,
        near_first: int,
        any_hit: int,
        counters: int,
        hits: wp.array(dtype=Hit),
        visited: wp.array(dtype=wp.int32),
        tested: wp.array(dtype=wp.int32),
        overflow: wp.array(dtype=wp.int32),
    ):
        """One thread per ray over ``max(t_min, min_start) <= t <= t_max``; writes the 16-byte
        hit record (inst_prim = ``tri_index[slot]``, or MISS) and, with ``counters``, the nodes
        visited and triangles tested."""
        i = wp.tid()
        origin = origins[i]
        direction = directions[i]
        t_min = wp.max(t_mins[i], min_start)
        t_best = t_maxs[i]
        # ray constants: the reciprocal direction and the slab signs
        inv_direction = wp.vec3(1.0 / direction[0], 1.0 / direction[1], 1.0 / direction[2])
        negative = wp.vec3i(
            int(inv_direction[0] < 0.0), int(inv_direction[1] < 0.0), int(inv_direction[2] < 0.0)
        )
        t = float(0.0)
        u = float(0.0)
        v = float(0.0)
        slot = int(-1)
        n_visited = int(0)
        n_tested = int(0)
        # one walk per octant, each compiled with its near planes fixed (or the one walk for
        # any ray); the loop is unrolled at compile time, so each branch names its walk
        # (wp.static) as warp needs
        choice = int(0)
        if wp.static(SPECIALISE):
            choice = negative[0] + 2 * negative[1] + 4 * negative[2]
        box_a = origin
        box_b = origin
        if wp.static(SLAB == "fused"):
            box_a = wp.cw_mul(origin, inv_direction)
            box_b = box_a
        if wp.static(SLAB == "bounded"):
            usable = int(0)
            box_a, box_b, usable = bounded_offsets(origin, inv_direction, root_min, root_max)
            if usable == 0:
                box_a = origin
                choice = 8
        for k in range(wp.static(len(walks))):
            if choice == k:
                t, u, v, slot, n_visited, n_tested = wp.static(walks[k])(
                    nodes,
                    tris,
                    root_min,
                    root_max,
                    root_ref,
                    root_count,
                    origin,
                    direction,
                    box_a,
                    box_b,
                    inv_direction,
                    negative,
                    t_min,
                    t_best,
                    det_epsilon,
                    far_scale,
                    two_sided,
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

    return wp.kernel(closest_hit, module=module)


#: The kernel with the watertight test, and the one with Möller–Trumbore (the exact slab test).
closest_hit_watertight = make_closest_hit(True)
closest_hit_moller = make_closest_hit(False)
_made = {("exact", True): closest_hit_watertight, ("exact", False): closest_hit_moller}


def closest_hit_kernel(watertight: bool, slab: str = "exact"):
    """The closest-hit kernel for one triangle test and one slab test of
    :data:`SLAB_TESTS`, made once (the exact ones at import)."""
    key = (slab, bool(watertight))
    if key not in _made:
        _made[key] = make_closest_hit(bool(watertight), SLAB=slab)
    return _made[key]
