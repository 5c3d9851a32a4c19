"""``bvhlab robustness``: speed against error for every intersection and slab variant.

For each hard case of :mod:`bvhlab.hardcases`, each variant and each CPU backend: Mrays/s, the
leak rate (rays that must hit but miss), the false-hit rate (hits where the reference finds
none) and the largest relative ``t`` error against the reference. The reference is the float64
brute force with the *watertight* test: float64 Möller–Trumbore itself slips through shared
edges and vertices on these rays. Output: a table, JSON, and an
SVG plot of speed against error (no plotting library needed).
"""

from __future__ import annotations

import json
import time

import numpy as np

from .builders import build_bvh
from .oracle import intersect_brute
from .traverse import SERIES_DET_EPSILON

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
        from .traverse import intersect

        options = {k: v for k, v in options.items() if k != "two_sided"}  # same math in numpy
        return lambda: intersect(tree, rays, threads=None, **options)
    from .warp_trace import Launch

    launch = Launch(tree, rays, backend, **options)
    return lambda: launch(None).result()


def run(quick: bool = False, backends=("numpy", "warp-cpu"), json_path=None, svg_path=None):
    from .hardcases import cases

    rows = []
    print(f"{'case':52s} {'variant':26s} {'backend':9s} {'Mrays/s':>8s} {'leaks':>8s} "
          f"{'false':>8s} {'max rel t err':>13s}")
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
                row = {"case": case.name, "variant": name, "backend": backend,
                       "rays": len(case.rays), "mrays_per_s": len(case.rays) / seconds / 1e6,
                       "leak_rate": float((must & ~hit).mean()),
                       "false_hit_rate": float((hit & ~np.isfinite(t_ref)).mean()),
                       "max_rel_t_error": float(rel.max()) if len(rel) else 0.0}
                rows.append(row)
                print(f"{case.name[:52]:52s} {name[:26]:26s} {backend:9s} {row['mrays_per_s']:8.3f} "
                      f"{row['leak_rate']:8.2%} {row['false_hit_rate']:8.2%} "
                      f"{row['max_rel_t_error']:13.2e}", flush=True)
    if json_path:
        with open(json_path, "w") as f:
            json.dump(rows, f, indent=1)
    if svg_path:
        write_svg(rows, svg_path)
    return rows


def write_svg(rows, path, width: int = 640, height: int = 420) -> None:
    """Speed (Mrays/s, all cases together) against error rate (leaks + false hits), one point
    per variant and backend, as a plain SVG file."""
    points = {}
    for r in rows:
        key = (r["variant"], r["backend"])
        p = points.setdefault(key, {"rays": 0, "seconds": 0.0, "bad": 0.0})
        p["rays"] += r["rays"]
        p["seconds"] += r["rays"] / (r["mrays_per_s"] * 1e6)
        p["bad"] += (r["leak_rate"] + r["false_hit_rate"]) * r["rays"]
    xs = {k: p["rays"] / p["seconds"] / 1e6 for k, p in points.items()}
    ys = {k: p["bad"] / p["rays"] for k, p in points.items()}
    x0, x1 = min(xs.values()) * 0.8, max(xs.values()) * 1.25
    y1 = max(max(ys.values()) * 1.2, 1e-6)
    left, right, top, bottom = 70, 220, 20, 50
    pw, ph = width - left - right, height - top - bottom

    def sx(x):
        return left + pw * (np.log(x) - np.log(x0)) / (np.log(x1) - np.log(x0))

    def sy(y):
        return top + ph * (1 - y / y1)

    colours = ["#1b9e77", "#d95f02", "#7570b3", "#e7298a", "#66a61e", "#e6ab02"]
    variants = list(dict.fromkeys(k[0] for k in points))
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'font-family="sans-serif" font-size="11">',
             f'<rect x="{left}" y="{top}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>',
             f'<text x="{left + pw / 2}" y="{height - 12}" text-anchor="middle">'
             f'Mrays/s over all hard cases (log)</text>',
             f'<text x="16" y="{top + ph / 2}" transform="rotate(-90 16 {top + ph / 2})" '
             f'text-anchor="middle">leaks + false hits (fraction of rays)</text>']
    for frac in (0, 0.5, 1):
        parts.append(f'<text x="{left - 6}" y="{sy(frac * y1) + 4}" text-anchor="end">'
                     f'{frac * y1:.2%}</text>')
    for x in (x0, np.sqrt(x0 * x1), x1):
        parts.append(f'<text x="{sx(x)}" y="{top + ph + 16}" text-anchor="middle">{x:.2f}</text>')
    for (variant, backend), x in xs.items():
        c = colours[variants.index(variant) % len(colours)]
        shape = (f'<circle cx="{sx(x)}" cy="{sy(ys[(variant, backend)])}" r="5" fill="{c}"/>'
                 if backend == "numpy" else
                 f'<rect x="{sx(x) - 5}" y="{sy(ys[(variant, backend)]) - 5}" width="10" '
                 f'height="10" fill="{c}"/>')
        parts.append(shape)
    for i, variant in enumerate(variants):
        c = colours[i % len(colours)]
        parts.append(f'<rect x="{width - right + 14}" y="{top + 16 * i}" width="10" height="10" '
                     f'fill="{c}"/><text x="{width - right + 30}" y="{top + 16 * i + 9}">'
                     f'{variant}</text>')
    parts.append(f'<text x="{width - right + 14}" y="{top + 16 * len(variants) + 14}">'
                 f'circle: numpy, square: warp-cpu</text></svg>')
    with open(path, "w") as f:
        f.write("\n".join(parts))
