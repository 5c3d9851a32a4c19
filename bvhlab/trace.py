"""One call for closest (or any) hits, whatever the backend.

``"numpy"`` is the readable reference (:mod:`bvhlab.traverse`); ``"warp-cpu"`` and
``"warp-cuda"`` run the kernels of :mod:`bvhlab.kernels` (:mod:`bvhlab.backends.warp_trace`). Every backend
returns the same hits on the same rays.
"""

from __future__ import annotations

from bvhlab.core.bvh import BVH
from bvhlab.core.rays import Hits, Rays

BACKENDS = ("numpy", "warp-cpu", "warp-cuda")


def trace(bvh: BVH, rays: Rays, backend: str = "numpy", **options) -> Hits:
    """Hits of ``rays`` against ``bvh`` on ``backend``.

    ``options`` go to the backend: ``order``, ``any_hit``, ``counters``, ``threads``,
    ``det_epsilon`` (see :func:`bvhlab.traverse.intersect`).
    """
    if backend == "numpy":
        from bvhlab.traverse import intersect

        return intersect(bvh, rays, **options)
    if backend in ("warp-cpu", "warp-cuda"):
        from bvhlab.backends.warp_trace import intersect

        return intersect(bvh, rays, backend=backend, **options)
    raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
