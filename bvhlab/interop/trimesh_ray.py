"""A drop-in for trimesh's ray intersectors, backed by a bvhlab BVH.

A trimesh user switches with one line::

    mesh.ray = bvhlab.interop.RayMeshIntersector(mesh)  # then mesh.ray.intersects_location(...)

and every method of trimesh's intersectors (``intersects_first``, ``intersects_any``,
``intersects_id``, ``intersects_location``, ``contains_points``) answers with trimesh's argument
names, shapes, dtypes and order. Where trimesh's two intersectors (``ray_triangle``, pure Python,
and ``ray_pyembree``, Embree) answer differently, this one answers as the Embree one does:

* **One hit per distinct location.** With ``multiple_hits=True`` a ray reports each place it
  crosses the surface once: hits of one ray closer together along it than Embree's re-cast step
  (``max(1e-8, 1e-6 * mesh.scale)``, trimesh's offset) are one location, the nearest (then the
  lowest triangle id) standing for them, so a ray through a shared edge or vertex counts one
  crossing. Embree gets there by re-casting each ray from just past its last hit; here every hit
  in the ray's interval is found in one traversal and the near-duplicates are merged, so no hit is
  lost to the step. At most ``max_hits`` (100) locations a ray; the hits come as Embree's do: all
  first hits (by ray), then all second hits, and so on.
* **The ray starts at its origin.** A hit at ``t = 0`` counts (an origin on the surface hits it,
  as Embree's ``tnear = 0``); a hit behind the origin by no more than float64 rounding
  (:data:`SURFACE_TOLERANCE` of the mesh's size) counts as ``t = 0``.
* **Zero directions.** A ray with a zero (or NaN or infinite) direction or origin gets no hit, and
  a ``RuntimeWarning`` says how many there were (bvhlab's own :class:`~bvhlab.core.rays.Rays`
  refuses such a ray with ``ValueError`` instead).
* Directions are normalized, as trimesh does; constructor arguments of both trimesh intersectors
  are taken (``mesh``/``geometry``, ``scale_to_box``).

It **follows the mesh**: before each query it compares the hashes trimesh keeps of the mesh's
vertices and faces (``TrackedArray``'s cached hash, recomputed only after a change) with those it
built from. Moved vertices (``apply_translation``, ``apply_transform``, a vertex edit) refit the
tree (:func:`bvhlab.refit.refit`, article 4); changed faces rebuild it. ``builds`` and ``refits``
count what ran.

Answers come from a float64 traversal that keeps every hit (:mod:`bvhlab.interop.hit_engine`,
the watertight triangle test on the mesh's own float64 vertices) on the numpy backend and for
every multiple-hit query; on a warp backend first and any hits come from bvhlab's warp kernels
(float32, the distance then refined in float64 on the hit triangle's plane), with one-ray queries
replayed from a recorded launch (:mod:`bvhlab.interop.warp_query`).
"""

from __future__ import annotations

import importlib.util
import time
import warnings

import numpy as np

from bvhlab import gpu_build
from bvhlab import refit as refit_stage
from bvhlab.backends import warp_build
from bvhlab.builders import BUILDERS, build_bvh
from bvhlab.core.bvh import BVH
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh
from bvhlab.interop.hit_engine import HitEngine, all_hits
from bvhlab.trace import BACKENDS

#: Embree's re-cast step in trimesh: ``max(OFFSET_FLOOR, OFFSET_FACTOR * mesh.scale)``; hits of
#: one ray closer together than this along it are one location.
OFFSET_FACTOR = 1e-6
OFFSET_FLOOR = 1e-8
#: A hit this far (times the mesh's size) behind the origin is float64 rounding of ``t = 0``.
SURFACE_TOLERANCE = 1e-12
#: Embree's (trimesh's) default cap on the locations a ray reports.
MAX_HITS = 100

__all__ = ["RayMeshIntersector", "all_hits"]


def _warp_installed() -> bool:
    return importlib.util.find_spec("warp") is not None


def default_backend() -> str:
    """``"warp-cpu"`` where warp-lang is installed, else ``"numpy"``."""
    return "warp-cpu" if _warp_installed() else "numpy"


def default_method() -> str:
    """``"lbvh"`` (a warp build on the CPU) where warp-lang is installed, else ``"binned"``."""
    return "lbvh" if _warp_installed() else "binned"


