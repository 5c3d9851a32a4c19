"""Reference solutions of the tutorials' hands-on cells and exercises.

Each notebook asks the student to write a function, checks it with ``checks.check(name, f)``
and lets the reader reveal the matching function here (``helpers.show_source``). The functions
favour clarity over speed; some loop over the nodes of one tree in Python, which is fine for
the small trees of the exercises (bvhlab's own code never does: it works level by level).
"""

from __future__ import annotations

import numpy as np

from bvhlab import build as engine

# ---------------------------------------------------------------------------------------------
# 01 basics


def slab_test(origins, inv_directions, t_best, box_min, box_max):
    """Entry distance of each ray into its box, or inf on a miss (article 1's slab test).

    All arrays (N, 3) float32 except ``t_best`` (N,). Per axis the ray is inside the slab for
    ``t`` between ``(min - o) / d`` and ``(max - o) / d``; it is inside the box where all three
    intervals overlap.
    """
    t1 = (box_min - origins) * inv_directions
    t2 = (box_max - origins) * inv_directions
    t_near = np.minimum(t1, t2).max(axis=1)
    t_far = np.maximum(t1, t2).min(axis=1)
    hit = (t_far >= t_near) & (t_near < t_best) & (t_far > 0)
    return np.where(hit, t_near, np.float32(np.inf))


def partition(centroids, index, first, count, axis, plane):
    """Article 1's partition of one node: reorder ``index[first:first + count]`` in place so
    that the triangles whose centroid lies below ``plane`` on ``axis`` come first; return how
    many they are. ``centroids`` (F, 3), ``index`` (F,) triangle ids."""
    part = index[first : first + count]
    left = centroids[part, axis] < plane
    index[first : first + count] = np.concatenate([part[left], part[~left]])
    return int(left.sum())


def closest_t_brute(mesh, rays):
    """Closest hit distance of every ray against every triangle (inf where none)."""
    from bvhlab.traverse import intersect_triangles

    tri = mesh.tri
    t, _, _ = intersect_triangles(
        rays.origins[:, None],
        rays.directions[:, None],
        tri["vertex0"][None],
        tri["vertex1"][None],
        tri["vertex2"][None],
    )
    return t.min(axis=1)


# ---------------------------------------------------------------------------------------------
# 02 SAH


def area32(lo, hi):
    """Surface area of boxes (..., 3) in float32, 0 for an empty box (as bvhlab's builders)."""
    e = np.maximum(hi - lo, np.float32(0))
    return np.float32(2) * (e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0])


def sweep_costs(lo, hi):
    """SAH cost ``n_L A_L + n_R A_R`` of the n - 1 splits of triangles sorted along one axis.

    ``lo``, ``hi`` (n, 3) float32: the triangles' boxes in centroid order. Split ``i`` puts
    triangles ``0..i`` left. One prefix scan and one suffix scan give every box at once.
    """
    n = len(lo)
    left_area = area32(np.minimum.accumulate(lo), np.maximum.accumulate(hi))[:-1]
    right_area = area32(np.minimum.accumulate(lo[::-1]), np.maximum.accumulate(hi[::-1]))
    right_area = right_area[::-1][1:]
    n_left = np.arange(1, n)
    return n_left * left_area + (n - n_left) * right_area


