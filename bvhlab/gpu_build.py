"""Past the series: GPU builders as warp kernels, LBVH (Karras 2012) and PLOC (Meister and
Bittner 2018), writing bvhlab's 32-byte nodes so every traversal and layout runs on their trees.

Both start from Morton codes: each primitive's box centre is quantized to 10 bits per axis inside
the scene box and the bits interleaved (x, y, z), so sorting by code lays the primitives along a
Z-order curve where neighbours in the array are (mostly) neighbours in space.

* **LBVH** reads the tree straight off the sorted codes: interior node ``i`` covers a run of keys
  that share a common prefix, and splits where the next bit changes. Every interior node finds
  its run and split on its own (one thread each), so the whole tree is one launch; the boxes
  follow bottom-up, one launch per level. Fast, but the splits follow the curve, not the
  surface-area heuristic.
* **PLOC** (parallel locally-ordered clustering) starts with one cluster per primitive in Morton
  order and repeats: every cluster finds, among its ``2 r`` neighbours in the array, the one whose
  merged box has the smallest surface area; pairs that chose each other merge; the survivors are
  compacted. It is the agglomerative best-match loop of article 6 with the search cut to a window,
  so every round is parallel, and its trees come close to SAH builds.

Leaves hold one primitive each. The same kernels build a TLAS over instance boxes
(:func:`tlas`). Runs on ``"warp-cpu"`` or ``"warp-cuda"``; :mod:`bvhlab.backends.warp_build`
holds the launches.
"""

from __future__ import annotations

import time

import numpy as np

from bvhlab import tlas as tlas_stage
from bvhlab.backends import warp_build
from bvhlab.core.bvh import BVH
from bvhlab.core.instances import Instances
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh
from bvhlab.trace import BACKENDS as TRACE_BACKENDS

METHODS = ("lbvh", "ploc")
#: PLOC's window: each cluster looks at this many neighbours on either side.
PLOC_RADIUS = warp_build.PLOC_RADIUS
#: The backends these builders run on: the warp ones of :data:`bvhlab.trace.BACKENDS`.
BACKENDS = tuple(b for b in TRACE_BACKENDS if b.startswith("warp-"))


def _triangle_boxes(mesh: Mesh) -> tuple[np.ndarray, np.ndarray]:
    v = np.stack([mesh.tri["vertex0"], mesh.tri["vertex1"], mesh.tri["vertex2"]], axis=1)
    return v.min(axis=1), v.max(axis=1)


def _build(mesh: Mesh | str, method: str, backend: str, params: dict) -> BVH:
    if backend not in BACKENDS:
        raise ValueError(f"the GPU builders run on {', '.join(BACKENDS)}, not {backend!r}")
    mesh = load(mesh)
    start = time.perf_counter()
    lo, hi = _triangle_boxes(mesh)
    nodes, index, phases = warp_build.build_boxes(lo, hi, method, backend=backend, **params)
    seconds = time.perf_counter() - start
    bvh = BVH(mesh, nodes, index, method, {"backend": backend, **params}, seconds)
    bvh.device_phases = phases  # device seconds per phase, upload excluded
    return bvh


def lbvh(mesh: Mesh | str, *, backend: str = "warp-cpu") -> BVH:
    """An LBVH over ``mesh`` built on ``backend`` (one triangle a leaf, 2n nodes)."""
    return _build(mesh, "lbvh", backend, {})


def ploc(mesh: Mesh | str, *, backend: str = "warp-cpu", radius: int = PLOC_RADIUS) -> BVH:
    """A PLOC tree over ``mesh`` built on ``backend`` with search ``radius`` (1 to 64)."""
    if (
        isinstance(radius, bool)
        or not isinstance(radius, (int, np.integer))
        or not 1 <= radius <= 64
    ):
        raise ValueError(f"radius must be an integer from 1 to 64, got {radius!r}")
    return _build(mesh, "ploc", backend, {"radius": int(radius)})


def tlas(
    instances: Instances,
    *,
    method: str = "ploc",
    backend: str = "warp-cpu",
    radius: int = PLOC_RADIUS,
) -> tlas_stage.TLAS:
    """A TLAS over the instances' world boxes, built by ``method`` ("ploc" or "lbvh") on
    ``backend``: article 6's agglomerative idea as parallel rounds (see the module text)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if backend not in BACKENDS:
        raise ValueError(f"the GPU builders run on {', '.join(BACKENDS)}, not {backend!r}")
    bits = tlas_stage.prim_bits(instances)
    start = time.perf_counter()
    lo = instances.world_bounds[:, 0].astype(np.float32)
    hi = instances.world_bounds[:, 1].astype(np.float32)
    params = {"radius": int(radius)} if method == "ploc" else {}
    nodes, index, _ = warp_build.build_boxes(lo, hi, method, backend=backend, **params)
    return tlas_stage.TLAS(instances, nodes, index, bits, method, time.perf_counter() - start)