class _Tree:
    """One built state: the tree, the float64 corners it answers with, and what it was built
    from (the hashes and the faces), plus the engines made from it on first use."""

    def __init__(self, bvh: BVH | None, corners: np.ndarray, keys, scale: float, refitted=None):
        self.bvh = bvh
        self.refitted_from = refitted
        self.corners = corners
        self.keys = keys
        self.offset = max(OFFSET_FLOOR, OFFSET_FACTOR * scale)
        self.surface = SURFACE_TOLERANCE * max(scale, np.finfo(np.float64).tiny)
        self.engine = None
        self.warp = None
        self._planes = None

    def planes(self) -> tuple[np.ndarray, np.ndarray]:
        """(F, 3) float64 normals (not unit) and (F,) offsets ``n . v0`` of the triangles."""
        if self._planes is None:
            c = self.corners
            normal = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
            self._planes = normal, np.einsum("ij,ij->i", normal, c[:, 0])
        return self._planes

    def hit_engine(self) -> HitEngine:
        if self.engine is None:
            before = self.refitted_from.engine if self.refitted_from is not None else None
            self.engine = HitEngine(self.bvh, self.corners, topology=before)
            self.refitted_from = None
        return self.engine


class RayMeshIntersector:
    """trimesh's ``RayMeshIntersector`` interface over a bvhlab BVH.

    Parameters
    ----------
    mesh : trimesh.Trimesh or anything :func:`bvhlab.load` takes
        The mesh; triangle ids in the answers are its face ids. A ``Trimesh`` is followed (see
        the module text); anything else is read once.
    scale_to_box : bool
        Taken for trimesh's Embree intersector, with no effect: it rescales the mesh to help
        Embree's float32; bvhlab's answers do not depend on where or how large the mesh is.
    geometry : trimesh.Trimesh, optional
        trimesh's Embree intersector's name for ``mesh``.
    backend : str, optional
        One of :data:`bvhlab.trace.BACKENDS` for first and any hits; default
        :func:`default_backend`.
    method : str, optional
        The builder (:data:`bvhlab.builders.BUILDERS`); default :func:`default_method`.
    build_params : dict, optional
        Passed to the builder (for ``"lbvh"`` the default is ``{"collapse": False}``, one
        triangle a leaf: the fastest build).
    bvh : BVH, optional
        A tree already built over the same mesh (then it is used until the mesh changes).

    Attributes
    ----------
    builds, refits : int
        How many times the tree was built and refitted.
    """

    def __init__(
        self,
        mesh=None,
        scale_to_box: bool = True,
        *,
        geometry=None,
        backend: str | None = None,
        method: str | None = None,
        build_params: dict | None = None,
        bvh: BVH | None = None,
    ):
        if mesh is None:
            mesh = geometry
        elif geometry is not None and geometry is not mesh:
            raise ValueError("give the mesh once: as mesh or as geometry, not two different ones")
        if mesh is None:
            raise ValueError("RayMeshIntersector needs a mesh")
        backend = default_backend() if backend is None else backend
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; choose from {', '.join(BACKENDS)}")
        method = default_method() if method is None else method
        if method not in BUILDERS:
            raise ValueError(f"unknown method {method!r}; choose from {', '.join(BUILDERS)}")
        if build_params is None:
            build_params = {"collapse": False} if method == "lbvh" else {}
        elif not isinstance(build_params, dict):
            raise ValueError(f"build_params must be a dict, got {type(build_params).__name__}")
        if bvh is not None and not isinstance(bvh, BVH):
            raise ValueError(f"bvh must be a bvhlab BVH, got {type(bvh).__name__}")
        self.mesh = mesh
        self._scale_to_box = bool(scale_to_box)
        self.backend = backend
        self.method = method
        self.build_params = dict(build_params)
        self.builds = 0
        self.refits = 0
        self._state: _Tree | None = None
        self._given_bvh = bvh

    # ---- the tree, following the mesh ---------------------------------------------------------

    def _is_trimesh(self) -> bool:
        return (
            hasattr(self.mesh, "vertices")
            and hasattr(self.mesh, "faces")
            and not isinstance(self.mesh, Mesh)
        )

    def _tree(self) -> _Tree:
        """The state for the mesh as it is now: built, refitted or kept (a hash check)."""
        state = self._state
        if not self._is_trimesh():
            if state is None:
                mesh = self.mesh if isinstance(self.mesh, Mesh) else load(self.mesh)
                bvh = self._given_bvh or _build_tree(mesh, self.method, self.build_params)
                self.builds += self._given_bvh is None
                span = np.ptp(mesh.vertices.astype(np.float64), axis=0)
                self._state = state = _Tree(
                    bvh, mesh.corners.astype(np.float64), None, float(np.linalg.norm(span))
                )
            return state
        vertices, faces = self.mesh.vertices, self.mesh.faces
        keys = (_hash(vertices), _hash(faces), len(vertices))
        if state is not None and state.keys == keys:
            return state
        if state is not None and state.keys[1] == keys[1] and state.bvh is not None:
            self._state = state = self._refit(state, vertices, faces, keys)
        else:
            self._state = state = self._build(vertices, faces, keys)
        return state

    def _build(self, vertices, faces, keys) -> _Tree:
        vertices = np.asarray(vertices, np.float64)
        faces = np.asarray(faces, np.int64)
        scale = _scale(vertices)
        if len(faces) == 0:
            return _Tree(None, np.zeros((0, 3, 3)), keys, scale)
        mesh = Mesh(vertices, faces, name="trimesh")
        corners = np.take(vertices, faces, axis=0)
        if self._given_bvh is not None and _same_faces(self._given_bvh, faces):
            bvh, self._given_bvh = self._given_bvh, None
        else:
            bvh = _build_tree(mesh, self.method, self.build_params, corners)
            self.builds += 1
        return _Tree(bvh, corners, keys, scale)

    def _refit(self, state: _Tree, vertices, faces, keys) -> _Tree:
        vertices = np.asarray(vertices, np.float64)
        faces = np.asarray(faces, np.int64)
        try:
            bvh = refit_stage.refit(state.bvh, Mesh(vertices, faces, name="trimesh"))
        except ValueError:  # a hash matched but the faces did not: rebuild
            return self._build(vertices, faces, keys)
        self.refits += 1
        # the nearest earlier state with an engine lends its tables (one state kept, no chain)
        donor = state if state.engine is not None else state.refitted_from
        return _Tree(bvh, np.take(vertices, faces, axis=0), keys, _scale(vertices), refitted=donor)

    @property
    def bvh(self) -> BVH | None:
        """The tree for the mesh as it is now (``None`` for a mesh without faces)."""
        return self._tree().bvh

    # ---- the queries --------------------------------------------------------------------------

    def _distinct_hits(self, state: _Tree, origins, directions, valid):
        """All hits of the valid rays as distinct locations: (ray, tri, t), by ray then t."""
        if state.bvh is None or (valid is not None and not valid.any()):
            empty = np.zeros(0, np.int64)
            return empty, empty, np.zeros(0)
        rays = None if valid is None or valid.all() else np.flatnonzero(valid)
        o = origins if rays is None else origins[rays]
        d = directions if rays is None else directions[rays]
        n = len(o)
        ray, tri, t = state.hit_engine().hits(o, d, np.full(n, -state.surface), np.full(n, np.inf))
        t = np.maximum(t, 0.0)
        if len(t):
            same = np.zeros(len(t), bool)
            same[1:] = (ray[1:] == ray[:-1]) & (t[1:] - t[:-1] < state.offset)
            ray, tri, t = ray[~same], tri[~same], t[~same]
        if rays is not None:
            ray = rays[ray]
        return ray, tri, t

    def _first_hits(self, state: _Tree, origins, directions, valid, any_hit=False, want_t=True):
        """(n,) t (inf on a miss; ``None`` where ``want_t`` is false and the backend need not
        compute it) and (n,) triangle (-1) of each ray's nearest (or any) hit."""
        n = len(origins)
        every = valid is None
        if state.bvh is None or (not every and not valid.any()):
            return np.full(n, np.inf), np.full(n, -1, np.int64)
        if self.backend == "numpy":
            ray, hit_tri, hit_t = self._distinct_hits(state, origins, directions, valid)
            if n == 1:  # one ray: its nearest hit is the first
                return (
                    (hit_t[:1], hit_tri[:1]) if len(ray) else (np.full(1, np.inf), np.full(1, -1))
                )
            first = np.ones(len(ray), bool)
            first[1:] = ray[1:] != ray[:-1]
            t = np.full(n, np.inf)
            tri = np.full(n, -1, np.int64)
            t[ray[first]] = hit_t[first]
            tri[ray[first]] = hit_tri[first]
            return t, tri
        if state.warp is None:
            from bvhlab.interop.warp_query import WarpQuery

            state.warp = WarpQuery(state.bvh, self.backend)
        rays = slice(None) if every or valid.all() else np.flatnonzero(valid)
        o, d = origins[rays], directions[rays]
        t32, prim = state.warp.closest(o, d, any_hit=any_hit, want_t=want_t)
        if want_t:
            t_rays = t32.astype(np.float64)
            hit = prim >= 0
            if hit.any():  # the distance again in float64, on the hit triangle's plane
                normal, offset = state.planes()
                t_rays[hit] = _plane_distance(
                    normal[prim[hit]], offset[prim[hit]], o[hit], d[hit], t_rays[hit]
                )
        if isinstance(rays, slice):
            return (t_rays if want_t else None), prim
        t = np.full(n, np.inf)
        tri = np.full(n, -1, np.int64)
        tri[rays] = prim
        if want_t:
            t[rays] = t_rays
        return t, tri

    def intersects_id(
        self,
        ray_origins,
        ray_directions,
        multiple_hits: bool = True,
        max_hits: int = MAX_HITS,
        return_locations: bool = False,
    ):
        """Triangles hit by each ray (Embree's argument order).

        Parameters
        ----------
        ray_origins, ray_directions : (n, 3) float
        multiple_hits : bool
            Every distinct location along each ray (default), or only the first.
        max_hits : int
            At most this many locations a ray (the nearest).
        return_locations : bool
            Also return the hit points.

        Returns
        -------
        index_tri : (h,) int64
        index_ray : (h,) int64
            All rays' first hits (by ray), then all second hits, ...; one per ray without
            ``multiple_hits``.
        locations : (h, 3) float64
            Only with ``return_locations``.
        """
        origins, directions, valid = _prepare(ray_origins, ray_directions)
        state = self._tree()
        if multiple_hits:
            ray, tri, t = self._distinct_hits(state, origins, directions, valid)
            rank = _rank_in_ray(ray)
            keep = rank < int(max_hits)
            order = np.lexsort((ray[keep], rank[keep]))
            ray, tri, t = ray[keep][order], tri[keep][order], t[keep][order]
        else:
            t_all, tri_all = self._first_hits(state, origins, directions, valid)
            ray = np.flatnonzero(tri_all >= 0)
            tri, t = tri_all[ray], t_all[ray]
        if not return_locations:
            return tri, ray
        return tri, ray, origins[ray] + t[:, None] * directions[ray]

    def intersects_location(
        self, ray_origins, ray_directions, multiple_hits: bool = True, max_hits: int = MAX_HITS
    ):
        """Hit points: ``(locations (h, 3) float64, index_ray (h,) int64, index_tri (h,) int64)``,
        one per distinct location along each ray (or the first only), in
        :meth:`intersects_id`'s order."""
        index_tri, index_ray, locations = self.intersects_id(
            ray_origins, ray_directions, multiple_hits, max_hits, return_locations=True
        )
        return locations, index_ray, index_tri

    def intersects_first(self, ray_origins, ray_directions) -> np.ndarray:
        """(n,) int64: the first triangle each ray hits, -1 for a miss."""
        origins, directions, valid = _prepare(ray_origins, ray_directions)
        return self._first_hits(self._tree(), origins, directions, valid, want_t=False)[1]

    def intersects_any(self, ray_origins, ray_directions) -> np.ndarray:
        """(n,) bool: whether each ray hits the mesh."""
        origins, directions, valid = _prepare(ray_origins, ray_directions)
        state = self._tree()
        return (
            self._first_hits(state, origins, directions, valid, any_hit=True, want_t=False)[1] >= 0
        )

    def contains_points(self, points) -> np.ndarray:
        """(n,) bool: points inside a closed mesh (trimesh's ray-parity rule, on these rays)."""
        from trimesh.ray.ray_util import contains_points

        return contains_points(self, points)

    # ---- copies and pickles, as trimesh's intersectors -----------------------------------------

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_state"] = None  # trees and device arrays are rebuilt on the next query
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    def __copy__(self, *args):
        return RayMeshIntersector(
            self.mesh,
            self._scale_to_box,
            backend=self.backend,
            method=self.method,
            build_params=self.build_params,
        )

    def __deepcopy__(self, *args):
        return self.__copy__()


