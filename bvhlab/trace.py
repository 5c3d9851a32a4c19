"""One call for closest (or any) hits, whatever the target and the backend.

``trace(target, rays, backend=..., options=..., **kwargs)`` takes a :class:`~bvhlab.core.bvh.BVH`
or a :class:`~bvhlab.tlas.TLAS` over instances. ``"numpy"`` is the readable reference
(:mod:`bvhlab.traverse`, :func:`bvhlab.tlas.intersect`); ``"warp-cpu"`` and ``"warp-cuda"`` run
the kernels of :mod:`bvhlab.kernels` (:mod:`bvhlab.backends.warp_trace`). Every backend returns
the same hits on the same rays, with the same options (:class:`TraceOptions`), robust by default
(watertight triangles, conservative slab test).
"""

from __future__ import annotations

from bvhlab import tlas as _tlas
from bvhlab import traverse, twobox, wide
from bvhlab.backends import warp_trace, warp_twobox, warp_wide
from bvhlab.core.bvh import BVH, ensure_checked
from bvhlab.core.intersection import (
    DEFAULT_INTERSECTION,
    INTERSECTIONS,
    ORDERS,
    TraceOptions,
    options_from,
)
from bvhlab.core.rays import Hits, Rays

#: The backends, by name: the one list the CLI, the benchmarks and the renderer read.
BACKENDS = ("numpy", "warp-cpu", "warp-cuda")
#: The node layouts a BVH can be traced in: the binary tree, its wide collapses
#: (:data:`bvhlab.wide.LAYOUTS`) and the two-box layout (:mod:`bvhlab.twobox`).
TRACE_LAYOUTS = (*wide.LAYOUTS, "twobox")

__all__ = [
    "BACKENDS",
    "TRACE_LAYOUTS",
    "in_layout",
    "DEFAULT_INTERSECTION",
    "INTERSECTIONS",
    "ORDERS",
    "TraceOptions",
    "trace",
]


def check_backend(backend: str) -> str:
    """``backend`` if it is one of :data:`BACKENDS`, else a clear ``ValueError``."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
    return backend


def in_layout(bvh: BVH, layout: str) -> BVH | wide.WideBVH | twobox.TwoBoxBVH:
    """``bvh`` in node layout ``layout`` (one of :data:`TRACE_LAYOUTS`; cached per tree).

    Raises
    ------
    ValueError
        For a layout that is not one of :data:`TRACE_LAYOUTS`.
    """
    if layout not in TRACE_LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose from {', '.join(TRACE_LAYOUTS)}")
    if layout == "bvh2":
        return bvh
    if layout == "twobox":
        return twobox.from_bvh(bvh)
    return wide.layout_of(bvh, layout)


#: The layouts whose warp kernels have the bounded slab test.
BOUNDED_LAYOUTS = ("twobox", "bvh4")


def check_slab(slab: str, layout: str, backend: str) -> None:
    """A clear error unless ``slab`` is a box test that ``layout`` offers on ``backend``: the
    exact one everywhere, the bounded one on the warp kernels of the two-box layout and of
    the 4-wide layout (its vector kernel)."""
    warp_twobox.check_slab(slab)
    if slab != "exact" and (layout not in BOUNDED_LAYOUTS or backend == "numpy"):
        raise ValueError(
            f"slab {slab!r} is a box test of the warp kernels of the two-box and bvh4 layouts: "
            "use layout 'twobox' or 'bvh4' with backend 'warp-cpu' or 'warp-cuda', or slab "
            "'exact'"
        )


def trace(
    target: BVH | _tlas.TLAS | wide.WideBVH,
    rays: Rays,
    *,
    backend: str = "numpy",
    layout: str = "bvh2",
    slab: str = "exact",
    options: TraceOptions | None = None,
    **kwargs,
) -> Hits:
    """Hits of ``rays`` against ``target`` on ``backend``.

    Parameters
    ----------
    target : BVH, TLAS, WideBVH or TwoBoxBVH
        One mesh's tree, a TLAS over instances (``inst_prim`` then packs the instance id), a
        wide tree of :mod:`bvhlab.wide` or a two-box tree of :mod:`bvhlab.twobox`.
    rays : Rays
    backend : {"numpy", "warp-cpu", "warp-cuda"}
    layout : {"bvh2", "bvh4", "bvh8", "cwbvh", "twobox"}
        For a BVH target: trace the binary tree as it is (``"bvh2"``), its collapse into a
        wide layout (:func:`bvhlab.wide.layout_of`, cached per tree) or its two-box layout
        (:func:`bvhlab.twobox.from_bvh`, cached per tree: the same nodes, both child boxes in
        the parent).
    slab : {"exact", "bounded"}
        The box test. ``"exact"`` everywhere; ``"bounded"`` (the two-box and bvh4 layouts on a
        warp backend only): one fused multiply-add a plane, widened by a bound of its rounding
        so that no box the ray enters is culled (:func:`bvhlab.backends.warp_twobox.intersect`,
        :func:`bvhlab.backends.warp_wide.intersect`).
    options : TraceOptions, optional
        ``any_hit``, ``order``, ``intersection`` (a name of :data:`INTERSECTIONS`; default
        ``"watertight-conservative"``, the series' test is ``"mt-series"``), ``counters``,
        ``threads``.
    **kwargs
        The same fields one by one, replacing those of ``options``.

    Returns
    -------
    Hits
        One 16-byte record per ray; with ``counters=True`` also ``nodes_visited`` and
        ``tris_tested``.

    Raises
    ------
    ValueError
        For an unknown backend or option, a target that is neither BVH nor TLAS, or a warp
        backend that is not there (no silent fallback).
    """
    options = options_from(options, kwargs)
    check_backend(backend)
    if isinstance(target, BVH):
        target = in_layout(target, layout)
    if isinstance(target, twobox.TwoBoxBVH):
        traced = "twobox"
    elif isinstance(target, BVH):
        traced = layout
    elif isinstance(target, wide.WideBVH):
        traced = target.layout
    else:  # a TLAS: binary trees
        traced = "bvh2"
    check_slab(slab, traced, backend)
    if isinstance(target, twobox.TwoBoxBVH):
        if backend == "numpy":
            return twobox.intersect(target, rays, options=options)
        return warp_twobox.intersect(target, rays, backend=backend, slab=slab, options=options)
    if isinstance(target, wide.WideBVH):
        if backend == "numpy":
            return wide.intersect(target, rays, options=options)
        return warp_wide.intersect(target, rays, backend=backend, slab=slab, options=options)
    if isinstance(target, _tlas.TLAS):
        if backend == "numpy":
            return _tlas.intersect(target, rays, options=options)
        return warp_trace.intersect_instanced(target, rays, backend=backend, options=options)
    if isinstance(target, BVH):
        if backend == "numpy":
            ensure_checked(target)  # the kernels' uploads check too; numpy walks the same arrays
            return traverse.intersect(target, rays, options=options)
        return warp_trace.intersect(target, rays, backend=backend, options=options)
    raise ValueError(
        f"trace needs a BVH, a TLAS, a WideBVH or a TwoBoxBVH, got {type(target).__name__} "
        "(build one first, e.g. bvhlab.builders.build_bvh(mesh, 'binned'))"
    )
