"""``bvhlab trace``."""

from __future__ import annotations

import argparse
import os
import time
import zipfile

import numpy as np

from bvhlab.backends.warp_twobox import SLAB_TESTS
from bvhlab.cli.common import (
    add_build_args,
    add_intersect_arg,
    build_from_args,
    check_backend,
    check_build_args,
)
from bvhlab.core.bvh import BVH
from bvhlab.core.io import atomic_write, prepare_output, writes_in_place
from bvhlab.core.rays import Rays
from bvhlab.trace import BACKENDS, TRACE_LAYOUTS, check_slab, in_layout, trace

#: The arrays a rays file must have, and the one it may have.
REQUIRED_KEYS = ("origins", "directions")
OPTIONAL_KEYS = ("tmax", "tmin")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("trace", help="closest hits for rays from an .npz file")
    add_build_args(p)
    p.add_argument(
        "--rays",
        required=True,
        help=".npz with origins, directions (N, 3), optional tmax and tmin (N,)",
    )
    p.add_argument("--out", required=True, help=".npz to write t, prim, u, v")
    p.add_argument("--backend", choices=BACKENDS, default="numpy")
    p.add_argument(
        "--layout",
        choices=TRACE_LAYOUTS,
        default="bvh2",
        help="node layout (bvhlab.wide, bvhlab.twobox)",
    )
    p.add_argument(
        "--slab",
        choices=SLAB_TESTS,
        default="exact",
        help="box test: exact, or bounded (one fused multiply-add a plane, widened by a bound "
        "of its rounding; --layout twobox or bvh4 on a warp backend)",
    )
    add_intersect_arg(p)
    p.set_defaults(func=run)


def read_rays(path: str | os.PathLike) -> Rays:
    """The rays of an ``.npz`` file with arrays ``origins``, ``directions`` (N, 3) and optionally
    ``tmax`` and ``tmin`` (N,), each ray's interval ``tmin <= t <= tmax`` (defaults 0 and
    inf); any other array is an error (a misspelt ``t_max`` must not trace unbounded
    rays). Raises ValueError naming ``path`` for a missing file, a file that is no ``.npz``
    archive (a ``.npy`` array, a mesh), or wrong keys."""
    path = os.fspath(path)
    known = ", ".join(REQUIRED_KEYS + OPTIONAL_KEYS)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such rays file")
    if not zipfile.is_zipfile(path):
        kind = "a .npy array" if path.lower().endswith(".npy") else "not an .npz archive"
        raise ValueError(f"{path}: {kind}; rays need an .npz (numpy.savez) with arrays {known}")
    try:
        with np.load(path, allow_pickle=False) as data:
            keys = set(data.files)
            unknown = sorted(keys - set(REQUIRED_KEYS + OPTIONAL_KEYS))
            if unknown:
                raise ValueError(f"{path}: unknown arrays {', '.join(unknown)}; known: {known}")
            missing = [k for k in REQUIRED_KEYS if k not in keys]
            if missing:
                raise ValueError(
                    f"{path}: needs arrays 'origins' and 'directions' (known: {known})"
                )
            arrays = {k: data[k] for k in keys}
    except (OSError, EOFError, zipfile.BadZipFile) as err:
        raise ValueError(f"{path}: cannot read rays: {err}") from None
    try:
        return Rays(arrays["origins"], arrays["directions"], arrays.get("tmax"), arrays.get("tmin"))
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def hits_path(out: str) -> str:
    """``out`` with the ``.npz`` suffix numpy.savez would give it (a device or FIFO, written in
    place, keeps its own name)."""
    if out.lower().endswith(".npz") or writes_in_place(out):
        return out
    return out + ".npz"


def run(args: argparse.Namespace) -> int:
    check_build_args(args)
    check_backend(args.backend)
    check_slab(args.slab, args.layout, args.backend)  # before the build
    out = hits_path(args.out)
    prepare_output(out)
    rays = read_rays(args.rays)
    bvh = build_from_args(args)
    if not isinstance(bvh, BVH):  # the API's trace() owns this check too (see the arch helper)
        raise ValueError(f"trace needs a BVH, got {type(bvh).__name__}")
    target = in_layout(bvh, args.layout)
    start = time.perf_counter()
    hits = trace(target, rays, backend=args.backend, slab=args.slab, intersection=args.intersect)
    seconds = time.perf_counter() - start
    with atomic_write(out, "wb") as f:
        np.savez(f, t=hits.t, prim=hits.prim, u=hits.u, v=hits.v)
    print(
        f"{len(rays)} rays, {int(hits.hit.sum())} hits, {seconds * 1e3:.1f} ms "
        f"({len(rays) / max(seconds, 1e-9) / 1e6:.3f} Mrays/s, {args.backend}, "
        f"{args.intersect}, {args.layout}"
        + (f", {args.slab} slab test" if args.slab != "exact" else "")
        + f") -> {out}"
    )
    return 0
