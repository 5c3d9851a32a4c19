"""Options shared by several commands."""

from __future__ import annotations

from bvhlab.builders import BUILDERS, build_bvh


def add_build_args(p):
    p.add_argument("mesh", help="mesh file (.tri, .obj, .ply, ...) or built-in scene name")
    p.add_argument("--method", choices=BUILDERS, default="binned")
    p.add_argument(
        "--bins", type=int, default=None, help="bins for --method binned or sbvh (default 8)"
    )
    p.add_argument(
        "--alpha", type=float, default=None, help="overlap threshold for --method sbvh (1e-5)"
    )
    p.add_argument("--optimize", action="store_true", help="then lower the SAH cost by reinsertion")


def build_from_args(args):
    """The BVH the shared build options ask for (an option the method does not take is an
    error, raised as ValueError)."""
    from bvhlab.core.loaders import load

    return build_bvh(
        load(args.mesh),
        args.method,
        args.bins,
        alpha=getattr(args, "alpha", None),
        optimize=bool(getattr(args, "optimize", False)),
    )