def per_node(split_node):
    """Turn ``split_node(node) -> answer`` (one node) into a split policy for bvhlab's build
    engine (``bvhlab.build.build_tree``), with a Python loop over the nodes of each level.

    ``node`` is a dict: ``"count"``, the node box ``"box_min"``/``"box_max"`` (3,), and the
    node's primitives as the engine sees them: ``"centroid"``, ``"lo"``, ``"hi"`` (n, 3) in slot
    order, and on presorted levels ``"sorted_lo"[k]``, ``"sorted_hi"[k]`` (n, 3) in centroid-``k``
    order. The answer is ``(split, axis, n_left)`` (presorted levels: the first ``n_left`` in
    centroid-``axis`` order go left) or ``(split, goes_left)`` with ``goes_left`` (n,) bool in
    slot order.
    """

    def policy(level):
        S = len(level.count)
        split = np.zeros(S, bool)
        axis = np.zeros(S, np.int64)
        n_left = np.zeros(S, np.int64)
        goes_left = np.zeros(len(level.segment), bool)
        by_slot = False
        for s in range(S):  # teaching code: a loop over the nodes of one level
            slots = level.node_slots(s)
            node = {
                "count": int(level.count[s]),
                "box_min": level.box_min[s],
                "box_max": level.box_max[s],
                "centroid": level.centroid[:, slots].T,
                "lo": level.lo[:, slots].T,
                "hi": level.hi[:, slots].T,
            }
            if level.presorted:
                data = [level.payload[k][:, slots] for k in range(3)]
                node["sorted_lo"] = [d[engine.BOX_MIN].T for d in data]
                node["sorted_hi"] = [d[engine.BOX_MAX].T for d in data]
            answer = split_node(node)
            if len(answer) == 2:
                by_slot = True
                split[s], goes_left[slots] = answer
            else:
                split[s], axis[s], n_left[s] = answer
        return (split, goes_left) if by_slot else (split, axis, n_left)

    return policy


def split_test(best_cost, node, rule):
    """The engine's leaf test: split when ``c_trav A + c_int cost < c_int n A``, computed in the
    builders' precisions (float32 areas and costs, the right side in float64)."""
    from bvhlab.core.bvh import cost_rule

    c_trav, c_int = cost_rule(rule)
    area = area32(node["box_min"], node["box_max"])
    left = np.float32(c_trav) * area + np.float32(c_int) * np.float32(best_cost)
    return bool(left < np.float64(c_int * node["count"]) * np.float64(area))


def sah_split_node(node, costs=sweep_costs, rule="sah"):
    """Article 2's choice for one node: the cheapest sorted-order split on any axis, or a leaf
    when even that does not beat ``n A`` (with ``rule``'s C_trav and C_int)."""
    best, best_axis, best_left = np.float32(np.inf), 0, 0
    for k in range(3):
        c = np.asarray(costs(node["sorted_lo"][k], node["sorted_hi"][k]), np.float64)
        i = int(np.argmin(c))
        if c[i] < best:  # the builder keeps the best cost in float32
            best, best_axis, best_left = np.float32(c[i]), k, i + 1
    return split_test(best, node, rule), best_axis, best_left


def near_first(bvh, origin, direction):
    """Article 2's ordered traversal of one ray: ``(t, visits)``, the closest hit distance (inf
    where none) and the number of nodes whose children or triangles were tested.

    At an interior node both children's boxes are tested; the ray goes on into the nearer one
    and pushes the farther, with its entry distance, when it is hit too. A node popped from the
    stack is skipped when its entry lies at or beyond the closest hit found since it was pushed.
    """
    from bvhlab import traverse

    nodes, tri = bvh.nodes, bvh.mesh.tri
    inv = traverse.inverse_directions(direction)
    t_best = np.float32(np.inf)

    def entry(i):
        return traverse.intersect_boxes(
            origin, inv, t_best, nodes["aabb_min"][i], nodes["aabb_max"][i]
        )

    visits, stack = 0, [(0, entry(0))]  # (node, entry distance): the root first
    while stack:
        node, t_entry = stack.pop()
        if t_entry >= min(t_best, traverse.NO_HIT):  # a miss, or beyond the closest hit
            continue
        visits += 1
        first, count = int(nodes["left_first"][node]), int(nodes["tri_count"][node])
        if count:  # a leaf: its triangles, through the tree's index
            ids = bvh.tri_index[first : first + count]
            t, _, _ = traverse.intersect_triangles(
                origin, direction, tri["vertex0"][ids], tri["vertex1"][ids], tri["vertex2"][ids]
            )
            t_best = min(t_best, t.min())
            continue
        near, far = (first, entry(first)), (first + 1, entry(first + 1))
        if far[1] < near[1]:
            near, far = far, near
        stack += [far, near]  # the near child on top: popped next
    return t_best, visits


