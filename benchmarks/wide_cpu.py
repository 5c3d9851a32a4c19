"""warp-cpu: each layout (bvh2 binary kernel, bvh4, bvh8, cwbvh) against wp.Mesh (sah) per
thread and embreex (one thread), on armadillo primary and incoherent rays, with counters.

    .venv/bin/python benchmarks/wide_cpu.py [MESH] [--size 512] [--incoherent 262144]
        [--kernel vector|generic]

Prints Mrays/s (best of --repeat rounds, each round running every engine once), ratios to wp.Mesh (1 thread) and Embree (1 thread), oracle
agreement on a sample, and per ray: wide nodes visited, triangles tested, node bytes fetched.
"""

from __future__ import annotations

import argparse

import numpy as np

from bvhlab import oracle, wide
from bvhlab.backends.warp_trace import Launch
from bvhlab.backends.warp_wide import WideLaunch
from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.lab import peers
from bvhlab.lab.bench import best_of_rounds, incoherent_rays


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("mesh", nargs="?", default="../shared/data/armadillo.tri")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--incoherent", type=int, default=1 << 18)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--sample", type=int, default=2000)
    ap.add_argument(
        "--kernel",
        choices=("vector", "generic"),
        default=None,
        help="bvh4's kernel (default: vector, the four child boxes as packed lanes)",
    )
    args = ap.parse_args()
    mesh = load(args.mesh)
    bvh = build_bvh(mesh, "binned")
    sets = {
        "primary": Rays.looking_at(mesh.bounds, args.size, args.size),
        "incoherent": incoherent_rays(mesh, args.incoherent),
    }
    rng = np.random.default_rng(1)
    samples = {k: rng.choice(len(r), args.sample, replace=False) for k, r in sets.items()}
    refs = {k: oracle.intersect_brute(mesh, r[samples[k]])[1] for k, r in sets.items()}
    layouts = {name: wide.layout_of(bvh, name) for name in wide.LAYOUTS}
    print(f"{mesh.name}: {len(mesh)} triangles, warp-cpu, best of {args.repeat} rounds")
    for name, w in layouts.items():
        if name != "bvh2":
            s = w.stats()
            print(
                f"  {name}: {s['nodes']} nodes of {s['node_bytes']} B, depth {s['depth']}, "
                f"SAH {s['sah_cost']:.2f} (binary {s['binary_sah_cost']:.2f}), "
                f"{s['bytes_per_triangle']:.1f} B/tri, collapse {s['collapse_ms']:.0f} ms"
            )
    for key, rays in sets.items():
        # every engine is prepared first, then timed in interleaved rounds (wall time: the
        # two-thread rows run on more than the calling thread), so a change of load hits all
        entries = []  # (label, threads, run, hits, counters)
        for label, make in (
            ("wp.Mesh sah", lambda: peers.warp_mesh(mesh, "cpu", "sah")),
            ("embreex", lambda: peers.embree(mesh)),
        ):
            try:
                run, fetch = make()(rays, False)
            except peers.Unavailable as err:
                print(f"  (skipped {label}: {err})")
                continue
            entries.append((label, 1, run, fetch, None))
        for name, w in layouts.items():
            if name == "bvh2":
                launch = Launch(bvh, rays, backend="warp-cpu")
                counted = Launch(bvh, rays, backend="warp-cpu", counters=True)
                node_bytes = 64  # a sibling pair
            else:
                kernel = args.kernel if w.width == 4 else None
                launch = WideLaunch(w, rays, backend="warp-cpu", kernel=kernel)
                counted = WideLaunch(w, rays, backend="warp-cpu", counters=True, kernel=kernel)
                node_bytes = w.nodes.dtype.itemsize
            counts = counted(1).result()
            nv, nt = counts.nodes_visited, counts.tris_tested
            c = (nv.mean(), nt.mean(), nv.mean() * node_bytes + nt.mean() * 48)
            for threads in (1, args.threads):
                entries.append(
                    (
                        f"bvhlab {name}",
                        threads,
                        lambda launch=launch, threads=threads: launch(threads),
                        lambda launch=launch: launch.result().t,
                        c,
                    )
                )
        seconds = best_of_rounds([e[2] for e in entries], args.repeat)
        ref_rate = {}
        rows = []
        for (label, threads, _, fetch, c), sec in zip(entries, seconds):
            rate = len(rays) / sec / 1e6
            if c is None:
                ref_rate[label] = rate
            ok = oracle.agreement(fetch()[samples[key]], refs[key]).mean()
            rows.append((label, threads, rate, ok, c))
        print(f"\n{key}: {len(rays)} rays")
        print(
            f"{'engine':16s} {'thr':>3s} {'Mr/s':>7s} {'/wp.Mesh1':>9s} {'/embree1':>8s} "
            f"{'agree':>6s} {'nodes/ray':>9s} {'tris/ray':>8s} {'bytes/ray':>9s}"
        )
        for label, thr, rate, ok, c in rows:
            r1 = rate / thr / ref_rate["wp.Mesh sah"] if "wp.Mesh sah" in ref_rate else np.nan
            r2 = rate / ref_rate["embreex"] if "embreex" in ref_rate else np.nan
            cs = "" if c is None else f" {c[0]:9.1f} {c[1]:8.1f} {c[2]:9.0f}"
            print(f"{label:16s} {thr:3d} {rate:7.3f} {r1:9.2f} {r2:8.2f} {ok:6.4f}{cs}")
    print(
        "\n/wp.Mesh1: Mrays/s per thread over wp.Mesh (sah, 1 thread); /embree1: Mrays/s over "
        "embreex (1 thread); bytes/ray: nodes visited x node bytes + triangles x 48 B"
    )


if __name__ == "__main__":
    main()
