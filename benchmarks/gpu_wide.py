"""Every layout (bvh2, bvh4, bvh8, cwbvh) against wp.Mesh's constructors (lbvh, sah, cubql) on
one device: primary, incoherent and shadow (any hit) rays, oracle agreement on sampled rays,
counters. Run by benchmarks/gpu_wide.sh; ``--device cpu`` for a dry run here.

    python benchmarks/gpu_wide.py MESH [MESH ...] [--device cuda:0] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from bvhlab import oracle, wide
from bvhlab.backends.warp_trace import Launch, _warp
from bvhlab.backends.warp_wide import WideLaunch
from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.lab import peers
from bvhlab.lab.bench import best_of
from bvhlab.lab.raysets import incoherent_rays, shadow_rays


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("meshes", nargs="+")
    ap.add_argument("--device", default="cuda:0")
    ap.add_argument("--size", type=int, nargs=2, default=(1920, 1080))
    ap.add_argument("--incoherent", type=int, default=2_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sample", type=int, default=256)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    wp = _warp()
    backend = "warp-cpu" if args.device == "cpu" else "warp-cuda"
    name = "cpu" if args.device == "cpu" else wp.get_device(args.device).name
    print(f"device: {name}, warp {wp.__version__}; best of {args.repeat}", flush=True)
    results = []
    for mesh_name in args.meshes:
        mesh = load(mesh_name)
        t0 = time.perf_counter()
        bvh = build_bvh(mesh, "binned")
        build_s = time.perf_counter() - t0
        layouts = {k: wide.layout_of(bvh, k) for k in wide.LAYOUTS}
        primary = Rays.looking_at(mesh.bounds, *args.size)
        first = Launch(bvh, primary, backend=backend)().result()
        sets = {
            "primary": primary,
            "incoherent": incoherent_rays(mesh, args.incoherent),
            "shadow": shadow_rays(mesh, primary, first),
        }
        rng = np.random.default_rng(1)
        n_check = int(min(args.sample, max(64, 2e8 // len(mesh))))
        samples = {
            k: rng.choice(len(r), min(n_check, len(r)), replace=False) for k, r in sets.items()
        }
        refs = {k: oracle.intersect_brute(mesh, r[samples[k]])[1] for k, r in sets.items()}
        print(
            f"\n{mesh.name}: {len(mesh)} triangles, binned build {build_s:.1f} s; "
            f"agreement on {n_check} rays a set",
            flush=True,
        )
        for k, w in layouts.items():
            if k != "bvh2":
                s = w.stats()
                print(
                    f"  {k}: {s['nodes']} nodes x {s['node_bytes']} B, SAH {s['sah_cost']:.2f} "
                    f"(binary {s['binary_sah_cost']:.2f}), {s['bytes_per_triangle']:.1f} B/tri, "
                    f"collapse {s['collapse_ms']:.0f} ms",
                    flush=True,
                )
        engines = [(f"wp.Mesh {c}", c) for c in ("lbvh", "sah", "cubql")]
        engines += [(f"bvhlab {k}", (k, None)) for k in wide.LAYOUTS]
        engines += [(f"bvhlab {k} octant", (k, "octant")) for k in ("bvh8", "cwbvh")]
        rates = {}
        lines = []
        for label, what in engines:
            row = {"mesh": mesh.name, "engine": label, "device": name}
            for key, rays in sets.items():
                any_hit = key == "shadow"
                counts = None
                try:
                    if label.startswith("wp.Mesh"):
                        run, fetch = peers.warp_mesh(mesh, args.device, what)(rays, any_hit)
                    else:
                        lay, order = what
                        if lay == "bvh2":
                            launch = Launch(bvh, rays, backend=backend, any_hit=any_hit)
                            counted = Launch(
                                bvh, rays, backend=backend, any_hit=any_hit, counters=True
                            )
                            node_bytes = 64
                        else:
                            w = layouts[lay]
                            launch = WideLaunch(
                                w, rays, backend=backend, any_hit=any_hit, child_order=order
                            )
                            counted = WideLaunch(
                                w,
                                rays,
                                backend=backend,
                                any_hit=any_hit,
                                counters=True,
                                child_order=order,
                            )
                            node_bytes = w.nodes.dtype.itemsize
                        run = launch
                        fetch = lambda launch=launch: launch.result().t  # noqa: E731
                        counted_hits = counted().result()
                        nv, nt = counted_hits.nodes_visited, counted_hits.tris_tested
                        counts = (
                            float(nv.mean()),
                            float(nt.mean()),
                            float(nv.mean() * node_bytes + nt.mean() * 48),
                        )
                    sec = best_of(run, args.repeat, warm_up=True)[0]
                    t = fetch()
                except Exception as err:
                    print(f"  ({label} {key}: {type(err).__name__}: {err})", flush=True)
                    continue
                if any_hit:
                    ok = np.isfinite(t[samples[key]]) == np.isfinite(refs[key])
                else:
                    ok = oracle.agreement(t[samples[key]], refs[key])
                mrays = len(rays) / sec / 1e6
                rates.setdefault(key, {})[label] = mrays
                row[key] = {"mrays_per_s": mrays, "agreement": float(ok.mean()), "counters": counts}
            results.append(row)
            lines.append(row)
        print(
            f"{'engine':16s}"
            + "".join(f" {k[:10] + ' Mr/s':>15s} {'/best':>5s} {'agree':>6s}" for k in sets)
            + "   nodes/tris/bytes per ray (inc.)"
        )
        for row in lines:
            out = f"{row['engine']:16s}"
            for key in sets:
                if key not in row:
                    out += f" {'-':>15s} {'':>5s} {'':>6s}"
                    continue
                best_mesh = max(v for k, v in rates[key].items() if k.startswith("wp.Mesh"))
                r = row[key]
                out += f" {r['mrays_per_s']:15.1f} {r['mrays_per_s'] / best_mesh:5.2f} {r['agreement']:6.4f}"
            c = row.get("incoherent", {}).get("counters")
            if c:
                out += f"   {c[0]:.1f} / {c[1]:.1f} / {c[2]:.0f}"
            print(out, flush=True)
        print("/best: over the fastest wp.Mesh constructor on that ray set, this run", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
