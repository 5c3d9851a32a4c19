"""The main job: the stage 1-3 builders side by side on a built-in scene, and a render."""

from __future__ import annotations

import time

import numpy as np

from bvhlab.builders import build_bvh
from bvhlab.core.intersection import DEFAULT_INTERSECTION
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.trace import trace

#: Direction towards the light of the demo's diffuse shading.
LIGHT = np.array([0.5, 0.8, 0.6]) / np.linalg.norm([0.5, 0.8, 0.6])


def shade_normals(mesh, hits, rays) -> np.ndarray:
    """(N, 3) float32 diffuse grey: the surface normal against :data:`LIGHT`, black background."""
    from bvhlab.shading import surface

    s = surface(mesh, hits, rays)
    rgb = np.zeros((len(rays), 3), np.float32)
    rgb[s.ray] = (0.1 + 0.85 * np.maximum(s.normal @ LIGHT, 0))[:, None] * np.array([0.9, 0.8, 0.7])
    return rgb


def run(
    scene: str = "spiky:100000",
    out: str = "demo.png",
    size: int = 512,
    intersection: str = DEFAULT_INTERSECTION,
) -> list[dict]:
    """Build the scene with every builder, trace ``size`` x ``size`` camera rays, print a table,
    write the render of the last builder to ``out``; returns the table rows."""
    mesh = load(scene)
    rays = Rays.looking_at(mesh.bounds, size, size)
    rows = []
    print(f"{mesh.name}: {len(mesh)} triangles, {len(rays)} primary rays (numpy traversal)")
    print(
        f"{'method':8s} {'build ms':>9s} {'SAH cost':>9s} {'depth':>6s} {'nodes':>8s} "
        f"{'Mrays/s':>8s} {'nodes/ray':>10s} {'tris/ray':>9s}"
    )
    for method in ("naive", "sah", "binned"):
        bvh = build_bvh(mesh, method)
        stats = bvh.stats()
        start = time.perf_counter()
        hits = trace(bvh, rays, counters=True, intersection=intersection)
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
        rows.append(row)
        print(
            f"{method:8s} {row['build_ms']:9.1f} {row['sah_cost']:9.2f} {row['depth']:6d} "
            f"{row['nodes']:8d} {row['mrays_per_s']:8.3f} {row['nodes_per_ray']:10.1f} "
            f"{row['tris_per_ray']:9.2f}"
        )
    if out:
        from bvhlab.core.image import write_png

        write_png(out, shade_normals(mesh, hits, rays).reshape(size, size, 3))
        print(f"render -> {out}")
    return rows


def run_world(
    name: str = "article10",
    out: str = "world.png",
    size: int = 512,
    backend: str = "warp-cpu",
    count: int | None = None,
    intersection: str = DEFAULT_INTERSECTION,
) -> dict:
    """Render one of :mod:`bvhlab.scenes.worlds` (TLAS + BLAS) with diffuse grey shading."""
    from bvhlab import tlas
    from bvhlab.scenes import worlds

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
    print(
        f"{name}: {len(scene)} instances, {scene.triangle_count} instanced triangles; TLAS "
        f"{1e3 * top.build_seconds:.1f} ms; {len(rays)} rays in {seconds:.2f} s on {backend}"
    )
    from bvhlab.shading import Scene, surface_at

    found = hits.hit
    s = surface_at(Scene(top, (0.8, 0.85, 0.9), -1), hits, rays.origins, rays.directions)
    rgb = np.zeros((len(rays), 3), np.float32)
    rgb[s.ray] = (0.1 + 0.85 * np.maximum(s.normal @ LIGHT, 0))[:, None] * np.array(
        [0.8, 0.85, 0.9]
    )
    if out:
        from bvhlab.core.image import write_png

        write_png(out, rgb.reshape(size, size, 3))
        print(f"render -> {out}")
    return {"seconds": seconds, "hit_fraction": float(found.mean())}
