"""What the two-box kernel's exact slab test costs: the kernel as bvhlab runs it (Möller–Trumbore,
``mt``) against the same kernel with tinybvh's slab test, and tinybvh's scalar BVH, on one
thread, on the same primary and incoherent rays.

    .venv/bin/python benchmarks/twobox_fused.py [MESH ...] [--size 512] [--incoherent 262144]
        [--repeat 5] [--sample 2000]

tinybvh's test computes a plane's distance as ``plane * inv - origin * inv`` in one fused
multiply-add, with ``origin * inv`` rounded once a ray, and folds the ray's interval into its
min and max trees (``bvhlab.kernels.twobox.make_fused_enter_box``); bvhlab's computes ``(plane -
origin) * inv``, the numpy reference's arithmetic. Prints Mrays/s (best of --repeat rounds, the
calling thread's CPU time), the fused kernel's speed-up, the rays whose closest hit (distance or
triangle) differs between the two, and oracle agreement on a sample of rays and on every ray
that differs (up to --sample of them). The fused kernel is compiled only here: no backend uses
it. Machines are shared and noisy: read the ratios of one run.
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

    fused_kernel = kernels.make_closest_hit(False, FUSED=True)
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
            exact = TwoBoxLaunch(layout, rays, backend="warp-cpu", intersection="mt")
            fused = TwoBoxLaunch(layout, rays, backend="warp-cpu", intersection="mt")
            fused.kernel = fused_kernel
            runs = [lambda: exact(1), lambda: fused(1)]
            try:
                tiny_run, _ = peers.tinybvh(mesh, "binned")(rays, False)
                runs.append(tiny_run)
            except peers.Unavailable as err:
                print(f"  (skipped tinybvh: {err})")
            seconds = best_of_rounds(runs, args.repeat, time.thread_time)
            rates = [len(rays) / s / 1e6 for s in seconds]
            a, b = exact.result(), fused.result()
            differs = np.flatnonzero(
                (a.t != b.t) & ~(np.isinf(a.t) & np.isinf(b.t)) | (a.prim != b.prim)
            )
            rng = np.random.default_rng(1)
            sample = rng.choice(len(rays), min(args.sample, len(rays)), replace=False)
            checked = differs[: args.sample]
            picked = np.concatenate([sample, checked])
            ref = oracle.intersect_brute(mesh, rays[picked])[1]
            agree_a = oracle.agreement(a.t[picked], ref)
            agree_b = oracle.agreement(b.t[picked], ref)
            n = len(sample)
            tiny = f", tinybvh BVH (scalar) {rates[2]:.2f}" if len(rates) > 2 else ""
            print(
                f"  {key} ({len(rays):,} rays): exact {rates[0]:.2f} Mrays/s, fused {rates[1]:.2f} "
                f"({rates[1] / rates[0]:.2f}x){tiny}"
            )
            print(
                f"    closest hit differs on {len(differs):,} rays; oracle agreement on "
                f"{n:,} sampled rays: exact {agree_a[:n].mean():.4f}, fused {agree_b[:n].mean():.4f}"
                + (
                    f"; on {len(checked):,} of the differing rays: exact "
                    f"{agree_a[n:].mean():.4f}, fused {agree_b[n:].mean():.4f}"
                    if len(checked)
                    else ""
                )
            )


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
