"""``bvhlab robustness``."""

from __future__ import annotations

from bvhlab.trace import BACKENDS


def register(sub) -> None:
    p = sub.add_parser("robustness", help="speed against error of the intersection variants")
    p.add_argument("--quick", action="store_true", help="small cases")
    p.add_argument("--json", default=None)
    p.add_argument("--svg", default="robustness.svg", help="plot of speed against error")
    p.add_argument("--backends", nargs="*", default=["numpy", "warp-cpu"], choices=BACKENDS)
    p.set_defaults(func=run)


def run(args) -> int:
    import logging

    from bvhlab.lab.robust import run

    # the report's rows are progress lines of the lab's logger: show them
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    run(quick=args.quick, backends=args.backends, json_path=args.json, svg_path=args.svg)
    if args.svg:
        print(f"plot -> {args.svg}")
    return 0
