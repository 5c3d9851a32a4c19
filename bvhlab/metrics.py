"""Tree quality beyond the SAH cost: end-point overlap, leaf count variability, ray distributions.

The SAH cost predicts the traversal cost of a tree imperfectly. Aila, Karras and Laine ("On
Quality Metrics of Bounding Volume Hierarchies", HPG 2013) add two measures that explain what it
misses; ray-distribution heuristics (Fabianowski, Fowler and Dingliana 2009; Bittner and Havran
2009) replace its surface-area probabilities by those of the rays a scene really shoots. This
module computes them side by side, for a binary :class:`~bvhlab.core.bvh.BVH` and for the wide
trees of :mod:`bvhlab.wide`, in numpy (loops over tree depth and over bounded batches only).

Notation: ``N`` the tree's nodes (for a wide tree: its wide nodes and its leaf children), ``I``
and ``L`` the interior nodes and the leaves, ``A(n)`` the surface area of node ``n``'s box,
``T(n)`` the triangles of leaf ``n``, and the cost of a node

    ``c(n) = c_trav`` for ``n`` in ``I``,  ``c(n) = c_int * T(n)`` for ``n`` in ``L``

(:data:`~bvhlab.core.bvh.C_TRAV`, :data:`~bvhlab.core.bvh.C_INT`; a wide node is one traversal
step, as in :func:`bvhlab.wide.wide_sah_cost`).

* :func:`sah` ``= sum_n c(n) A(n) / A(root)``: the expected cost of a random infinite line that
  hits the root box (:func:`bvhlab.core.bvh.sah_cost`, :func:`bvhlab.wide.wide_sah_cost`).
* :func:`epo` ``= sum_n c(n) A((S \\ Q(n)) & box(n)) / A(S)``: ``S`` the scene's surface (every
  triangle), ``Q(n)`` the surface referenced in ``n``'s subtree, ``A(X)`` the area of a piece of
  surface. A ray ending on surface that lies inside a node's box but belongs elsewhere must still
  enter that node: the end-point overlap counts that work; a tree without it scores 0.
* :func:`lcv`: the standard deviation, over a ray set, of the number of leaves a ray enters.
* :func:`ray_distribution` ``= sum_n c(n) P(n)``, ``P(n)`` the fraction of a ray set's rays whose
  segment enters ``n``'s box (a counting traversal that enters every box the segment passes).

:func:`spearman` and :func:`linear_fit` compare a metric with a measured cost across trees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bvhlab import traverse, wide
from bvhlab.core.bvh import BVH, C_INT, C_TRAV, ROOT, box_area, node_depths, sah_cost
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Rays

#: Weight of the EPO cost in tinybvh's ``BVH::EPOCost``: ``(1 - W_EPO) SAH + W_EPO EPO``.
W_EPO = 0.71
#: The segment a ray's counting traversal follows (:func:`ray_distribution`): ``"hit"`` from
#: ``t_min`` to its closest hit (or ``t_max`` on a miss), ``"full"`` from ``t_min`` to ``t_max``.
SEGMENTS = ("hit", "full")
#: Most (query, node) or (ray, node) pairs one batch of the pair loops holds.
PAIRS_PER_BATCH = 1 << 18


@dataclass(eq=False)
class NodeTable:
    """Any bvhlab tree as one table of boxes: what the metrics read.

    For a binary BVH the rows are its nodes (node 1, the padding slot, unused). For a wide tree
    the rows are its wide nodes (row ``i`` is wide node ``i``, its box the slot its parent holds
    it in) followed by one row per leaf child.

    Attributes
    ----------
    lo, hi : (M, 3) float32
        Node boxes.
    leaf : (M,) bool
    count : (M,) int64
        Triangles of a leaf (0 for an interior node).
    first : (M,) int64
        A leaf's first slot in ``tri``.
    children : (M, W) int64
        Child rows of an interior node, -1 for none.
    depth : (M,) int64
        Root 0; -1 for an unused row.
    tri : (R,) int64
        Mesh triangle of each leaf slot (R >= F with spatial splits).
    mesh : Mesh
    """

    lo: np.ndarray
    hi: np.ndarray
    leaf: np.ndarray
    count: np.ndarray
    first: np.ndarray
    children: np.ndarray
    depth: np.ndarray
    tri: np.ndarray
    mesh: Mesh

    @property
    def used(self) -> np.ndarray:
        """(M,) bool: rows that are nodes of the tree."""
        return self.depth >= 0

    def cost(self, c_trav: float = C_TRAV, c_int: float = C_INT) -> np.ndarray:
        """(M,) float64 ``c(n)``: ``c_trav`` interior, ``c_int * T(n)`` leaf, 0 unused."""
        c = np.where(self.leaf, c_int * self.count.astype(np.float64), c_trav)
        return np.where(self.used, c, 0.0)


def node_table(tree: BVH | wide.WideBVH) -> NodeTable:
    """The :class:`NodeTable` of a binary or a wide tree."""
    if isinstance(tree, BVH):
        nodes = tree.nodes
        depth = node_depths(nodes).astype(np.int64)
        count = nodes["tri_count"].astype(np.int64)
        leaf = (count > 0) & (depth >= 0)
        left = nodes["left_first"].astype(np.int64)
        interior = ~leaf & (depth >= 0)
        children = np.where(interior[:, None], left[:, None] + np.arange(2), -1)
        if len(nodes) == 1 and leaf[ROOT]:
            children = np.full((1, 2), -1, np.int64)
        return NodeTable(
            nodes["aabb_min"].astype(np.float32),
            nodes["aabb_max"].astype(np.float32),
            leaf,
            np.where(leaf, count, 0),
            np.where(leaf, left, 0),
            children,
            depth,
            tree.tri_index.astype(np.int64),
            tree.mesh,
        )
    if isinstance(tree, wide.WideBVH):
        kind = tree.child_kind
        n_wide, width = kind.shape
        inner, is_leaf = kind == 1, kind == 2
        n_leaf = int(is_leaf.sum())
        m = n_wide + n_leaf
        ref, _ = wide.decoded_children(tree)
        children = np.full((m, width), -1, np.int64)
        block = np.full((n_wide, width), -1, np.int64)
        block[inner] = 1 + np.arange(int(inner.sum()))  # breadth first, row-major (wide.check)
        block[is_leaf] = n_wide + np.arange(n_leaf)
        children[:n_wide] = block
        lo = np.empty((m, 3), np.float32)
        hi = np.empty((m, 3), np.float32)
        lo[0], hi[0] = tree.root_box
        lo[block[inner]], hi[block[inner]] = tree.child_lo[inner], tree.child_hi[inner]
        lo[n_wide:], hi[n_wide:] = tree.child_lo[is_leaf], tree.child_hi[is_leaf]
        depth = np.empty(m, np.int64)
        depth[:n_wide] = tree.node_depth
        parent_row = np.repeat(np.arange(n_wide), is_leaf.sum(axis=1))
        depth[n_wide:] = tree.node_depth[parent_row] + 1
        leaf = np.zeros(m, bool)
        leaf[n_wide:] = True
        count = np.zeros(m, np.int64)
        count[n_wide:] = tree.child_count[is_leaf]
        first = np.zeros(m, np.int64)
        first[n_wide:] = ref[is_leaf]
        return NodeTable(lo, hi, leaf, count, first, children, depth,
                         tree.tri_order.astype(np.int64), tree.mesh)  # fmt: skip
    raise ValueError(f"expected a BVH or a WideBVH, got {type(tree).__name__}")


# ---- SAH ----------------------------------------------------------------------------------


def sah(tree: BVH | wide.WideBVH, c_trav: float = C_TRAV, c_int: float = C_INT) -> float:
    """The SAH cost ``sum_n c(n) A(n) / A(root)`` (the tree's own cost function).

    Binary trees: :func:`bvhlab.core.bvh.sah_cost`; wide trees: :func:`bvhlab.wide.wide_sah_cost`.
    """
    if isinstance(tree, BVH):
        return sah_cost(tree, c_trav, c_int)
    if isinstance(tree, wide.WideBVH):
        return wide.wide_sah_cost(tree, c_trav, c_int)
    raise ValueError(f"expected a BVH or a WideBVH, got {type(tree).__name__}")


def table_sah(table: NodeTable, c_trav: float = C_TRAV, c_int: float = C_INT) -> float:
    """``sum_n c(n) A(n) / A(root)`` over a :class:`NodeTable` (equals :func:`sah`)."""
    area = box_area(table.lo, table.hi)
    root_area = area[ROOT]
    if root_area <= 0:
        area, root_area = np.ones_like(area), 1.0
    return float((table.cost(c_trav, c_int) * area).sum() / root_area)


# ---- EPO ----------------------------------------------------------------------------------


def subtree_slots(tree: BVH | wide.WideBVH | NodeTable, node: int) -> np.ndarray:
    """(k,) int64 leaf slots (indices into the tree's triangle order) under row ``node``: its
    leaves' ranges, found a level at a time. ``table.tri[subtree_slots(...)]`` are the mesh
    triangles of ``Q(node)``."""
    table = tree if isinstance(tree, NodeTable) else node_table(tree)
    if not 0 <= int(node) < len(table.depth) or table.depth[int(node)] < 0:
        raise ValueError(f"node {node} is not a node of this tree")
    level = np.array([int(node)], np.int64)
    leaves = []
    while len(level):  # a loop over the subtree's levels
        leaves.append(level[table.leaf[level]])
        kids = table.children[level[~table.leaf[level]]]
        level = kids[kids >= 0]
    leaf = np.concatenate(leaves)
    count = table.count[leaf]
    return np.repeat(table.first[leaf], count) + (
        np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    )


def triangle_areas(v0: np.ndarray, v1: np.ndarray, v2: np.ndarray) -> np.ndarray:
    """(...,) float64 areas of triangles given by their corners (..., 3)."""
    a, b, c = (np.asarray(v, np.float64) for v in (v0, v1, v2))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=-1)


def clipped_areas(
    v0: np.ndarray, v1: np.ndarray, v2: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Areas of triangles clipped to boxes, elementwise (Sutherland-Hodgman, float64).

    Parameters
    ----------
    v0, v1, v2 : (P, 3) float arrays
        Triangle corners.
    lo, hi : (P, 3) float arrays
        Box corners; the box is closed (a triangle on a face keeps that face's part, of area 0
        for a triangle lying in the face plane only if it is degenerate there).

    Returns
    -------
    (P,) float64
        ``A(triangle & box)``: 0 where they do not overlap, the triangle's area where the box
        holds it.

    The triangle is clipped by the six planes ``x_k >= lo_k`` and ``x_k <= hi_k`` in turn; a
    clipped vertex is placed exactly on its plane; the convex polygon left is fanned from its
    first vertex.
    """
    poly = np.stack([v0, v1, v2], axis=1).astype(np.float64)  # (P, 3, 3)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    out = np.zeros(len(poly), np.float64)
    inside = np.all((poly >= lo[:, None]) & (poly <= hi[:, None]), axis=(1, 2))
    out[inside] = triangle_areas(poly[inside, 0], poly[inside, 1], poly[inside, 2])
    rows = np.flatnonzero(~inside)  # the polygons still being clipped
    verts = poly[rows]
    n = np.full(len(rows), 3, np.int64)
    for axis in range(3):  # six planes: a loop over axes and sides
        for side in (0, 1):
            plane = (lo if side == 0 else hi)[rows, axis]
            k = verts.shape[1]
            valid = np.arange(k)[None] < n[:, None]
            x = verts[..., axis]
            outside = valid & ((x < plane[:, None]) if side == 0 else (x > plane[:, None]))
            cut = np.flatnonzero(outside.any(axis=1))  # only these change
            grown = np.zeros((len(rows), k + 1, 3), np.float64)
            grown[:, :k] = verts
            if len(cut):
                clipped, n_cut = _clip_plane(verts[cut], n[cut], axis, plane[cut], side == 0)
                grown[cut] = clipped
                n[cut] = n_cut
            alive = n >= 3
            rows, verts, n = rows[alive], grown[alive], n[alive]
    if len(rows):
        a = verts[:, :1]
        fan = 0.5 * np.linalg.norm(np.cross(verts[:, 1:-1] - a, verts[:, 2:] - a), axis=-1)
        j = np.arange(1, verts.shape[1] - 1)
        out[rows] = np.where(j[None] < (n - 1)[:, None], fan, 0.0).sum(axis=1)
    return out


def _clip_plane(verts, n, axis, plane, keep_above):
    """One Sutherland-Hodgman step: keep the side ``x_axis >= plane`` (or ``<=``) of each
    convex polygon (``verts`` (p, k, 3), ``n`` vertices each). Each edge ``i -> i + 1`` emits
    its start if kept, then the crossing point if it crosses; (p, k + 1, 3) and the new counts
    come back (a convex polygon gains at most one vertex)."""
    p, k = verts.shape[:2]
    idx = np.arange(k)
    valid = idx[None] < n[:, None]
    a = verts
    b = np.concatenate([verts[:, 1:], verts[:, :1]], axis=1)
    b[np.arange(p), n - 1] = verts[:, 0]  # the closing edge
    pa = plane[:, None]
    ina = (a[..., axis] >= pa) if keep_above else (a[..., axis] <= pa)
    inb = (b[..., axis] >= pa) if keep_above else (b[..., axis] <= pa)
    cross = valid & (ina != inb)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(cross, (pa - a[..., axis]) / (b[..., axis] - a[..., axis]), 0.0)
    x = a + s[..., None] * (b - a)
    x[..., axis] = np.where(cross, pa, x[..., axis])  # exactly on the plane
    cand = np.stack([a, x], axis=2).reshape(p, 2 * k, 3)
    keep = np.stack([valid & ina, cross], axis=2).reshape(p, 2 * k)
    pos = np.cumsum(keep, axis=1) - 1
    new_n = np.minimum(keep.sum(axis=1), k + 1)
    out = np.zeros((p, k + 1, 3), np.float64)
    r, c = np.nonzero(keep & (pos <= k))
    out[r, pos[r, c]] = cand[r, c]
    return out, new_n


def leaf_ranges(table: NodeTable) -> tuple[np.ndarray, np.ndarray]:
    """Where each row's leaves sit in a depth-first order of the tree's leaves.

    Returns
    -------
    offset, n_leaves : (M,) int64
        Row ``n``'s subtree holds the leaves numbered ``offset[n] .. offset[n] + n_leaves[n] - 1``
        (children in their slot order), so ``n`` is leaf ``l``'s ancestor or ``l`` itself exactly
        when ``offset[n] <= offset[l] < offset[n] + n_leaves[n]`` (:func:`on_leaf_path`).
        Found a level at a time: counts bottom-up, offsets top-down.
    """
    m = len(table.depth)
    n_leaves = np.where(table.leaf & table.used, 1, 0).astype(np.int64)
    offset = np.zeros(m, np.int64)
    interior = table.used & ~table.leaf
    deepest = int(table.depth.max()) if m else 0
    levels = [np.flatnonzero(interior & (table.depth == d)) for d in range(deepest + 1)]
    for rows in reversed(levels):  # a loop over tree depth: children's counts first
        kids = table.children[rows]
        n_leaves[rows] = np.where(kids >= 0, n_leaves[np.maximum(kids, 0)], 0).sum(axis=1)
    for rows in levels:  # a loop over tree depth: parents' offsets first
        kids = table.children[rows]
        counts = np.where(kids >= 0, n_leaves[np.maximum(kids, 0)], 0)
        before = np.cumsum(counts, axis=1) - counts
        real = kids >= 0
        offset[kids[real]] = (offset[rows][:, None] + before)[real]
    return offset, n_leaves


def on_leaf_path(offset, n_leaves, node, leaf) -> np.ndarray:
    """Elementwise: is row ``node`` the row ``leaf`` or one of its ancestors? (:func:`leaf_ranges`)"""
    return (offset[node] <= offset[leaf]) & (offset[leaf] < offset[node] + n_leaves[node])


def slot_leaves(table: NodeTable) -> np.ndarray:
    """(R,) int64: the leaf row holding each slot of ``table.tri``."""
    leaves = np.flatnonzero(table.leaf & table.used)
    count = table.count[leaves]
    out = np.full(len(table.tri), -1, np.int64)
    rank = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    out[np.repeat(table.first[leaves], count) + rank] = np.repeat(leaves, count)
    return out


def epo_areas(tree: BVH | wide.WideBVH | NodeTable, nodes=None) -> np.ndarray:
    """Per node, the area of surface inside its box that its subtree does not hold.

    ``E(n) = A((S \\ Q(n)) & box(n))`` (see the module docstring), found with the tree itself
    as the search structure, one leaf reference (a slot of the tree's triangle order) at a time
    in the kernel's terms, all of them at once here: each reference walks the tree from the
    root, entering every node whose box overlaps the part of its triangle its leaf holds; a node
    that is not on the path from the root to the reference's own leaf gets the area of that
    part inside its box (:func:`clipped_areas`). The walk advances bounded batches of
    (reference, node) pairs a step at a time, as :func:`count_entries` does with rays;
    :func:`bvhlab.backends.warp_metrics.epo_areas` runs the same walk one reference per thread.

    With spatial splits (:mod:`bvhlab.sbvh`) a leaf holds a *piece* of a triangle, the part
    inside the leaf's box, so a reference is clipped to the overlap of its leaf's box and the
    node's box. Without them a triangle lies inside its leaf's box and this changes nothing.

    Parameters
    ----------
    tree : BVH, WideBVH or NodeTable
    nodes : array of int, optional
        Rows of :func:`node_table` to compute (default: all). For a binary BVH these are its
        node indices.

    Returns
    -------
    (M,) float64
        ``E(n)`` for the requested rows, 0 elsewhere (and for the root, which holds everything).
    """
    table = tree if isinstance(tree, NodeTable) else node_table(tree)
    m = len(table.depth)
    wanted = epo_wanted(table, nodes)
    out = np.zeros(m, np.float64)
    offset, n_leaves = leaf_ranges(table)
    leaf_of = slot_leaves(table)
    corners = table.mesh.corners.astype(np.float64)[table.tri]  # (R, 3, 3)
    # the part of each reference's triangle its leaf can hold: its box within the leaf's
    region_lo = np.maximum(corners.min(axis=1), table.lo[leaf_of])
    region_hi = np.minimum(corners.max(axis=1), table.hi[leaf_of])
    n_refs = len(leaf_of)
    stack = [(np.arange(n_refs), np.full(n_refs, ROOT, np.int64))]
    while stack:  # a loop over bounded batches of (reference, node) pairs, a step at a time
        ref, node = stack.pop()
        if len(ref) > PAIRS_PER_BATCH:
            stack.append((ref[PAIRS_PER_BATCH:], node[PAIRS_PER_BATCH:]))
            ref, node = ref[:PAIRS_PER_BATCH], node[:PAIRS_PER_BATCH]
        keep = _overlap(table.lo[node], table.hi[node], region_lo[ref], region_hi[ref])
        ref, node = ref[keep], node[keep]
        leaf = leaf_of[ref]
        # a node on the reference's own leaf path holds it: no end-point overlap there
        add = wanted[node] & ~on_leaf_path(offset, n_leaves, node, leaf)
        if add.any():
            r, n, lf = ref[add], node[add], leaf[add]
            lo = np.maximum(table.lo[n], table.lo[lf])
            hi = np.minimum(table.hi[n], table.hi[lf])
            c = corners[r]
            area = clipped_areas(c[:, 0], c[:, 1], c[:, 2], lo, hi)
            where, inverse = np.unique(n, return_inverse=True)
            out[where] += np.bincount(inverse, weights=area, minlength=len(where))
        inner = ~table.leaf[node]
        ref, node = ref[inner], node[inner]
        if len(ref):
            kids = table.children[node]  # (k, W)
            real = kids >= 0
            stack.append((np.repeat(ref, real.sum(axis=1)), kids[real]))
    return out


def epo_wanted(table: NodeTable, nodes=None) -> np.ndarray:
    """(M,) bool: the rows :func:`epo_areas` computes (``nodes``, default all, of the tree)."""
    m = len(table.depth)
    wanted = table.used.copy()
    if nodes is not None:
        pick = np.asarray(nodes, np.int64).ravel()
        if len(pick) and (pick.min() < 0 or pick.max() >= m):
            raise ValueError(f"nodes must be rows 0..{m - 1} of the tree's node table")
        chosen = np.zeros(m, bool)
        chosen[pick] = True
        wanted &= chosen
    return wanted


def _overlap(lo_a, hi_a, lo_b, hi_b) -> np.ndarray:
    return np.all((lo_a <= hi_b) & (lo_b <= hi_a), axis=-1)


def surface_area(mesh: Mesh) -> float:
    """``A(S)``: the total area of the mesh's triangles (float64)."""
    c = mesh.corners
    return float(triangle_areas(c[:, 0], c[:, 1], c[:, 2]).sum())


def epo(
    tree: BVH | wide.WideBVH,
    c_trav: float = C_TRAV,
    c_int: float = C_INT,
    *,
    areas: np.ndarray | None = None,
) -> float:
    """The end-point overlap cost of Aila, Karras and Laine (2013).

    ``EPO = sum_n c(n) A((S \\ Q(n)) & box(n)) / A(S)``

    with ``c(n)`` the node cost of the module docstring, ``S`` all of the mesh's surface,
    ``Q(n)`` the surface held by ``n``'s subtree and ``A(S)`` the mesh's total triangle area
    (:func:`surface_area`): the expected extra work for a ray that ends on a random point of the
    surface, from nodes whose boxes hold that point though their subtrees do not. 0 for a tree
    whose boxes hold only their own surface. ``areas`` reuses :func:`epo_areas`.
    """
    table = node_table(tree)
    e = epo_areas(table) if areas is None else areas
    total = surface_area(table.mesh)
    if total <= 0:
        return 0.0
    return float((table.cost(c_trav, c_int) * e).sum() / total)


def sah_epo(tree: BVH, weight: float = W_EPO, *, epo_value: float | None = None) -> float:
    """tinybvh's ``BVH::EPOCost``: ``(1 - weight) * SAH + weight * EPO`` (weight 0.71)."""
    e = epo(tree) if epo_value is None else epo_value
    return float((1.0 - weight) * sah(tree) + weight * e)


# ---- rays: ray-distribution cost and LCV --------------------------------------------------


@dataclass(eq=False)
class RayCounts:
    """What the counting traversal of a ray set found (:func:`count_entries`).

    Attributes
    ----------
    entered : (M,) int64
        Rays whose segment enters each node's box.
    interior, leaves, triangles : (n_rays,) int64
        Per ray: interior nodes and leaves entered, and the triangles of those leaves.
    n_rays : int
    segment : str
    """

    entered: np.ndarray
    interior: np.ndarray
    leaves: np.ndarray
    triangles: np.ndarray
    n_rays: int
    segment: str

    @property
    def probability(self) -> np.ndarray:
        """(M,) float64 ``P(n)``: the fraction of the rays entering each node."""
        return self.entered / max(self.n_rays, 1)


def segment_ends(tree: BVH | wide.WideBVH, rays: Rays, segment: str = "hit") -> np.ndarray:
    """(n,) float64 end of each ray's segment: its closest hit (numpy traversal) or ``t_max``."""
    if segment not in SEGMENTS:
        raise ValueError(f"segment must be one of {SEGMENTS}, got {segment!r}")
    t_max = np.asarray(rays.t_max, np.float64)
    if segment == "full":
        return t_max
    if isinstance(tree, wide.WideBVH):
        hits = wide.intersect(tree, rays)
    else:
        hits = traverse.intersect(tree, rays)
    return np.minimum(np.where(hits.hit, np.asarray(hits.t, np.float64), np.inf), t_max)


def _enters(o, inv, t0, t1, lo, hi) -> np.ndarray:
    """Does the segment ``o + t d``, ``t0 <= t <= t1``, meet the closed box? (float64 slabs; a
    NaN from ``0 * inf`` -- a ray in a face plane -- leaves that slab unbounded)."""
    with np.errstate(invalid="ignore", over="ignore"):
        a = (lo - o) * inv
        b = (hi - o) * inv
        near = np.fmax.reduce(np.fmin(a, b), axis=-1)
        far = np.fmin.reduce(np.fmax(a, b), axis=-1)
    near = np.fmax(near, t0)
    far = np.fmin(far, t1)
    return near <= far


def count_entries(
    tree: BVH | wide.WideBVH,
    rays: Rays,
    segment: str = "hit",
    *,
    t_end=None,
    table: NodeTable | None = None,
) -> RayCounts:
    """The counting traversal: every node whose box each ray's segment enters.

    Top-down, a level at a time, over (ray, node) pairs: a child's box lies in its parent's, so
    a segment that misses a node misses its whole subtree. No closest-hit culling and no
    order: ``segment="hit"`` (from ``t_min`` to the closest hit) counts the nodes any closest-hit
    traversal must enter whatever its order (a lower bound of what it visits);
    ``segment="full"`` (to ``t_max``) the nodes a traversal that never shortens the ray enters
    (an upper bound). ``t_end`` (n,) overrides the segment's end; ``table`` reuses the tree's
    :func:`node_table`.
    """
    if not isinstance(rays, Rays):
        raise ValueError(f"rays must be a bvhlab Rays, got {type(rays).__name__}")
    table = node_table(tree) if table is None else table
    n = len(rays)
    t1 = segment_ends(tree, rays, segment) if t_end is None else np.asarray(t_end, np.float64)
    t0 = np.asarray(rays.t_min, np.float64)
    o = rays.origins.astype(np.float64)
    with np.errstate(divide="ignore"):
        inv = 1.0 / rays.directions.astype(np.float64)
    entered = np.zeros(len(table.depth), np.int64)
    interior = np.zeros(n, np.int64)
    leaves = np.zeros(n, np.int64)
    triangles = np.zeros(n, np.int64)
    stack = [(np.arange(n), np.full(n, ROOT, np.int64))]
    while stack:  # a loop over bounded batches of (ray, node) pairs, depth by depth
        ray, node = stack.pop()
        if len(ray) > PAIRS_PER_BATCH:
            stack.append((ray[PAIRS_PER_BATCH:], node[PAIRS_PER_BATCH:]))
            ray, node = ray[:PAIRS_PER_BATCH], node[:PAIRS_PER_BATCH]
        hit = _enters(o[ray], inv[ray], t0[ray], t1[ray], table.lo[node], table.hi[node])
        ray, node = ray[hit], node[hit]
        entered += np.bincount(node, minlength=len(entered))
        at_leaf = table.leaf[node]
        leaves += np.bincount(ray[at_leaf], minlength=n)
        triangles += np.bincount(ray[at_leaf], weights=table.count[node[at_leaf]], minlength=n
                                 ).astype(np.int64)  # fmt: skip
        interior += np.bincount(ray[~at_leaf], minlength=n)
        ray, node = ray[~at_leaf], node[~at_leaf]
        if len(ray):
            kids = table.children[node]
            real = kids >= 0
            stack.append((np.repeat(ray, real.sum(axis=1)), kids[real]))
    return RayCounts(entered, interior, leaves, triangles, n, segment)


def ray_distribution(
    tree: BVH | wide.WideBVH,
    rays: Rays,
    segment: str = "hit",
    c_trav: float = C_TRAV,
    c_int: float = C_INT,
    *,
    counts: RayCounts | None = None,
) -> float:
    """The ray-distribution cost of a ray set: ``sum_n c(n) P(n)``.

    ``P(n)`` is the fraction of *all* the rays whose segment enters ``n``'s box
    (:func:`count_entries`), so the cost is the mean over rays of ``c_trav * (interior nodes
    entered) + c_int * (triangles of the leaves entered)``: the SAH cost with the surface-area
    probabilities ``A(n) / A(root)`` replaced by the rays' own (a ray that misses the root costs
    0). ``segment="hit"`` is the cost of a perfectly ordered closest-hit traversal,
    ``"full"`` that of one that never culls.
    """
    rc = count_entries(tree, rays, segment) if counts is None else counts
    table = node_table(tree)
    return float((table.cost(c_trav, c_int) * rc.probability).sum())


def lcv(tree: BVH | wide.WideBVH, rays: Rays, segment: str = "hit", *, counts=None) -> float:
    """Leaf count variability: ``sqrt(mean_r (L_r - mean L)^2)``, the (population) standard
    deviation over the rays of ``L_r``, the number of leaves ray ``r``'s segment enters
    (:func:`count_entries`; ``segment="hit"``: up to its closest hit).

    Aila, Karras and Laine count the leaves a ray meets to measure how unevenly the rays of
    one SIMD group work: a tree whose rays need very different numbers of leaf visits keeps
    lanes idle. Here ``L_r`` is the traversal-order-free count of leaves the segment enters.
    """
    rc = count_entries(tree, rays, segment) if counts is None else counts
    return float(np.std(rc.leaves.astype(np.float64)))


# ---- measured cost and how metrics predict it ---------------------------------------------


def measured_counts(tree: BVH | wide.WideBVH, rays: Rays, *, hits=None) -> dict:
    """The numpy traversal's counters: mean nodes visited and triangles tested per ray, and
    ``cost = C_TRAV * nodes + C_INT * triangles`` per ray (the measured side of the SAH's
    model). Binary trees count every node stepped into; wide trees their wide nodes (one
    traversal step each, as the SAH cost of a wide tree counts them). ``hits`` reuses
    :func:`counted_hits`."""
    hits = counted_hits(tree, rays) if hits is None else hits
    nodes = float(np.mean(hits.nodes_visited)) if len(rays) else 0.0
    tris = float(np.mean(hits.tris_tested)) if len(rays) else 0.0
    return {"nodes_per_ray": nodes, "tris_per_ray": tris, "cost": C_TRAV * nodes + C_INT * tris}


def counted_hits(tree: BVH | wide.WideBVH, rays: Rays):
    """The numpy traversal's closest hits with its counters (``nodes_visited``,
    ``tris_tested``)."""
    if isinstance(tree, wide.WideBVH):
        return wide.intersect(tree, rays, counters=True)
    return traverse.intersect(tree, rays, counters=True, threads=1)


def ranks(values) -> np.ndarray:
    """(n,) float64 ranks 1..n of ``values``, ties given their mean rank."""
    v = np.asarray(values, np.float64)
    order = np.argsort(v, kind="stable")
    r = np.empty(len(v), np.float64)
    r[order] = np.arange(1, len(v) + 1)
    uniq, inverse = np.unique(v, return_inverse=True)
    sums = np.bincount(inverse, weights=r)
    return sums[inverse] / np.bincount(inverse)[inverse]


def pearson(x, y) -> float:
    """Pearson's r of two (n,) samples (NaN with fewer than 2 points or a constant one)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if len(x) != len(y):
        raise ValueError(f"x has {len(x)} values, y has {len(y)}")
    if len(x) < 2:
        return float("nan")
    dx, dy = x - x.mean(), y - y.mean()
    den = np.sqrt((dx * dx).sum() * (dy * dy).sum())
    return float((dx * dy).sum() / den) if den > 0 else float("nan")


def spearman(x, y) -> float:
    """Spearman's rank correlation: Pearson's r of the ranks (ties at their mean rank)."""
    return pearson(ranks(x), ranks(y))


def linear_fit(x, y) -> tuple[float, float, float]:
    """Least-squares line ``y = slope * x + intercept`` and Pearson's r: ``(slope, intercept,
    r)``."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    r = pearson(x, y)
    if len(x) < 2 or np.ptp(x) == 0:
        return float("nan"), float("nan"), r
    slope, intercept = np.polyfit(x, y, 1)
    return float(slope), float(intercept), r


def tree_metrics(
    tree: BVH | wide.WideBVH,
    ray_sets: dict[str, Rays] | None = None,
    *,
    areas: np.ndarray | None = None,
) -> dict:
    """Every metric of ``tree``: ``sah``, ``epo``, ``sah_epo``, and per ray set ``name``:
    ``rd_<name>`` (ray-distribution cost to the closest hit), ``rd_full_<name>``,
    ``lcv_<name>``, and the measured ``nodes_<name>``, ``tris_<name>``, ``cost_<name>``.
    ``areas`` (M,) reuses :func:`epo_areas` computed elsewhere (the warp kernel's, say)."""
    table = node_table(tree)
    area = epo_areas(table) if areas is None else areas
    total = surface_area(table.mesh)
    e = float((table.cost() * area).sum() / total) if total > 0 else 0.0  # as epo()
    s = sah(tree)
    out = {"sah": s, "epo": e, "sah_epo": (1 - W_EPO) * s + W_EPO * e}
    cost = table.cost()
    for name, rays in (ray_sets or {}).items():
        hits = counted_hits(tree, rays)  # one traversal: the segments' ends and the counters
        t_max = np.asarray(rays.t_max, np.float64)
        t_hit = np.minimum(np.where(hits.hit, np.asarray(hits.t, np.float64), np.inf), t_max)
        hit = count_entries(tree, rays, "hit", t_end=t_hit, table=table)
        full = count_entries(tree, rays, "full", t_end=t_max, table=table)
        out[f"rd_{name}"] = float((cost * hit.probability).sum())
        out[f"rd_full_{name}"] = float((cost * full.probability).sum())
        out[f"lcv_{name}"] = float(np.std(hit.leaves.astype(np.float64)))
        measured = measured_counts(tree, rays, hits=hits)
        out[f"nodes_{name}"] = measured["nodes_per_ray"]
        out[f"tris_{name}"] = measured["tris_per_ray"]
        out[f"cost_{name}"] = measured["cost"]
    return out
