"""Options shared by several commands."""

from __future__ import annotations

from bvhlab.builders import BUILDERS


def add_build_args(p):
    p.add_argument("mesh", help="mesh file (.tri, .obj, .ply, ...) or built-in scene name")
    p.add_argument("--method", choices=BUILDERS, default="binned")
    p.add_argument("--bins", type=int, default=None, help="bins for --method binned (default 8)")
