"""warp kernels of the GPU builders: Morton codes, Karras' radix tree (LBVH), PLOC's
nearest-neighbour merges, bottom-up boxes, and the flattening into bvhlab's 32-byte nodes.

Every builder works on primitive boxes (a triangle's box or an instance's world box), so the same
kernels build a BLAS over triangles and a TLAS over instances. Node ids follow Karras (2012):
interior nodes ``0 .. n-2`` (the root is 0), leaf ``p`` (the primitive at position ``p`` of the
Morton order) is ``n - 1 + p``. The glue is :mod:`bvhlab.backends.warp_build`.
"""

import warp as wp

from bvhlab.kernels.traverse import Node

#: Bits per axis of a Morton code (3 x 10 = 30 bits: a non-negative int32 key for the radix sort).
MORTON_BITS = wp.constant(10)


@wp.func
def interleave(x: int, y: int, z: int):
    # bit b of x, y, z goes to bit 3b + 2, 3b + 1, 3b of the code (x the most significant)
    code = int(0)
    for b in range(MORTON_BITS):
        code = (
            code
            | (((x >> b) & 1) << (3 * b + 2))
            | (((y >> b) & 1) << (3 * b + 1))
            | (((z >> b) & 1) << (3 * b))
        )
    return code


@wp.kernel
def scene_box(
    box_lo: wp.array(dtype=wp.vec3), box_hi: wp.array(dtype=wp.vec3), scene: wp.array(dtype=wp.vec3)
):
    # scene[0] / scene[1]: the min / max of all box centres (the Morton grid spans the centres)
    i = wp.tid()
    c = 0.5 * (box_lo[i] + box_hi[i])
    wp.atomic_min(scene, 0, c)
    wp.atomic_max(scene, 1, c)


