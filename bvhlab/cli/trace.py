"""``bvhlab trace``."""

from __future__ import annotations

import time

import numpy as np

from bvhlab.builders import build_bvh
from bvhlab.cli.common import add_build_args
from bvhlab.trace import BACKENDS
from bvhlab.wide import LAYOUTS


def register(sub) -> None:
    p = sub.add_parser("trace", help="closest hits for rays from an .npz file")
    add_build_args(p)
    p.add_argument("--rays", required=True, help=".npz with origins, directions (N, 3), tmax (N,)")
    p.add_argument("--out", required=True, help=".npz to write t, prim, u, v")
    p.add_argument("--backend", choices=BACKENDS, default="numpy")
    p.add_argument("--layout", choices=LAYOUTS, default="bvh2", help="node layout (bvhlab.wide)")
    p.set_defaults(func=run)


def run(args) -> int:
    from bvhlab.core.loaders import load
    from bvhlab.core.rays import Rays
    from bvhlab.wide import layout_of, trace

    try:
        with np.load(args.rays) as data:
            if "origins" not in data or "directions" not in data:
                raise ValueError(f"{args.rays}: needs arrays 'origins' and 'directions'")
            rays = Rays(
                data["origins"], data["directions"], data["tmax"] if "tmax" in data else None
            )
    except (OSError, EOFError) as err:
        raise ValueError(f"{args.rays}: cannot read rays: {err}") from None
    bvh = layout_of(build_bvh(load(args.mesh), args.method, args.bins), args.layout)
    start = time.perf_counter()
    hits = trace(bvh, rays, backend=args.backend)
    seconds = time.perf_counter() - start
    np.savez(args.out, t=hits.t, prim=hits.prim, u=hits.u, v=hits.v)
    print(
        f"{len(rays)} rays, {int(hits.hit.sum())} hits, {seconds * 1e3:.1f} ms "
        f"({len(rays) / max(seconds, 1e-9) / 1e6:.3f} Mrays/s, {args.backend}, {args.layout}) "
        f"-> {args.out}"
    )
    return 0