def child_probability(parent_min, parent_max, child_min, child_max):
    """Chance that a random line through the parent box also crosses the child box."""
    from bvhlab.core.bvh import box_area

    return float(
        box_area(np.asarray(child_min), np.asarray(child_max))
        / box_area(np.asarray(parent_min), np.asarray(parent_max))
    )


# ---------------------------------------------------------------------------------------------
# 03 binned


def plane_cost(centroids, lo, hi, axis, position):
    """Article 2's EvaluateSAH: the cost of one plane, by a pass over all n triangles.

    A triangle goes left when its centroid lies below ``position``; an empty side makes the
    plane useless (inf, the article's 1e30).
    """
    left = centroids[:, axis] < position
    n_left, n_right = int(left.sum()), int((~left).sum())
    if n_left == 0 or n_right == 0:
        return np.inf
    a_left = area32(lo[left].min(axis=0), hi[left].max(axis=0))
    a_right = area32(lo[~left].min(axis=0), hi[~left].max(axis=0))
    return n_left * float(a_left) + n_right * float(a_right)


def all_plane_costs(centroids, lo, hi):
    """(3, n) costs of every candidate plane (each centroid, each axis): O(n^2)."""
    return np.array([[plane_cost(centroids, lo, hi, k, c[k]) for c in centroids] for k in range(3)])


def bin_index(c, c_min, c_max, bins):
    """Bin of each centroid: ``min(B - 1, floor((c - c_min) * B / (c_max - c_min)))``, in float32
    as the builder computes it."""
    scale = np.float32(bins) / (np.float32(c_max) - np.float32(c_min))
    b = ((np.asarray(c, np.float32) - np.float32(c_min)) * scale).astype(np.int64)
    return np.minimum(b, bins - 1)


def bin_costs(centroid, lo, hi, bins):
    """Binned SAH along one axis: ``(cost, n_left)``, each (bins - 1,), for the planes between
    bins. ``centroid`` (n,) along the axis, ``lo``/``hi`` (n, 3) the triangles' boxes."""
    c_min, c_max = centroid.min(), centroid.max()
    if not c_max > c_min:  # a flat axis: no useful plane
        return np.full(bins - 1, np.inf, np.float32), np.zeros(bins - 1, np.int64)
    b = bin_index(centroid, c_min, c_max, bins)
    count = np.bincount(b, minlength=bins)
    bin_lo = np.full((bins, 3), np.inf, np.float32)
    bin_hi = np.full((bins, 3), -np.inf, np.float32)
    np.minimum.at(bin_lo, b, lo)
    np.maximum.at(bin_hi, b, hi)
    # the two sweeps over the B - 1 planes: boxes of bins 0..j and of bins j+1..B-1
    left_n = np.cumsum(count)[:-1]
    left_a = area32(np.minimum.accumulate(bin_lo), np.maximum.accumulate(bin_hi))[:-1]
    right_n = np.cumsum(count[::-1])[::-1][1:]
    right_lo = np.minimum.accumulate(bin_lo[::-1])[::-1][1:]
    right_hi = np.maximum.accumulate(bin_hi[::-1])[::-1][1:]
    cost = (left_n * left_a + right_n * area32(right_lo, right_hi)).astype(np.float32)
    cost[(left_n == 0) | (right_n == 0)] = np.inf
    return cost, left_n


def binned_split_node(node, bins=8, costs=bin_costs, rule="sah"):
    """Article 3's choice for one node: the cheapest bin plane on any axis; ``(split,
    goes_left)``. Like bvhlab's builder, a node of fewer than ``bins`` triangles gets the next
    power of two of bins (at least 2)."""
    n = node["count"]
    bins = int(min(bins, 2 ** int(np.ceil(np.log2(max(n, 2))))))
    best, best_axis, best_plane = np.float32(np.inf), 0, 0
    for k in range(3):
        c, _ = costs(node["centroid"][:, k], node["lo"], node["hi"], bins)
        j = int(np.argmin(c))
        if c[j] < best:
            best, best_axis, best_plane = c[j], k, j
    c = node["centroid"][:, best_axis]
    goes_left = bin_index(c, c.min(), c.max(), bins) <= best_plane
    return split_test(best, node, rule), goes_left


