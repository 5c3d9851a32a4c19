"""A drop-in for trimesh's ray intersector, backed by a bvhlab BVH on any backend.

A trimesh user switches with one line::

    mesh.ray = bvhlab.interop.RayMeshIntersector(mesh)  # then mesh.ray.intersects_location(...)

and every method of trimesh's ``RayMeshIntersector`` (``intersects_first``, ``intersects_any``,
``intersects_id``, ``intersects_location``, ``contains_points``) answers with trimesh's argument
names and return shapes. What differs, on purpose:

* **Exact closest hits.** ``intersects_first`` and ``multiple_hits=False`` are
  :func:`bvhlab.trace.trace` on the chosen backend (numpy, warp-cpu, warp-cuda): the same hits as
  bvhlab's float64 oracle (the project's agreement test), no triangle skipped by a tolerance.
* **Multiple hits without re-shooting.** ``multiple_hits=True`` walks every BVH leaf a ray's
  box test admits (a numpy traversal that keeps all hits instead of the nearest, float64
  watertight triangle test), so no hit is lost or repeated by moving the origin past a hit the
  way an any-hit loop does. Hits come sorted by ray, then by distance; a ray through a shared
  edge or vertex reports each triangle it touches (like trimesh), and ``intersects_location``
  reports such a point once (like trimesh's unique locations: hits of one ray whose distances
  differ by less than :data:`SAME_POINT`, relative, are one location). ``max_hits`` keeps the
  nearest that many hits a ray.
* Rays are ``origin + t * direction`` for ``t`` above bvhlab's scale-free ``t_min``
  (:func:`bvhlab.core.intersection.interval_start`, the same for every query and backend);
  directions need not be unit length.
  A zero, NaN or inf direction or origin raises ``ValueError`` instead of being skipped.
"""

from __future__ import annotations

import numpy as np

from bvhlab.builders import build_bvh
from bvhlab.core.bvh import BVH
from bvhlab.core.intersection import interval_start
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.trace import BACKENDS, trace
from bvhlab.traverse import intersect_triangles_watertight, root_scale

#: Two hits of one ray whose distances differ by less than this (relative) are one location.
SAME_POINT = 1e-9
#: Rays walked together by the all-hits traversal (bounds the memory of its pair arrays).
RAYS_PER_CHUNK = 1 << 14
#: Relative slack on a box's exit distance, so rounding never drops a box a ray touches.
BOX_SLACK = 1e-9


