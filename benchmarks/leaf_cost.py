"""The bvh4 collapse's leaf cost: leaves counted in blocks of four triangles (the default for
``bvh4``: its vector kernel tests a leaf four triangles at a time) against the per-triangle
count of the 8-wide layouts (``leaf_block=1, max_leaf=3``), through the vector kernel, per slab
test and triangle test, on one thread, in interleaved rounds (thread CPU time; each round
starts one run later), on the same rays.

    .venv/bin/python benchmarks/leaf_cost.py [MESH ...] [--size 512] [--incoherent 262144]
        [--repeat 12]

Prints each tree's nodes, mean leaf size and SAH costs (per triangle, in blocks), the nodes
visited and triangles tested per ray, Mrays/s (best of --repeat rounds), the median over rounds
of the per-triangle tree's time over the block tree's, and whether both find the same hits.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bvhlab import wide
from bvhlab.backends.warp_wide import WideLaunch
from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.lab.bench import timed_rounds
from bvhlab.lab.raysets import incoherent_rays

TESTS = ("watertight-conservative", "mt")


def describe(label: str, tree: wide.WideBVH) -> None:
    s = tree.stats()
    sizes = tree.child_count[tree.child_kind == 2]
    print(
        f"  {label:13s} {s['nodes']:6d} nodes, mean leaf {sizes.mean():.2f} triangles, SAH per "
        f"triangle {s['sah_cost']:.2f}, in blocks of 4 {wide.wide_sah_cost(tree, leaf_block=4):.2f}"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*", default=["armadillo", "bigben", "unity"])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--incoherent", type=int, default=1 << 18)
    ap.add_argument("--repeat", type=int, default=12)
    args = ap.parse_args()
    print(f"one thread; {args.repeat} interleaved rounds (thread time)")
    for name in args.meshes:
        mesh = load(name)
        bvh = build_bvh(mesh, "binned")
        trees = {
            "blocks of 4": wide.collapse(bvh, "bvh4"),
            "per triangle": wide.collapse(bvh, "bvh4", leaf_block=1, max_leaf=3),
        }
        print(f"\n{mesh.name}: {len(mesh)} triangles")
        for label, tree in trees.items():
            describe(label, tree)
        sets = {
            "primary": Rays.looking_at(mesh.bounds, args.size, args.size),
            "incoherent": incoherent_rays(mesh, args.incoherent),
        }
        for key, rays in sets.items():
            print(f"  {key} ({len(rays)} rays)")
            for slab in ("exact", "bounded"):
                for intersection in TESTS:
                    opts = dict(intersection=intersection, slab=slab, kernel="vector")
                    runs = [WideLaunch(tree, rays, **opts) for tree in trees.values()]
                    counted = [
                        WideLaunch(tree, rays, counters=True, **opts)().result()
                        for tree in trees.values()
                    ]
                    seconds = timed_rounds(
                        [lambda run=run: run(1) for run in runs], args.repeat, time.thread_time
                    )
                    same = np.array_equal(counted[0].t, counted[1].t)
                    visits = " / ".join(
                        f"{h.nodes_visited.mean():.2f} visits {h.tris_tested.mean():.2f} tests"
                        for h in counted
                    )
                    rates = " / ".join(f"{len(rays) / s / 1e6:.2f}" for s in seconds.min(axis=0))
                    print(
                        f"    {slab:7s} {intersection:24s} {visits} a ray; {rates} Mrays/s; "
                        f"per triangle x blocks {np.median(seconds[:, 1] / seconds[:, 0]):.3f} "
                        f"(median); same distances: {same}"
                    )


if __name__ == "__main__":
    main()
