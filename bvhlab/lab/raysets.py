"""Ray sets for benchmarks, tests and tutorials: points on a mesh, incoherent rays through it,
shadow rays towards a light.

Primary (camera) rays are :meth:`bvhlab.core.rays.Rays.looking_at`; the sets here are the other
two workloads of ``bvhlab bench trace``. Every generator takes a seed or a
:class:`numpy.random.Generator`, so a set is the same on every run.
"""

from __future__ import annotations

import numpy as np

from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Hits, Rays

#: Fraction of the way to its other end (incoherent) or to the light (shadow) at which a ray
#: starts, so that no engine needs its own self-intersection offset.
START_FRACTION = 1e-3
#: How far the box that incoherent rays start and end in reaches beyond the mesh's bounds.
BOX_GROWTH = 0.1
#: Where the shadow rays' point light sits: bounds centre + this times the bounds' size.
LIGHT_OFFSET = (0.6, 1.5, 0.8)


def surface_points(mesh: Mesh, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) float64 points uniform over the mesh's triangles (by count, not area)."""
    c = mesh.corners[rng.integers(0, len(mesh), n)].astype(np.float64)
    r1, r2 = rng.random((2, n, 1))
    s = np.sqrt(r1)
    return (1 - s) * c[:, 0] + s * (1 - r2) * c[:, 1] + s * r2 * c[:, 2]


def incoherent_rays(mesh: Mesh, n: int, *, seed: int = 0) -> Rays:
    """``n`` rays between random points on and around the mesh.

    Each end is, with even odds, on the surface or uniform in the mesh's box grown by
    :data:`BOX_GROWTH`; unit directions, no ``t_max``. Each ray starts
    :data:`START_FRACTION` of the way to its other end, off the surface its point may lie on.
    """
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds.astype(np.float64)
    grow = BOX_GROWTH * (hi - lo)

    def ends():
        box = lo - grow + rng.random((n, 3)) * (hi - lo + 2 * grow)
        return np.where(rng.random((n, 1)) < 0.5, surface_points(mesh, n, rng), box)

    a, b = ends(), ends()
    d = b - a
    d[np.linalg.norm(d, axis=1) == 0] = (1.0, 0.0, 0.0)
    return Rays(a + START_FRACTION * d, d / np.linalg.norm(d, axis=1, keepdims=True))


def shadow_rays(mesh: Mesh, primary: Rays, hits: Hits) -> Rays:
    """Segments from the hit points of ``primary`` towards a point light above the mesh (see
    :data:`LIGHT_OFFSET`); one ray per hit, each starting :data:`START_FRACTION` of the way
    along and ending just short of the light (trace them as any-hit rays)."""
    lo, hi = mesh.bounds.astype(np.float64)
    light = (lo + hi) / 2 + np.array(LIGHT_OFFSET) * (hi - lo)
    p = hits.points(primary)[hits.hit].astype(np.float64)
    d = light - p
    return Rays(p + START_FRACTION * d, (1 - START_FRACTION) * d, np.float32(0.998))
