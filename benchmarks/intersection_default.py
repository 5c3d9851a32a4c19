"""The default intersection (watertight + conservative slab) against the series' Möller–Trumbore
and plain Möller–Trumbore, on one backend: Mrays/s on primary and incoherent rays, with ratios.

    python benchmarks/intersection_default.py [MESH] [--backend warp-cpu] [--size 1024]
        [--incoherent 1000000] [--repeat 5] [--threads N]

Runs alternate between the variants (best of ``--repeat`` each), so drift hits all alike.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from bvhlab.backends.warp_trace import Launch
from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.lab.raysets import incoherent_rays

VARIANTS = ("watertight-conservative", "mt-series", "mt")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("mesh", nargs="?", default="../shared/data/armadillo.tri")
    p.add_argument("--backend", default="warp-cpu")
    p.add_argument("--size", type=int, default=1024)
    p.add_argument("--incoherent", type=int, default=1_000_000)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--threads", type=int, default=None)
    args = p.parse_args()
    mesh = load(args.mesh)
    tree = build_bvh(mesh, "binned")
    sets = {
        "primary": Rays.looking_at(mesh.bounds, args.size, args.size),
        "incoherent": incoherent_rays(mesh, args.incoherent),
    }
    threads = args.threads or os.cpu_count()
    print(
        f"{mesh.name}: {len(mesh)} triangles, binned BVH, {args.backend}, {threads} threads, "
        f"best of {args.repeat} alternating runs"
    )
    for set_name, rays in sets.items():
        launches = {v: Launch(tree, rays, backend=args.backend, intersection=v) for v in VARIANTS}
        best = dict.fromkeys(VARIANTS, np.inf)
        for launch in launches.values():
            launch(threads)  # warm-up (and compile)
        for _ in range(args.repeat):
            for v, launch in launches.items():
                start = time.perf_counter()
                launch(threads)
                best[v] = min(best[v], time.perf_counter() - start)
        hits = {v: launches[v].result().hit.mean() for v in VARIANTS}
        for v in VARIANTS:
            print(
                f"  {set_name:10s} {v:24s} {len(rays) / best[v] / 1e6:7.3f} Mrays/s  "
                f"hit {100 * hits[v]:5.1f}%  time / default {best[v] / best[VARIANTS[0]]:.3f}"
            )


if __name__ == "__main__":
    main()