def fewest_bins_within(costs_by_bins: dict, sweep_cost: float, tolerance: float = 0.02):
    """The smallest bin count whose tree costs at most ``1 + tolerance`` times the sweep's."""
    return min(b for b, c in costs_by_bins.items() if c <= (1 + tolerance) * sweep_cost)


# ---------------------------------------------------------------------------------------------
# 04 animation


def refit_loop(nodes, tri_index, corners):
    """Article 4's refit: walk the nodes from the last to the root, skipping the unused node 1.

    A leaf takes the box of its triangles; an interior node the union of its two children,
    which are already refitted because children always sit at higher indices than their
    parent. ``corners`` (F, 3, 3): the moved triangles. Returns a refitted copy of ``nodes``.
    """
    nodes = nodes.copy()
    for i in range(len(nodes) - 1, -1, -1):
        if i == 1:
            continue
        count, first = int(nodes["tri_count"][i]), int(nodes["left_first"][i])
        if count > 0:
            tris = corners[tri_index[first : first + count]].reshape(-1, 3)
            nodes["aabb_min"][i], nodes["aabb_max"][i] = tris.min(axis=0), tris.max(axis=0)
        else:
            nodes["aabb_min"][i] = np.minimum(
                nodes["aabb_min"][first], nodes["aabb_min"][first + 1]
            )
            nodes["aabb_max"][i] = np.maximum(
                nodes["aabb_max"][first], nodes["aabb_max"][first + 1]
            )
    return nodes


def series_twist(mesh, a):
    """Article 4's animation: each vertex turns about the z axis by ``s = a (y - 0.2) 0.2``."""
    from bvhlab.refit import with_vertices

    v = mesh.vertices.astype(np.float64)
    s = a * (v[:, 1] - 0.2) * 0.2
    out = v.copy()
    out[:, 0] = v[:, 0] * np.cos(s) - v[:, 1] * np.sin(s)
    out[:, 1] = v[:, 0] * np.sin(s) + v[:, 1] * np.cos(s)
    return with_vertices(mesh, out)


def first_frame_over(ratios, threshold):
    """Index of the first frame whose cost ratio exceeds ``threshold`` (None if none)."""
    over = np.flatnonzero(np.asarray(ratios) > threshold)
    return int(over[0]) if len(over) else None


def first_frame_over_ratio(mesh, tree, step, threshold, last=50):
    """The first frame (1, 2, ...) of ``refit.explode(mesh, step * frame)`` at which ``tree``
    refitted costs more than ``threshold`` times a fresh binned build (None if none by
    ``last``)."""
    from bvhlab import binned, refit
    from bvhlab.core.bvh import sah_cost

    for frame in range(1, last):
        moved = refit.explode(mesh, step * frame)
        if sah_cost(refit.refit(tree, moved)) > threshold * sah_cost(binned.build(moved)):
            return frame
    return None


# ---------------------------------------------------------------------------------------------
# 05 instances


def to_object(origins, directions, inverse):
    """A world ray in an instance's object space: ``o' = M^-1 [o, 1]``, ``d' = M^-1 [d, 0]``.

    ``d'`` is not renormalised, so a hit at ``t`` in object space lies at the same ``t`` on
    the world ray.
    """
    inverse = np.asarray(inverse, np.float64)
    return origins @ inverse[:3, :3].T + inverse[:3, 3], directions @ inverse[:3, :3].T


