"""The level-by-level build shared by the stage 1-3 builders.

The builders differ only in how they choose a split; this module does everything else, one tree
level at a time, with no Python loop over nodes or triangles:

1. Before the first level, sort the triangle indices by centroid once per axis: ``order[k]``.
2. Every node owns one range ``first .. first + count`` of slots, the same range in all three
   orders, and in ``order[k]`` its triangles are sorted by centroid ``k``.
3. For all nodes of a level at once: compute the boxes (one ``reduceat`` over the range), ask the
   split policy for ``(split, axis, n_left)`` per node, and partition every order *stably* within
   each range: the first ``n_left`` triangles of ``order[axis]`` go left, all other go right. A
   stable partition keeps each child's triangles sorted in all three orders, so nothing is sorted
   again (that is what makes the full-sweep SAH of stage 2 affordable).
4. The children become the next level; the loop runs once per level.

Depth is limited by :data:`bvhlab.bvh.MAX_DEPTH`: a node at depth ``MAX_DEPTH - 1`` becomes a
leaf whatever its size, so the traversal stack never overflows. Splits always leave both children
non-empty, so the build also ends on degenerate input (all centroids equal, duplicates, slivers);
there, the policies make leaves of the triangles they cannot separate.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .bvh import BVH, MAX_DEPTH, NODE_DTYPE, ROOT
from .mesh import Mesh


@dataclass
class Level:
    """The nodes of one tree level, handed to a split policy.

    ``S`` nodes own ``m`` slots in all; arrays of length ``S`` are per node, of length ``m`` per
    slot (in slot order, so the slots of node ``s`` are ``starts[s] .. starts[s] + count[s]``).
    """

    depth: int
    first: np.ndarray    # (S,) int64: first slot of each node
    count: np.ndarray    # (S,) int64: triangles per node
    starts: np.ndarray   # (S,) int64: index of each node's first slot in ``slots``
    slots: np.ndarray    # (m,) int64: the slots of all nodes, ascending
    segment: np.ndarray  # (m,) int64: which node (0..S-1) owns each slot
    box_min: np.ndarray  # (S, 3) float32: node boxes
    box_max: np.ndarray  # (S, 3) float32
    order: np.ndarray    # (3, F) int32: triangle index per slot, sorted by centroid per axis
    centroids: np.ndarray  # (F, 3) float32
    tri_min: np.ndarray  # (F, 3) float32: triangle boxes
    tri_max: np.ndarray  # (F, 3) float32

    def sorted_along(self, axis: int) -> np.ndarray:
        """(m,) int32: the triangles of every node, sorted by centroid ``axis``."""
        return self.order[axis, self.slots]


def build(mesh: Mesh, choose_split, method: str, params: dict) -> BVH:
    """Build a BVH level by level with the split policy ``choose_split(level)``.

    The policy returns ``(split, axis, n_left)``, three (S,) arrays: whether to split each node,
    along which axis, and how many triangles (the first ones in ``order[axis]``) go left.
    """
    start_time = time.perf_counter()
    corners = mesh.corners
    tri_min, tri_max = corners.min(axis=1), corners.max(axis=1)
    centroids = mesh.tri["centroid"]
    n = len(mesh)
    order = np.stack([np.argsort(centroids[:, k], kind="stable") for k in range(3)]).astype(np.int32)
    nodes = np.zeros(max(2 * n, 1), NODE_DTYPE)
    goes_left = np.zeros(n, bool)

    node_id = np.array([ROOT])
    first = np.array([0], np.int64)
    count = np.array([n], np.int64)
    next_free = ROOT + 2  # node 1 stays unused: sibling pairs then share a 64-byte line
    for depth in range(MAX_DEPTH):
        starts = np.cumsum(count) - count
        slots = np.repeat(first - starts, count) + np.arange(count.sum())
        segment = np.repeat(np.arange(len(count)), count)
        tris = order[0, slots]
        box_min = np.minimum.reduceat(tri_min[tris], starts)
        box_max = np.maximum.reduceat(tri_max[tris], starts)
        nodes["aabb_min"][node_id] = box_min
        nodes["aabb_max"][node_id] = box_max
        level = Level(depth, first, count, starts, slots, segment, box_min, box_max,
                      order, centroids, tri_min, tri_max)
        if depth == MAX_DEPTH - 1:
            split = np.zeros(len(count), bool)
        else:
            split, axis, n_left = choose_split(level)
            split = split & (n_left >= 1) & (n_left < count)

        leaf = ~split
        nodes["left_first"][node_id[leaf]] = first[leaf]
        nodes["tri_count"][node_id[leaf]] = count[leaf]
        if not split.any():
            break
        children = next_free + 2 * np.arange(split.sum())
        next_free += 2 * int(split.sum())
        nodes["left_first"][node_id[split]] = children
        _partition(level, split, axis, n_left, goes_left)

        nl, f, c = n_left[split], first[split], count[split]
        node_id = np.stack([children, children + 1], axis=1).reshape(-1)
        first = np.stack([f, f + nl], axis=1).reshape(-1)
        count = np.stack([nl, c - nl], axis=1).reshape(-1)

    nodes = nodes[: next_free if next_free > ROOT + 2 else 1]
    return BVH(mesh, nodes, order[0].astype(np.uint32), method, dict(params),
               time.perf_counter() - start_time)


def _partition(level: Level, split, axis, n_left, goes_left) -> None:
    """Stable in-range partition of all three orders of the splitting nodes (in place)."""
    keep = split[level.segment]
    slots = level.slots[keep]
    seg = level.segment[keep]
    # which triangles go left: the first n_left of each node along its split axis
    along_axis = level.order[axis[seg], slots]
    rank = slots - level.first[seg]
    goes_left[along_axis] = rank < n_left[seg]

    # slots are grouped by node; index of each node's first slot inside `slots`
    counts = level.count[split]
    seg_start = np.repeat(np.cumsum(counts) - counts, counts)
    local = np.arange(len(slots)) - seg_start
    first = level.first[seg]
    left_total = n_left[seg]
    for k in range(3):
        tris = level.order[k, slots]
        left = goes_left[tris]
        lefts_before = np.cumsum(left) - left
        lefts_before -= lefts_before[seg_start]
        new_slot = np.where(left, first + lefts_before, first + left_total + (local - lefts_before))
        level.order[k, new_slot] = tris

