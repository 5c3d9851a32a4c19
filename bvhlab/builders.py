"""Every builder by name: what the CLI, the benchmarks and the comparison read.

``build_bvh(mesh, method, **params)`` builds with the builder named ``method``; an option that
the method does not take is an error. ``optimize=True`` (any method) runs the reinsertion
optimiser of :mod:`bvhlab.optimize` on the tree afterwards.
"""

from __future__ import annotations

from bvhlab import binned, naive, sah

#: builder name -> (build function, the keyword options it takes)
_REGISTRY = {
    "naive": (naive.build, ()),
    "sah": (sah.build, ("rule",)),
    "binned": (binned.build, ("bins", "rule")),
}
BUILDERS = tuple(_REGISTRY)


def options(method: str) -> tuple[str, ...]:
    """The keyword options builder ``method`` takes."""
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
        For ``"binned"`` (and the other binning builders); ``None`` is the builder's default.
        Kept positional for older call sites: ``build_bvh(mesh, "binned", 8)``.
    **params
        The builder's keyword options (:func:`options`); ``None`` values mean "the default".

    Returns
    -------
    BVH
    """
    build, accepted = _entry(method)
    if bins is not None:
        params["bins"] = bins
    params = {k: v for k, v in params.items() if v is not None}
    unknown = sorted(set(params) - set(accepted))
    if unknown:
        takes = ", ".join(accepted) if accepted else "no options"
        raise ValueError(f"method {method!r} does not take {', '.join(unknown)} (it takes {takes})")
    return build(mesh, **params)
