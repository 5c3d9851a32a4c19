"""The level-by-level build shared by the stage 1-3 builders.

The builders differ only in how they choose a split; this module does everything else, one tree
level at a time, with no Python loop over nodes or triangles:

1. Before the first level, sort the triangles by centroid once per axis: ``order[k]``, and next
   to each order a *payload* (the centroid along ``k`` and the triangle's box) in the same order.
2. The nodes of a level own consecutive ranges ``first .. first + count`` of these working
   arrays, the same range in all three orders; in ``order[k]`` a node's triangles are sorted by
   centroid ``k``.
3. For all nodes of a level at once: compute the boxes (one ``reduceat`` over the ranges), ask
   the split policy for ``(split, axis, n_left)`` per node, and partition every order and
   payload *stably*: the first ``n_left`` triangles of ``order[axis]`` go left, the others right.
   A stable partition keeps each child's triangles sorted in all three orders, so nothing is
   sorted again (that is what makes the full-sweep SAH of stage 2 affordable).
4. Leaves leave the working arrays (their triangles go to ``tri_index``), so the next level's
   arrays hold only the triangles still to split, in order: the policies read plain slices.

Depth is limited by :data:`bvhlab.core.bvh.MAX_TREE_DEPTH`: a node at depth ``MAX_TREE_DEPTH - 1`` becomes a
leaf whatever its size, so the traversal stack never overflows. Splits always leave both children
non-empty, so the build also ends on degenerate input (all centroids equal, duplicates, slivers);
there, the policies make leaves of the triangles they cannot separate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from bvhlab.core.bvh import BVH, MAX_TREE_DEPTH, NODE_DTYPE, ROOT
from bvhlab.core.mesh import Mesh

#: Rows of the per-axis payload that travels with each order: the centroid along that axis,
#: then the triangle's box (min x, y, z, max x, y, z).
CENTROID, BOX_MIN, BOX_MAX = 0, slice(1, 4), slice(4, 7)


@dataclass
class Level:
    """The nodes of one tree level, handed to a split policy.

    ``S`` nodes, each with at least two triangles, own the ``m`` working slots in order: node
    ``s`` owns ``first[s] .. first[s] + count[s]``.
    """

    depth: int
    first: np.ndarray  # (S,) int64: first working slot of each node
    count: np.ndarray  # (S,) int64: triangles per node, >= 2
    segment: np.ndarray  # (m,) int64: which node (0..S-1) owns each slot
    box_min: np.ndarray  # (S, 3) float32: node boxes
    box_max: np.ndarray  # (S, 3) float32
    order: np.ndarray  # (3, m) int32: triangle per slot, sorted by centroid per axis
    payload: np.ndarray  # (3, 7, m) float32: per axis, CENTROID/BOX_MIN/BOX_MAX rows in that order

    @property
    def starts(self) -> np.ndarray:
        """(S,) first slot of each node (the same as ``first``: slots are consecutive)."""
        return self.first

    def sorted_along(self, axis: int) -> np.ndarray:
        """(m,) int32: the triangles of every node, sorted by centroid ``axis``."""
        return self.order[axis]

    def payload_along(self, axis: int) -> np.ndarray:
        """(7, m) float32: centroid ``axis`` and box of every triangle, in ``order[axis]``."""
        return self.payload[axis]


def run_boxes(payload: np.ndarray, run: np.ndarray):
    """Boxes ((R, 3) min, (R, 3) max) of the runs of ``payload`` (7, m) starting at ``run``."""
    return (
        np.minimum.reduceat(payload[BOX_MIN], run, axis=1).T,
        np.maximum.reduceat(payload[BOX_MAX], run, axis=1).T,
    )


def area32(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Surface areas of boxes (..., 3) in float32, 0 for an empty box: the split policies'
    working precision (the tree's reported cost uses :func:`bvhlab.core.bvh.box_area`)."""
    e = np.maximum(hi - lo, np.float32(0))
    x, y, z = e[..., 0], e[..., 1], e[..., 2]
    return np.float32(2) * (x * y + y * z + z * x)


def build(mesh: Mesh, choose_split, method: str, params: dict) -> BVH:
    """Build a BVH level by level with the split policy ``choose_split(level)``.

    The policy returns ``(split, axis, n_left)``, three (S,) arrays: whether to split each node,
    along which axis, and how many triangles (the first ones in ``order[axis]``) go left.
    """
    start_time = time.perf_counter()
    corners = mesh.corners
    nodes, index = build_boxes(
        corners.min(axis=1), corners.max(axis=1), mesh.tri["centroid"], choose_split
    )
    return BVH(mesh, nodes, index, method, dict(params), time.perf_counter() - start_time)


