"""``bvhlab demo``."""

from __future__ import annotations

from bvhlab.cli.common import add_intersect_arg
from bvhlab.trace import BACKENDS


def register(sub) -> None:
    p = sub.add_parser("demo", help="the three builders side by side on a built-in scene")
    p.add_argument("--scene", default="spiky:100000")
    p.add_argument("--out", default="demo.png", help="picture of the render")
    p.add_argument("--size", type=int, default=512, help="image width and height")
    p.add_argument(
        "--world",
        choices=("article5", "article6", "article10"),
        default=None,
        help="render an instanced scene (TLAS + BLAS) instead",
    )
    p.add_argument("--count", type=int, default=None, help="instances (article6, article10)")
    p.add_argument("--backend", choices=BACKENDS, default="warp-cpu", help="for --world")
    add_intersect_arg(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from bvhlab.lab.demo import run, run_world

    if args.world:
        run_world(
            args.world,
            out=args.out,
            size=args.size,
            backend=args.backend,
            count=args.count,
            intersection=args.intersect,
        )
    else:
        run(scene=args.scene, out=args.out, size=args.size, intersection=args.intersect)
    return 0
