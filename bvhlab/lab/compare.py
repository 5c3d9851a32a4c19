"""``bvhlab compare MESH...``: the build-heuristics report.

For every builder and setting (naive, full-sweep SAH, binned with 4 to 64 bins, a binned tree
refitted after N frames of a twist, and warp's own ``wp.Mesh`` builders for reference): build
time, SAH cost, nodes visited and triangles tested per primary ray, Mrays/s on each CPU backend,
bytes per triangle and agreement with the float64 oracle. Output: a terminal table, JSON, and a
self-contained HTML page with plots (SVG), level views and heat maps (embedded PNG).
"""

from __future__ import annotations

import base64
import html
import json
import time

import numpy as np

from bvhlab.builders import build_bvh
from bvhlab.core.io import atomic_write
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays

BIN_COUNTS = (4, 8, 16, 32, 64)


def _settings(refit_frames: int):
    from bvhlab import refit

    out = [
        ("naive", lambda m: build_bvh(m, "naive")),
        ("sah (full sweep)", lambda m: build_bvh(m, "sah")),
    ]
    out += [(f"binned {b}", lambda m, b=b: build_bvh(m, "binned", b)) for b in BIN_COUNTS]

    def refitted(m):
        tree = build_bvh(m, "binned")
        moved = refit.twist(m, 0.25 * refit_frames)
        start = time.perf_counter()
        fitted = refit.refit(tree, moved)
        fitted.build_seconds = time.perf_counter() - start
        return fitted

    out.append((f"binned 8, refit after {refit_frames} twist frames", refitted))
    return out


def _png_base64(rgb) -> str:
    import os
    import tempfile

    from bvhlab.core.image import write_png

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "x.png")
        write_png(path, rgb, srgb=False)
        with open(path, "rb") as f:
            return base64.b64encode(f.read()).decode()


def _scatter_svg(points, xlabel, ylabel, logx=False) -> str:
    """An SVG scatter of labelled points [(x, y, label)], one colour per label."""
    from bvhlab.lab.plots import scatter_svg

    return scatter_svg(
        [("", [(x, y, label, "") for x, y, label in points])],
        None,
        xlabel,
        ylabel,
        log_x=logx,
        panel_width=300,
        height=300,
    )


def run(
    meshes,
    size: int = 128,
    refit_frames: int = 5,
    backends=("numpy", "warp-cpu"),
    json_path=None,
    html_path=None,
    pictures: bool = True,
) -> list[dict]:
    """Measure every setting on every mesh; returns the rows (and writes JSON / HTML)."""
    from bvhlab.lab import viz
    from bvhlab.oracle import agreement, intersect_brute
    from bvhlab.trace import trace

    rows, sections = [], []
    header = (
        f"{'mesh':16s} {'setting':34s} {'build ms':>9s} {'SAH cost':>9s} {'nodes/ray':>9s} "
        f"{'tris/ray':>8s} "
        + " ".join(f"{b + ' Mr/s':>14s}" for b in backends)
        + f" {'B/tri':>6s} {'agree':>6s}"
    )
    print(header)
    # a mesh that fails stops the run; what finished is still written (labcli, issue 14)
    meshes = list(meshes)
    failed = None
    for index, name in enumerate(meshes):
        finished = len(rows)
        try:
            mesh = load(name)
            rays = Rays.looking_at(mesh.bounds, size, size)
            sample = np.random.default_rng(0).choice(len(rays), min(len(rays), 512), replace=False)
            _, t_ref = intersect_brute(mesh, rays[sample])
            pics = []
            for label, make in _settings(refit_frames):
                tree = make(mesh)
                moved = tree.mesh is not mesh
                stats = tree.stats()
                rr = Rays.looking_at(tree.mesh.bounds, size, size) if moved else rays
                from bvhlab.traverse import intersect

                hits, visited, tested = intersect(tree, rr, counters=True, threads=None)
                speeds = {}
                for backend in backends:
                    try:
                        trace(tree, rr[:64], backend=backend)  # warm-up
                        start = time.perf_counter()
                        trace(tree, rr, backend=backend, threads=None)
                        speeds[backend] = len(rr) / (time.perf_counter() - start) / 1e6
                    except ValueError as err:
                        speeds[backend] = float("nan")
                        print(f"  ({backend}: {err})")
                if moved:
                    _, t_moved = intersect_brute(tree.mesh, rr[sample])
                    agree = float(agreement(hits.t[sample], t_moved).mean())
                else:
                    agree = float(agreement(hits.t[sample], t_ref).mean())
                nbytes = stats["bytes"]["nodes"] + stats["bytes"]["tri_index"]
                row = {
                    "mesh": mesh.name,
                    "setting": label,
                    "build_ms": stats["build_ms"],
                    "sah_cost": stats["sah_cost"],
                    "nodes_per_ray": float(visited.mean()),
                    "tris_per_ray": float(tested.mean()),
                    "mrays_per_s": speeds,
                    "bytes_per_triangle": nbytes / len(mesh),
                    "agreement": agree,
                }
                rows.append(row)
                print(
                    f"{mesh.name[:16]:16s} {label[:34]:34s} {row['build_ms']:9.1f} {row['sah_cost']:9.2f} "
                    f"{row['nodes_per_ray']:9.1f} {row['tris_per_ray']:8.2f} "
                    + " ".join(f"{speeds[b]:14.3f}" for b in backends)
                    + f" {row['bytes_per_triangle']:6.1f} {agree:6.3f}",
                    flush=True,
                )
                if pictures and html_path and label in ("naive", "binned 8"):
                    img, _ = viz.traversal_heatmap(tree, 160, 160, "nodes", vmax=120)
                    pics.append((f"{label}: nodes visited per ray", _png_base64(img)))
            rows += _wide_rows(mesh, rays, sample, t_ref, backends)
            rows += _warp_reference(mesh, rays, sample, t_ref)
            if html_path:
                sections.append(
                    _section(
                        mesh, [r for r in rows if r["mesh"] == mesh.name], pics, pictures, backends
                    )
                )
        except Exception as err:  # reported below, after the writes
            del rows[finished:]
            failed = (index, name, err)
            break
    if json_path:
        with atomic_write(json_path) as f:  # atomic and checked (bvhlab.core.io)
            json.dump(rows, f, indent=1)
    if html_path:
        with atomic_write(html_path) as f:
            f.write(
                "<!doctype html><html><head><meta charset='utf-8'><title>bvhlab compare</title>"
                "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse}"
                "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
                "figure{display:inline-block;margin:0 1em 1em 0}</style></head><body>"
                "<h1>bvhlab build heuristics</h1>" + "".join(sections) + "</body></html>"
            )
    if failed is not None:
        index, name, err = failed
        raise ValueError(
            f"mesh {index + 1} of {len(meshes)} ({name}) failed: {type(err).__name__}: {err}; "
            f"the results of the {index} before it were written"
        ) from err
    return rows