def _build_tree(mesh: Mesh, method: str, params: dict, corners=None) -> BVH:
    """The tree over ``mesh``: the warp builders with all their options (``collapse`` too), the
    others by name. An uncollapsed warp build over given float64 ``corners`` (F, 3, 3) goes
    straight to the device builder with the triangles' boxes taken from them (their float32
    rounding is the box of the float32 triangles: rounding keeps order), and is handed over
    as :mod:`bvhlab.gpu_build` hands over its trees (:meth:`BVH.built`: a builder's tree, not
    checked again)."""
    if method in gpu_build.METHODS:
        options = {"backend": "warp-cpu", "collapse": True, **params}
        if corners is None or options["collapse"] or len(corners) < 2:
            return getattr(gpu_build, method)(mesh, **options)
        start = time.perf_counter()
        a, b, c = corners[:, 0], corners[:, 1], corners[:, 2]  # not a reduction over 3 corners:
        lo = np.minimum(np.minimum(a, b), c).astype(np.float32)  # numpy runs those slowly
        hi = np.maximum(np.maximum(a, b), c).astype(np.float32)
        extra = {k: v for k, v in options.items() if k not in ("backend", "collapse")}
        nodes, index, phases = warp_build.build_boxes(
            lo, hi, method, backend=options["backend"], **extra
        )
        seconds = time.perf_counter() - start
        bvh = BVH.built(mesh, nodes, index, method, {**options}, seconds)
        bvh.device_phases = phases
        return bvh
    return build_bvh(mesh, method, **params)


