"""How long the end-point overlap takes: the numpy reference against the warp kernel.

    python benchmarks/epo_speed.py [MESH ...] [--layouts bvh2 bvh8] [--numpy-max 40000]

For each mesh, a binned-8 tree (and its wide collapses): the EPO areas from
:func:`bvhlab.metrics.epo_areas` (numpy, on meshes of at most ``--numpy-max`` triangles) and
from :func:`bvhlab.backends.warp_metrics.epo_areas` (warp-cpu: one thread; its kernel compiled
before the clock starts), their largest relative difference, and per run the wall and the CPU
seconds of this process (``time.process_time``: on a machine shared with other jobs the CPU
seconds are the steadier measure).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bvhlab import metrics, wide
from bvhlab.backends import warp_metrics
from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.core.shapes import make


def timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*", default=["bunny", "dragon", "sphere:1300000"])
    ap.add_argument("--layouts", nargs="+", default=["bvh2"], choices=["bvh2", *wide.LAYOUTS])
    ap.add_argument("--numpy-max", type=int, default=40_000)
    args = ap.parse_args()
    warp_metrics.epo_areas(build_bvh(make("spiky:50"), "binned"))  # compile the kernel
    for name in args.meshes:
        mesh = load(name)
        tree = build_bvh(mesh, "binned", bins=8)
        for layout in args.layouts:
            t = tree if layout == "bvh2" else wide.collapse(tree, layout)
            table = metrics.node_table(t)
            fast, w_wall, w_cpu = timed(lambda: warp_metrics.epo_areas(table))
            line = (
                f"{name} ({len(mesh):,} triangles, {layout}): EPO {metrics.epo(t, areas=fast):.4f}; "
                f"warp-cpu {w_wall:.2f} s wall, {w_cpu:.2f} s CPU "
                f"({1e6 * w_cpu / len(mesh):.1f} us CPU a triangle)"
            )
            if len(mesh) <= args.numpy_max:
                ref, n_wall, n_cpu = timed(lambda: metrics.epo_areas(table))
                diff = np.max(np.abs(fast - ref) / np.maximum(np.abs(ref), 1e-300))
                line += (
                    f"; numpy {n_wall:.2f} s wall, {n_cpu:.2f} s CPU "
                    f"({1e6 * n_cpu / len(mesh):.1f} us CPU a triangle, {n_cpu / w_cpu:.0f}x); "
                    f"largest relative difference {diff:.1e}"
                )
            print(line, flush=True)


if __name__ == "__main__":
    main()
