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

from dataclasses import dataclass

import numpy as np

from bvhlab import build as _build
from bvhlab.core.bvh import BVH, box_area, cost_rule
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh

_LOW = np.int64(0xFFFFFFFF)


def build(mesh: Mesh | str, *, rule: str = "sah") -> BVH:
    """Build a BVH with full-sweep SAH splits (article 2).

    Parameters
    ----------
    mesh : Mesh or str
        The mesh, or anything :func:`bvhlab.core.loaders.load` takes.
    rule : str
        The cost rule of the split and leaf tests (:data:`bvhlab.core.bvh.COST_RULES`):
        ``"sah"`` (the reported cost's C_TRAV and C_INT) or ``"article3"`` (C_trav = 0).

    Returns
    -------
    BVH
        ``method="sah"``.
    """
    cost_rule(rule)
    return _build.build(
        load(mesh), lambda level: choose_split(level, rule=rule), "sah", {"rule": rule}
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


def sweep_costs(level: _build.Level, axis: int) -> np.ndarray:
    """(m,) float32: ``n_L A_L + n_R A_R`` of the split after each slot of ``order[axis]``.

    Slot ``i`` of node ``s`` stands for "the first ``i - first[s] + 1`` go left"; areas are in
    the node's scale (:meth:`bvhlab.build.Level.node_scale`); the last slot of a node is inf.
    """
    S = len(level.count)
    m = len(level.segment)
    seg, starts = level.segment, level.starts
    n_left = np.arange(1, m + 1) - starts[seg]
    n_right = level.count[seg] - n_left
    up = seg << 32
    down = (S << 32) - up
    scale = level.node_scale()[seg]
    keys = float_to_key(level.payload_along(axis)[1:]).astype(np.int64)  # (6, m)
    pre_lo, pre_hi = _segmented_scan(keys, down, up, reverse=False)
    suf_lo, suf_hi = _segmented_scan(keys, down, up, reverse=True)
    right_area = np.zeros(m, np.float32)
    right_area[:-1] = box_area(suf_lo[:, 1:].T, suf_hi[:, 1:].T, scale=scale[:-1], dtype=np.float32)
    cost = (
        n_left * box_area(pre_lo.T, pre_hi.T, scale=scale, dtype=np.float32) + n_right * right_area
    )
    cost[n_right == 0] = np.inf
    return cost


def choose_split(level: _build.Level, *, rule: str = "sah"):
    """Per node: the cheapest of all sorted-order splits on all axes, and its left count.

    Returns ``(split, axis, n_left)`` (S,) each; a node splits when
    ``c_trav A + c_int (n_L A_L + n_R A_R) < c_int n A`` under the cost ``rule``.
    """
    c_trav, c_int = cost_rule(rule)
    S = len(level.count)
    m = len(level.segment)
    seg, starts = level.segment, level.starts
    local = np.arange(m) - starts[seg]
    best_cost = np.full(S, np.inf, np.float32)
    best_axis = np.zeros(S, np.int64)
    best_left = np.zeros(S, np.int64)
    for axis in range(3):
        cost = sweep_costs(level, axis)
        seg_best = np.minimum.reduceat(cost, starts)
        at = np.minimum.reduceat(np.where(cost == seg_best[seg], local, m), starts)
        better = seg_best < best_cost
        best_cost[better] = seg_best[better]
        best_axis[better] = axis
        best_left[better] = at[better] + 1
    area = box_area(level.box_min, level.box_max, scale=level.node_scale(), dtype=np.float32)
    split = c_trav * area + c_int * best_cost < c_int * level.count * area
    return split, best_axis, best_left


@dataclass
class PlaneCosts:
    """The SAH cost of every candidate plane of one node (see :func:`plane_costs`).

    Costs are per unit of the node's area, ``c_trav + c_int (n_L A_L + n_R A_R) / A``, so they
    compare directly with ``leaf_cost = c_int n`` (NaN where the node box is flat).
    """

    axes: tuple  # the axes evaluated
    position: np.ndarray  # (len(axes), n - 1) float32: plane between centroids i and i + 1
    n_left: np.ndarray  # (n - 1,) int64: triangles left of candidate i (1 .. n - 1)
    cost: np.ndarray  # (len(axes), n - 1) float64
    leaf_cost: float
    best_axis: int
    best_index: int  # candidate index: n_left = best_index + 1
    best_cost: float
    split: bool  # whether the builder splits this node (best_cost < leaf_cost)


def plane_costs(
    mesh_or_level, node: int = 0, axis: int | None = None, *, rule: str = "sah"
) -> PlaneCosts:
    """The SAH cost of every candidate plane of one node, with the plane the builder picks.

    Parameters
    ----------
    mesh_or_level : Mesh, str or bvhlab.build.Level
        A mesh (its root level is used) or a presorted level of the engine.
    node : int
        Which node of the level (0 for the root).
    axis : int or None
        One axis (0, 1, 2), or None for all three.
    rule : str
        The cost rule (:data:`bvhlab.core.bvh.COST_RULES`).

    Returns
    -------
    PlaneCosts
        Candidate ``i`` sends the first ``i + 1`` triangles in centroid order left; its plane
        lies halfway between centroids ``i`` and ``i + 1``. The best candidate is the one
        :func:`choose_split` picks (over all axes, whatever ``axis`` shows).
    """
    c_trav, c_int = cost_rule(rule)
    if isinstance(mesh_or_level, _build.Level):
        level = mesh_or_level
        if not level.presorted:
            raise ValueError("plane_costs needs a presorted level (build.root_level(mesh))")
    else:
        level = _build.root_level(load(mesh_or_level))
    if axis is not None and axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1, 2 or None, got {axis!r}")
    slots = level.node_slots(node)
    n = slots.stop - slots.start
    area = float(
        box_area(level.box_min, level.box_max, scale=level.node_scale(), dtype=np.float32)[node]
    )
    costs, positions = [], []
    for k in range(3):
        raw = sweep_costs(level, k)[slots][:-1].astype(np.float64)
        costs.append(c_trav + c_int * raw / area if area > 0 else np.full(n - 1, np.nan))
        c = level.payload_along(k)[_build.CENTROID, slots]
        positions.append(np.float32(0.5) * (c[:-1] + c[1:]))
    split, best_axis, best_left = choose_split(level, rule=rule)
    axes = (0, 1, 2) if axis is None else (axis,)
    return PlaneCosts(
        axes=axes,
        position=np.stack([positions[k] for k in axes]),
        n_left=np.arange(1, n),
        cost=np.stack([costs[k] for k in axes]),
        leaf_cost=c_int * n,
        best_axis=int(best_axis[node]),
        best_index=int(best_left[node] - 1),
        best_cost=float(costs[int(best_axis[node])][int(best_left[node] - 1)]),
        split=bool(split[node]),
    )
