"""One call for closest hits, whatever the backend.

Only ``"numpy"`` (:mod:`bvhlab.traverse`) exists at this stage; the warp backends plug in here.
"""

from __future__ import annotations

from .bvh import BVH
from .rays import Hits, Rays

BACKENDS = ("numpy",)


def trace(bvh: BVH, rays: Rays, backend: str = "numpy", **options) -> Hits:
    """Closest hits of ``rays`` against ``bvh`` on ``backend``.

    ``options`` go to the backend (numpy: ``order``, ``threads``).
    """
    if backend == "numpy":
        from .traverse import intersect

        return intersect(bvh, rays, **options)
    raise ValueError(f"unknown backend {backend!r}; available: {', '.join(BACKENDS)}")
