"""``bvhlab robustness``."""

from __future__ import annotations

import argparse
import json

from bvhlab.cli.common import check_backend
from bvhlab.core.io import prepare_output, write_text
from bvhlab.lab import robust
from bvhlab.trace import BACKENDS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robustness", help="speed against error of the intersection variants")
    p.add_argument("--quick", action="store_true", help="small cases")
    p.add_argument("--json", default=None)
    p.add_argument("--svg", default="robustness.svg", help="plot of speed against error")
    p.add_argument("--backends", nargs="*", default=["numpy", "warp-cpu"], choices=BACKENDS)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    for backend in args.backends:
        check_backend(backend)
    for path in (args.json, args.svg):
        if path:
            prepare_output(path)
    rows = robust.run(quick=args.quick, backends=args.backends, json_path=None, svg_path=None)
    if args.json:
        write_text(args.json, json.dumps(rows, indent=1))
        print(f"results -> {args.json}")
    if args.svg:
        robust.write_svg(rows, args.svg)
        print(f"plot -> {args.svg}")
    return 0