def _wide_rows(mesh, rays, sample, t_ref, backends) -> list[dict]:
    """The binned 8 tree collapsed into each wide layout (bvhlab.wide): build + collapse time,
    the wide tree's SAH cost, wide nodes and triangles per ray, Mr/s, bytes per triangle."""
    from bvhlab import wide
    from bvhlab.oracle import agreement

    tree = build_bvh(mesh, "binned")
    out = []
    for layout in ("bvh4", "bvh8", "cwbvh"):
        w = wide.collapse(tree, layout)
        stats = w.stats()
        hits, visited, tested = wide.intersect(w, rays, counters=True)
        speeds = {}
        for backend in backends:
            try:
                wide.trace(w, rays[:64], backend=backend)  # warm-up
                start = time.perf_counter()
                wide.trace(w, rays, backend=backend)
                speeds[backend] = len(rays) / (time.perf_counter() - start) / 1e6
            except ValueError as err:
                speeds[backend] = float("nan")
                print(f"  ({backend}: {err})")
        row = {
            "mesh": mesh.name,
            "setting": f"binned 8 -> {layout}",
            "build_ms": stats["build_ms"] + stats["collapse_ms"],
            "sah_cost": stats["sah_cost"],
            "nodes_per_ray": float(visited.mean()),
            "tris_per_ray": float(tested.mean()),
            "mrays_per_s": speeds,
            # as for the binary rows: the tree's own arrays, not the triangle records
            "bytes_per_triangle": sum(v for k, v in stats["bytes"].items() if k != "tris")
            / len(mesh),
            "agreement": float(agreement(hits.t[sample], t_ref).mean()),
        }
        out.append(row)
        print(
            f"{mesh.name[:16]:16s} {row['setting'][:34]:34s} {row['build_ms']:9.1f} "
            f"{row['sah_cost']:9.2f} {row['nodes_per_ray']:9.1f} {row['tris_per_ray']:8.2f} "
            + " ".join(f"{speeds[b]:14.3f}" for b in backends)
            + f" {row['bytes_per_triangle']:6.1f} {row['agreement']:6.3f}",
            flush=True,
        )
    return out


