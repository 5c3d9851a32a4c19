"""Stage 2 (article 2): full-sweep SAH.

Every split between two neighbours in centroid order, on every axis, is a candidate, with cost
``n_L * A_L + n_R * A_R``; a node becomes a leaf when no candidate beats ``n * A_node``. Article 2
evaluates each candidate plane in O(n) (O(n^2) a node); here the triangles of every node are
already sorted per axis (:mod:`bvhlab.build`), so one prefix and one suffix scan of the triangle
boxes give the cost of all ``n - 1`` splits at once, for all nodes of a level together.

Candidates are object splits in sorted order, so triangles with equal centroids may still be
separated; the tree's cost is then never worse than a plane sweep's.

The scans run on integers: a float32 maps to a uint32 with the same order, and adding
``node << 32`` (or ``(S - node) << 32``) makes one ``np.minimum.accumulate`` restart at every
node, exactly, with no rounding.
"""

from __future__ import annotations

import numpy as np

from bvhlab import build as _build
from bvhlab.core.bvh import BVH, box_area
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh

_LOW = np.int64(0xFFFFFFFF)


def build(mesh: Mesh | str, traversal_cost: float = 0.0) -> BVH:
    """Build a BVH with full-sweep SAH splits (article 2).

    Parameters
    ----------
    mesh : Mesh or str
        The mesh, or anything :func:`bvhlab.core.loaders.load` takes.
    traversal_cost : float
        As in :func:`bvhlab.binned.build`: 0 is the article's rule, 1 tinybvh's.
    """
    if not traversal_cost >= 0:
        raise ValueError(f"traversal_cost must be >= 0, got {traversal_cost}")
    return _build.build(
        load(mesh),
        lambda level: choose_split(level, traversal_cost),
        "sah",
        {"traversal_cost": float(traversal_cost)},
    )


_SIGN = np.int32(-0x80000000)


def float_to_key(x: np.ndarray) -> np.ndarray:
    """uint32 keys ordered like the float32 values ``x`` (-0.0 just below +0.0).

    Negative floats get all bits flipped, the others only the sign bit: ``bits ^ mask`` with
    ``mask = (bits >> 31) | SIGN`` (an arithmetic shift), three cheap integer passes.
    """
    bits = np.ascontiguousarray(x, np.float32).view(np.int32)
    return (bits ^ ((bits >> 31) | _SIGN)).view(np.uint32)


def key_to_float(k: np.ndarray) -> np.ndarray:
    """Inverse of :func:`float_to_key`."""
    k = np.ascontiguousarray(k.astype(np.uint32, copy=False)).view(np.int32)
    return (k ^ (~(k >> 31) | _SIGN)).view(np.float32)


def _segmented_scan(keys, down, up, reverse: bool):
    """Running box of (6, m) keys (rows: min x, y, z, max x, y, z), restarted at every node.

    ``down`` (m,) falls and ``up`` rises along the slots by ``1 << 32`` per node; adding them
    to the keys makes one accumulate restart at each node boundary.
    """
    if reverse:
        keys, down, up = keys[:, ::-1], up[::-1], down[::-1]
    lo = np.minimum.accumulate(keys[:3] + down, axis=1) - down
    hi = np.maximum.accumulate(keys[3:] + up, axis=1) - up
    if reverse:
        lo, hi = lo[:, ::-1], hi[:, ::-1]
    return key_to_float(lo), key_to_float(hi)


def _area_rows(lo, hi):
    """Areas of boxes given as rows (3, m) of min and max."""
    e = np.maximum(hi - lo, np.float32(0))
    return np.float32(2) * (e[0] * e[1] + e[1] * e[2] + e[2] * e[0])


def choose_split(level: _build.Level, traversal_cost: float = 0.0):
    """Per node: the cheapest of all sorted-order splits on all axes, and its left count."""
    S = len(level.count)
    m = len(level.segment)
    seg, starts = level.segment, level.starts
    local = np.arange(m) - starts[seg]
    n_left = local + 1
    n_right = level.count[seg] - n_left
    last = n_right == 0
    best_cost = np.full(S, np.inf)
    best_axis = np.zeros(S, np.int64)
    best_left = np.zeros(S, np.int64)
    up = seg << 32
    down = (S << 32) - up
    for axis in range(3):
        keys = float_to_key(level.payload_along(axis)[1:]).astype(np.int64)  # (6, m)
        pre_lo, pre_hi = _segmented_scan(keys, down, up, reverse=False)
        suf_lo, suf_hi = _segmented_scan(keys, down, up, reverse=True)
        right_area = np.zeros(m, np.float32)
        right_area[:-1] = _area_rows(suf_lo[:, 1:], suf_hi[:, 1:])
        cost = n_left * _area_rows(pre_lo, pre_hi) + n_right * right_area
        cost[last] = np.inf
        seg_best = np.minimum.reduceat(cost, starts)
        at = np.minimum.reduceat(np.where(cost == seg_best[seg], local, m), starts)
        better = seg_best < best_cost
        best_cost[better] = seg_best[better]
        best_axis[better] = axis
        best_left[better] = at[better] + 1
    area = box_area(level.box_min, level.box_max)
    return best_cost + traversal_cost * area < level.count * area, best_axis, best_left
