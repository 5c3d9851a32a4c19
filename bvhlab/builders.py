"""The stage 1-3 builders by name."""

from __future__ import annotations

BUILDERS = ("naive", "sah", "binned")


def build_bvh(mesh, method: str = "binned", bins: int | None = None):
    """Build with the builder named ``method`` (``bins`` only for ``"binned"``, default 8)."""
    from bvhlab import binned, naive, sah

    if method == "naive":
        return naive.build(mesh)
    if method == "sah":
        return sah.build(mesh)
    if method == "binned":
        return binned.build(mesh, bins=binned.BINS if bins is None else bins)
    raise ValueError(f"unknown method {method!r}; choose from {', '.join(BUILDERS)}")