def _warp_reference(mesh, rays, sample, t_ref) -> list[dict]:
    """warp's own ``wp.Mesh`` builders, for reference: build time, its CPU query's Mrays/s (one
    thread) and agreement on the same rays (its trees are not bvhlab arrays: no SAH cost)."""
    from bvhlab.lab import peers
    from bvhlab.oracle import agreement

    out = []
    for constructor in ("sah", "median"):
        try:
            start = time.perf_counter()
            prepare = peers.warp_mesh(mesh, "cpu", constructor)
            build_ms = 1e3 * (time.perf_counter() - start)
            run, fetch = prepare(rays)
            run()  # warm-up (compiles the query kernel once)
            start = time.perf_counter()
            run()
            mrays = len(rays) / (time.perf_counter() - start) / 1e6
        except peers.Unavailable:
            return out
        agree = float(agreement(fetch()[sample], t_ref).mean())
        out.append(
            {
                "mesh": mesh.name,
                "setting": f"wp.Mesh {constructor} (reference)",
                "build_ms": build_ms,
                "wp_mesh_cpu_mrays_per_s": mrays,
                "agreement": agree,
            }
        )
        print(
            f"{mesh.name[:16]:16s} {'wp.Mesh ' + constructor + ' (reference)':34s} "
            f"{build_ms:9.1f}   (wp.Mesh query, 1 thread: {mrays:.3f} Mrays/s, agree {agree:.3f})"
        )
    return out


def _section(mesh, rows, pics, pictures, backends) -> str:
    ours = [r for r in rows if "sah_cost" in r]
    cells = "".join(
        f"<tr><td style='text-align:left'>{html.escape(r['setting'])}</td><td>{r['build_ms']:.1f}</td>"
        + (
            f"<td>{r['sah_cost']:.2f}</td><td>{r['nodes_per_ray']:.1f}</td><td>{r['tris_per_ray']:.2f}</td>"
            + "".join(f"<td>{r['mrays_per_s'][b]:.3f}</td>" for b in backends)
            + f"<td>{r['bytes_per_triangle']:.1f}</td><td>{r['agreement']:.3f}</td>"
            if "sah_cost" in r
            else f"<td colspan='99' style='text-align:left'>wp.Mesh CPU query, one thread: "
            f"{r.get('wp_mesh_cpu_mrays_per_s', float('nan')):.3f} Mrays/s</td>"
        )
        + "</tr>"
        for r in rows
    )
    head = (
        "<tr><th>setting</th><th>build ms</th><th>SAH cost</th><th>nodes/ray</th><th>tris/ray</th>"
        + "".join(f"<th>{b} Mrays/s</th>" for b in backends)
        + "<th>bytes/tri</th><th>agree</th></tr>"
    )
    plot1 = _scatter_svg(
        [(r["build_ms"], r["sah_cost"], r["setting"].split(",")[0]) for r in ours],
        "build time (ms, log)",
        "SAH cost",
        logx=True,
    )
    main = backends[-1]
    plot2 = _scatter_svg(
        [
            (r["build_ms"], r["mrays_per_s"][main], r["setting"].split(",")[0])
            for r in ours
            if np.isfinite(r["mrays_per_s"][main])
        ],
        "build time (ms, log)",
        f"{main} Mrays/s",
        logx=True,
    )
    plot3 = _scatter_svg(
        [(r["mrays_per_s"]["numpy"], 1 - r["agreement"], r["setting"].split(",")[0]) for r in ours],
        "numpy Mrays/s",
        "disagreement with the oracle",
    )
    figs = "".join(
        f"<figure><img src='data:image/png;base64,{b64}'><figcaption>{html.escape(c)}"
        f"</figcaption></figure>"
        for c, b64 in pics
    )
    if pictures:
        try:
            import os
            import tempfile

            from bvhlab.lab import viz

            with tempfile.TemporaryDirectory() as d:
                path = os.path.join(d, "levels.png")
                viz.plot_levels(build_bvh(mesh, "binned"), range(0, 5), out=path, size=360)
                with open(path, "rb") as f:
                    b64 = base64.b64encode(f.read()).decode()
            figs += (
                f"<figure><img src='data:image/png;base64,{b64}'><figcaption>binned 8: "
                f"levels 0-4</figcaption></figure>"
            )
        except ImportError:
            figs += "<p>(level view skipped: pyvista is not installed)</p>"
    return (
        f"<h2>{html.escape(mesh.name)} ({len(mesh)} triangles)</h2><table>{head}{cells}</table>"
        f"<h3>build time against SAH cost</h3>{plot1}<h3>trace speed against build time</h3>{plot2}"
        f"<h3>speed against error</h3>{plot3}<h3>pictures</h3>{figs}"
    )
