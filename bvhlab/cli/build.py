"""``bvhlab build``."""

from __future__ import annotations

import argparse
import json

from bvhlab.cli.common import add_build_args, build_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("build", help="build a BVH and print its statistics")
    add_build_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    bvh = build_from_args(args)
    stats = bvh.stats()
    stats["bytes"]["total"] = int(sum(stats["bytes"].values()))
    if args.json:
        print(json.dumps(stats))
        return 0
    print(
        f"{bvh.mesh.name}: {stats['triangles']} triangles, {args.method} "
        f"{stats['params'] or ''}".rstrip()
    )
    for key in ("nodes", "leaves", "depth", "mean_leaf_size", "sah_cost", "build_ms"):
        value = stats[key]
        print(f"  {key:16s} {value:.3f}" if isinstance(value, float) else f"  {key:16s} {value}")
    print(
        f"  {'leaf sizes':16s} "
        + ", ".join(f"{size}: {n}" for size, n in enumerate(stats["leaf_size_histogram"]) if n)
    )
    print("  bytes            " + ", ".join(f"{k} {v}" for k, v in stats["bytes"].items()))
    return 0
