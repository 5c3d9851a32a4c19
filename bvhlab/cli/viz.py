"""``bvhlab viz``."""

from __future__ import annotations

from bvhlab.builders import build_bvh
from bvhlab.cli.common import add_build_args, add_intersect_arg


def register(sub) -> None:
    p = sub.add_parser("viz", help="pictures of a BVH: traversal heat map or level boxes")
    add_build_args(p)
    p.add_argument(
        "what",
        choices=("nodes", "tris", "levels"),
        help="heat map of nodes visited / triangles tested per ray, or level boxes",
    )
    p.add_argument("--depths", default="0:6", help="levels to draw, as first:last (levels)")
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--vmax", type=float, default=None, help="top of the heat map's colour bar")
    p.add_argument("--out", default="bvh.png")
    add_intersect_arg(p, " of the heat maps")
    p.set_defaults(func=run)


def run(args) -> int:
    from bvhlab.core.loaders import load
    from bvhlab.lab import viz

    bvh = build_bvh(load(args.mesh), args.method, args.bins)
    if args.what == "levels":
        lo, _, hi = args.depths.partition(":")
        try:
            depths = range(int(lo), int(hi or lo) + 1)
        except ValueError:
            raise ValueError(f"--depths must be first:last, got {args.depths!r}") from None
        viz.plot_levels(bvh, depths, out=args.out, size=args.size)
    else:
        from bvhlab.core.image import write_png

        img, counts = viz.traversal_heatmap(
            bvh, args.size, args.size, args.what, vmax=args.vmax, intersection=args.intersect
        )
        write_png(args.out, img, srgb=False)
        print(f"{args.what} per ray: mean {counts.mean():.1f}, max {counts.max()}")
    print(f"picture -> {args.out}")
    return 0