def trace_tlas(top, origin, direction):
    """Closest hit of one world ray in a TLAS: ``(t, instance)``, ``(inf, -1)`` on a miss.

    A stack walks the TLAS over the instances' world boxes; at a leaf, each instance gets the
    ray moved into its object space (``to_object``, the direction not renormalised, so ``t``
    keeps its world meaning) and traced through its BLAS with ``t_max`` set to the closest hit
    so far.
    """
    import bvhlab
    from bvhlab import traverse

    inst = top.instances
    nodes = top.nodes
    inv = traverse.inverse_directions(direction.astype(np.float32))
    t_best, best_inst = np.float32(np.inf), -1
    stack = [0]
    while stack:
        node = nodes[stack.pop()]
        entry = traverse.intersect_boxes(
            origin.astype(np.float32), inv, t_best, node["aabb_min"], node["aabb_max"]
        )
        if entry >= traverse.NO_HIT:
            continue
        first, count = int(node["left_first"]), int(node["tri_count"])
        if not count:  # interior: both children
            stack += [first, first + 1]
            continue
        for k in top.inst_index[first : first + count]:
            o, d = to_object(origin[None], direction[None], inst.inverses[k])
            blas = inst.blas[inst.blas_id[k]]
            t = traverse.intersect(blas, bvhlab.Rays(o, d, t_max=t_best)).t[0]
            if t < t_best:
                t_best, best_inst = t, int(k)
    return t_best, best_inst


def world_box(box_min, box_max, transform):
    """The world box of an instance: the bounds of its root box's 8 transformed corners."""
    corners = np.array(
        [
            [x, y, z]
            for x in (box_min[0], box_max[0])
            for y in (box_min[1], box_max[1])
            for z in (box_min[2], box_max[2])
        ]
    )
    world = corners @ np.asarray(transform)[:3, :3].T + np.asarray(transform)[:3, 3]
    return world.min(axis=0), world.max(axis=0)


# ---------------------------------------------------------------------------------------------
# the article's own builder, for reproducing its numbers


def article1_build(mesh, partition=partition):
    """Article 1's builder as the article writes it: depth first, midpoint split on the longest
    axis, a leaf at two triangles or when one side would be empty, and no cap on leaf size or
    depth (bvhlab's engine caps leaves at ``build.MAX_LEAF_SIZE`` and halves such nodes).

    ``partition(centroids, index, first, count, axis, plane) -> n_left`` reorders one node's
    triangle ids (:func:`partition` by default; notebook 1 passes the student's). Teaching
    code: a Python loop over the nodes (about a second on the car).
    """
    import time

    from bvhlab.core.bvh import BVH, NODE_DTYPE

    start = time.perf_counter()
    corners = mesh.corners
    centroid = mesh.tri["centroid"]
    n = len(mesh)
    nodes = np.zeros(2 * n, NODE_DTYPE)
    index = np.arange(n, dtype=np.uint32)
    used = 2  # node 1 stays unused, as in the article
    stack = [(0, 0, n)]  # (node, first, count)
    while stack:
        i, first, count = stack.pop()
        tris = index[first : first + count]
        lo, hi = corners[tris].min(axis=(0, 1)), corners[tris].max(axis=(0, 1))
        nodes["aabb_min"][i], nodes["aabb_max"][i] = lo, hi
        axis = int(np.argmax(hi - lo))
        plane = lo[axis] + 0.5 * (hi[axis] - lo[axis])
        n_left = partition(centroid, index, first, count, axis, plane) if count > 2 else 0
        if count <= 2 or n_left == 0 or n_left == count:
            nodes["left_first"][i], nodes["tri_count"][i] = first, count
            continue
        nodes["left_first"][i] = used
        stack.append((used + 1, first + n_left, count - n_left))
        stack.append((used, first, n_left))
        used += 2
    return BVH(mesh, nodes[:used], index, "article1", {}, time.perf_counter() - start)


# ---------------------------------------------------------------------------------------------
# 06 tlas


