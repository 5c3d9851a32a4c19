"""Every builder by name: what the CLI, the benchmarks and the comparison read.

``build_bvh(mesh, method, **params)`` builds with the builder named ``method``; an option that
the method does not take is an error. ``optimize=True`` (any method) then runs the reinsertion
optimiser of :mod:`bvhlab.optimize`: the tree keeps its leaves, its SAH cost drops, and its
``params`` record ``optimized=True`` and the cost per round (``optimize_costs``).
"""

from __future__ import annotations

from bvhlab import binned, gpu_build, naive, sah, sbvh, warp_binned
from bvhlab.optimize import optimize as _optimize


def _gpu(method):
    """A warp builder of :mod:`bvhlab.gpu_build` by name (warp itself is imported when it runs)."""

    def build(mesh, **params):
        return getattr(gpu_build, method)(mesh, **params)

    build.__name__ = method
    return build


#: builder name -> (build function, the keyword options it takes)
_REGISTRY = {
    "naive": (naive.build, ()),
    "sah": (sah.build, ("rule",)),
    "binned": (binned.build, ("bins", "rule")),
    "sbvh": (sbvh.build, ("bins", "spatial_bins", "alpha", "max_duplicates", "rule")),
    "lbvh": (_gpu("lbvh"), ("backend",)),
    "ploc": (_gpu("ploc"), ("backend", "radius")),
    "binned-warp": (warp_binned.build, ("bins", "rule", "backend", "threads")),
}
#: The numpy builders (no warp needed).
NUMPY_BUILDERS = ("naive", "sah", "binned", "sbvh")
#: The builders' names, in the order the reports list them.
BUILDERS = tuple(_REGISTRY)


def options(method: str) -> tuple[str, ...]:
    """The keyword options builder ``method`` takes (``optimize`` applies to all)."""
    return _entry(method)[1]


def _entry(method):
    try:
        return _REGISTRY[method]
    except (KeyError, TypeError):
        raise ValueError(f"unknown method {method!r}; choose from {', '.join(BUILDERS)}") from None


def build_bvh(mesh, method: str = "binned", bins: int | None = None, **params):
    """Build with the builder named ``method`` (a name in :data:`BUILDERS`).

    Parameters
    ----------
    mesh : Mesh or str
        The mesh, or anything :func:`bvhlab.core.loaders.load` takes.
    method : str
        The builder.
    bins : int or None
        For the binning builders (``"binned"``, ``"sbvh"``); ``None`` is the builder's default.
        Kept positional for older call sites: ``build_bvh(mesh, "binned", 8)``.
    **params
        The builder's keyword options (:func:`options`), and ``optimize`` (bool, any method);
        ``None`` values mean "the default".

    Returns
    -------
    BVH
    """
    build, accepted = _entry(method)
    if bins is not None:
        params["bins"] = bins
    params = {k: v for k, v in params.items() if v is not None}
    optimize = params.pop("optimize", False)
    if not isinstance(optimize, bool):
        raise ValueError(f"optimize must be True or False, got {optimize!r}")
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        takes = ", ".join(accepted) if accepted else "no options"
        raise ValueError(
            f"method {method!r} does not take {', '.join(unknown)} (it takes {takes}, optimize)"
        )
    tree = build(mesh, **params)
    if optimize:
        result = _optimize(tree)
        tree = result.bvh
        tree.params["optimize_costs"] = [float(c) for c in result.costs]
    return tree
