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
from dataclasses import dataclass, field

import numpy as np

from .bvh import BVH, MAX_DEPTH, NODE_DTYPE, ROOT
from .mesh import Mesh


#: Rows of the per-axis payload that travels with each order: the centroid along that axis,
#: then the triangle's box (min x, y, z, max x, y, z).
CENTROID, BOX_MIN, BOX_MAX = 0, slice(1, 4), slice(4, 7)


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
    payload: np.ndarray  # (3, 7, F) float32: per axis, CENTROID/BOX_MIN/BOX_MAX rows in that order
    _gathered: dict = field(default_factory=dict, repr=False)

    def sorted_along(self, axis: int) -> np.ndarray:
        """(m,) int32: the triangles of every node, sorted by centroid ``axis``."""
        return self.order[axis, self.slots]

    def payload_along(self, axis: int) -> np.ndarray:
        """(7, m) float32: centroid ``axis`` and box of every triangle, in ``order[axis]``.

        The payload is kept sorted with the order, so this reads memory nearly in sequence
        instead of gathering by triangle index.
        """
        if axis not in self._gathered:  # the partition moves the same data: gather it once
            self._gathered[axis] = np.take(self.payload[axis], self.slots, axis=1)
        return self._gathered[axis]


def run_boxes(payload: np.ndarray, run: np.ndarray):
    """Boxes ((R, 3) min, (R, 3) max) of the runs of ``payload`` (7, m) starting at ``run``."""
    return (np.minimum.reduceat(payload[BOX_MIN], run, axis=1).T,
            np.maximum.reduceat(payload[BOX_MAX], run, axis=1).T)


def area32(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Surface areas of boxes (..., 3) in float32, 0 for an empty box: the split policies'
    working precision (the tree's reported cost uses :func:`bvhlab.bvh.box_area`)."""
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
    centroids = mesh.tri["centroid"]
    n = len(mesh)
    order = np.stack([np.argsort(centroids[:, k], kind="stable") for k in range(3)]).astype(np.int32)
    rows = np.concatenate([centroids.T, corners.min(axis=1).T, corners.max(axis=1).T])  # (9, F)
    payload = np.stack([rows[[k, 3, 4, 5, 6, 7, 8]][:, order[k]] for k in range(3)])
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
        level = Level(depth, first, count, starts, slots, segment, None, None, order, payload)
        level.box_min, level.box_max = run_boxes(level.payload_along(0), starts)
        nodes["aabb_min"][node_id] = level.box_min
        nodes["aabb_max"][node_id] = level.box_max
        # a single triangle cannot be split: only the others go to the policy
        split = np.zeros(len(count), bool)
        axis = np.zeros(len(count), np.int64)
        n_left = np.zeros(len(count), np.int64)
        several = count > 1
        if depth < MAX_DEPTH - 1 and several.any():
            asked = level if several.all() else _subset(level, several)
            s, a, nl = choose_split(asked)
            split[several], axis[several], n_left[several] = s, a, nl
            split &= (n_left >= 1) & (n_left < count)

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
    """Stable in-range partition of all three orders (and payloads) of the splitting nodes."""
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
        data = level.payload_along(k)
        level.payload[k][:, new_slot] = data if len(slots) == len(level.slots) else data[:, keep]


def _subset(level: Level, mask: np.ndarray) -> Level:
    """The nodes of ``level`` where ``mask`` (S,) is True, as a level of their own."""
    count = level.count[mask]
    starts = np.cumsum(count) - count
    keep = mask[level.segment]
    return Level(level.depth, level.first[mask], count, starts, level.slots[keep],
                 np.repeat(np.arange(len(count)), count), level.box_min[mask], level.box_max[mask],
                 level.order, level.payload)
