"""The README's CPU table, measured in one run: bvhlab's warp-cpu kernels against tinybvh (the
series author's C++ library, compiled here) and Embree (embreex), all on one thread, on the same
triangles and the same primary and incoherent rays; then build times.

    .venv/bin/python benchmarks/cpu_table.py [MESH ...] [--size 1024] [--incoherent 1048576]
        [--repeat 3] [--build-mesh sphere:1300000] [--json out/cpu_table.json]

Prints Mrays/s (best of --repeat), each row's ratio to tinybvh's scalar BVH and to Embree,
oracle agreement on a sample of rays, and nodes visited and triangles tested per ray for
bvhlab's rows. Machines are shared and noisy: read the ratios of one run, not the times.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from bvhlab import oracle, twobox, wide
from bvhlab.backends.warp_trace import Launch
from bvhlab.backends.warp_twobox import TwoBoxLaunch
from bvhlab.backends.warp_wide import WideLaunch
from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.lab import peers
from bvhlab.lab import tinybvh as tb
from bvhlab.lab.bench import best_of, best_of_rounds
from bvhlab.lab.raysets import incoherent_rays

DEFAULT_MESHES = ("armadillo", "bigben", "unity")


def engines(mesh, tree):
    """(label, prepare) pairs; prepare(rays) -> (run, fetch)."""

    def ours(layout, intersection, counters=False, kernel=None):
        def prepare(rays):
            if layout == "bvh2":
                launch = Launch(
                    tree, rays, backend="warp-cpu", intersection=intersection, counters=counters
                )
            elif layout in ("twobox", "twobox-bounded"):  # the exact or the bounded slab test
                launch = TwoBoxLaunch(
                    twobox.from_bvh(tree),
                    rays,
                    backend="warp-cpu",
                    slab="bounded" if layout == "twobox-bounded" else "exact",
                    intersection=intersection,
                    counters=counters,
                )
            else:  # "bvh4-bounded": the vector kernel with the bounded slab test
                launch = WideLaunch(
                    wide.layout_of(tree, layout.removesuffix("-bounded")),
                    rays,
                    backend="warp-cpu",
                    intersection=intersection,
                    counters=counters,
                    kernel=kernel,
                    slab="bounded" if layout.endswith("-bounded") else "exact",
                )
            return (lambda: launch(1)), (lambda: launch.result())

        return prepare

    def peer(make):
        def prepare(rays):
            run, fetch = make(rays, False)
            return run, fetch

        return prepare

    rows = []
    for kind, label in (("binned", "tinybvh BVH (scalar)"), ("bvh8_cpu", "tinybvh BVH8_CPU")):
        try:
            rows.append((label, peer(peers.tinybvh(mesh, kind))))
        except peers.Unavailable as err:
            print(f"  (skipped {label}: {err})")
    try:
        # the same scalar traversal on bvhlab's own tree (node for node the tree bvhlab's rows
        # traverse): the ratio of a visit's cost alone, the trees' differences taken out
        same_tree = tb.TinyBVH.from_bvh(tree)

        def prepare_same_tree(rays):
            batch = same_tree.prepare(rays)
            last = {}

            def run():
                last["traced"] = same_tree.trace(batch)

            return run, lambda: last["traced"].t

        rows.append(("tinybvh BVH (scalar), bvhlab's tree", prepare_same_tree))
    except tb.Unavailable as err:
        print(f"  (skipped tinybvh on bvhlab's tree: {err})")
    try:
        rows.append(("embreex", peer(peers.embree(mesh))))
    except peers.Unavailable as err:
        print(f"  (skipped embreex: {err})")
    for layout in ("bvh2", "twobox", "twobox-bounded"):
        for intersection in ("watertight-conservative", "mt"):
            rows.append((f"bvhlab {layout} {intersection}", ours(layout, intersection)))
    # bvh4: the vector kernel (four child boxes as packed lanes; the default) and the generic one
    for layout in ("bvh4", "bvh4-bounded"):
        for intersection in ("watertight-conservative", "mt"):
            rows.append((f"bvhlab {layout} {intersection}", ours(layout, intersection)))
    rows.append(
        (
            "bvhlab bvh4 generic watertight-conservative",
            ours("bvh4", "watertight-conservative", kernel="generic"),
        )
    )
    for layout in ("bvh8", "cwbvh"):
        rows.append(
            (f"bvhlab {layout} watertight-conservative", ours(layout, "watertight-conservative"))
        )
    return rows, ours


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*", default=list(DEFAULT_MESHES))
    ap.add_argument("--size", type=int, default=1024, help="primary rays: SIZE x SIZE")
    ap.add_argument("--incoherent", type=int, default=1 << 20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sample", type=int, default=2000, help="rays checked against the oracle")
    ap.add_argument("--build-mesh", default="sphere:1300000", help="'' to skip the big build")
    ap.add_argument("--json", default=None)
    ap.add_argument(
        "--clock",
        choices=("thread", "wall"),
        default="thread",
        help="thread: the calling thread's CPU time (every engine runs on it; time spent waiting "
        "for a core on a loaded machine is left out); wall: elapsed time",
    )
    args = ap.parse_args()
    clock = time.thread_time if args.clock == "thread" else time.perf_counter
    out = {"host": platform.node(), "cpu": platform.processor(), "tinybvh": tb.VERSION, "rows": []}
    print(
        f"one thread each; best of {args.repeat} rounds over all engines ({args.clock} time); "
        f"tinybvh {tb.VERSION} ({tb.COMMIT[:7]})"
    )
    for name in args.meshes:
        mesh = load(name)
        tree = build_bvh(mesh, "binned")
        sets = {
            "primary": Rays.looking_at(mesh.bounds, args.size, args.size),
            "incoherent": incoherent_rays(mesh, args.incoherent),
        }
        rng = np.random.default_rng(1)
        rows, ours = engines(mesh, tree)
        print(f"\n{mesh.name}: {len(mesh)} triangles")
        for key, rays in sets.items():
            sample = rng.choice(len(rays), min(args.sample, len(rays)), replace=False)
            ref = oracle.intersect_brute(mesh, rays[sample])[1]
            prepared = [(label, *prepare(rays)) for label, prepare in rows]
            seconds = best_of_rounds([run for _, run, _ in prepared], args.repeat, clock)
            rates = {}
            for (label, _, fetch), best in zip(prepared, seconds):
                ok = float(oracle.agreement(_t(fetch())[sample], ref).mean())
                rates[label] = len(rays) / best / 1e6
                out["rows"].append(
                    {
                        "mesh": mesh.name,
                        "rays": key,
                        "engine": label,
                        "mrays": rates[label],
                        "agreement": ok,
                    }
                )
            del prepared
            counted = {}
            for layout in ("bvh2", "twobox", "twobox-bounded", "bvh4", "bvh4-bounded", "bvh8"):
                run, fetch = ours(layout, "watertight-conservative", counters=True)(rays)
                run()
                hits = fetch()
                counted[layout] = (hits.nodes_visited.mean(), hits.tris_tested.mean())
            base = rates.get("tinybvh BVH (scalar)")
            embree = rates.get("embreex")
            print(f"  {key} ({len(rays)} rays)")
            for row in out["rows"]:
                if row["mesh"] != mesh.name or row["rays"] != key:
                    continue
                label, r = row["engine"], row["mrays"]
                ratio = f"{r / base:5.2f}x tinybvh" if base else ""
                ratio_e = f"{r / embree:5.2f}x embree" if embree else ""
                print(
                    f"    {label:42s} {r:7.2f} Mrays/s  {ratio}  {ratio_e}  "
                    f"oracle {row['agreement']:.4f}"
                )
            for layout, (nv, nt) in counted.items():
                cost = ""
                for test in ("watertight-conservative", "mt"):
                    r = rates.get(f"bvhlab {layout} {test}")
                    if r:  # a ray's time over its visits: what one visit costs, leaves included
                        cost += f", {test} {1e3 / r / nv:.1f} ns a visit"
                print(
                    f"    bvhlab {layout}: {nv:.1f} nodes visited, {nt:.1f} triangles tested "
                    f"a ray{cost}"
                )
            if base:
                print(f"    tinybvh BVH (scalar): {1e3 / base:.0f} ns a ray")
            same = rates.get("tinybvh BVH (scalar), bvhlab's tree")
            if same:  # the same nodes as bvhlab's binary layouts visit: a visit's cost
                print(
                    f"    tinybvh BVH (scalar) on bvhlab's tree: "
                    f"{1e3 / same / counted['bvh2'][0]:.1f} ns a visit (bvhlab's bvh2 visits)"
                )
    if args.build_mesh:
        print("\nbuilds (one thread for tinybvh's Build and Embree; bvhlab numpy binned 8)")
        for name in [*args.meshes[:1], args.build_mesh]:
            mesh = load(name)
            t_ours, b8 = best_of(lambda: build_bvh(mesh, "binned", 8), 1)
            row = {
                "mesh": mesh.name,
                "triangles": len(mesh),
                "bvhlab_binned8_s": t_ours,
                "bvhlab_sah": b8.stats()["sah_cost"],
            }
            for kind in ("binned", "avx"):
                try:
                    peer, _ = tb.timed_build(mesh, kind)
                    row[f"tinybvh_{kind}_s"] = peer.build_seconds
                    row[f"tinybvh_{kind}_sah"] = peer.sah_cost
                except tb.Unavailable as err:
                    print(f"  (skipped tinybvh: {err})")
            try:
                t_e, _ = best_of(lambda: peers.embree_scene(mesh), 1)
                row["embree_s"] = t_e
            except peers.Unavailable:
                pass
            out.setdefault("builds", []).append(row)
            print(
                "  "
                + ", ".join(
                    f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()
                )
            )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(out, indent=1))


def _t(got):
    return got.t if hasattr(got, "t") else got


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