class RayMeshIntersector:
    """trimesh's ``RayMeshIntersector`` interface over a bvhlab BVH.

    Parameters
    ----------
    mesh : trimesh.Trimesh or anything :func:`bvhlab.load` takes
        The mesh; triangle indices in the answers are its face indices.
    backend : str
        One of :data:`bvhlab.trace.BACKENDS` for the closest and any-hit queries.
    method : str
        The builder (:data:`bvhlab.builders.BUILDERS`), ``"binned"`` by default.
    bvh : BVH, optional
        A tree already built over the same mesh (then ``method`` and ``build_params`` are unused).
    **build_params
        Passed to the builder (``bins=16``).
    """

    def __init__(
        self, mesh, *, backend: str = "numpy", method: str = "binned", bvh=None, **build_params
    ):
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
        self.mesh = mesh
        self.backend = backend
        if bvh is None:
            bvh = build_bvh(load(mesh), method, **build_params)
        elif not isinstance(bvh, BVH):
            raise ValueError(f"bvh must be a bvhlab BVH, got {type(bvh).__name__}")
        self.bvh = bvh

    # ---- trimesh's methods -------------------------------------------------------------------

    def intersects_first(self, ray_origins, ray_directions, **kwargs) -> np.ndarray:
        """(n,) int64: the first triangle each ray hits, -1 for a miss."""
        rays = _rays(ray_origins, ray_directions)
        if rays is None:
            return np.zeros(0, np.int64)
        hits = trace(self.bvh, rays, backend=self.backend)
        return np.asarray(hits.prim, np.int64)

    def intersects_any(self, ray_origins, ray_directions, **kwargs) -> np.ndarray:
        """(n,) bool: whether each ray hits any triangle (an any-hit traversal)."""
        rays = _rays(ray_origins, ray_directions)
        if rays is None:
            return np.zeros(0, bool)
        return np.asarray(trace(self.bvh, rays, backend=self.backend, any_hit=True).hit)

    def intersects_id(
        self,
        ray_origins,
        ray_directions,
        return_locations: bool = False,
        multiple_hits: bool = True,
        max_hits: int | None = None,
        **kwargs,
    ):
        """Triangles hit by each ray.

        Parameters
        ----------
        ray_origins, ray_directions : (n, 3) float
        return_locations : bool
            Also return the hit points (and, like trimesh, one hit per location and ray).
        multiple_hits : bool
            Every hit along each ray (default), or only the first.
        max_hits : int, optional
            At most this many (the nearest) hits a ray.

        Returns
        -------
        index_tri : (h,) int64
        index_ray : (h,) int64
        locations : (h, 3) float64
            Only with ``return_locations``.
        """
        rays = _rays(ray_origins, ray_directions)
        if rays is None:
            empty = np.zeros(0, np.int64)
            return (empty, empty, np.zeros((0, 3))) if return_locations else (empty, empty)
        if multiple_hits:
            index_ray, index_tri, t = all_hits(self.bvh, rays)
            if return_locations:
                keep = _distinct_points(index_ray, t)
                index_ray, index_tri, t = index_ray[keep], index_tri[keep], t[keep]
            if max_hits is not None:
                keep = _rank_in_ray(index_ray) < int(max_hits)
                index_ray, index_tri, t = index_ray[keep], index_tri[keep], t[keep]
        else:
            hits = trace(self.bvh, rays, backend=self.backend)
            index_ray = np.flatnonzero(hits.hit).astype(np.int64)
            index_tri = np.asarray(hits.prim[index_ray], np.int64)
            t = hits.t[index_ray].astype(np.float64)
        if not return_locations:
            return index_tri, index_ray
        origins = np.asarray(ray_origins, np.float64).reshape(-1, 3)[index_ray]
        directions = np.asarray(ray_directions, np.float64).reshape(-1, 3)[index_ray]
        return index_tri, index_ray, origins + t[:, None] * directions

    def intersects_location(self, ray_origins, ray_directions, **kwargs):
        """Hit points: ``(locations (h, 3) float64, index_ray (h,) int64, index_tri (h,) int64)``.

        Takes ``multiple_hits`` and ``max_hits`` as :meth:`intersects_id` does.
        """
        index_tri, index_ray, locations = self.intersects_id(
            ray_origins, ray_directions, return_locations=True, **kwargs
        )
        return locations, index_ray, index_tri

    def contains_points(self, points) -> np.ndarray:
        """(n,) bool: points inside a closed mesh (trimesh's own ray-parity rule, on these rays)."""
        from trimesh.ray.ray_util import contains_points

        return contains_points(self, points)


def _rays(origins, directions) -> Rays | None:
    origins = np.asarray(origins, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    if origins.size == 0 and directions.size == 0:
        return None
    return Rays(
        origins.reshape(-1, 3) if origins.ndim == 1 else origins,
        directions.reshape(-1, 3) if directions.ndim == 1 else directions,
    )


def _boxes_hit(origins, directions, lo, hi) -> np.ndarray:
    """Slab test in float64 that counts a ray on a face (or inside a zero-width slab) as inside."""
    t_near = np.zeros(len(origins))
    t_far = np.full(len(origins), np.inf)
    for k in range(3):  # the three slabs
        d = directions[:, k]
        parallel = d == 0
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo[:, k] - origins[:, k]) / d
            t2 = (hi[:, k] - origins[:, k]) / d
        inside = (origins[:, k] >= lo[:, k]) & (origins[:, k] <= hi[:, k])
        near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
        far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
        t_near = np.maximum(t_near, near)
        t_far = np.minimum(t_far, far)
    with np.errstate(invalid="ignore"):  # inf - inf for a ray parallel to and outside a slab
        return t_far * (1 + BOX_SLACK) + BOX_SLACK * np.abs(t_near) >= t_near