@wp.kernel
def morton_codes(
    box_lo: wp.array(dtype=wp.vec3),
    box_hi: wp.array(dtype=wp.vec3),
    scene: wp.array(dtype=wp.vec3),
    codes: wp.array(dtype=wp.int32),
    ids: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    scene_lo = scene[0]
    extent = scene[1] - scene_lo
    inv_extent = wp.vec3(0.0)
    for axis in range(3):
        if extent[axis] > 0.0:
            inv_extent[axis] = 1.0 / extent[axis]
    c = 0.5 * (box_lo[i] + box_hi[i])
    q = wp.cw_mul(c - scene_lo, inv_extent) * float((1 << MORTON_BITS) - 1)
    top = (1 << MORTON_BITS) - 1
    x = wp.clamp(int(q[0]), 0, top)
    y = wp.clamp(int(q[1]), 0, top)
    z = wp.clamp(int(q[2]), 0, top)
    codes[i] = interleave(x, y, z)
    ids[i] = i


@wp.func
def leading_zeros(x: wp.uint32):
    # count by halving: is the top half empty? then shift it out (no constants above 2^31)
    if x == wp.uint32(0):
        return 32
    n = int(0)
    for width in range(4, -1, -1):
        half = wp.uint32(1 << width)  # 16, 8, 4, 2, 1
        if (x >> (wp.uint32(32) - half)) == wp.uint32(0):
            n += 1 << width
            x = x << half
    return n


@wp.func
def common_prefix(codes: wp.array(dtype=wp.int32), n: int, i: int, j: int):
    # Karras' delta: the length of the common prefix of keys i and j, with the position as a
    # tie-breaker so that equal Morton codes still give a binary tree; -1 outside the array.
    if j < 0 or j >= n:
        return -1
    a = wp.uint32(codes[i])
    b = wp.uint32(codes[j])
    if a == b:
        return 32 + leading_zeros(wp.uint32(i) ^ wp.uint32(j))
    return leading_zeros(a ^ b)


@wp.kernel
def radix_tree(
    codes: wp.array(dtype=wp.int32),
    n: int,
    child_a: wp.array(dtype=wp.int32),
    child_b: wp.array(dtype=wp.int32),
    parent: wp.array(dtype=wp.int32),
):
    i = wp.tid()  # interior node i, 0 .. n-2
    d = 1
    if common_prefix(codes, n, i, i + 1) < common_prefix(codes, n, i, i - 1):
        d = -1
    # the range of keys below node i runs from i in direction d; find its far end j
    floor = common_prefix(codes, n, i, i - d)
    span = int(2)
    while common_prefix(codes, n, i, i + span * d) > floor:
        span *= 2
    length = int(0)
    step = span // 2
    while step >= 1:
        if common_prefix(codes, n, i, i + (length + step) * d) > floor:
            length += step
        step = step // 2
    j = i + length * d
    # the split: the last key that shares more than the range's common prefix with key i
    node_prefix = common_prefix(codes, n, i, j)
    split = int(0)
    step = length
    while step > 1:
        step = (step + 1) // 2
        if common_prefix(codes, n, i, i + (split + step) * d) > node_prefix:
            split += step
    gamma = i + split * d + wp.min(d, 0)
    first = wp.min(i, j)
    last = wp.max(i, j)
    a = gamma
    if first == gamma:
        a = n - 1 + gamma
    b = gamma + 1
    if last == gamma + 1:
        b = n - 1 + gamma + 1
    child_a[i] = a
    child_b[i] = b
    parent[a] = i
    parent[b] = i


@wp.kernel
def node_depth(parent: wp.array(dtype=wp.int32), depth: wp.array(dtype=wp.int32)):
    i = wp.tid()  # interior nodes: steps up to the root
    d = int(0)
    k = i
    while k != 0:
        k = parent[k]
        d += 1
    depth[i] = d


@wp.kernel
def leaf_boxes(
    box_lo: wp.array(dtype=wp.vec3),
    box_hi: wp.array(dtype=wp.vec3),
    ids: wp.array(dtype=wp.int32),
    n: int,
    lo: wp.array(dtype=wp.vec3),
    hi: wp.array(dtype=wp.vec3),
):
    p = wp.tid()
    lo[n - 1 + p] = box_lo[ids[p]]
    hi[n - 1 + p] = box_hi[ids[p]]


@wp.kernel
def interior_boxes_at(
    depth: wp.array(dtype=wp.int32),
    level: int,
    child_a: wp.array(dtype=wp.int32),
    child_b: wp.array(dtype=wp.int32),
    lo: wp.array(dtype=wp.vec3),
    hi: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if depth[i] == level:
        a = child_a[i]
        b = child_b[i]
        lo[i] = wp.min(lo[a], lo[b])
        hi[i] = wp.max(hi[a], hi[b])


@wp.func
def half_area(lo: wp.vec3, hi: wp.vec3):
    e = hi - lo
    return e[0] * e[1] + e[1] * e[2] + e[2] * e[0]


@wp.func
def pair_before(area: float, i: int, j: int, best_area: float, best: int):
    # the order in which cluster i ranks its candidates j: merged area first; on a tie the
    # nearer index, then the partner i ^ 1, then the lower pair. Every key is symmetric in
    # (i, j), so the order over pairs is total and its first pair chooses itself both ways:
    # each round merges at least one pair, and equal boxes (a mesh in one spot) pair up as
    # (0, 1), (2, 3), ... instead of queueing behind one another into a chain
    if best < 0 or area < best_area:
        return True
    if area > best_area:
        return False
    d, d_best = wp.abs(j - i), wp.abs(best - i)
    if d != d_best:
        return d < d_best
    partner, partner_best = int(j == (i ^ 1)), int(best == (i ^ 1))
    if partner != partner_best:
        return partner > partner_best
    return wp.min(i, j) < wp.min(i, best)


@wp.kernel
def nearest_neighbours(
    clusters: wp.array(dtype=wp.int32),
    m: int,
    radius: int,
    lo: wp.array(dtype=wp.vec3),
    hi: wp.array(dtype=wp.vec3),
    nearest: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    a_lo = lo[clusters[i]]
    a_hi = hi[clusters[i]]
    best = int(-1)
    best_area = float(3.4e38)
    for j in range(wp.max(i - radius, 0), wp.min(i + radius + 1, m)):
        if j != i:
            area = half_area(wp.min(a_lo, lo[clusters[j]]), wp.max(a_hi, hi[clusters[j]]))
            if pair_before(area, i, j, best_area, best):
                best_area = area
                best = j
    nearest[i] = best


@wp.kernel
def mutual_pairs(
    nearest: wp.array(dtype=wp.int32),
    merges: wp.array(dtype=wp.int32),
    keep: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    j = nearest[i]
    mutual = j >= 0 and nearest[j] == i
    merges[i] = 0
    keep[i] = 1
    if mutual and i < j:
        merges[i] = 1
    if mutual and i > j:
        keep[i] = 0


@wp.kernel
def merge_pairs(
    clusters: wp.array(dtype=wp.int32),
    nearest: wp.array(dtype=wp.int32),
    merges: wp.array(dtype=wp.int32),
    merge_rank: wp.array(dtype=wp.int32),
    next_interior: int,
    child_a: wp.array(dtype=wp.int32),
    child_b: wp.array(dtype=wp.int32),
    lo: wp.array(dtype=wp.vec3),
    hi: wp.array(dtype=wp.vec3),
):
    i = wp.tid()
    if merges[i] == 1:
        # interior ids count down from n-2, so the last merge (the root) gets id 0
        k = next_interior - (merge_rank[i] - 1)
        a = clusters[i]
        b = clusters[nearest[i]]
        child_a[k] = a
        child_b[k] = b
        lo[k] = wp.min(lo[a], lo[b])
        hi[k] = wp.max(hi[a], hi[b])
        clusters[i] = k


@wp.kernel
def compact(
    clusters: wp.array(dtype=wp.int32),
    keep: wp.array(dtype=wp.int32),
    keep_rank: wp.array(dtype=wp.int32),
    out: wp.array(dtype=wp.int32),
):
    i = wp.tid()
    if keep[i] == 1:
        out[keep_rank[i] - 1] = clusters[i]


@wp.func
def node_record(k: int, n: int, lo: wp.array(dtype=wp.vec3), hi: wp.array(dtype=wp.vec3)):
    # an interior node k keeps its children at slots 2 + 2k and 3 + 2k; a leaf holds one primitive
    first = wp.uint32(2 + 2 * k)
    count = wp.uint32(0)
    if k >= n - 1:
        first = wp.uint32(k - (n - 1))
        count = wp.uint32(1)
    return Node(lo[k], first, hi[k], count)


@wp.kernel
def flatten(
    child_a: wp.array(dtype=wp.int32),
    child_b: wp.array(dtype=wp.int32),
    n: int,
    lo: wp.array(dtype=wp.vec3),
    hi: wp.array(dtype=wp.vec3),
    nodes: wp.array(dtype=Node),
):
    k = wp.tid()
    nodes[2 + 2 * k] = node_record(child_a[k], n, lo, hi)
    nodes[3 + 2 * k] = node_record(child_b[k], n, lo, hi)
    if k == 0:
        nodes[0] = node_record(0, n, lo, hi)


@wp.kernel
def boxes_and_nodes_up_from_leaves(
    box_lo: wp.array(dtype=wp.vec3),
    box_hi: wp.array(dtype=wp.vec3),
    ids: wp.array(dtype=wp.int32),
    n: int,
    child_a: wp.array(dtype=wp.int32),
    child_b: wp.array(dtype=wp.int32),
    parent: wp.array(dtype=wp.int32),
    arrivals: wp.array(dtype=wp.int32),
    lo: wp.array(dtype=wp.vec3),
    hi: wp.array(dtype=wp.vec3),
    nodes: wp.array(dtype=Node),
):
    # The LBVH's boxes and flat nodes in one launch, for the CPU only: thread p places leaf p
    # and walks up; at each interior node the first child's thread to arrive stops and the
    # second (both children's boxes are then done) fits the node's box, writes its children's
    # records (as flatten does) and goes on up. warp runs a CPU launch's threads one after
    # another, so the second arrival reads boxes the first wrote; on a GPU that needs a memory
    # fence between the box writes and the counter, which warp kernels cannot place, so CUDA
    # builds keep the per-level passes (interior_boxes_at) and flatten.
    p = wp.tid()
    k = n - 1 + p
    lo[k] = box_lo[ids[p]]
    hi[k] = box_hi[ids[p]]
    while k != 0:
        k = parent[k]
        if wp.atomic_add(arrivals, k, 1) == 0:
            return
        a = child_a[k]
        b = child_b[k]
        lo[k] = wp.min(lo[a], lo[b])
        hi[k] = wp.max(hi[a], hi[b])
        nodes[2 + 2 * k] = node_record(a, n, lo, hi)
        nodes[3 + 2 * k] = node_record(b, n, lo, hi)
    nodes[0] = node_record(0, n, lo, hi)
