"""The warp backends for the two-box layout (:mod:`bvhlab.twobox`): ``"warp-cpu"`` and
``"warp-cuda"``.

The kernels live in :mod:`bvhlab.kernels.twobox`, one per triangle test; this module moves a
:class:`~bvhlab.twobox.TwoBoxBVH`'s arrays (:meth:`TwoBoxBVH.arrays`, nothing else) to the
device once per tree, test and device, launches, and hands back :class:`Hits`, as
:mod:`bvhlab.backends.warp_trace` does for the 32-byte layout (the same CPU chunking over a
thread pool, the same hit records).
"""

from __future__ import annotations

import weakref

from bvhlab import twobox
from bvhlab.backends import warp_trace
from bvhlab.backends.warp_trace import RayLaunch, _warp
from bvhlab.core.intersection import TraceOptions
from bvhlab.core.rays import Hits, Rays

#: The box tests the two-box kernels offer (``intersect``'s ``slab``).
SLAB_TESTS = ("exact", "bounded")

_device_arrays: weakref.WeakKeyDictionary[twobox.TwoBoxBVH, dict] = weakref.WeakKeyDictionary()


def _kernels():
    from bvhlab.kernels import twobox as kernels

    return kernels


def twobox_arrays(two: twobox.TwoBoxBVH, device: str, watertight: bool) -> dict:
    """warp arrays of ``two`` on ``device`` for the watertight test or Möller–Trumbore
    (:meth:`TwoBoxBVH.arrays`); checked first (:func:`bvhlab.twobox.ensure_twobox_checked`:
    free for trees from :func:`bvhlab.twobox.from_bvh`), cached per device, test and version."""
    twobox.ensure_twobox_checked(two)
    per_device = _device_arrays.setdefault(two, {})
    key = warp_trace.fresh_key(per_device, (device, two.version))
    if key not in per_device:
        per_device[key] = {}
    if watertight not in per_device[key]:
        wp, k = _warp(), _kernels()
        a = two.arrays(watertight)
        tri_type = k.TriCorners if watertight else k.TriEdges
        nodes = a["nodes"].view(k.TwoBoxNode.numpy_dtype()) if len(a["nodes"]) else None
        per_device[key][watertight] = {
            # an all-leaf tree has no node: the kernel never reads the (one-record) array then
            "nodes": wp.array(nodes, dtype=k.TwoBoxNode, device=device)
            if nodes is not None
            else wp.zeros(1, dtype=k.TwoBoxNode, device=device),
            "tris": wp.array(
                a["tris"].reshape(-1, 9).view(tri_type.numpy_dtype())[:, 0],
                dtype=tri_type,
                device=device,
            ),
            "tri_index": wp.array(a["tri_index"], dtype=wp.uint32, device=device),
            "root_min": wp.vec3(*a["root_box"][0].tolist()),
            "root_max": wp.vec3(*a["root_box"][1].tolist()),
            "root_ref": a["root_ref"],
            "root_count": a["root_count"],
        }
    return per_device[key][watertight]


def check_slab(slab: str) -> str:
    """``slab`` if it names a slab test of :data:`SLAB_TESTS`, else a clear error."""
    if slab not in SLAB_TESTS:
        raise ValueError(f"unknown slab test {slab!r}; choose from {', '.join(SLAB_TESTS)}")
    return slab


class TwoBoxLaunch(RayLaunch):
    """Device arrays for one batch of rays against a two-box tree, ready to launch again and
    again (benchmarks): ``TwoBoxLaunch(two, rays, backend=..., slab=..., options=...,
    **kwargs)()`` traverses, :meth:`result` returns the hits (options as in
    :func:`bvhlab.trace.trace`, ``slab`` as in :func:`intersect`)."""

    def __init__(
        self,
        two: twobox.TwoBoxBVH,
        rays: Rays,
        *,
        backend: str = "warp-cpu",
        slab: str = "exact",
        options: TraceOptions | None = None,
        **kwargs,
    ):
        if not isinstance(two, twobox.TwoBoxBVH):
            raise ValueError(f"expected a TwoBoxBVH (twobox.from_bvh), got {type(two).__name__}")
        self.slab = check_slab(slab)
        k = _kernels()
        self._prepare(rays, backend, options, kwargs, k)
        watertight = bool(self.options.variant.watertight)
        self.arrays = twobox_arrays(two, self.device, watertight)
        self.kernel = k.closest_hit_kernel(watertight, slab)

    def _launch(self, lo: int, hi: int) -> None:
        a, b, o, v = self.arrays, self.buffers, self.options, self.options.variant
        self._wp.launch(
            self.kernel,
            dim=hi - lo,
            device=self.device,
            inputs=[
                a["nodes"],
                a["tris"],
                a["tri_index"],
                a["root_min"],
                a["root_max"],
                a["root_ref"],
                a["root_count"],
                b.origins[lo:hi],
                b.directions[lo:hi],
                b.t_min[lo:hi],
                b.t_max[lo:hi],
                float(v.det_epsilon),
                float(v.far_scale),
                int(v.two_sided),
                float(v.min_start),
                int(o.near_first),
                int(o.any_hit),
                int(o.counters),
                *b.slices(lo, hi),
            ],
        )


def intersect(
    two: twobox.TwoBoxBVH,
    rays: Rays,
    *,
    backend: str = "warp-cpu",
    slab: str = "exact",
    options: TraceOptions | None = None,
    **kwargs,
) -> Hits:
    """Closest (or any) hits on a warp device.

    Parameters
    ----------
    two : TwoBoxBVH
    rays : Rays
        N rays.
    backend : {"warp-cpu", "warp-cuda"}
    slab : {"exact", "bounded"}
        The box test. ``"exact"``: the numpy reference's arithmetic, ``(plane - origin) *
        inv_direction``, so the records and counters are those of
        :func:`bvhlab.twobox.intersect` (and of the binary tree's traversal), bit for bit on
        the CPU. ``"bounded"``: one fused multiply-add a plane, as tinybvh computes it, with
        the ray's offsets moved by a bound of the rounding (``kernels.twobox.bounded_offsets``):
        it never culls a box the ray enters, whatever the variant (a box grows by up to five
        units in the last place of the ray's origin and three of the scene's extent), and the
        walk drops a popped child that a hit found since is nearer than. No hit is lost to
        the box test; among hits at one distance another triangle may come first; a triangle
        test's own false hit (Möller–Trumbore's, near an edge) can lie in a box the exact walk
        culls; the counters count this walk's visits (fewer). Faster on the CPU.
    options, **kwargs
        As in :func:`bvhlab.trace.trace`.

    Returns
    -------
    Hits
        (N,) 16-byte records; with ``counters=True`` also ``nodes_visited`` and ``tris_tested``.

    Raises
    ------
    ValueError
        On a bad argument, without warp, or for ``"warp-cuda"`` without a GPU.
    RuntimeError
        If the stack overflowed (cannot happen for a checked tree: the stack holds its depth).
    """
    return TwoBoxLaunch(two, rays, backend=backend, slab=slab, options=options, **kwargs)().result()
