"""Build times of the GPU builders (:mod:`bvhlab.gpu_build`) beside warp's own ``wp.Mesh``
constructors and bvhlab's binned numpy build, measured in one run on one device.

Times are device seconds with the triangles already on the device (upload excluded, as for
``wp.Mesh``, which builds from device arrays); best of ``repeat``. SAH costs use
:func:`bvhlab.core.bvh.sah_cost` on the flat trees; ``wp.Mesh`` keeps its tree inside warp, so
its rows have a time but no cost.
"""

from __future__ import annotations

import numpy as np

from bvhlab import binned, gpu_build
from bvhlab.backends import warp_build
from bvhlab.backends.warp_trace import _warp, device_name
from bvhlab.core.bvh import sah_cost
from bvhlab.core.loaders import load
from bvhlab.lab.bench import best_of

WP_MESH_CONSTRUCTORS = ("lbvh", "sah", "cubql")


def run(
    meshes, *, backend: str = "warp-cuda", repeat: int = 5, binned_reference: bool = True
) -> list[dict]:
    """Rows of ``{mesh, builder, ms, sah_cost, x_binned_cost}`` for every mesh in ``meshes``."""
    wp = _warp()
    device = device_name(backend)
    rows = []
    for name in meshes:  # a loop over meshes
        mesh = load(name)
        v = np.stack([mesh.tri["vertex0"], mesh.tri["vertex1"], mesh.tri["vertex2"]], axis=1)
        lo = wp.array(v.min(axis=1), dtype=wp.vec3, device=device)
        hi = wp.array(v.max(axis=1), dtype=wp.vec3, device=device)
        reference = None
        if binned_reference:
            tree = binned.build(mesh)
            reference = sah_cost(tree)
            rows.append(
                dict(
                    mesh=mesh.name,
                    builder="binned-8 (numpy, CPU)",
                    ms=1e3 * tree.build_seconds,
                    sah_cost=reference,
                )
            )
        for method in gpu_build.METHODS:
            warp_build.build_on_device(lo, hi, method)  # compile and warm up
            seconds = best_of(lambda: warp_build.build_on_device(lo, hi, method), repeat)[0]
            cost = sah_cost(getattr(gpu_build, method)(mesh, backend=backend))
            rows.append(
                dict(
                    mesh=mesh.name, builder=f"{method} ({backend})", ms=1e3 * seconds, sah_cost=cost
                )
            )
        points = wp.array(mesh.vertices, dtype=wp.vec3, device=device)
        indices = wp.array(mesh.faces.reshape(-1), dtype=wp.int32, device=device)
        for constructor in WP_MESH_CONSTRUCTORS:

            def construct():
                wp.Mesh(points, indices, bvh_constructor=constructor)
                wp.synchronize_device(device)

            try:
                construct()
            except (RuntimeError, ValueError):
                continue  # a constructor this warp or device lacks
            rows.append(
                dict(
                    mesh=mesh.name,
                    builder=f"wp.Mesh {constructor}",
                    ms=1e3 * best_of(construct, repeat)[0],
                    sah_cost=None,
                )
            )
        for row in rows:
            if row["mesh"] == mesh.name and reference and row["sah_cost"] is not None:
                row["x_binned_cost"] = row["sah_cost"] / reference
    return rows


def format_rows(rows: list[dict]) -> str:
    lines = [f"{'mesh':24s} {'builder':26s} {'ms':>10s} {'SAH cost':>9s} {'x binned':>9s}"]
    for r in rows:
        cost = f"{r['sah_cost']:9.2f}" if r["sah_cost"] is not None else f"{'-':>9s}"
        ratio = f"{r['x_binned_cost']:9.3f}" if r.get("x_binned_cost") else f"{'-':>9s}"
        lines.append(f"{r['mesh'][:24]:24s} {r['builder']:26s} {r['ms']:10.2f} {cost} {ratio}")
    return "\n".join(lines)
