"""The warp backends for the wide layouts (:mod:`bvhlab.wide`): ``"warp-cpu"`` and ``"warp-cuda"``.

The kernels live in :mod:`bvhlab.kernels.wide`; this module moves a :class:`WideBVH`'s arrays
(:meth:`WideBVH.arrays`, nothing else) to the device once per tree and device, launches, and
hands back :class:`Hits`, as :mod:`bvhlab.backends.warp_trace` does for the binary tree (the
same CPU chunking over a thread pool).
"""

from __future__ import annotations

import os
import weakref
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from bvhlab.backends.warp_trace import CPU_CHUNK, _warp, device_name
from bvhlab.core.rays import HIT_DTYPE, Hits, Rays
from bvhlab.traverse import CONSERVATIVE_FAR, DET_EPSILON
from bvhlab.wide import ORDERS, STACK_SIZE, WideBVH, default_order

_device_arrays: weakref.WeakKeyDictionary[WideBVH, dict] = weakref.WeakKeyDictionary()


def _kernels():
    from bvhlab.kernels import wide as kernels

    assert kernels.STACK_SIZE >= STACK_SIZE
    return kernels


def wide_arrays(wide: WideBVH, device: str) -> dict:
    """warp arrays of ``wide`` on ``device`` (cached)."""
    per_device = _device_arrays.setdefault(wide, {})
    if device not in per_device:
        wp, k = _warp(), _kernels()
        node_type = {"bvh4": k.Node4, "bvh8": k.Node8, "cwbvh": k.NodeC}[wide.layout]
        a = wide.arrays()
        # the same bytes, seen through the warp struct's own numpy dtype (its fields are words)
        nodes = np.ascontiguousarray(a["nodes"]).view(np.dtype(node_type.numpy_dtype()))
        per_device[device] = {
            "nodes": wp.array(nodes, dtype=node_type, device=device),
            "tris": wp.array(a["tris"], dtype=_tri(), device=device),
            "tri_index": wp.array(a["tri_index"], dtype=wp.uint32, device=device),
            "exp2": wp.array(a.get("exp2", np.ones(1, np.float32)), dtype=float, device=device),
            "root_lo": wp.vec3(*a["root_box"][0].tolist()),
            "root_hi": wp.vec3(*a["root_box"][1].tolist()),
        }
    return per_device[device]


def _tri():
    from bvhlab.kernels.traverse import Tri

    return Tri


class WideLaunch:
    """Device arrays for one batch of rays against a wide tree, ready to launch again and again
    (benchmarks): ``WideLaunch(wide, rays, backend, ...)()`` traverses, :meth:`result` returns
    the hits."""

    def __init__(
        self,
        wide: WideBVH,
        rays: Rays,
        backend: str = "warp-cpu",
        *,
        any_hit: bool = False,
        counters: bool = False,
        watertight: bool = True,
        conservative: bool = True,
        det_epsilon: float = DET_EPSILON,
        order: str | None = None,
    ):
        if not isinstance(wide, WideBVH):
            raise ValueError(f"wide must be a WideBVH, got {type(wide).__name__}")
        if not isinstance(rays, Rays):
            raise ValueError(f"rays must be a bvhlab Rays, got {type(rays).__name__}")
        order = default_order(wide) if order is None else order
        if order not in ORDERS or (order == "octant" and wide.width != 8):
            raise ValueError(f"order must be one of {ORDERS} (octant for 8-wide), got {order!r}")
        self.device = device = device_name(backend)
        wp, k = _warp(), _kernels()
        self._wp, self._k = wp, k
        self.arrays = wide_arrays(wide, device)
        self.width = wide.width
        self.n = n = len(rays)
        self.counters = counters
        copy = device != "cpu"
        self.origins = wp.array(rays.origins, dtype=wp.vec3, device=device, copy=copy)
        self.directions = wp.array(rays.directions, dtype=wp.vec3, device=device, copy=copy)
        self.t_max = wp.array(rays.t_max, dtype=wp.float32, device=device, copy=copy)
        self.record = np.empty(n, HIT_DTYPE)
        self.hits = wp.array(self.record, dtype=_hit(), device=device, copy=copy)
        self.visited_np = np.zeros(n if counters else 1, np.int32)
        self.tested_np = np.zeros(n if counters else 1, np.int32)
        self.visited = wp.array(self.visited_np, dtype=wp.int32, device=device, copy=copy)
        self.tested = wp.array(self.tested_np, dtype=wp.int32, device=device, copy=copy)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=device)
        self.flags = [
            float(det_epsilon),
            int(watertight),
            float(CONSERVATIVE_FAR) if conservative else 1.0,
            int(any_hit),
            int(counters),
        ]
        self.octant_order = int(order == "octant")

    def _launch(self, lo: int, hi: int) -> None:
        if hi <= lo:
            return
        a, c = self.arrays, self.counters
        self._wp.launch(
            self._k.closest_hit_8 if self.width == 8 else self._k.closest_hit_4,
            dim=hi - lo,
            device=self.device,
            inputs=[
                a["nodes"],
                a["tris"],
                a["tri_index"],
                a["exp2"],
                a["root_lo"],
                a["root_hi"],
                self.octant_order,
                self.origins[lo:hi],
                self.directions[lo:hi],
                self.t_max[lo:hi],
                *self.flags,
                self.hits[lo:hi],
                self.visited[lo:hi] if c else self.visited,
                self.tested[lo:hi] if c else self.tested,
                self.overflow,
            ],
        )

    def __call__(self, threads: int | None = None) -> WideLaunch:
        """Traverse all rays (CPU: on ``threads`` threads, None for one per core); waits."""
        threads = (os.cpu_count() or 1) if threads is None else max(1, int(threads))
        if self.device == "cpu" and threads > 1 and self.n > CPU_CHUNK:
            bounds = list(range(0, self.n, CPU_CHUNK)) + [self.n]
            with ThreadPoolExecutor(threads) as pool:
                list(pool.map(lambda b: self._launch(*b), zip(bounds[:-1], bounds[1:])))
        else:
            self._launch(0, self.n)
            self._wp.synchronize_device(self.device)
        return self

    def result(self):
        """Hits (and the counters, if asked for) of the last launch."""
        record, visited, tested = self.record, self.visited_np, self.tested_np
        if self.device != "cpu":
            record = self.hits.numpy().view(HIT_DTYPE).copy()
            visited, tested = self.visited.numpy(), self.tested.numpy()
        overflow = int(self.overflow.numpy()[0])
        if overflow:
            raise RuntimeError(f"wide traversal stack overflow on {overflow} pushes")
        hits = Hits(record)
        return (hits, visited, tested) if self.counters else hits


def _hit():
    from bvhlab.kernels.traverse import Hit

    return Hit


def intersect(
    wide: WideBVH,
    rays: Rays,
    backend: str = "warp-cpu",
    *,
    any_hit: bool = False,
    counters: bool = False,
    threads: int | None = None,
    watertight: bool = True,
    conservative: bool = True,
    det_epsilon: float = DET_EPSILON,
    order: str | None = None,
):
    """Closest (or any) hits on a warp device; the same results as :func:`bvhlab.wide.intersect`.

    Raises
    ------
    ValueError
        On a bad argument, without warp, or for ``"warp-cuda"`` without a GPU.
    RuntimeError
        If the stack overflowed (cannot happen: :func:`bvhlab.wide.collapse` checks the bound).
    """
    return WideLaunch(
        wide,
        rays,
        backend,
        any_hit=any_hit,
        counters=counters,
        watertight=watertight,
        conservative=conservative,
        det_epsilon=det_epsilon,
        order=order,
    )(threads).result()
