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

from bvhlab.core.bvh import BVH, MAX_DEPTH
from bvhlab.core.rays import HIT_DTYPE, Hits, Rays
from bvhlab.traverse import CONSERVATIVE_FAR, DET_EPSILON, ORDERS

#: Rays per CPU launch when several threads share the work.
CPU_CHUNK = 1 << 14

_device_arrays: weakref.WeakKeyDictionary[BVH, dict] = weakref.WeakKeyDictionary()


def _warp():
    try:
        import warp as wp
    except ImportError:
        raise ValueError("the warp backends need warp-lang: pip install 'bvhlab[warp]'") from None
    from bvhlab import kernels  # noqa: F401  (sets warp's log level before it starts)

    wp.init()
    return wp


def _kernels():
    from bvhlab.kernels import traverse as kernels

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
            raise ValueError(
                "backend 'warp-cuda' needs a CUDA GPU, and warp finds none on this "
                "machine; use backend='warp-cpu'"
            )
        return "cuda:0"
    raise ValueError(f"not a warp backend: {backend!r}")


def bvh_arrays(bvh: BVH, device: str) -> dict:
    """warp arrays of ``bvh`` on ``device``: nodes (32-byte), ``Tri`` records (48-byte) in leaf
    order, triangle ids."""
    per_device = _device_arrays.setdefault(bvh, {})
    if device not in per_device:
        wp, k = _warp(), _kernels()
        per_device[device] = {
            "nodes": wp.array(bvh.nodes, dtype=k.Node, device=device),
            "tris": wp.array(bvh.mesh.tri[bvh.tri_index], dtype=k.Tri, device=device),
            "tri_index": wp.array(bvh.tri_index, dtype=wp.uint32, device=device),
        }
    return per_device[device]