def _hash(array) -> int:
    """trimesh's cached content hash of a TrackedArray (recomputed only after a change); any
    other array is hashed by its bytes."""
    try:
        return hash(array)
    except TypeError:
        from trimesh.caching import hash_fast

        return hash_fast(np.ascontiguousarray(array).tobytes())


def _scale(vertices: np.ndarray) -> float:
    """trimesh's ``mesh.scale``: the diagonal of the vertices' box (1 for an empty mesh)."""
    if len(vertices) == 0:
        return 1.0
    # one coordinate a contiguous row: numpy reduces an (n, 3) array's columns slowly
    columns = np.ascontiguousarray(np.asarray(vertices).T)
    span = columns.max(axis=1) - columns.min(axis=1)
    return float(np.linalg.norm(span)) or 1.0


def _same_faces(bvh: BVH, faces: np.ndarray) -> bool:
    return len(bvh.mesh.faces) == len(faces) and np.array_equal(bvh.mesh.faces, faces)


def _prepare(origins, directions):
    """float64 (n, 3) origins and unit directions, and which rays can be traced at all: an
    (n,) bool mask, or ``None`` when every ray can (the common case, checked with whole-array
    tests; the per-ray mask is made only when one fails). The origins may be the caller's own
    array (nothing writes into them)."""
    origins = np.asarray(origins, dtype=np.float64)
    directions = np.asarray(directions, dtype=np.float64)
    if origins.shape != directions.shape or origins.ndim != 2:
        if origins.ndim == 1 and origins.size == 3:
            origins = origins.reshape(1, 3)
        if directions.ndim == 1 and directions.size == 3:
            directions = directions.reshape(1, 3)
        if origins.size == 0 and directions.size == 0:
            origins, directions = origins.reshape(0, 3), directions.reshape(0, 3)
        if origins.shape != directions.shape:
            raise ValueError(
                f"ray origins and directions must have the same shape, got {origins.shape} and "
                f"{directions.shape}"
            )
    if origins.ndim != 2 or origins.shape[1] != 3:
        raise ValueError(f"rays must be (n, 3) arrays, got shape {origins.shape}")
    length = np.sqrt(np.einsum("ij,ij->i", directions, directions))
    # one finiteness test for all: a sum of non-negative numbers is finite only if each is
    # (an overflow of the sum only sends the rays to the exact test below)
    if len(length) and length.min() > 0 and np.isfinite(length.sum() + np.abs(origins).sum()):
        return origins, directions / length[:, None], None
    valid = (length > 0) & np.isfinite(length) & np.isfinite(origins).all(axis=1)
    if not valid.all():
        bad = int((~valid).sum())
        warnings.warn(
            f"{bad} of {len(valid)} rays have a zero or non-finite direction (or origin): "
            "no hit for them",
            RuntimeWarning,
            stacklevel=3,
        )
        length = np.where(valid, length, 1.0)
        directions = np.where(valid[:, None], directions, 0.0)
    return origins, directions / length[:, None], valid


def _plane_distance(normal, offset, origins, directions, fallback):
    """(k,) float64 distance along unit ``directions`` to the planes ``normal . x = offset``;
    ``fallback`` where the ray runs along the plane (or the triangle has no area)."""
    along = np.einsum("ij,ij->i", normal, directions)
    ahead = offset - np.einsum("ij,ij->i", normal, origins)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ahead / along
    ok = np.isfinite(t) & (along != 0)
    return np.where(ok, np.maximum(t, 0.0), fallback)


def _rank_in_ray(index_ray: np.ndarray) -> np.ndarray:
    """0, 1, 2, ... within each run of equal (sorted) ray indices."""
    if len(index_ray) == 0:
        return np.zeros(0, np.int64)
    start = np.ones(len(index_ray), bool)
    start[1:] = index_ray[1:] != index_ray[:-1]
    first = np.maximum.accumulate(np.where(start, np.arange(len(index_ray)), 0))
    return np.arange(len(index_ray)) - first
