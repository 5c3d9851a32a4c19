"""The warp backends of the end-point overlap: :func:`epo_areas` and :func:`epo`.

The kernel lives in :mod:`bvhlab.kernels.metrics` and mirrors the numpy reference
:func:`bvhlab.metrics.epo_areas` step for step; this module prepares the same arrays the
reference reads (the node table, its leaf ranges, each reference's leaf and triangle), moves
them to the device and launches one thread per leaf reference. On ``"warp-cpu"`` warp runs a
launch on one thread.
"""

from __future__ import annotations

import numpy as np

from bvhlab import metrics, wide
from bvhlab.backends.warp_trace import _warp, device_name
from bvhlab.core.bvh import BVH, C_INT, C_TRAV


def _kernels():
    from bvhlab.kernels import metrics as kernels

    return kernels


def epo_areas(
    tree: BVH | wide.WideBVH | metrics.NodeTable, nodes=None, backend: str = "warp-cpu"
) -> np.ndarray:
    """:func:`bvhlab.metrics.epo_areas` on a warp device: the same (M,) float64 areas, equal to
    float64 rounding (the kernel sums with atomic adds, in the threads' order).

    Parameters
    ----------
    tree : BVH, WideBVH or NodeTable
    nodes : array of int, optional
        Rows of :func:`bvhlab.metrics.node_table` to compute (default: all).
    backend : {"warp-cpu", "warp-cuda"}

    Raises
    ------
    ValueError
        On an unknown backend, a missing CUDA device, or a tree deeper than the kernel's stack.
    """
    device = device_name(backend)
    wp = _warp()
    k = _kernels()
    table = tree if isinstance(tree, metrics.NodeTable) else metrics.node_table(tree)
    m = len(table.depth)
    wanted = metrics.epo_wanted(table, nodes)
    width = table.children.shape[1]
    deepest = int(table.depth.max()) if m else 0
    if 1 + deepest * (width - 1) > k.STACK_SIZE:
        raise ValueError(
            f"a tree of depth {deepest} and width {width} needs a stack of "
            f"{1 + deepest * (width - 1)} entries, more than the kernel's {k.STACK_SIZE}"
        )
    offset, n_leaves = metrics.leaf_ranges(table)
    leaf_of = metrics.slot_leaves(table)
    corners = table.mesh.corners.astype(np.float64)[table.tri]  # (R, 3, 3)
    out = np.zeros(m, np.float64)
    if len(leaf_of) == 0 or not wanted.any():
        return out

    def on_device(a, dtype):
        return wp.array(np.ascontiguousarray(a), dtype=dtype, device=device)

    area = wp.zeros(m, dtype=wp.float64, device=device)
    wp.launch(
        k.epo_areas,
        dim=len(leaf_of),
        inputs=[
            on_device(table.lo.astype(np.float64), wp.vec3d),
            on_device(table.hi.astype(np.float64), wp.vec3d),
            on_device(table.leaf.astype(np.int32), wp.int32),
            on_device(table.children.astype(np.int32), wp.int32),
            on_device(offset, wp.int64),
            on_device(n_leaves, wp.int64),
            on_device(wanted.astype(np.int32), wp.int32),
            on_device(leaf_of.astype(np.int32), wp.int32),
            on_device(corners[:, 0], wp.vec3d),
            on_device(corners[:, 1], wp.vec3d),
            on_device(corners[:, 2], wp.vec3d),
            area,
        ],
        device=device,
    )
    out[:] = area.numpy()
    return out


def epo(
    tree: BVH | wide.WideBVH,
    c_trav: float = C_TRAV,
    c_int: float = C_INT,
    backend: str = "warp-cpu",
) -> float:
    """:func:`bvhlab.metrics.epo` with the areas of :func:`epo_areas` on ``backend``."""
    return metrics.epo(tree, c_trav, c_int, areas=epo_areas(tree, backend=backend))