def best_match_loop(lo, hi, stats=None):
    """Article 6's agglomerative TLAS build over boxes ``lo``, ``hi`` (P, 3).

    Returns ``(left, right, box_lo, box_hi)`` as :func:`bvhlab.tlas.agglomerate`: nodes 0..P-1
    are the boxes, node P + k the k-th merge. ``stats["evaluations"]`` (where given) counts the
    union areas computed: the loop's cost.
    """
    from bvhlab.core.bvh import box_area

    n = len(lo)
    left, right = np.full(2 * n - 1, -1), np.full(2 * n - 1, -1)
    box_lo = np.concatenate([lo, np.empty((n - 1, 3), lo.dtype)])
    box_hi = np.concatenate([hi, np.empty((n - 1, 3), hi.dtype)])
    active = list(range(n))

    def find_best_match(a):
        others = [c for c in active if c != a]
        area = box_area(
            np.minimum(box_lo[a], box_lo[others]), np.maximum(box_hi[a], box_hi[others])
        )
        if stats is not None:
            stats["evaluations"] = stats.get("evaluations", 0) + len(others)
        return others[int(np.argmin(area))]

    a, new = active[0], n
    b = find_best_match(a)
    while len(active) > 1:
        c = find_best_match(b)
        if c == a:  # A and B choose each other: merge them into a new cluster
            left[new], right[new] = a, b
            box_lo[new] = np.minimum(box_lo[a], box_lo[b])
            box_hi[new] = np.maximum(box_hi[a], box_hi[b])
            active.remove(a)
            active.remove(b)
            active.append(new)
            a, new = new, new + 1
            if len(active) > 1:
                b = find_best_match(a)
        else:  # B prefers C: walk on along the chain of best matches
            a, b = b, c
    return left, right, box_lo, box_hi


def tree_clusters(left, right):
    """The set of clusters (frozensets of leaf ids) of a pointer tree: equal for equal trees."""
    n = (len(left) + 1) // 2
    sets = [frozenset([i]) for i in range(n)] + [None] * (n - 1)
    for k in range(n, len(left)):
        sets[k] = sets[left[k]] | sets[right[k]]
    return set(sets[n:])


def cheapest_window(costs_by_window: dict):
    """The window whose tree has the lowest SAH cost."""
    return min(costs_by_window, key=costs_by_window.get)


#: Article 6's 32-byte TLAS node: the box, the two children packed in one word, the instance.
ARTICLE6_NODE = np.dtype(
    [("aabb_min", "<f4", (3,)), ("left_right", "<u4"), ("aabb_max", "<f4", (3,)), ("blas", "<u4")]
)
#: The largest child index a 16-bit half of ``left_right`` holds.
MAX_CHILD_INDEX = 0xFFFF


def pack_children(left, right):
    """Two child indices (arrays of ints below 2**16) in one uint32 word each: the left child
    in the low 16 bits, the right child in the high 16 bits (article 6's ``leftRight``)."""
    left = np.asarray(left, np.uint32)  # 32 bits before the shift, or the right child is lost
    right = np.asarray(right, np.uint32)
    return left | (right << np.uint32(16))


def unpack_children(left_right):
    """The (left, right) child indices of packed words: the low and the high 16 bits."""
    words = np.asarray(left_right, np.uint32)
    return words & np.uint32(0xFFFF), words >> np.uint32(16)


def to_article_nodes(nodes, inst_index, pack=pack_children):
    """bvhlab's TLAS nodes (``NODE_DTYPE``, one instance a leaf) in article 6's layout.

    An interior node's children are ``left_first`` and ``left_first + 1`` (bvhlab keeps
    siblings side by side); a leaf gets ``left_right = 0`` and its instance in ``blas``.
    Raises ``ValueError`` where a child index passes 16 bits or a leaf holds several instances.
    """
    count, first = nodes["tri_count"].astype(np.int64), nodes["left_first"].astype(np.int64)
    inner = (count == 0) & (first > 0)  # node 1, the unused slot, has neither
    if len(nodes) - 1 > MAX_CHILD_INDEX:
        raise ValueError(
            f"{len(nodes):,} nodes: a 16-bit child index addresses nodes up to "
            f"{MAX_CHILD_INDEX:,} only"
        )
    if (count > 1).any():
        raise ValueError("article 6's node holds one instance a leaf; this tree has larger leaves")
    out = np.zeros(len(nodes), ARTICLE6_NODE)
    out["aabb_min"], out["aabb_max"] = nodes["aabb_min"], nodes["aabb_max"]
    out["left_right"][inner] = pack(first[inner], first[inner] + 1)
    leaf = count == 1
    out["blas"][leaf] = inst_index[first[leaf]]
    return out


