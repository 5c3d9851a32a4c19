"""Options shared by several commands."""

from __future__ import annotations

from bvhlab.builders import BUILDERS
from bvhlab.core.intersection import DEFAULT_INTERSECTION, INTERSECTIONS


def add_build_args(p):
    p.add_argument("mesh", help="mesh file (.tri, .obj, .ply, ...) or built-in scene name")
    p.add_argument("--method", choices=BUILDERS, default="binned")
    p.add_argument("--bins", type=int, default=None, help="bins for --method binned (default 8)")


def add_intersect_arg(p, what: str = "") -> None:
    """``--intersect NAME``: the intersection variant (default watertight + conservative)."""
    p.add_argument(
        "--intersect",
        choices=list(INTERSECTIONS),
        default=DEFAULT_INTERSECTION,
        help=f"ray-triangle and slab test{what} (default {DEFAULT_INTERSECTION}; the series' "
        "Möller–Trumbore is mt-series)",
    )