def build_boxes(box_min, box_max, centroids, choose_split):
    """The engine over any primitives given by their boxes and centroids ((P, 3) float32 each).

    Returns ``(nodes, index)``: the node array and the primitive index per leaf slot.
    """
    n = len(centroids)
    order = np.stack([np.argsort(centroids[:, k], kind="stable") for k in range(3)]).astype(
        np.int32
    )
    rows = np.concatenate([centroids.T, box_min.T, box_max.T]).astype(np.float32)  # (9, P)
    payload = np.stack([rows[[k, 3, 4, 5, 6, 7, 8]][:, order[k]] for k in range(3)])
    nodes = np.zeros(max(2 * n, 1), NODE_DTYPE)
    tri_index = np.zeros(n, np.uint32)
    goes_left = np.zeros(n, bool)

    if n == 1:  # a single primitive: the root is the only node, a leaf
        nodes["aabb_min"][0], nodes["aabb_max"][0] = box_min[0], box_max[0]
        nodes["tri_count"][0] = 1
        return nodes[:1], tri_index
    node_id = np.array([ROOT])
    first = np.array([0], np.int64)  # in the working arrays
    out_first = np.array([0], np.int64)  # in tri_index
    count = np.array([n], np.int64)
    next_free = ROOT + 2  # node 1 stays unused: sibling pairs then share a 64-byte line
    for depth in range(MAX_TREE_DEPTH):
        segment = np.repeat(np.arange(len(count)), count)
        box_min, box_max = run_boxes(payload[0], first)
        nodes["aabb_min"][node_id] = box_min
        nodes["aabb_max"][node_id] = box_max
        level = Level(depth, first, count, segment, box_min, box_max, order, payload)
        if depth < MAX_TREE_DEPTH - 1:
            split, axis, n_left = choose_split(level)
            split = split & (n_left >= 1) & (n_left < count)
        else:
            split = np.zeros(len(count), bool)

        leaf = ~split
        _emit_leaves(
            nodes, tri_index, node_id[leaf], first[leaf], out_first[leaf], count[leaf], order[0]
        )
        if not split.any():
            break
        children = next_free + 2 * np.arange(split.sum())
        next_free += 2 * int(split.sum())
        nodes["left_first"][node_id[split]] = children
        nl, c, of = n_left[split], count[split], out_first[split]
        child_id = np.stack([children, children + 1], axis=1).reshape(-1)
        child_count = np.stack([nl, c - nl], axis=1).reshape(-1)
        child_out = np.stack([of, of + nl], axis=1).reshape(-1)
        order, payload, child_first = _partition(
            level,
            split,
            axis,
            n_left,
            goes_left,
            child_count,
            child_id,
            child_out,
            nodes,
            tri_index,
        )
        keep = child_count > 1  # single triangles became leaves in the partition
        node_id, first = child_id[keep], child_first[keep]
        out_first, count = child_out[keep], child_count[keep]
        if not len(count):
            break

    return nodes[:next_free], tri_index


def _emit_leaves(nodes, tri_index, ids, first, out_first, count, order0) -> None:
    """Make leaves of nodes ``ids``: their triangles go to ``tri_index`` at ``out_first``."""
    nodes["left_first"][ids] = out_first
    nodes["tri_count"][ids] = count
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    tri_index[np.repeat(out_first, count) + local] = order0[np.repeat(first, count) + local]


def _partition(
    level: Level, split, axis, n_left, goes_left, child_count, child_id, child_out, nodes, tri_index
):
    """Stable partition of the splitting nodes' triangles into next level's working arrays.

    Returns the new ``order``, ``payload`` and each child's first slot there. Children of one
    triangle become leaves here and get no slot (they are written to a spare last column).
    """
    seg = level.segment
    m = len(seg)
    slot = np.arange(m)
    # which triangles go left: the first n_left of each node along its split axis
    along_axis = level.order[axis[seg], slot]
    goes_left[along_axis] = slot - level.first[seg] < n_left[seg]

    keep_child = child_count > 1
    child_first = np.cumsum(np.where(keep_child, child_count, 0)) - np.where(
        keep_child, child_count, 0
    )
    m_next = int(child_count[keep_child].sum())
    # per splitting node (index into the split nodes): its children are 2j and 2j + 1
    split_rank = np.cumsum(split) - 1
    in_split = split[seg]
    j = split_rank[seg]
    order = np.empty((3, m_next + 1), np.int32)
    payload = np.empty((3, 7, m_next + 1), np.float32)
    first = level.first[seg]
    for k in range(3):
        tris = level.order[k]
        left = goes_left[tris]
        lefts_before = np.cumsum(left) - left
        lefts_before -= lefts_before[first]  # within the node
        rights_before = (slot - first) - lefts_before
        child = 2 * j + (~left)
        rank = np.where(left, lefts_before, rights_before)
        dest = np.where(in_split & keep_child[child], child_first[child] + rank, m_next)
        order[k, dest] = tris
        payload[k][:, dest] = level.payload[k]
        if k == 0:  # single-triangle children: leaves now
            single = np.flatnonzero(in_split & ~keep_child[child])
            c = child[single]
            tri_index[child_out[c]] = tris[single]
            ids = child_id[c]
            nodes["aabb_min"][ids] = level.payload[0][BOX_MIN, single].T
            nodes["aabb_max"][ids] = level.payload[0][BOX_MAX, single].T
            nodes["left_first"][ids] = child_out[c]
            nodes["tri_count"][ids] = 1
    return order[:, :m_next], payload[:, :, :m_next], child_first
