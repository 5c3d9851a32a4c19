"""Benchmarks: ``bvhlab bench build`` and ``bvhlab bench trace``.

Every figure is measured against a reference in the same run (Embree through ``embreex``, an
optional ``bench`` extra) and printed as a ratio, since these machines are shared and noisy.
Benchmarks are not tests: nothing here asserts a time.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from .builders import build_bvh
from .mesh import load
from .rays import Rays

SHARED_MESHES = ("armadillo.tri", "bigben.tri", "unity.tri", "dragon.obj", "teapot.obj", "bunny.obj")
BIG_SCENE = "icosphere:1300000"


def data_dir(explicit=None) -> Path | None:
    """The folder of the shared meshes: ``explicit``, ``$BVHLAB_DATA``, or ``../shared/data``
    beside the checkout or the working directory."""
    candidates = [explicit, os.environ.get("BVHLAB_DATA"),
                  Path(__file__).resolve().parents[2] / "shared" / "data",
                  Path.cwd().parent / "shared" / "data"]
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    return None


def _best_of(fn, repeat: int):
    best, result = np.inf, None
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def embree_scene(mesh):
    """An embreex scene over ``mesh``, committed (the first ``run`` commits, which builds)."""
    try:
        from embreex import mesh_construction, rtcore_scene
    except ImportError:
        raise ValueError("the benchmark's reference needs embreex: pip install 'bvhlab[bench]'") from None
    scene = rtcore_scene.EmbreeScene()
    mesh_construction.TriangleMesh(scene, mesh.corners.astype(np.float32))
    scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))
    return scene


def _mesh_list(args):
    if args.meshes:
        return list(args.meshes)
    folder = data_dir(args.data)
    found = [str(folder / m) for m in SHARED_MESHES] if folder else []
    if not found:
        print("(shared meshes not found: pass --data or set BVHLAB_DATA)")
    return found + [BIG_SCENE]


def bench_build(args) -> int:
    rows = []
    header = (f"{'mesh':18s} {'tris':>8s} {'embree ms':>9s} {'binned8 ms':>10s} {'x embree':>8s} "
              f"{'sah ms':>8s} {'x embree':>8s} {'sah cost':>8s} {'b8/sah':>7s} {'b32/sah':>7s}")
    print("build times are the best of", args.repeat, "runs (full sweep: one run above 1M triangles)")
    print(header)
    for name in _mesh_list(args):
        mesh = load(name)
        big = len(mesh) > 1_000_000
        t_embree, _ = _best_of(lambda: embree_scene(mesh), args.repeat)
        t_binned, b8 = _best_of(lambda: build_bvh(mesh, "binned", 8), args.repeat)
        t_sah, full = _best_of(lambda: build_bvh(mesh, "sah"), 1 if big else args.repeat)
        b32 = build_bvh(mesh, "binned", 32)
        ref = full.stats()["sah_cost"]
        row = {"mesh": mesh.name, "triangles": len(mesh), "embree_ms": 1e3 * t_embree,
               "binned8_ms": 1e3 * t_binned, "sah_ms": 1e3 * t_sah, "sah_cost": ref,
               "binned8_cost_ratio": b8.stats()["sah_cost"] / ref,
               "binned32_cost_ratio": b32.stats()["sah_cost"] / ref}
        rows.append(row)
        print(f"{row['mesh'][:18]:18s} {len(mesh):8d} {row['embree_ms']:9.1f} {row['binned8_ms']:10.1f} "
              f"{t_binned / t_embree:8.2f} {row['sah_ms']:8.0f} {t_sah / t_embree:8.2f} {ref:8.2f} "
              f"{row['binned8_cost_ratio']:7.4f} {row['binned32_cost_ratio']:7.4f}", flush=True)
    return 0


def bench_trace(args) -> int:
    from .oracle import agreement, intersect_brute
    from .traverse import intersect

    name = args.mesh
    if name is None:
        folder = data_dir()
        if folder is None:
            raise ValueError("armadillo.tri not found: pass --mesh or set BVHLAB_DATA")
        name = str(folder / "armadillo.tri")
    mesh = load(name)
    rays = Rays.looking_at(mesh.bounds, args.size, args.size)
    threads = args.threads or os.cpu_count()
    scene = embree_scene(mesh)
    t_embree, out = _best_of(lambda: scene.run(rays.origins, rays.directions, output=1), 2)
    # the oracle is brute force: check agreement on a fixed sample of the rays
    sample = np.random.default_rng(0).choice(len(rays), min(len(rays), 2048), replace=False)
    _, t_ref = intersect_brute(mesh, rays[sample])
    print(f"{mesh.name}: {len(mesh)} triangles, {len(rays)} primary rays "
          f"({args.size}x{args.size}), numpy on {threads} threads; agreement on {len(sample)} rays")
    print(f"{'engine':28s} {'Mrays/s':>8s} {'x embree':>8s} {'nodes/ray':>9s} {'tris/ray':>8s} "
          f"{'agree':>7s} {'hit %':>6s}")
    embree_t = np.where(out["primID"] >= 0, out["tfar"], np.inf).astype(np.float32)
    print(f"{'embreex (1 thread)':28s} {len(rays) / t_embree / 1e6:8.3f} {1.0:8.2f} {'':>9s} {'':>8s} "
          f"{agreement(embree_t[sample], t_ref).mean():7.4f} {100 * np.isfinite(embree_t).mean():6.1f}")
    for method in ("binned", "sah", "naive"):
        bvh = build_bvh(mesh, method)
        for order in ("near", "unordered"):
            seconds, (hits, visited, tested) = _best_of(
                lambda: intersect(bvh, rays, order=order, counters=True, threads=threads), 1)
            ok = agreement(hits.t[sample], t_ref)
            print(f"{'numpy ' + method + ' ' + order:28s} {len(rays) / seconds / 1e6:8.3f} "
                  f"{t_embree / seconds:8.3f} {visited.mean():9.1f} {tested.mean():8.2f} "
                  f"{ok.mean():7.4f} {100 * hits.hit.mean():6.1f}", flush=True)
    return 0


def main(args) -> int:
    return bench_build(args) if args.what == "build" else bench_trace(args)
