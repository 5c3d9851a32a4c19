"""The warp backends for the wide layouts (:mod:`bvhlab.wide`): ``"warp-cpu"`` and ``"warp-cuda"``.

The kernels live in :mod:`bvhlab.kernels.wide`; this module moves a :class:`WideBVH`'s arrays
(:meth:`WideBVH.arrays`, nothing else) to the device once per tree and device, launches, and
hands back :class:`Hits`, as :mod:`bvhlab.backends.warp_trace` does for the binary tree (the
same CPU chunking over a thread pool).

Two kernels serve the 4-wide layout (``kernel=`` of :func:`intersect`, one of :data:`KERNELS`):
``"vector"`` (the default, :mod:`bvhlab.kernels.wide4`) tests a node's four child boxes at once
as 4-lane arithmetic, ``"generic"`` is the one traversal of every wide layout; both give the
same hits and counters, bit for bit. The 8-wide layouts have the generic kernel only.

The vector kernel has the two-box kernels' two slab tests (``slab=`` of :func:`intersect`, one
of :data:`SLAB_TESTS`): ``"exact"`` (the default, the reference's arithmetic) and
``"bounded"`` (one multiply-add a plane, widened by a bound of its rounding, so that no box the
ray enters is culled: :func:`bvhlab.kernels.twobox.bounded_offsets`).
"""

from __future__ import annotations

import weakref

import numpy as np

from bvhlab.backends import warp_trace
from bvhlab.backends.warp_trace import RayLaunch, _warp
from bvhlab.core.intersection import TraceOptions
from bvhlab.core.rays import Hits, Rays
from bvhlab.wide import STACK_SIZE, WideBVH, check_order, ensure_wide_checked

_device_arrays: weakref.WeakKeyDictionary[WideBVH, dict] = weakref.WeakKeyDictionary()


def _kernels():
    from bvhlab.kernels import wide as kernels

    assert kernels.STACK_SIZE >= STACK_SIZE
    return kernels


def wide_arrays(wide: WideBVH, device: str) -> dict:
    """warp arrays of ``wide`` on ``device``: checked first
    (:func:`bvhlab.wide.ensure_wide_checked`: free for collapsed trees), cached per device and
    :attr:`WideBVH.version` (its arrays are read-only)."""
    ensure_wide_checked(wide)
    per_device = _device_arrays.setdefault(wide, {})
    key = warp_trace.fresh_key(per_device, (device, wide.version))
    if key not in per_device:
        wp, k = _warp(), _kernels()
        node_type = {"bvh4": k.Node4, "bvh8": k.Node8, "cwbvh": k.NodeC}[wide.layout]
        a = wide.arrays()
        # the same bytes, seen through the warp struct's own numpy dtype (its fields are words)
        nodes = np.ascontiguousarray(a["nodes"]).view(np.dtype(node_type.numpy_dtype()))
        per_device[key] = {
            "nodes": wp.array(nodes, dtype=node_type, device=device),
            "tris": wp.array(a["tris"], dtype=_tri(), device=device),
            "tri_index": wp.array(a["tri_index"], dtype=wp.uint32, device=device),
            "exp2": wp.array(a.get("exp2", np.ones(1, np.float32)), dtype=float, device=device),
            "root_lo": wp.vec3(*a["root_box"][0].tolist()),
            "root_hi": wp.vec3(*a["root_box"][1].tolist()),
        }
    return per_device[key]


#: The kernels a 4-wide tree can be traced with (the first is the default).
KERNELS = ("vector", "generic")

#: The box tests of the vector kernel (``intersect``'s ``slab``; the generic kernel has the
#: exact one only).
SLAB_TESTS = ("exact", "bounded")