def from_article_nodes(article_nodes, unpack=unpack_children):
    """(left, right, instance) of article-6 nodes: the children of interior nodes (0 at
    leaves), and each leaf's instance (-1 at interior nodes)."""
    left, right = unpack(article_nodes["left_right"])
    leaf = article_nodes["left_right"] == 0
    instance = np.where(leaf, article_nodes["blas"].astype(np.int64), -1)
    return left.astype(np.int64), right.astype(np.int64), instance


# ---------------------------------------------------------------------------------------------
# 07 shading


def shading_normal(tri_ex, hits):
    """Unit interpolated normals (K, 3) at the K hits of ``hits`` (rays in order), from the
    ``TriEx`` records ``tri_ex`` (fields N0, N1, N2) and the hit record's u, v and prim."""
    ray = np.flatnonzero(hits.hit)
    prim, u, v = hits.prim[ray], hits.u[ray, None], hits.v[ray, None]
    n = (1 - u - v) * tri_ex["N0"][prim] + u * tri_ex["N1"][prim] + v * tri_ex["N2"][prim]
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def sample_texture(pixels, uv):
    """Bilinear texture lookup with wrapping: (K, 3) colours of the (H, W, 3) image ``pixels`` at
    ``uv`` (K, 2). u runs left to right and v bottom to top, so uv (0, 0) is the image's
    bottom-left corner; texel (row, col) has its centre at x = col + 0.5, y = row + 0.5."""
    h, w, _ = pixels.shape
    x = uv[:, 0] * w - 0.5  # continuous texel coordinates, measured between texel centres
    y = (1 - uv[:, 1]) * h - 0.5  # image rows run top to bottom, v bottom to top
    x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]

    def texel(row, col):
        return pixels[row % h, col % w]  # wrap: the texture repeats

    top = (1 - fx) * texel(y0, x0) + fx * texel(y0, x0 + 1)
    bottom = (1 - fx) * texel(y0 + 1, x0) + fx * texel(y0 + 1, x0 + 1)
    return (1 - fy) * top + fy * bottom


def normal_to_world(normals, matrix):
    """Unit world normals (K, 3): the inverse transpose of the 3x3 part of ``matrix`` (4, 4)."""
    inverse = np.linalg.inv(matrix[:3, :3])
    n = normals @ inverse  # row vectors: n @ M^-1 is (M^-T n^T)^T
    return n / np.linalg.norm(n, axis=1, keepdims=True)


# ---------------------------------------------------------------------------------------------
# 08 whitted


def reflect(d, n):
    """Mirror directions (K, 3) of unit directions ``d`` about unit normals ``n``."""
    return d - 2 * (d * n).sum(axis=1, keepdims=True) * n


def refract(d, n, eta):
    """Snell's law: ``(directions (K, 3), total (K,) bool)`` for unit ``d``, unit normals ``n``
    on the side the ray comes from, and ``eta = n1 / n2`` (a float or (K,)); ``total`` marks total internal
    reflection (the direction there is not used)."""
    eta = np.asarray(eta, float)  # one for all rays, or (K,) one per ray
    cos_i = -(d * n).sum(axis=1)
    k = 1 - eta**2 * (1 - cos_i**2)
    cos_t = np.sqrt(np.maximum(k, 0))
    return eta[..., None] * d + (eta * cos_i - cos_t)[:, None] * n, k < 0


def critical_angle(refract, n1=1.5, n2=1.0, steps=100_000):
    """The smallest angle of incidence (degrees) at which ``refract`` reports total internal
    reflection, leaving a medium of index ``n1`` for one of ``n2``, found by trying angles."""
    theta = np.linspace(0, np.pi / 2, steps)
    d = np.stack([np.sin(theta), -np.cos(theta), np.zeros(steps)], axis=1)
    n = np.tile([0.0, 1.0, 0.0], (steps, 1))
    _, total = refract(d, n, n1 / n2)
    return float(np.degrees(theta[np.argmax(total)]))


