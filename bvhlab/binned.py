"""Stage 3 (article 3): binned SAH.

Per node and axis, the centroid range is cut into :data:`BINS` equal bins; each bin keeps a
triangle count and the box of its triangles, and the ``BINS - 1`` planes between bins are the
candidate splits, with cost ``n_L * A_L + n_R * A_R``. A node becomes a leaf when no candidate
beats ``n * A_node`` (or when every axis has a flat centroid range).

Because :mod:`bvhlab.build` keeps every node's triangles sorted by centroid along each axis, the
triangles of one bin are contiguous, so the bin boxes are one ``reduceat`` per axis and level
(no scattered min/max updates).
"""

from __future__ import annotations

import numpy as np

from bvhlab import build as _build
from bvhlab.core.bvh import BVH, box_area
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh

#: Article 3's bin count.
BINS = 8


def build(mesh: Mesh | str, bins: int = BINS, traversal_cost: float = 0.0) -> BVH:
    """Build a BVH with binned SAH splits (article 3).

    Parameters
    ----------
    mesh : Mesh or str
        The mesh, or anything :func:`bvhlab.core.loaders.load` takes.
    bins : int
        Bins per axis, at least 2.
    traversal_cost : float
        Cost of one traversal step in units of a triangle test, charged to every split: a node
        splits only when ``cost + traversal_cost * A_node < n * A_node``. 0 is article 3's rule;
        1 is tinybvh's, which stops earlier and makes leaves of a few triangles.
    """
    bins = int(bins)
    if bins < 2:
        raise ValueError(f"bins must be >= 2, got {bins}")
    if not traversal_cost >= 0:
        raise ValueError(f"traversal_cost must be >= 0, got {traversal_cost}")
    return _build.build(
        load(mesh),
        lambda level: choose_split(level, bins, traversal_cost),
        "binned",
        {"bins": bins, "traversal_cost": float(traversal_cost)},
    )


def choose_split(level: _build.Level, bins: int = BINS, traversal_cost: float = 0.0):
    """Per node: the best of the ``3 * (bins - 1)`` bin planes, and its left count."""
    S = len(level.count)
    best_cost = np.full(S, np.inf)
    best_axis = np.zeros(S, np.int64)
    best_left = np.zeros(S, np.int64)
    seg, starts = level.segment, level.starts
    ends = starts + level.count - 1
    for axis in range(3):
        data = level.payload_along(axis)
        c = data[_build.CENTROID]
        c_min, c_max = c[starts], c[ends]
        flat = c_max <= c_min
        scale = np.where(flat, 0.0, bins / np.where(flat, 1.0, c_max - c_min)).astype(np.float32)
        b = np.minimum(((c - c_min[seg]) * scale[seg]).astype(np.int64), bins - 1)
        group = seg * bins + b  # non-decreasing along the slots: bins are runs
        run = np.flatnonzero(np.diff(group, prepend=-1))
        # per-bin arrays laid out (bins, S): scans over bins then run over contiguous rows
        at = b[run] * S + seg[run]
        bin_min = np.full((bins * S, 3), np.inf, np.float32)
        bin_max = np.full((bins * S, 3), -np.inf, np.float32)
        bin_count = np.zeros(bins * S, np.int64)
        bin_min[at], bin_max[at] = _build.run_boxes(data, run)
        bin_count[at] = np.diff(run, append=len(group))
        bin_min, bin_max = bin_min.reshape(bins, S, 3), bin_max.reshape(bins, S, 3)
        bin_count = bin_count.reshape(bins, S)

        left_n, left_area = _sweep(bin_count, bin_min, bin_max)
        right_n, right_area = _sweep(bin_count[::-1], bin_min[::-1], bin_max[::-1])
        right_n, right_area = right_n[::-1], right_area[::-1]
        cost = left_n * left_area + right_n * right_area
        cost[(left_n == 0) | (right_n == 0) | flat[None, :]] = np.inf
        j = np.argmin(cost, axis=0)
        axis_cost = cost[j, np.arange(S)]
        better = axis_cost < best_cost
        best_cost[better] = axis_cost[better]
        best_axis[better] = axis
        best_left[better] = left_n[j, np.arange(S)][better]
    area = box_area(level.box_min, level.box_max)
    return best_cost + traversal_cost * area < level.count * area, best_axis, best_left


def _sweep(count, lo, hi):
    """Counts and box areas of bins ``0..j`` for ``j = 0 .. bins - 2``: (bins - 1, S) each."""
    n = np.cumsum(count[:-1], axis=0)
    area = np.empty(n.shape, np.float32)
    run_lo, run_hi = lo[0].copy(), hi[0].copy()
    for j in range(len(n)):  # a loop over bins
        if j:
            np.minimum(run_lo, lo[j], out=run_lo)
            np.maximum(run_hi, hi[j], out=run_hi)
        area[j] = _build.area32(run_lo, run_hi)
    return n, area