def check_slab(slab: str, kernel: str) -> str:
    """``slab`` if the wide ``kernel`` (a name of :data:`KERNELS`) has that box test, else a
    clear error."""
    if slab not in SLAB_TESTS:
        raise ValueError(f"unknown slab test {slab!r}; choose from {', '.join(SLAB_TESTS)}")
    if slab != "exact" and kernel != "vector":
        raise ValueError(
            f"slab {slab!r} is a box test of the 4-wide vector kernel, not of the {kernel} "
            "kernel: pass kernel='vector' (a 4-wide tree) or slab='exact'"
        )
    return slab


def check_kernel(wide: WideBVH, kernel: str | None, device: str = "cpu") -> str:
    """The kernel to use for ``wide`` on ``device`` (``None``: ``"vector"`` for 4-wide trees
    whose stack bound fits its stack on the CPU, else ``"generic"``: on CUDA the vector
    kernel is there to be asked for by name, the generic one being the kernel measured on a
    GPU); a clear ValueError for an unknown one, or ``"vector"`` on an 8-wide tree or a tree
    too deep for it."""
    from bvhlab.kernels.wide4 import STACK_SIZE as VECTOR_STACK

    fits = wide.width == 4 and wide.stack_bound <= VECTOR_STACK
    if kernel is None:
        return "vector" if fits and not str(device).startswith("cuda") else "generic"
    if kernel not in KERNELS or (kernel == "vector" and not fits):
        raise ValueError(
            f"kernel must be one of {KERNELS} (vector: 4-wide trees of stack bound <= "
            f"{VECTOR_STACK}), got {kernel!r} for a {wide.layout} tree of stack bound "
            f"{wide.stack_bound}"
        )
    return kernel


def node_words(wide: WideBVH, device: str):
    """The 4-wide nodes as the vector kernel reads them: each node's 128 bytes as 32 words,
    seen twice, as float32 (the child boxes' planes, rows 0-5) and as int32 (references and
    counts, rows 6-7); the two views share the device memory of :func:`wide_arrays`."""
    arrays = wide_arrays(wide, device)
    if "boxes" not in arrays:
        wp = _warp()
        nodes = arrays["nodes"]
        shape = len(wide.nodes) * 32
        arrays["boxes"] = wp.array(ptr=nodes.ptr, shape=shape, dtype=float, device=device)
        arrays["refs"] = wp.array(ptr=nodes.ptr, shape=shape, dtype=wp.int32, device=device)
    return arrays["boxes"], arrays["refs"]


def leaf_records(wide: WideBVH, device: str, watertight: bool):
    """The triangles in wide leaf order in the record the vector kernel's test reads: the three
    corners (watertight) or vertex 0 and the float32 edges (Möller–Trumbore), as the two-box
    layout stores them; cached beside :func:`wide_arrays`."""
    arrays = wide_arrays(wide, device)
    key = ("corners", "edges")[not watertight]
    if key not in arrays:
        from bvhlab.kernels import twobox as k

        tri = wide.arrays()["tris"]
        a, b, c = (np.asarray(tri[f"vertex{i}"], np.float32) for i in range(3))
        if not watertight:
            b, c = b - a, c - a  # the float32 edges the generic test computes
        records = np.ascontiguousarray(np.stack([a, b, c], axis=1)).reshape(-1, 9)
        tri_type = k.TriCorners if watertight else k.TriEdges
        arrays[key] = _warp().array(
            records.view(tri_type.numpy_dtype())[:, 0], dtype=tri_type, device=device
        )
    return arrays[key]


def _tri():
    from bvhlab.kernels.traverse import Tri

    return Tri


