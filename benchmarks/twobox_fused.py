"""What the two-box kernel's slab tests cost: the kernel with the exact test (Möller–Trumbore,
``mt``), with tinybvh's fused test and with the bounded one (``slab="bounded"``), and tinybvh's
scalar BVH, on one thread, on the same primary and incoherent rays.

    .venv/bin/python benchmarks/twobox_fused.py [MESH ...] [--size 512] [--incoherent 262144]
        [--repeat 5] [--sample 2000]

tinybvh's test computes a plane's distance as ``plane * inv - origin * inv`` in one fused
multiply-add, with ``origin * inv`` rounded once a ray, and folds the ray's interval into its
min and max trees (``bvhlab.kernels.twobox.make_fma_enter_box``); the exact test computes
``(plane - origin) * inv``, the numpy reference's arithmetic; the bounded test is the fused one
with the ray's offsets moved by a bound of its rounding (``bounded_offsets``). Prints Mrays/s
(best of --repeat rounds, the calling thread's CPU time), each kernel's speed-up over the exact
one, the rays whose closest hit (distance or triangle) differs from the exact kernel's, and
oracle agreement on a sample of rays and on every ray that differs (up to --sample of them).
The fused kernel is compiled only here: no backend offers it. Machines are shared and noisy:
read the ratios of one run.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from bvhlab import oracle, twobox
from bvhlab.backends.warp_twobox import TwoBoxLaunch
from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.lab import peers
from bvhlab.lab.bench import best_of_rounds
from bvhlab.lab.raysets import incoherent_rays

DEFAULT_MESHES = ("armadillo", "bigben", "unity")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("meshes", nargs="*", default=list(DEFAULT_MESHES))
    ap.add_argument("--size", type=int, default=512, help="primary rays: SIZE x SIZE")
    ap.add_argument("--incoherent", type=int, default=1 << 18)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sample", type=int, default=2000, help="rays checked against the oracle")
    args = ap.parse_args(argv)
    from bvhlab.kernels import twobox as kernels

    fused_kernel = kernels.closest_hit_kernel(False, "fused")
    print(f"one thread each; best of {args.repeat} rounds (thread CPU time)")
    for name in args.meshes:  # a loop over meshes
        mesh = load(name)
        layout = twobox.from_bvh(build_bvh(mesh, "binned"))
        print(f"\n{mesh.name}: {len(mesh):,} triangles")
        sets = {
            "primary": Rays.looking_at(mesh.bounds, args.size, args.size),
            "incoherent": incoherent_rays(mesh, args.incoherent),
        }
        for key, rays in sets.items():  # a loop over ray sets

            def launch(slab, counters=False):
                made = TwoBoxLaunch(
                    layout,
                    rays,
                    intersection="mt",
                    slab="exact" if slab == "fused" else slab,
                    counters=counters,
                )
                if slab == "fused":
                    made.kernel = fused_kernel
                return made

            launches = {slab: launch(slab) for slab in ("exact", "fused", "bounded")}
            runs = [lambda made=made: made(1) for made in launches.values()]
            try:
                tiny_run, _ = peers.tinybvh(mesh, "binned")(rays, False)
                runs.append(tiny_run)
            except peers.Unavailable as err:
                print(f"  (skipped tinybvh: {err})")
            seconds = best_of_rounds(runs, args.repeat, time.thread_time)
            rates = [len(rays) / s / 1e6 for s in seconds]
            # the counters from a second launch of each (the timed ones write none)
            hits = {slab: launch(slab, counters=True)(1).result() for slab in launches}
            a = hits["exact"]
            tiny = f", tinybvh BVH (scalar) {rates[3]:.2f}" if len(rates) > 3 else ""
            print(
                f"  {key} ({len(rays):,} rays): exact {rates[0]:.2f} Mrays/s"
                + "".join(
                    f", {slab} {rate:.2f} ({rate / rates[0]:.2f}x)"
                    for slab, rate in zip(("fused", "bounded"), rates[1:3], strict=True)
                )
                + tiny
                + (f"; exact x tinybvh {rates[0] / rates[3]:.2f}" if tiny else "")
                + (f", bounded x tinybvh {rates[2] / rates[3]:.2f}" if tiny else "")
            )
            rng = np.random.default_rng(1)
            sample = rng.choice(len(rays), min(args.sample, len(rays)), replace=False)
            n = len(sample)
            for slab in ("fused", "bounded"):  # the two fused tests against the exact one
                b = hits[slab]
                differs = np.flatnonzero(
                    (a.t != b.t) & ~(np.isinf(a.t) & np.isinf(b.t)) | (a.prim != b.prim)
                )
                checked = differs[: args.sample]
                picked = np.concatenate([sample, checked])
                ref = oracle.intersect_brute(mesh, rays[picked])[1]
                agree_a = oracle.agreement(a.t[picked], ref)
                agree_b = oracle.agreement(b.t[picked], ref)
                print(
                    f"    {slab}: closest hit differs on {len(differs):,} rays; nodes visited "
                    f"{b.nodes_visited.mean():.2f} a ray (exact {a.nodes_visited.mean():.2f}); "
                    f"oracle agreement on {n:,} sampled rays: exact {agree_a[:n].mean():.4f}, "
                    f"{slab} {agree_b[:n].mean():.4f}"
                    + (
                        f"; on {len(checked):,} of the differing rays: exact "
                        f"{agree_a[n:].mean():.4f}, {slab} {agree_b[n:].mean():.4f}"
                        if len(checked)
                        else ""
                    )
                )


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
