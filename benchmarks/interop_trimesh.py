"""bvhlab.interop.RayMeshIntersector against trimesh's two intersectors, in one run.

For one small mesh (an icosphere, 5,120 triangles by default) it times, for each intersector:

* **build**: what the first query pays for the acceleration structure (bvhlab's tree, trimesh's
  r-tree of triangle boxes, Embree's scene), best of ``4 * --repeat`` on fresh meshes, wall
  clock and (in brackets) the process's CPU time, which a loaded machine inflates less;
* **1 ray**: one ``intersects_first`` call with one ray, and one ``intersects_location`` call
  (all hits) with one ray, on a built structure (best of ``200 * --repeat`` calls);
* **many rays**: the same two calls with ``--rays`` random rays through the mesh, reported per
  million rays. Where that would take minutes, a call takes fewer rays and is scaled to a
  million (each cell says how many it took): ``--rays-slow`` for bvhlab's float64 all-hits
  engine (every numpy query, and every all-hits query) and ``--rays-python`` for trimesh's
  pure-Python intersector.

    PYTHONPATH=. python benchmarks/interop_trimesh.py               # the README's table
    PYTHONPATH=. python benchmarks/interop_trimesh.py --rays 100000 --rays-slow 5000 --repeat 3

Times are wall-clock seconds, best of the repeats, on whatever else the machine is running.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import time

import numpy as np
import trimesh

from bvhlab.interop import RayMeshIntersector


def best_of(call, repeat: int) -> float:
    call()  # warm up: compiles, caches
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return min(times)


def rays_through(mesh, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    centre, radius = mesh.bounding_sphere.primitive.center, mesh.scale
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    origins = centre - 2 * radius * direction
    targets = centre + 0.5 * radius * (rng.random((n, 3)) - 0.5)
    return origins, targets - origins


def engines(mesh_factory):
    """name -> (make an intersector for a fresh mesh, build its structure, kind of speed: the
    first-hit query's and the all-hits query's)."""
    out = {}
    for backend in ("numpy", "warp-cpu"):
        if backend == "warp-cpu" and importlib.util.find_spec("warp") is None:
            continue
        out[f"bvhlab {backend}"] = (
            lambda m, b=backend: RayMeshIntersector(m, backend=b),
            lambda r: r.bvh,
            ("slow" if backend == "numpy" else "fast", "slow"),
        )
    out["trimesh ray_triangle"] = (
        trimesh.ray.ray_triangle.RayMeshIntersector,
        lambda r: r.mesh.triangles_tree,
        ("python", "python"),
    )
    if trimesh.ray.has_embree:
        out["trimesh Embree"] = (
            trimesh.ray.ray_pyembree.RayMeshIntersector,
            lambda r: r._scene,
            ("fast", "fast"),
        )
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--subdivisions", type=int, default=4, help="icosphere subdivisions")
    parser.add_argument("--rays", type=int, default=1_000_000)
    parser.add_argument("--rays-slow", type=int, default=20_000)
    parser.add_argument("--rays-python", type=int, default=1_000)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    def mesh_factory():
        return trimesh.creation.icosphere(subdivisions=args.subdivisions)

    faces = len(mesh_factory().faces)
    one_o, one_d = rays_through(mesh_factory(), 1, seed=1)
    print(
        f"icosphere, {faces} triangles; {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}"
    )
    header = (
        "| intersector | build (ms; CPU ms) | 1-ray first (ms) | 1-ray all hits (ms) | "
        "first, per 1M rays (s) | all hits, per 1M rays (s) |"
    )
    print(header)
    print("|" + " --- |" * 6)
    sizes = {"fast": args.rays, "slow": args.rays_slow, "python": args.rays_python}
    for name, (make, build, speeds) in engines(mesh_factory).items():
        builds, build_cpu = [], []
        for _ in range(4 * args.repeat + 1):  # the first one warms up (warp compiles, caches)
            mesh = mesh_factory()
            start, start_cpu = time.perf_counter(), time.process_time()
            build(make(mesh))
            builds.append(time.perf_counter() - start)
            build_cpu.append(time.process_time() - start_cpu)
        build_s, build_cpu_s = min(builds[1:]), min(build_cpu[1:])
        intersector = make(mesh_factory())
        build(intersector)
        calls = 200 * args.repeat  # a one-ray call is short: many, so one runs undisturbed
        first_1 = best_of(lambda: intersector.intersects_first(one_o, one_d), calls)
        all_1 = best_of(lambda: intersector.intersects_location(one_o, one_d), calls)
        per_million = []
        for query, speed in zip(("intersects_first", "intersects_location"), speeds):
            n = sizes[speed]
            origins, directions = rays_through(mesh_factory(), n)
            call = getattr(intersector, query)
            start = time.perf_counter()  # one call: the kernels are warm from the 1-ray calls
            call(origins, directions)
            seconds = (time.perf_counter() - start) * 1e6 / n
            per_million.append(f"{seconds:.2f}" + ("" if n == 1_000_000 else f" ({n:,} rays)"))
        print(
            f"| {name} | {build_s * 1e3:.2f} ({build_cpu_s * 1e3:.2f}) | {first_1 * 1e3:.3f} | "
            f"{all_1 * 1e3:.3f} | "
            f"{per_million[0]} | {per_million[1]} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