class WideLaunch(RayLaunch):
    """Device arrays for one batch of rays against a wide tree, ready to launch again and again
    (benchmarks): ``WideLaunch(wide, rays, backend=..., options=..., child_order=...,
    kernel=..., slab=..., **kwargs)()`` traverses, :meth:`result` returns the hits (options
    as in :func:`intersect`)."""

    def __init__(
        self,
        wide: WideBVH,
        rays: Rays,
        *,
        backend: str = "warp-cpu",
        options: TraceOptions | None = None,
        child_order: str | None = None,
        kernel: str | None = None,
        slab: str = "exact",
        **kwargs,
    ):
        if not isinstance(wide, WideBVH):
            raise ValueError(f"wide must be a WideBVH, got {type(wide).__name__}")
        if slab != "exact" and kernel is None:
            kernel = "vector"  # the only kernel with another box test: asked for by name
        k = _kernels()
        self._prepare(rays, backend, options, kwargs, k)
        self.kernel_name = check_kernel(wide, kernel, self.device)
        self.slab = check_slab(slab, self.kernel_name)
        self.octant_order = int(check_order(wide, child_order) == "octant")
        self.arrays = wide_arrays(wide, self.device)
        self.kernel = k.closest_hit_8 if wide.width == 8 else k.closest_hit_4
        self.stack_size = k.STACK_SIZE
        if self.kernel_name == "vector":
            from bvhlab.kernels import wide4

            self.stack_size = wide4.STACK_SIZE
            watertight = bool(self.options.variant.watertight)
            self.records = leaf_records(wide, self.device, watertight)
            self.boxes, self.refs = node_words(wide, self.device)
            self.kernel = wide4.closest_hit_kernel(watertight, self.slab)

    def result(self) -> Hits:
        """Hits (with the counters, if asked for) of the last launch."""
        return self.buffers.result(self.prim_bits, self.stack_size)

    def _launch(self, lo: int, hi: int) -> None:
        a, b, o = self.arrays, self.buffers, self.options
        if self.kernel_name == "vector":
            v = self.options.variant
            self._wp.launch(
                self.kernel,
                dim=hi - lo,
                device=self.device,
                inputs=[
                    self.boxes,
                    self.refs,
                    self.records,
                    a["tri_index"],
                    a["root_lo"],
                    a["root_hi"],
                    b.origins[lo:hi],
                    b.directions[lo:hi],
                    b.t_min[lo:hi],
                    b.t_max[lo:hi],
                    float(v.det_epsilon),
                    float(v.far_scale),
                    int(v.two_sided),
                    float(v.min_start),
                    int(o.any_hit),
                    int(o.counters),
                    *b.slices(lo, hi),
                ],
            )
            return
        self._wp.launch(
            self.kernel,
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
                b.origins[lo:hi],
                b.directions[lo:hi],
                b.t_min[lo:hi],
                b.t_max[lo:hi],
                self.variant,
                int(o.any_hit),
                int(o.counters),
                *b.slices(lo, hi),
            ],
        )


def intersect(
    wide: WideBVH,
    rays: Rays,
    *,
    backend: str = "warp-cpu",
    options: TraceOptions | None = None,
    child_order: str | None = None,
    kernel: str | None = None,
    slab: str = "exact",
    **kwargs,
) -> Hits:
    """Closest (or any) hits on a warp device; the same results as :func:`bvhlab.wide.intersect`
    with the exact slab test.

    ``child_order`` is that of :func:`bvhlab.wide.intersect`; ``kernel`` one of
    :data:`KERNELS` for a 4-wide tree (default ``"vector"``), ``None`` or ``"generic"`` for an
    8-wide one. ``slab`` is one of :data:`SLAB_TESTS`: ``"bounded"`` (the vector kernel only;
    ``kernel=None`` then picks it, on CUDA too) tests a plane with one multiply-add, widened so
    that no box the ray enters within ``[t_min, t_best]`` is culled, wherever the ray starts; its
    hits are the exact test's up to a tie or a triangle test's rounding in a box only it enters,
    and it visits other nodes (the counters then count its walk).

    Raises
    ------
    ValueError
        On a bad argument, without warp, or for ``"warp-cuda"`` without a GPU.
    RuntimeError
        If the stack overflowed (cannot happen: :func:`bvhlab.wide.collapse` checks the bound).
    """
    launch = WideLaunch(
        wide,
        rays,
        backend=backend,
        options=options,
        child_order=child_order,
        kernel=kernel,
        slab=slab,
        **kwargs,
    )
    return launch().result()