# ---------------------------------------------------------------------------------------------
# 09 gpu


def trace_one(bvh, origin, direction):
    """Closest hit distance of one ray (``origin``, ``direction``: (3,) float32) in ``bvh``, as
    one GPU thread finds it: a loop over a stack of node ids (inf where nothing is hit)."""
    from bvhlab import traverse

    nodes, tri = bvh.nodes, bvh.mesh.tri
    inv = traverse.inverse_directions(direction)
    t_best = np.float32(np.inf)
    stack = [0]  # the root
    while stack:
        node = nodes[stack.pop()]
        entry = traverse.intersect_boxes(origin, inv, t_best, node["aabb_min"], node["aabb_max"])
        if entry >= traverse.NO_HIT:  # missed, or starts beyond the closest hit so far
            continue
        first, count = int(node["left_first"]), int(node["tri_count"])
        if count:  # a leaf: test its triangles
            ids = bvh.tri_index[first : first + count]
            t, _, _ = traverse.intersect_triangles(
                origin, direction, tri["vertex0"][ids], tri["vertex1"][ids], tri["vertex2"][ids]
            )
            t_best = min(t_best, t.min())
        else:  # interior: both children go on the stack
            stack += [first, first + 1]
    return t_best


def warp_efficiency(visits, warp=32):
    """Mean over warps (``warp`` consecutive rays) of mean / max of ``visits`` per warp,
    skipping warps whose rays all miss (max 0)."""
    per_warp = np.asarray(visits, float).reshape(-1, warp)
    top = per_warp.max(axis=1)
    busy = top > 0
    return float((per_warp[busy].mean(axis=1) / top[busy]).mean())


# ---------------------------------------------------------------------------------------------
# 10 massive


def split_bits(n_instances, max_prims):
    """Low bits of the 32-bit ``inst_prim`` for the primitive id: just enough for ``max_prims``
    triangles; raises ValueError where the instance ids do not fit the rest."""
    bits = max(1, int(max_prims - 1).bit_length())  # ids 0 .. max_prims - 1
    largest = ((n_instances - 1) << bits) | (max_prims - 1)
    if n_instances > 1 << (32 - bits) or largest >= 0xFFFFFFFF:  # 0xFFFFFFFF marks a miss
        raise ValueError(f"{n_instances} instances of {max_prims} triangles need over 32 bits")
    return bits


def most_instances(split_bits, max_prims):
    """The largest instance count whose ids fit beside ``max_prims`` triangle ids, found by
    bisection on ``split_bits`` raising ValueError."""
    lo, hi = 1, 1 << 32  # lo fits, hi does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            split_bits(mid, max_prims)
            lo = mid
        except ValueError:
            hi = mid
    return lo


# ---------------------------------------------------------------------------------------------
# 11 workflow


def pareto_front(x, y):
    """Indices of the points (x, y) that no other point beats in both (smaller is better), in
    order of x."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    order = np.lexsort((y, x))  # by x; of equal x, the best y first
    best_so_far = np.minimum.accumulate(y[order])
    before = np.concatenate([[np.inf], best_so_far[:-1]])
    return order[y[order] < before]  # strictly better y than everything at smaller or equal x


def break_even_rays(a, b, k):
    """The number of rays R at which settings ``a`` and ``b`` (rows with ``"build_ms"`` and
    ``"sah_cost"``) take equally long a frame, ``T = t_build + R k C`` with ``k`` seconds per ray
    and unit of SAH cost; inf where their costs are equal (the two lines never cross). A
    negative R means one of them is faster at every ray count."""
    extra_build = (b["build_ms"] - a["build_ms"]) / 1e3  # seconds
    saved_per_ray = k * (a["sah_cost"] - b["sah_cost"])  # seconds
    if saved_per_ray == 0:
        return float("inf")
    return extra_build / saved_per_ray
