"""The bvh4 vector kernel with its leaf children's triangles tested four at a time in packed
lanes (the default) against the same kernel testing them one by one, per slab test and
triangle test, on one thread, in interleaved rounds (thread CPU time; each round starts one
run later, so no run always follows the same one), on the same rays.

    .venv/bin/python benchmarks/packed_leaves.py [MESH ...] [--size 512] [--incoherent 262144]
        [--repeat 10]

Prints Mrays/s (best of --repeat rounds), the median over rounds of the one-by-one kernel's
time over the packed one's, and whether the two give the same records (they must).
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
from bvhlab.kernels import wide4
from bvhlab.lab.bench import timed_rounds
from bvhlab.lab.raysets import incoherent_rays

TESTS = (("watertight-conservative", True), ("mt", False))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*", default=["armadillo", "bigben", "unity"])
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--incoherent", type=int, default=1 << 18)
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args()
    print(f"one thread; {args.repeat} interleaved rounds (thread time)")
    for name in args.meshes:
        mesh = load(name)
        tree = wide.layout_of(build_bvh(mesh, "binned"), "bvh4")
        sets = {
            "primary": Rays.looking_at(mesh.bounds, args.size, args.size),
            "incoherent": incoherent_rays(mesh, args.incoherent),
        }
        print(f"\n{mesh.name}: {len(mesh)} triangles")
        for key, rays in sets.items():
            rows = []  # (label, packed launch, one-by-one launch)
            for slab in wide4.SLAB_TESTS:
                for intersection, watertight in TESTS:
                    opts = dict(intersection=intersection, slab=slab, kernel="vector")
                    packed = WideLaunch(tree, rays, **opts)
                    single = WideLaunch(tree, rays, **opts)
                    single.kernel = wide4.closest_hit_kernel(watertight, slab, packed=False)
                    rows.append((f"{slab} {intersection}", packed, single))
            runs = [launch for _, p, s in rows for launch in (p, s)]
            seconds = timed_rounds(
                [lambda run=run: run(1) for run in runs], args.repeat, time.thread_time
            )
            print(f"  {key} ({len(rays)} rays)")
            for i, (label, packed, single) in enumerate(rows):
                tp, ts = seconds[:, 2 * i], seconds[:, 2 * i + 1]
                same = np.array_equal(packed.result().record, single.result().record)
                print(
                    f"    {label:32s} packed {len(rays) / tp.min() / 1e6:6.2f} Mrays/s, "
                    f"one by one {len(rays) / ts.min() / 1e6:6.2f}, packed x one by one "
                    f"{np.median(ts / tp):.3f} (median), same records: {same}"
                )


if __name__ == "__main__":
    main()
