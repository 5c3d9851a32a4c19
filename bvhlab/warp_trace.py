"""The warp backends: ``"warp-cpu"`` (all cores) and ``"warp-cuda"``.

The kernels live in :mod:`bvhlab.kernels.traverse`; this module moves bvhlab's arrays to the
device (once per BVH and device, then cached), launches, and hands back :class:`Hits`.

warp runs one CPU launch on one thread, so the CPU path cuts the rays into chunks and launches
them from a thread pool; warp releases the GIL during a launch, so the chunks run in parallel.
The chunks write disjoint slices of one output, so the result is bit-identical to one launch.

warp compiles the kernels on first use and caches them on disk (``~/.cache/warp``): the first
call on a machine pays the compile, later calls and processes do not.
"""

from __future__ import annotations

import os
import weakref
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .bvh import BVH, MAX_DEPTH
from .rays import HIT_DTYPE, Hits, Rays
from .traverse import DET_EPSILON, ORDERS

#: Rays per CPU launch when several threads share the work.
CPU_CHUNK = 1 << 14

_device_arrays: "weakref.WeakKeyDictionary[BVH, dict]" = weakref.WeakKeyDictionary()


def _warp():
    try:
        import warp as wp
    except ImportError:
        raise ValueError("the warp backends need warp-lang: pip install 'bvhlab[warp]'") from None
    wp.config.quiet = True
    wp.init()
    return wp


def _kernels():
    from .kernels import traverse as kernels

    assert kernels.STACK_SIZE >= MAX_DEPTH
    return kernels


def cuda_available() -> bool:
    """True when warp sees a CUDA device."""
    try:
        wp = _warp()
    except ValueError:
        return False
    return wp.is_cuda_available()


def device_name(backend: str) -> str:
    """The warp device for ``backend``; a clear error when CUDA is asked for but absent."""
    if backend == "warp-cpu":
        return "cpu"
    if backend == "warp-cuda":
        wp = _warp()
        if not wp.is_cuda_available():
            raise ValueError("backend 'warp-cuda' needs a CUDA GPU, and warp finds none on this "
                             "machine; use backend='warp-cpu'")
        return "cuda:0"
    raise ValueError(f"not a warp backend: {backend!r}")


def bvh_arrays(bvh: BVH, device: str) -> dict:
    """warp arrays of ``bvh`` on ``device``: nodes (32-byte structs), corners in leaf order, ids."""
    per_device = _device_arrays.setdefault(bvh, {})
    if device not in per_device:
        wp, k = _warp(), _kernels()
        tri = bvh.mesh.tri
        corners = [np.ascontiguousarray(tri[key][bvh.tri_index]) for key in ("vertex0", "vertex1", "vertex2")]
        per_device[device] = {
            "nodes": wp.array(bvh.nodes, dtype=k.Node, device=device),
            "v0": wp.array(corners[0], dtype=wp.vec3, device=device),
            "v1": wp.array(corners[1], dtype=wp.vec3, device=device),
            "v2": wp.array(corners[2], dtype=wp.vec3, device=device),
            "tri_index": wp.array(bvh.tri_index, dtype=wp.uint32, device=device),
        }
    return per_device[device]


def intersect(bvh: BVH, rays: Rays, backend: str = "warp-cpu", order: str = "near",
              any_hit: bool = False, counters: bool = False, threads: int | None = None,
              det_epsilon: float = DET_EPSILON):
    """Closest (or any) hits on a warp device; the same results as :func:`bvhlab.traverse.intersect`.

    Parameters
    ----------
    backend : {"warp-cpu", "warp-cuda"}
    threads : int or None
        CPU threads (``None``: one per core); ignored on CUDA.
    Other parameters as in :func:`bvhlab.traverse.intersect`.

    Raises
    ------
    ValueError
        On a bad argument, without warp, or for ``"warp-cuda"`` without a GPU.
    RuntimeError
        If a traversal stack overflowed (cannot happen for trees from bvhlab's builders).
    """
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
    if not isinstance(rays, Rays):
        raise ValueError(f"rays must be a bvhlab Rays, got {type(rays).__name__}")
    device = device_name(backend)
    wp, k = _warp(), _kernels()
    arrays = bvh_arrays(bvh, device)
    n = len(rays)
    on_cpu = device == "cpu"
    copy = not on_cpu  # on the CPU, warp arrays alias the numpy buffers
    origins = wp.array(rays.origins, dtype=wp.vec3, device=device, copy=copy)
    directions = wp.array(rays.directions, dtype=wp.vec3, device=device, copy=copy)
    t_max = wp.array(rays.t_max, dtype=wp.float32, device=device, copy=copy)
    record = np.empty(n, HIT_DTYPE)
    hits = wp.array(record, dtype=k.Hit, device=device, copy=copy)
    visited_np = np.zeros(n if counters else 1, np.int32)
    tested_np = np.zeros(n if counters else 1, np.int32)
    visited = wp.array(visited_np, dtype=wp.int32, device=device, copy=copy)
    tested = wp.array(tested_np, dtype=wp.int32, device=device, copy=copy)
    overflow = wp.zeros(1, dtype=wp.int32, device=device)
    flags = [float(det_epsilon), int(order == "near"), int(any_hit), int(counters)]

    def launch(lo: int, hi: int):
        if hi <= lo:
            return
        wp.launch(k.closest_hit, dim=hi - lo, device=device, inputs=[
            arrays["nodes"], arrays["v0"], arrays["v1"], arrays["v2"], arrays["tri_index"],
            origins[lo:hi], directions[lo:hi], t_max[lo:hi], *flags,
            hits[lo:hi], visited[lo:hi] if counters else visited,
            tested[lo:hi] if counters else tested, overflow])

    threads = (os.cpu_count() or 1) if threads is None else max(1, int(threads))
    if on_cpu and threads > 1 and n > CPU_CHUNK:
        bounds = list(range(0, n, CPU_CHUNK)) + [n]
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(lambda b: launch(*b), zip(bounds[:-1], bounds[1:])))
    else:
        launch(0, n)
    if not on_cpu:
        record = hits.numpy().view(HIT_DTYPE).copy()
        visited_np, tested_np = visited.numpy(), tested.numpy()
    if int(overflow.numpy()[0]):
        raise RuntimeError(f"traversal stack overflow on {int(overflow.numpy()[0])} pushes: "
                           f"the tree is deeper than the kernel's stack ({k.STACK_SIZE})")
    result = Hits(record)
    return (result, visited_np, tested_np) if counters else result