class Launch:
    """Device arrays for one batch of rays, ready to launch again and again (for benchmarks).

    ``Launch(bvh, rays, backend, ...)()`` traverses; :meth:`result` returns the hits. On the
    CPU the arrays alias the numpy buffers; on CUDA the rays are uploaded once, here.
    """

    def __init__(
        self,
        bvh: BVH,
        rays: Rays,
        backend: str = "warp-cpu",
        order: str = "near",
        any_hit: bool = False,
        counters: bool = False,
        det_epsilon: float = DET_EPSILON,
        watertight: bool = False,
        conservative: bool = False,
        two_sided: bool = False,
    ):
        if order not in ORDERS:
            raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
        if not isinstance(rays, Rays):
            raise ValueError(f"rays must be a bvhlab Rays, got {type(rays).__name__}")
        self.device = device = device_name(backend)
        wp, k = _warp(), _kernels()
        self._wp, self._k = wp, k
        self.arrays = bvh_arrays(bvh, device)
        self.n = n = len(rays)
        self.counters = counters
        copy = device != "cpu"  # on the CPU, warp arrays alias the numpy buffers
        self.origins = wp.array(rays.origins, dtype=wp.vec3, device=device, copy=copy)
        self.directions = wp.array(rays.directions, dtype=wp.vec3, device=device, copy=copy)
        self.t_max = wp.array(rays.t_max, dtype=wp.float32, device=device, copy=copy)
        self.record = np.empty(n, HIT_DTYPE)
        self.hits = wp.array(self.record, dtype=k.Hit, device=device, copy=copy)
        self.visited_np = np.zeros(n if counters else 1, np.int32)
        self.tested_np = np.zeros(n if counters else 1, np.int32)
        self.visited = wp.array(self.visited_np, dtype=wp.int32, device=device, copy=copy)
        self.tested = wp.array(self.tested_np, dtype=wp.int32, device=device, copy=copy)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=device)
        self.flags = [
            float(det_epsilon),
            int(two_sided),
            int(watertight),
            float(CONSERVATIVE_FAR) if conservative else 1.0,
            int(order == "near"),
            int(any_hit),
            int(counters),
        ]

    def _launch(self, lo: int, hi: int) -> None:
        if hi <= lo:
            return
        a, c = self.arrays, self.counters
        self._wp.launch(
            self._k.closest_hit,
            dim=hi - lo,
            device=self.device,
            inputs=[
                a["nodes"],
                a["tris"],
                a["tri_index"],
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

    def __call__(self, threads: int | None = None) -> Launch:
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
            raise RuntimeError(
                f"traversal stack overflow on {overflow} pushes: the tree is "
                f"deeper than the kernel's stack ({self._k.STACK_SIZE})"
            )
        hits = Hits(record)
        return (hits, visited, tested) if self.counters else hits


def intersect(
    bvh: BVH,
    rays: Rays,
    backend: str = "warp-cpu",
    order: str = "near",
    any_hit: bool = False,
    counters: bool = False,
    threads: int | None = None,
    det_epsilon: float = DET_EPSILON,
    watertight: bool = False,
    conservative: bool = False,
    two_sided: bool = False,
):
    """Closest (or any) hits on a warp device; the same results as :func:`bvhlab.traverse.intersect`.

    Parameters
    ----------
    backend : {"warp-cpu", "warp-cuda"}
    threads : int or None
        CPU threads (``None``: one per core); ignored on CUDA.
    two_sided : bool
        The series' two-sided form of the parallel test (same predicate, other branches; see
        ``kernels.traverse.intersect_triangle``); numpy has no branches to differ in.
    Other parameters as in :func:`bvhlab.traverse.intersect`.

    Raises
    ------
    ValueError
        On a bad argument, without warp, or for ``"warp-cuda"`` without a GPU.
    RuntimeError
        If a traversal stack overflowed (cannot happen for trees from bvhlab's builders).
    """
    launch = Launch(
        bvh,
        rays,
        backend,
        order,
        any_hit,
        counters,
        det_epsilon,
        watertight,
        conservative,
        two_sided,
    )
    return launch(threads).result()


_scene_arrays: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def tlas_arrays(tlas, device: str) -> dict:
    """warp arrays of an instanced scene: the TLAS, per-instance BLAS ids and inverses (float32),
    and all distinct BLAS concatenated with their node and triangle offsets."""
    per_device = _scene_arrays.setdefault(tlas, {})
    if device not in per_device:
        wp, k = _warp(), _kernels()
        blas = tlas.instances.blas
        node_counts = np.array([len(b.nodes) for b in blas])
        tri_counts = np.array([len(b.tri_index) for b in blas])
        nodes = np.concatenate([b.nodes for b in blas])
        tris = np.concatenate([b.mesh.tri[b.tri_index] for b in blas])
        ids = np.concatenate([b.tri_index for b in blas])
        per_device[device] = {
            "tlas": wp.array(tlas.nodes, dtype=k.Node, device=device),
            "inst_index": wp.array(tlas.inst_index, dtype=wp.uint32, device=device),
            "inst_blas": wp.array(tlas.instances.blas_id, dtype=wp.int32, device=device),
            "inverses": wp.array(
                tlas.instances.inverses.astype(np.float32), dtype=wp.mat44, device=device
            ),
            "blas_nodes": wp.array(nodes, dtype=k.Node, device=device),
            "blas_tris": wp.array(tris, dtype=k.Tri, device=device),
            "blas_tri_index": wp.array(ids, dtype=wp.uint32, device=device),
            "node_base": wp.array(
                (np.cumsum(node_counts) - node_counts).astype(np.int32),
                dtype=wp.int32,
                device=device,
            ),
            "tri_base": wp.array(
                (np.cumsum(tri_counts) - tri_counts).astype(np.int32), dtype=wp.int32, device=device
            ),
        }
    return per_device[device]


class InstancedLaunch:
    """Like :class:`Launch`, for a TLAS over instances (``bvhlab.tlas.TLAS``)."""

    def __init__(
        self,
        tlas,
        rays: Rays,
        backend: str = "warp-cpu",
        any_hit: bool = False,
        det_epsilon: float = DET_EPSILON,
        watertight: bool = False,
        conservative: bool = False,
    ):
        if not isinstance(rays, Rays):
            raise ValueError(f"rays must be a bvhlab Rays, got {type(rays).__name__}")
        self.device = device = device_name(backend)
        wp, k = _warp(), _kernels()
        self._wp, self._k, self.tlas = wp, k, tlas
        self.arrays = tlas_arrays(tlas, device)
        self.n = len(rays)
        copy = device != "cpu"
        self.origins = wp.array(rays.origins, dtype=wp.vec3, device=device, copy=copy)
        self.directions = wp.array(rays.directions, dtype=wp.vec3, device=device, copy=copy)
        self.t_max = wp.array(rays.t_max, dtype=wp.float32, device=device, copy=copy)
        self.record = np.empty(self.n, HIT_DTYPE)
        self.hits = wp.array(self.record, dtype=k.Hit, device=device, copy=copy)
        self.overflow = wp.zeros(1, dtype=wp.int32, device=device)
        self.flags = [
            float(det_epsilon),
            0,
            int(watertight),
            float(CONSERVATIVE_FAR) if conservative else 1.0,
            int(any_hit),
        ]

    def _launch(self, lo: int, hi: int) -> None:
        if hi <= lo:
            return
        a = self.arrays
        self._wp.launch(
            self._k.closest_hit_instanced,
            dim=hi - lo,
            device=self.device,
            inputs=[
                a["tlas"],
                a["inst_index"],
                a["inst_blas"],
                a["inverses"],
                a["blas_nodes"],
                a["blas_tris"],
                a["blas_tri_index"],
                a["node_base"],
                a["tri_base"],
                int(self.tlas.prim_bits),
                self.origins[lo:hi],
                self.directions[lo:hi],
                self.t_max[lo:hi],
                *self.flags,
                self.hits[lo:hi],
                self.overflow,
            ],
        )

    __call__ = Launch.__call__

    def result(self):
        record = self.record if self.device == "cpu" else self.hits.numpy().view(HIT_DTYPE).copy()
        if int(self.overflow.numpy()[0]):
            raise RuntimeError("traversal stack overflow in the instanced kernel")
        return Hits(record, self.tlas.prim_bits)


def intersect_instanced(
    tlas,
    rays: Rays,
    backend: str = "warp-cpu",
    any_hit: bool = False,
    threads: int | None = None,
    det_epsilon: float = DET_EPSILON,
    watertight: bool = False,
    conservative: bool = False,
) -> Hits:
    """Closest (or any) hits against an instanced scene on a warp device; the same hits as
    :func:`bvhlab.tlas.intersect` (``t`` to float32 rounding of the object-space rays)."""
    return InstancedLaunch(tlas, rays, backend, any_hit, det_epsilon, watertight, conservative)(
        threads
    ).result()
