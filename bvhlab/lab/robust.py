"""``bvhlab robustness``: speed against error for every intersection and slab variant.

For each hard case of :mod:`bvhlab.scenes.hardcases`, each variant and each CPU backend: Mrays/s, the
leak rate (rays that must hit but miss), the false-hit rate (hits where the reference finds
none) and the largest relative ``t`` error against the reference. The reference is the float64
brute force with the *watertight* test: float64 Möller–Trumbore itself slips through shared
edges and vertices on these rays. Output: a table, JSON, and a matplotlib plot of speed
against error (SVG, or PNG / PDF by the file's suffix).
"""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING

import numpy as np

from bvhlab.builders import build_bvh
from bvhlab.lab import plots
from bvhlab.oracle import intersect_brute
from bvhlab.traverse import SERIES_DET_EPSILON

if TYPE_CHECKING:
    from matplotlib.figure import Figure

#: name -> options for the traversal call.
VARIANTS = {
    "mt (det == 0)": {},
    "mt series (|det| < 1e-4)": {"det_epsilon": SERIES_DET_EPSILON},
    "mt series, two-sided test": {"det_epsilon": SERIES_DET_EPSILON, "two_sided": True},
    "mt + conservative slab": {"conservative": True},
    "watertight": {"watertight": True},
    "watertight + conservative": {"watertight": True, "conservative": True},
}


def _trace(tree, rays, backend, options):
    if backend == "numpy":
        from bvhlab.traverse import intersect

        options = {k: v for k, v in options.items() if k != "two_sided"}  # same math in numpy
        return lambda: intersect(tree, rays, threads=None, **options)
    from bvhlab.backends.warp_trace import Launch

    launch = Launch(tree, rays, backend, **options)
    return lambda: launch(None).result()


def run(quick: bool = False, backends=("numpy", "warp-cpu"), json_path=None, svg_path=None):
    from bvhlab.scenes.hardcases import cases

    rows = []
    print(
        f"{'case':52s} {'variant':26s} {'backend':9s} {'Mrays/s':>8s} {'leaks':>8s} "
        f"{'false':>8s} {'max rel t err':>13s}"
    )
    for case in cases(quick):
        tree = build_bvh(case.mesh, "binned")
        _, t_ref = intersect_brute(case.mesh, case.rays, watertight=True)
        must = np.isfinite(t_ref) if case.must_hit is None else case.must_hit
        for name, options in VARIANTS.items():
            for backend in backends:
                run_once = _trace(tree, case.rays, backend, options)
                run_once()  # warm-up
                start = time.perf_counter()
                hits = run_once()
                seconds = time.perf_counter() - start
                hit = hits.hit
                both = hit & np.isfinite(t_ref)
                rel = np.abs(hits.t[both] - t_ref[both]) / np.maximum(np.abs(t_ref[both]), 1e-30)
                row = {
                    "case": case.name,
                    "variant": name,
                    "backend": backend,
                    "rays": len(case.rays),
                    "mrays_per_s": len(case.rays) / seconds / 1e6,
                    "leak_rate": float((must & ~hit).mean()),
                    "false_hit_rate": float((hit & ~np.isfinite(t_ref)).mean()),
                    "max_rel_t_error": float(rel.max()) if len(rel) else 0.0,
                }
                rows.append(row)
                print(
                    f"{case.name[:52]:52s} {name[:26]:26s} {backend:9s} {row['mrays_per_s']:8.3f} "
                    f"{row['leak_rate']:8.2%} {row['false_hit_rate']:8.2%} "
                    f"{row['max_rel_t_error']:13.2e}",
                    flush=True,
                )
    if json_path:
        with open(json_path, "w") as f:
            json.dump(rows, f, indent=1)
    if svg_path:
        write_svg(rows, svg_path)
    return rows


def speed_error_figure(rows: list[dict]) -> Figure:
    """Speed (Mrays/s over all cases together) against error rate (leaks + false hits), one
    point per variant (colour) and backend (marker)."""
    points = {}
    for r in rows:
        key = (r["variant"], r["backend"])
        p = points.setdefault(key, {"rays": 0, "seconds": 0.0, "bad": 0.0})
        p["rays"] += r["rays"]
        p["seconds"] += r["rays"] / (r["mrays_per_s"] * 1e6)
        p["bad"] += (r["leak_rate"] + r["false_hit_rate"]) * r["rays"]
    return plots.scatter(
        [
            (
                "all hard cases",
                [
                    (p["rays"] / p["seconds"] / 1e6, p["bad"] / p["rays"], variant, backend)
                    for (variant, backend), p in points.items()
                ],
            )
        ],
        xlabel="Mrays/s (log)",
        ylabel="leaks + false hits (fraction of rays)",
        title="Intersection variants: speed against error",
        log_x=True,
        panel_size=(5.5, 4.0),
    )


def write_svg(rows: list[dict], path) -> None:
    """:func:`speed_error_figure` written to ``path`` (SVG, or PNG / PDF by the suffix)."""
    plots.save(speed_error_figure(rows), path)
