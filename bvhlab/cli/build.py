"""``bvhlab build``."""

from __future__ import annotations

import argparse
import json

from bvhlab.cli.common import add_build_args, build_from_args
from bvhlab.wide import LAYOUTS, layout_of


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("build", help="build a BVH and print its statistics")
    add_build_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--layout", choices=LAYOUTS, default="bvh2", help="node layout (bvhlab.wide)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    bvh = build_from_args(args)
    if args.layout != "bvh2":
        return _wide(bvh, args)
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


def _wide(bvh, args) -> int:
    stats = layout_of(bvh, args.layout).stats()
    stats["bytes"]["total"] = int(sum(stats["bytes"].values()))
    if args.json:
        print(json.dumps(stats))
        return 0
    print(f"{bvh.mesh.name}: {stats['triangles']} triangles, {args.method} -> {args.layout}")
    for key in ("nodes", "node_bytes", "leaves", "depth", "mean_children", "sah_cost"):
        value = stats[key]
        print(f"  {key:16s} {value:.3f}" if isinstance(value, float) else f"  {key:16s} {value}")
    print(f"  {'bytes/triangle':16s} {stats['bytes_per_triangle']:.1f}")
    print("  bytes            " + ", ".join(f"{k} {v}" for k, v in stats["bytes"].items()))
    return 0