def all_hits(bvh: BVH, rays: Rays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every hit of every ray: ``(index_ray, index_tri, t)``, sorted by ray, then ``t``.

    A traversal that keeps all hits: (ray, node) pairs advance one tree level per step, box test
    in float64 (:func:`_boxes_hit`), leaves expand to (ray, triangle) pairs tested with the
    float64 watertight test. Loops over chunks of rays and over tree levels only.
    """
    nodes, tri_index = bvh.nodes, bvh.tri_index.astype(np.int64)
    tri = bvh.mesh.tri
    corners = [tri[k].astype(np.float64) for k in ("vertex0", "vertex1", "vertex2")]
    box_lo = nodes["aabb_min"].astype(np.float64)
    box_hi = nodes["aabb_max"].astype(np.float64)
    left_first = nodes["left_first"].astype(np.int64)
    count = nodes["tri_count"].astype(np.int64)
    all_origins = rays.origins.astype(np.float64)
    all_directions = rays.directions.astype(np.float64)
    # the same scale-free interval start as the closest-hit traversal
    all_t_min = interval_start(rays.directions, root_scale(nodes)).astype(np.float64)
    found_ray, found_tri, found_t = [], [], []
    for lo in range(0, len(rays), RAYS_PER_CHUNK):  # a loop over chunks of rays
        o = all_origins[lo : lo + RAYS_PER_CHUNK]
        d = all_directions[lo : lo + RAYS_PER_CHUNK]
        t_max = rays.t_max[lo : lo + RAYS_PER_CHUNK].astype(np.float64)
        t_min = all_t_min[lo : lo + RAYS_PER_CHUNK]
        ray = np.arange(len(o))
        node = np.zeros(len(o), np.int64)
        while len(ray):  # a loop over tree levels
            keep = _boxes_hit(o[ray], d[ray], box_lo[node], box_hi[node])
            ray, node = ray[keep], node[keep]
            leaf = count[node] > 0
            leaf_ray, leaf_node = ray[leaf], node[leaf]
            sizes = count[leaf_node]
            pair_ray = np.repeat(leaf_ray, sizes)
            starts = np.repeat(left_first[leaf_node] - (np.cumsum(sizes) - sizes), sizes)
            pair_tri = tri_index[starts + np.arange(sizes.sum())]
            t, _, _ = intersect_triangles_watertight(
                o[pair_ray],
                d[pair_ray],
                *(c[pair_tri] for c in corners),
                t_min=t_min[pair_ray],
                dtype=np.float64,
            )
            hit = np.isfinite(t) & (t < t_max[pair_ray])
            found_ray.append(pair_ray[hit] + lo)
            found_tri.append(pair_tri[hit])
            found_t.append(t[hit])
            inner_ray, inner_node = ray[~leaf], node[~leaf]
            children = left_first[inner_node]
            ray = np.concatenate([inner_ray, inner_ray])
            node = np.concatenate([children, children + 1])
    if not found_ray:
        empty = np.zeros(0, np.int64)
        return empty, empty, np.zeros(0)
    index_ray = np.concatenate(found_ray)
    index_tri = np.concatenate(found_tri)
    t = np.concatenate(found_t)
    order = np.lexsort((index_tri, t, index_ray))
    return index_ray[order], index_tri[order], t[order]


def _distinct_points(index_ray: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Mask keeping the first of each run of one ray's hits at (relatively) the same distance."""
    if len(t) == 0:
        return np.zeros(0, bool)
    same = np.zeros(len(t), bool)
    same[1:] = (index_ray[1:] == index_ray[:-1]) & (
        t[1:] - t[:-1] <= SAME_POINT * np.maximum(np.abs(t[1:]), 1.0)
    )
    return ~same


def _rank_in_ray(index_ray: np.ndarray) -> np.ndarray:
    """0, 1, 2, ... within each run of equal (sorted) ray indices."""
    if len(index_ray) == 0:
        return np.zeros(0, np.int64)
    start = np.ones(len(index_ray), bool)
    start[1:] = index_ray[1:] != index_ray[:-1]
    first = np.maximum.accumulate(np.where(start, np.arange(len(index_ray)), 0))
    return np.arange(len(index_ray)) - first
