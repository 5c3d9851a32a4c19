"""SAH cost of the GPU builders' trees with and without the leaf collapse, against binned-8.

Usage: ``python benchmarks/collapse_leaves.py MESH [MESH ...] [--backend warp-cpu]``
(a mesh is a path or a procedural name such as ``icosphere:200000``). Prints one row per mesh and
builder: the SAH cost raw and collapsed, each as a ratio to binned-8's in the same run, the node
counts, the device build time and the collapse's (numpy, host) time, each the best of
``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time

from bvhlab import binned, gpu_build
from bvhlab.core.bvh import sah_cost
from bvhlab.core.loaders import load


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("meshes", nargs="+")
    parser.add_argument("--backend", default="warp-cpu", choices=gpu_build.BACKENDS)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    print(
        f"{'mesh':>20} {'tris':>8} {'method':>6} {'binned8':>8} {'raw':>8} {'collapsed':>9} "
        f"{'raw/b8':>7} {'coll/b8':>7} {'nodes raw':>9} {'nodes col':>9} "
        f"{'device ms':>9} {'collapse ms':>11}"
    )
    for name in args.meshes:
        mesh = load(name)
        reference = sah_cost(binned.build(mesh, bins=8))
        for method in gpu_build.METHODS:
            build = getattr(gpu_build, method)
            raw = build(mesh, backend=args.backend, collapse=False)
            device_s = min(
                sum(build(mesh, backend=args.backend, collapse=False).device_phases.values())
                for _ in range(args.repeat)
            )
            collapse_s = []
            for _ in range(args.repeat):
                start = time.perf_counter()
                tree = gpu_build.collapse_leaves(raw)
                collapse_s.append(time.perf_counter() - start)
            raw_cost, cost = sah_cost(raw), sah_cost(tree)
            label = name.rsplit("/", 1)[-1]
            print(
                f"{label:>20} {len(mesh):>8} {method:>6} {reference:>8.3f} {raw_cost:>8.3f} "
                f"{cost:>9.3f} {raw_cost / reference:>7.3f} {cost / reference:>7.3f} "
                f"{len(raw.nodes):>9} {len(tree.nodes):>9} {1e3 * device_s:>9.1f} "
                f"{1e3 * min(collapse_s):>11.1f}"
            )


if __name__ == "__main__":
    main()
