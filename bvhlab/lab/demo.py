"""The main job: the stage 1-3 builders side by side on a built-in scene, and instanced worlds
(TLAS + BLAS) rendered with diffuse grey shading.

The functions measure and shade; they return their rows and the picture (an (H, W, 3) float32
buffer) and print nothing: ``bvhlab demo`` (:mod:`bvhlab.cli.demo`) prints and writes.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from bvhlab import shading, tlas
from bvhlab.builders import build_bvh
from bvhlab.core.intersection import DEFAULT_INTERSECTION
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Hits, Rays
from bvhlab.scenes import worlds
from bvhlab.trace import trace
from bvhlab.traverse import intersect

#: Direction towards the light of the demo's diffuse shading.
LIGHT = np.array([0.5, 0.8, 0.6]) / np.linalg.norm([0.5, 0.8, 0.6])
#: Surface colours of the single-mesh demo and of the instanced worlds.
MESH_COLOUR = np.array([0.9, 0.8, 0.7])
WORLD_COLOUR = np.array([0.8, 0.85, 0.9])
#: The builders of the side-by-side table, in the order of the series.
DEMO_METHODS = ("naive", "sah", "binned")
#: The instanced worlds of :mod:`bvhlab.scenes.worlds` the demo renders.
WORLDS = ("article5", "article6", "article10")


def _diffuse(ray: np.ndarray, normal: np.ndarray, n: int, colour: np.ndarray) -> np.ndarray:
    rgb = np.zeros((n, 3), np.float32)
    rgb[ray] = (0.1 + 0.85 * np.maximum(normal @ LIGHT, 0))[:, None] * colour
    return rgb


def shade_normals(mesh: Mesh, hits: Hits, rays: Rays) -> np.ndarray:
    """(N, 3) float32 diffuse grey: the surface normal against :data:`LIGHT`, black background."""
    s = shading.surface(mesh, hits, rays)
    return _diffuse(s.ray, s.normal, len(rays), MESH_COLOUR)


def compare_builders(
    *,
    scene: str = "spiky:100000",
    size: int = 512,
    progress: Callable[[str, dict], None] | None = None,
    intersection: str = DEFAULT_INTERSECTION,
) -> dict:
    """Build ``scene`` with every builder of :data:`DEMO_METHODS`, trace ``size`` x ``size``
    camera rays on the numpy reference with counters.

    Returns ``{"mesh", "triangles", "rays", "rows", "image"}``: one row per builder (build ms,
    SAH cost, depth, nodes, Mrays/s, nodes and triangles per ray) and the (size, size, 3)
    float32 render of the last builder. ``progress("start", ...)`` and ``progress("row", row)``
    are called as they are ready.
    """
    mesh = load(scene)
    rays = Rays.looking_at(mesh.bounds, size, size)
    result = {"mesh": mesh.name, "triangles": len(mesh), "rays": len(rays), "rows": []}
    if progress:
        progress("start", {k: result[k] for k in ("mesh", "triangles", "rays")})
    hits = None
    for method in DEMO_METHODS:
        bvh = build_bvh(mesh, method)
        stats = bvh.stats()
        start = time.perf_counter()
        hits = intersect(bvh, rays, counters=True, intersection=intersection)
        visited, tested = hits.nodes_visited, hits.tris_tested
        seconds = time.perf_counter() - start
        row = {
            "method": method,
            "build_ms": stats["build_ms"],
            "sah_cost": stats["sah_cost"],
            "depth": stats["depth"],
            "nodes": stats["nodes"],
            "mrays_per_s": len(rays) / seconds / 1e6,
            "nodes_per_ray": float(visited.mean()),
            "tris_per_ray": float(tested.mean()),
        }
        result["rows"].append(row)
        if progress:
            progress("row", row)
    result["image"] = shade_normals(mesh, hits, rays).reshape(size, size, 3)
    return result


def render_world(
    *,
    name: str = "article10",
    size: int = 512,
    backend: str = "warp-cpu",
    count: int | None = None,
    intersection: str = DEFAULT_INTERSECTION,
) -> dict:
    """Render the instanced world ``name`` (one of :data:`WORLDS`; ``count`` instances where
    it takes one) with diffuse grey shading on ``backend``.

    Returns ``{"name", "instances", "triangles", "tlas_ms", "rays", "seconds", "backend",
    "hit_fraction", "image"}`` with the (size, size, 3) float32 picture.
    """
    if name not in WORLDS:
        raise ValueError(f"unknown world {name!r}; choose from {', '.join(WORLDS)}")
    kwargs = {} if count is None else {"count": count}
    scene = (
        getattr(worlds, name)(**kwargs) if name != "article6" else worlds.article6(0.5, **kwargs)
    )
    top = tlas.build(scene)
    bounds = np.stack([scene.world_bounds[:, 0].min(0), scene.world_bounds[:, 1].max(0)])
    rays = Rays.looking_at(bounds, size, size, direction=(0.3, 1.0, 0.8))
    start = time.perf_counter()
    hits = trace(top, rays, backend=backend, intersection=intersection)
    seconds = time.perf_counter() - start
    s = shading.surface_at(
        shading.Scene(top, tuple(WORLD_COLOUR), -1), hits, rays.origins, rays.directions
    )
    return {
        "name": name,
        "instances": len(scene),
        "triangles": scene.triangle_count,
        "tlas_ms": 1e3 * top.build_seconds,
        "rays": len(rays),
        "seconds": seconds,
        "backend": backend,
        "hit_fraction": float(hits.hit.mean()),
        "image": _diffuse(s.ray, s.normal, len(rays), WORLD_COLOUR).reshape(size, size, 3),
    }
