"""Binned SAH as warp kernels: the tree of :func:`bvhlab.binned.build`, built on ``"warp-cpu"``
(all cores) or ``"warp-cuda"``.

The numpy builder stays the readable reference; this one runs its steps as kernels, one round of
launches per tree level (breadth-first, top-down), with every array kept on the device between
levels:

1. per node and axis, the centroids' range is cut into the node's bins (``bins``, or the next
   power of two at or above a small node's triangle count, as the numpy builder does), and every
   triangle of the level is counted into its bin, the bin's box grown by the triangle's box;
2. per node, the ``3 (B - 1)`` planes are scored by the two sweeps with the cost rule, the best
   is kept where it beats the leaf (``c_trav A + c_int (n_L A_L + n_R A_R) < c_int n A``), and
   the engine's limits apply (:data:`bvhlab.build.MAX_LEAF_SIZE`, the depth cap);
3. a prefix sum over the nodes gives every child its node id (sibling pairs, breadth-first, from
   slot 2), its slots and its place in ``tri_index``; a stable partition moves each triangle to
   its child, and the children's boxes and centroid bounds are gathered on the way.

The arithmetic is the numpy builder's, operation for operation (float32 where it is float32,
float64 where numpy promotes to it), the partition is stable as the engine's, and the node ids
are handed out in the same order: the tree is the numpy builder's, node for node (the tests check
that the arrays are equal).

No step needs an atomic operation: the work is cut into *items* of at most ``chunk`` slots of one
node, each item binned by one thread into registers, so on the CPU every launch is cut into
pieces that run side by side on ``threads`` threads (warp runs one CPU launch on one thread).

On the CPU the deep levels are not built level by level: once no node of a level holds more than
:data:`bvhlab.backends.warp_binned.CPU_FINISH_SLOTS` slots, one thread builds each node's
subtree, depth first, in that node's own slots (which stay in the core's caches). The decisions
and the partition are the same; the node ids come out the same too, because among the nodes of
one depth a depth-first walk (left first) meets them in the order the level rounds number them:
each thread ranks its split nodes per depth, and a prefix sum over (depth, subtree) turns a rank
into the level rounds' id.
"""

from __future__ import annotations

import time

import numpy as np

from bvhlab.backends.warp_binned import MAX_BINS, build_corners
from bvhlab.binned import BINS
from bvhlab.core.bvh import BVH, cost_rule
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh

#: The backends this builder runs on.
BACKENDS = ("warp-cpu", "warp-cuda")
#: The most bins per axis (the kernels hold each thread's bins in registers or on its stack).
MAX_WARP_BINS = MAX_BINS


def _corner_rows(mesh: Mesh) -> np.ndarray:
    """The triangles' corners as an (n, r, 3) float32 view of ``mesh.tri`` when its records
    start with the three corners (no (n, 3, 3) copy of a big mesh), else ``mesh.corners``."""
    tri = mesh.tri
    fields = tri.dtype.fields or {}
    starts = [fields[f"vertex{k}"][1] if f"vertex{k}" in fields else None for k in range(3)]
    all_float = all(fields[name][0].base == np.float32 for name in fields)
    if starts == [0, 12, 24] and all_float and tri.dtype.itemsize % 12 == 0 and len(tri):
        if tri.flags.c_contiguous:
            return tri.view(np.float32).reshape(len(tri), -1, 3)
    return mesh.corners


def check_bins(bins) -> int:
    """``bins`` as an int, or a ValueError: an integer in ``2 .. MAX_WARP_BINS``."""
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)):
        raise ValueError(f"bins must be an integer in 2..{MAX_WARP_BINS}, got {bins!r}")
    if not 2 <= bins <= MAX_WARP_BINS:
        raise ValueError(f"bins must be an integer in 2..{MAX_WARP_BINS}, got {bins}")
    return int(bins)


def build(
    mesh: Mesh | str,
    *,
    bins: int = BINS,
    rule: str = "sah",
    backend: str = "warp-cpu",
    threads: int | None = None,
) -> BVH:
    """Build a BVH with binned SAH splits on a warp device: :func:`bvhlab.binned.build`'s tree.

    Parameters
    ----------
    mesh : Mesh or str
        The mesh, or anything :func:`bvhlab.core.loaders.load` takes.
    bins : int
        Bins per axis, an integer in ``2 .. MAX_WARP_BINS``.
    rule : str
        The cost rule of the split and leaf tests (:data:`bvhlab.core.bvh.COST_RULES`).
    backend : {"warp-cpu", "warp-cuda"}
        Where the kernels run.
    threads : int or None
        CPU threads for ``"warp-cpu"`` (``None``: one per core); the tree does not depend on it.
        Ignored on CUDA.

    Returns
    -------
    BVH
        ``method="binned-warp"``; ``params`` hold ``bins``, ``rule`` and ``backend``; the 32-byte
        nodes (:data:`bvhlab.core.bvh.NODE_DTYPE`, root 0, padding slot 1) and ``tri_index``
        ((n,) uint32) equal those of ``bvhlab.binned.build(mesh, bins=bins, rule=rule)``.
        ``device_phases`` holds the seconds per kernel (summed over the levels), the number of
        ``levels`` and ``per_level`` (nodes, items and seconds of each level).

    Raises
    ------
    ValueError
        Bad ``bins``, ``rule``, ``backend`` or ``threads``; ``"warp-cuda"`` without a GPU; no
        warp installed.
    """
    bins = check_bins(bins)
    c_trav, c_int = cost_rule(rule)
    if backend not in BACKENDS:
        raise ValueError(f"the warp binned builder runs on {', '.join(BACKENDS)}, not {backend!r}")
    mesh = load(mesh)
    start = time.perf_counter()
    nodes, index, phases = build_corners(
        _corner_rows(mesh), bins=bins, c_trav=c_trav, c_int=c_int, backend=backend, threads=threads
    )
    seconds = time.perf_counter() - start
    bvh = BVH.built(
        mesh, nodes, index, "binned-warp", {"bins": bins, "rule": rule, "backend": backend}, seconds
    )
    bvh.device_phases = phases
    return bvh
