"""``bvhlab compare MESH... --metrics``: which tree-quality metric predicts traversal cost?

For every builder of the report (:data:`SETTINGS`) and layout, on every mesh, the metrics of
:mod:`bvhlab.metrics` (SAH, EPO, the SAH-EPO blend, the ray-distribution cost to the closest
hit and to the ray's end, LCV) beside the measured costs of two ray sets, primary rays from the
default camera and incoherent rays through the mesh (:func:`bvhlab.lab.raysets.incoherent_rays`):
nodes visited and triangles tested per ray (the numpy traversal's counters), their sum (the
*count cost*, the quantity the cost model predicts), and the time per ray on each backend.

Per metric, ray set and measured cost (count cost and each backend's time): the Spearman rank
correlation within each (mesh, layout) group, averaged over the groups (how well the metric
orders the trees of one scene), and, pooled over all groups after dividing metric and cost by
their group's mean (so scenes of different size share one scale), Spearman's rho, Pearson's r
and the least-squares line. The page draws one figure per metric: normalised metric against
normalised count cost, a marker per builder, the fit line, r in the legend.

Runs like :mod:`bvhlab.lab.compare`: the untimed work (builds, metrics, counters) one job a
cell through joblib (``n_jobs`` workers), then the timings one cell at a time in this process.
Every layout of a (mesh, builder) is collapsed from one binary build, with the per-triangle
leaf cost (``leaf_block=1, max_leaf=3``: the metrics count triangles); EPO is computed by the
warp kernel on the CPU by default (:data:`EPO_BACKENDS`). Runs made apart (a large mesh beside
the small ones, say) become one study with :func:`combine`
(``python -m bvhlab.lab.metric_study A.json B.json --json J --html H``).
"""

from __future__ import annotations

import functools
import html
import json
import logging
import os
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from tqdm.auto import tqdm

from bvhlab import metrics, wide
from bvhlab.builders import build_bvh
from bvhlab.core.io import write_text
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.lab import plots, raysets
from bvhlab.trace import trace

log = logging.getLogger(__name__)

#: Metrics of a tree, in report order: key -> (label, depends on the ray set?).
METRICS = {
    "sah": ("SAH cost", False),
    "epo": ("EPO cost", False),
    "sah_epo": (f"SAH-EPO blend (w = {metrics.W_EPO})", False),
    "rd": ("ray-distribution cost, to the hit", True),
    "rd_full": ("ray-distribution cost, whole ray", True),
    "lcv": ("leaf count variability", True),
}
#: The ray sets: primary rays from the default camera, incoherent rays through the mesh.
RAY_SETS = ("primary", "incoherent")
#: Timings are the best of this many runs after a warm-up.
TIMING_REPEATS = 3


@dataclass(frozen=True)
class Setting:
    """A builder with its options (one tree per mesh); ``max_triangles``: skipped on larger
    meshes (a build too slow for the study there)."""

    label: str
    method: str
    bins: int | None = None
    optimize: bool = False
    max_triangles: int | None = None


#: Meshes above this many triangles skip SBVH and the reinsertion optimiser: their numpy
#: builds take many minutes there (SBVH's per-node spatial bins, reinsertion's rounds over
#: every node), longer than the rest of a mesh's cells together.
LARGE_MESH = 200_000

#: Every builder of the study: the article builders, binned 4 to 32 bins, SBVH, the reinsertion
#: optimiser on binned 8, LBVH and PLOC.
SETTINGS = (
    Setting("naive", "naive"),
    Setting("sah (full sweep)", "sah"),
    *(Setting(f"binned {b}", "binned", b) for b in (4, 8, 16, 32)),
    Setting("sbvh", "sbvh", max_triangles=LARGE_MESH),
    Setting("binned 8 + reinsertion", "binned", 8, optimize=True, max_triangles=LARGE_MESH),
    Setting("lbvh", "lbvh"),
    Setting("ploc", "ploc"),
)


def settings_named(labels: Sequence[str] | None) -> tuple[Setting, ...]:
    """The :data:`SETTINGS` of these labels, in the study's order (None: all of them)."""
    if labels is None:
        return SETTINGS
    known = {s.label: s for s in SETTINGS}
    unknown = [label for label in labels if label not in known]
    if unknown:
        raise ValueError(
            f"unknown builder {unknown[0]!r}; choose from {', '.join(map(repr, known))}"
        )
    return tuple(s for s in SETTINGS if s.label in set(labels))


#: Where the EPO areas are computed: the warp kernel on the CPU (:mod:`bvhlab.kernels.metrics`,
#: the same areas as the numpy reference, orders of magnitude sooner on large trees), or
#: ``"numpy"`` (:func:`bvhlab.metrics.epo_areas`).
EPO_BACKENDS = ("warp-cpu", "warp-cuda", "numpy")


@functools.lru_cache(maxsize=16)
def _mesh(name: str):
    return load(name)


def ray_sets(mesh, size: int) -> dict[str, Rays]:
    """``{"primary": size x size camera rays, "incoherent": size * size rays}``."""
    return {
        "primary": Rays.looking_at(mesh.bounds, size, size),
        "incoherent": raysets.incoherent_rays(mesh, size * size, seed=0),
    }


@functools.lru_cache(maxsize=512)
def _cached_tree(name: str, setting: Setting, layout: str):
    """Trees are deterministic: with ``n_jobs=1`` the timed pass reuses the untimed pass's, and
    every layout collapses the one binary build."""
    if layout == "bvh2":
        return _binary_tree(_mesh(name), setting)
    # the per-triangle leaf cost (bvh4's default counts blocks of four, what its vector kernel
    # tests at once): the metrics and the count cost count triangles, so the collapse does too
    return wide.collapse(_cached_tree(name, setting, "bvh2"), layout, leaf_block=1, max_leaf=3)


def _binary_tree(mesh, setting: Setting):
    params = {} if setting.bins is None else {"bins": setting.bins}
    if setting.optimize:
        params["optimize"] = True
    return build_bvh(mesh, setting.method, **params)


def _epo_areas(tree, backend: str) -> np.ndarray:
    if backend == "numpy":
        return metrics.epo_areas(tree)
    from bvhlab.backends import warp_metrics

    return warp_metrics.epo_areas(tree, backend=backend)


def untimed_cell(
    name: str, setting: Setting, layout: str, size: int, epo_backend: str = "warp-cpu"
) -> dict | None:
    """Metrics and counters of one (mesh, setting, layout); None where the layout cannot hold
    the tree (a wide collapse of a tree with spatial splits) or the mesh is over the setting's
    ``max_triangles``."""
    mesh = _mesh(name)
    if setting.max_triangles is not None and len(mesh) > setting.max_triangles:
        log.warning(
            "%s, %s: skipped (%d triangles, more than its %d)",
            name, setting.label, len(mesh), setting.max_triangles,
        )  # fmt: skip
        return None
    try:
        tree = _cached_tree(name, setting, layout)
    except (ValueError, AssertionError) as err:
        log.warning("%s, %s, %s: skipped (%s)", name, setting.label, layout, err)
        return None
    start = time.perf_counter()
    areas = _epo_areas(tree, epo_backend)
    epo_seconds = time.perf_counter() - start
    values = metrics.tree_metrics(tree, ray_sets(mesh, size), areas=areas)
    return {
        "mesh": mesh.name,
        "source": name,
        "setting": setting.label,
        "layout": layout,
        "triangles": len(mesh),
        **values,
        "metrics_seconds": time.perf_counter() - start,
        "epo_seconds": epo_seconds,
        "epo_backend": epo_backend,
        "cell_host": socket.gethostname(),
    }


def timed_cell(name: str, setting: Setting, layout: str, size: int, backends) -> dict:
    """Nanoseconds per ray of each ray set on each backend (best of :data:`TIMING_REPEATS`)."""
    mesh = _mesh(name)
    tree = _cached_tree(name, setting, layout)
    out = {}
    for set_name, rays in ray_sets(mesh, size).items():
        for backend in backends:
            try:
                trace(tree, rays[:64], backend=backend)  # warm-up (compiles a kernel once)
                best = np.inf
                for _ in range(TIMING_REPEATS):
                    start = time.perf_counter()
                    trace(tree, rays, backend=backend)
                    best = min(best, time.perf_counter() - start)
                out[f"ns_{backend}_{set_name}"] = 1e9 * best / len(rays)
            except ValueError as err:  # a backend this machine lacks
                log.warning("%s on %s: %s", backend, name, err)
                out[f"ns_{backend}_{set_name}"] = float("nan")
    return out


def run(
    meshes: Sequence[str],
    *,
    size: int = 64,
    layouts: Sequence[str] = ("bvh2",),
    backends: Sequence[str] = ("numpy", "warp-cpu"),
    json_path: str | os.PathLike | None = None,
    html_path: str | os.PathLike | None = None,
    n_jobs: int = 1,
    timings: bool = True,
    settings: Sequence[Setting] | None = None,
    progress: bool = True,
    epo_backend: str = "warp-cpu",
) -> dict:
    """The study on ``meshes``; returns ``{"rows", "correlations", "best"}`` (also the JSON).

    Parameters
    ----------
    meshes : list of str
        What :func:`bvhlab.load` takes.
    size : int
        ``size`` x ``size`` primary rays and as many incoherent rays per mesh.
    layouts : list of str
        ``"bvh2"`` (the binary tree) and any of :data:`bvhlab.wide.LAYOUTS`.
    backends : list of str
        Timed backends (time per ray).
    json_path, html_path : path, optional
    n_jobs : int
        joblib workers for the untimed pass (-1: every core).
    timings : bool
        Time each cell (else only the count costs are measured).
    settings : list of Setting, optional
        The trees (default :data:`SETTINGS`).
    epo_backend : str
        One of :data:`EPO_BACKENDS`: where the EPO areas are computed.
    """
    from joblib import Parallel, delayed

    if size < 1:
        raise ValueError(f"size must be at least 1, got {size}")
    layouts = tuple(dict.fromkeys(layouts or ("bvh2",)))
    for layout in layouts:
        if layout not in wide.LAYOUTS:
            raise ValueError(f"unknown layout {layout!r}; choose from {', '.join(wide.LAYOUTS)}")
    backends = tuple(backends) if timings else ()
    if epo_backend not in EPO_BACKENDS:
        raise ValueError(f"epo_backend must be one of {EPO_BACKENDS}, got {epo_backend!r}")
    _cached_tree.cache_clear()
    settings = SETTINGS if settings is None else tuple(settings)
    cells = [(m, s, lay) for m in meshes for s in settings for lay in layouts]
    jobs = [delayed(untimed_cell)(m, s, lay, size, epo_backend) for m, s, lay in cells]
    runner = Parallel(n_jobs=n_jobs, return_as="generator")
    untimed = list(tqdm(runner(jobs), total=len(jobs), desc="metrics", disable=not progress))
    rows = []
    for (m, s, lay), row in zip(cells, tqdm(untimed, desc="timings", disable=not progress)):
        if row is None:
            continue
        if backends:
            row.update(timed_cell(m, s, lay, size, backends))
        rows.append({**row, "host": socket.gethostname()})
    _cached_tree.cache_clear()
    return summarise(rows, backends, json_path=json_path, html_path=html_path)


def summarise(rows: Sequence[dict], backends: Sequence[str] = (), *, json_path=None,
              html_path=None) -> dict:  # fmt: skip
    """``{"rows", "correlations", "best"}`` of finished rows (written to ``json_path`` and
    ``html_path`` when given): the correlations with the count cost and each backend's time."""
    rows = list(rows)
    targets = ["cost"] + [f"ns_{b}" for b in backends]
    table = correlations(rows, targets)
    result = {"rows": rows, "correlations": table, "best": best_metrics(table)}
    if json_path:
        write_text(json_path, json.dumps(result, indent=1, default=float))
    if html_path:
        write_text(html_path, report_page(result))
    return result


def combine(paths: Sequence[str | os.PathLike], *, json_path=None, html_path=None) -> dict:
    """One study of the rows of several earlier runs' JSON files (meshes run apart, say a large
    one beside the small ones): the rows concatenated, the correlations computed afresh over
    all of them, with the timed backends every file has."""
    rows, backends = [], None
    for path in paths:
        with open(path, encoding="utf-8") as f:
            found = json.load(f)["rows"]
        rows += found
        timed = {k[3 : -len("_primary")] for r in found for k in r
                 if k.startswith("ns_") and k.endswith("_primary")}  # fmt: skip
        backends = timed if backends is None else backends & timed
    return summarise(rows, sorted(backends or ()), json_path=json_path, html_path=html_path)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m bvhlab.lab.metric_study A.json B.json --json J --html H``: :func:`combine`,
    printing the table and the best metric as ``bvhlab compare --metrics`` does."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m bvhlab.lab.metric_study", description=combine.__doc__
    )
    p.add_argument("inputs", nargs="+", help="JSON files of bvhlab compare --metrics")
    p.add_argument("--json", default=None)
    p.add_argument("--html", default=None)
    args = p.parse_args(argv)
    result = combine(args.inputs, json_path=args.json, html_path=args.html)
    rows = result["rows"]
    print(format_table(result["correlations"]))
    for key, metric in result["best"].items():
        print(f"best predictor of {key}: {metric}")
    for layout in dict.fromkeys(r["layout"] for r in rows):
        print(f"\n{layout} trees only:")
        print(format_table(correlations([r for r in rows if r["layout"] == layout])))
    for ray_set, tally in disagreements(rows).items():
        print(
            f"{ray_set} rays: {tally['pairs']} pairs of trees that SAH and EPO order oppositely;"
            f" the count cost sides with SAH in {tally['sah']}, with EPO in {tally['epo']}"
        )
    print("\nsbvh against binned 8 (binary trees): relative change")
    for c in changes(rows):
        print("  " + " ".join(f"{k} {v:+.1%}" if k != "mesh" else v for k, v in c.items()))
    return 0


def _metric_key(metric: str, ray_set: str) -> str:
    return f"{metric}_{ray_set}" if METRICS[metric][1] else metric


def correlations(rows: Sequence[dict], targets: Sequence[str] = ("cost",)) -> list[dict]:
    """Per ray set, measured target and metric: the mean within-group Spearman rho over the
    (mesh, layout) groups of at least three trees, and the pooled Spearman rho, Pearson r and
    line ``y = slope x + intercept`` of the group-mean-normalised values."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["mesh"], r["layout"]), []).append(r)
    out = []
    for ray_set in RAY_SETS:
        for target in targets:
            y_key = f"{target}_{ray_set}"
            for metric in METRICS:
                x_key = _metric_key(metric, ray_set)
                within, xs, ys = [], [], []
                for group in groups.values():
                    g = [r for r in group if np.isfinite(r.get(y_key, np.nan))]
                    if len(g) < 3 or x_key not in g[0]:
                        continue
                    x = np.array([r[x_key] for r in g], np.float64)
                    y = np.array([r[y_key] for r in g], np.float64)
                    rho = metrics.spearman(x, y)
                    if np.isfinite(rho):
                        within.append(rho)
                    if x.mean() > 0 and y.mean() > 0:
                        xs.append(x / x.mean())
                        ys.append(y / y.mean())
                if not xs:
                    continue
                x, y = np.concatenate(xs), np.concatenate(ys)
                slope, intercept, r = metrics.linear_fit(x, y)
                out.append(
                    {
                        "rays": ray_set,
                        "target": target,
                        "metric": metric,
                        "spearman_within": float(np.mean(within)) if within else float("nan"),
                        "groups": len(within),
                        "spearman_pooled": metrics.spearman(x, y),
                        "pearson_pooled": r,
                        "slope": slope,
                        "intercept": intercept,
                        "points": len(x),
                    }
                )
    return out


def best_metrics(table: Sequence[dict]) -> dict:
    """``"<rays>/<target>" -> metric`` with the highest mean within-group Spearman rho."""
    best: dict = {}
    for row in table:
        key = f"{row['rays']}/{row['target']}"
        score = row["spearman_within"]
        if np.isfinite(score) and (key not in best or score > best[key][1]):
            best[key] = (row["metric"], score)
    return {k: v[0] for k, v in best.items()}


def format_table(table: Sequence[dict]) -> str:
    """The correlation table as fixed-width text (what the command prints)."""
    lines = [
        f"{'rays':10s} {'measured':16s} {'metric':10s} {'rho within':>10s} {'groups':>6s} "
        f"{'rho pooled':>10s} {'r pooled':>8s} {'slope':>7s}"
    ]
    for r in table:
        lines.append(
            f"{r['rays']:10s} {r['target']:16s} {r['metric']:10s} {r['spearman_within']:10.3f} "
            f"{r['groups']:6d} {r['spearman_pooled']:10.3f} {r['pearson_pooled']:8.3f} "
            f"{r['slope']:7.3f}"
        )
    return "\n".join(lines)


def disagreements(rows: Sequence[dict], first: str = "sah", second: str = "epo") -> dict:
    """Pairs of trees of one (mesh, layout) that two metrics order oppositely, and which metric
    the measured count cost sides with: ``{ray set: {"pairs", first, second}}``.

    The paper's question in numbers: where EPO and SAH disagree about which of two trees is
    better, is EPO the one the traversal agrees with? Pairs whose count costs are equal count
    for neither.
    """
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["mesh"], r["layout"]), []).append(r)
    out = {}
    for ray_set in RAY_SETS:
        tally = {"pairs": 0, first: 0, second: 0}
        for group in groups.values():
            x = np.array([r[_metric_key(first, ray_set)] for r in group], np.float64)
            y = np.array([r[_metric_key(second, ray_set)] for r in group], np.float64)
            c = np.array([r[f"cost_{ray_set}"] for r in group], np.float64)
            i, j = np.triu_indices(len(group), 1)
            dx, dy, dc = x[i] - x[j], y[i] - y[j], c[i] - c[j]
            opposite = (dx * dy < 0) & (dc != 0)
            tally["pairs"] += int(opposite.sum())
            tally[first] += int((opposite & (dx * dc > 0)).sum())
            tally[second] += int((opposite & (dy * dc > 0)).sum())
        out[ray_set] = tally
    return out


def changes(rows: Sequence[dict], setting: str = "sbvh", against: str = "binned 8") -> list[dict]:
    """Per mesh (binary trees): the relative change of SAH, EPO and each ray set's count cost
    from the ``against`` tree to the ``setting`` tree (``0.05`` is 5% more)."""
    keys = ["sah", "epo", *(f"cost_{s}" for s in RAY_SETS)]
    found = {(r["mesh"], r["setting"]): r for r in rows if r["layout"] == "bvh2"}
    out = []
    for mesh in dict.fromkeys(r["mesh"] for r in rows):
        a, b = found.get((mesh, against)), found.get((mesh, setting))
        if a is None or b is None:
            continue
        out.append({"mesh": mesh, **{k: (b[k] / a[k] - 1.0) if a[k] else 0.0 for k in keys}})
    return out


def format_rows(rows: Sequence[dict]) -> str:
    """Every tree's metrics beside its measured count costs, as fixed-width text."""
    head = f"{'mesh':14s} {'setting':24s} {'layout':6s} {'SAH':>7s} {'EPO':>7s} {'SAH-EPO':>7s}"
    for s in RAY_SETS:
        head += f" {'rd ' + s[:4]:>8s} {'lcv ' + s[:4]:>8s} {'cost ' + s[:4]:>9s}"
    lines = [head]
    for r in rows:
        line = (
            f"{r['mesh'][:14]:14s} {r['setting'][:24]:24s} {r['layout']:6s} {r['sah']:7.2f} "
            f"{r['epo']:7.2f} {r['sah_epo']:7.2f}"
        )
        for s in RAY_SETS:
            line += f" {r[f'rd_{s}']:8.2f} {r[f'lcv_{s}']:8.2f} {r[f'cost_{s}']:9.2f}"
        lines.append(line)
    return "\n".join(lines)


def plot_metric(rows: Sequence[dict], table: Sequence[dict], metric: str, style: dict):
    """Normalised ``metric`` against normalised count cost, a panel per ray set."""
    panels = []
    for ray_set in RAY_SETS:
        x_key, y_key = _metric_key(metric, ray_set), f"cost_{ray_set}"
        points = []
        groups: dict = {}
        for r in rows:
            groups.setdefault((r["mesh"], r["layout"]), []).append(r)
        for group in groups.values():
            x = np.array([r[x_key] for r in group], np.float64)
            y = np.array([r[y_key] for r in group], np.float64)
            if len(group) < 2 or x.mean() <= 0 or y.mean() <= 0:
                continue
            points += [
                (xi / x.mean(), yi / y.mean(), r["setting"]) for xi, yi, r in zip(x, y, group)
            ]
        fit = next(
            (
                t
                for t in table
                if (t["rays"], t["target"], t["metric"]) == (ray_set, "cost", metric)
            ),
            None,
        )
        line = None if fit is None else (fit["slope"], fit["intercept"], fit["pearson_pooled"],
                                         fit["spearman_within"])  # fmt: skip
        panels.append((f"{ray_set} rays", points, line))
    return plots.fit_scatter(
        panels,
        xlabel=f"{METRICS[metric][0]} / mean of its scene",
        ylabel="count cost per ray / mean of its scene",
        style=style,
    )


def report_page(result: dict) -> str:
    """The study's self-contained HTML page: the correlation table, the best metric per ray
    set and measure, a figure per metric (inline SVG) and every tree's row."""
    rows, table = result["rows"], result["correlations"]
    style = plots.styles([r["setting"] for r in rows])
    head = "".join(
        f"<th>{h}</th>"
        for h in (
            "rays",
            "measured",
            "metric",
            "Spearman within (mean)",
            "groups",
            "Spearman pooled",
            "Pearson pooled",
            "slope",
            "intercept",
        )  # fmt: skip
    )
    body = "\n".join(
        "<tr>"
        + "".join(
            f"<td>{html.escape(str(v))}</td>"
            for v in (t["rays"], t["target"], METRICS[t["metric"]][0])
        )
        + f"<td>{t['spearman_within']:.3f}</td><td>{t['groups']}</td>"
        + f"<td>{t['spearman_pooled']:.3f}</td><td>{t['pearson_pooled']:.3f}</td>"
        + f"<td>{t['slope']:.3f}</td><td>{t['intercept']:.3f}</td></tr>"
        for t in table
    )
    best = "".join(
        f"<li>{html.escape(k)}: {html.escape(METRICS[v][0])}</li>"
        for k, v in result["best"].items()
    )
    figures = ""
    for metric in METRICS:
        try:
            fig = plot_metric(rows, table, metric, style)
        except ValueError:  # no points
            continue
        svg = plots.figure_bytes(fig, "svg").decode("utf-8")
        figures += (
            f'<figure data-plot="metric-{metric}">{svg[svg.index("<svg") :]}<figcaption>'
            f"{html.escape(METRICS[metric][0])} against the measured count cost (nodes + "
            "triangles per ray), each divided by its scene's mean; the line is the least-squares "
            "fit over all scenes, r its Pearson correlation, rho the mean Spearman rank "
            "correlation within a scene.</figcaption></figure>\n"
        )
    keys = ["mesh", "setting", "layout", "sah", "epo", "sah_epo"]
    keys += [k for k in (rows[0] if rows else {}) if k.split("_")[-1] in RAY_SETS]
    row_head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    row_body = "\n".join(
        "<tr>"
        + "".join(
            f"<td>{html.escape(format(r[k], '.3f') if isinstance(r[k], float) else str(r[k]))}</td>"
            for k in keys
        )
        + "</tr>"
        for r in rows
    )
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>bvhlab compare --metrics</title>
<style>
body{{font-family:sans-serif;margin:2em;max-width:1400px}}
table{{border-collapse:collapse;margin-bottom:1em;font-size:90%}}
td,th{{border:1px solid #ccc;padding:2px 6px;text-align:right}}
figure{{display:inline-block;vertical-align:top;margin:0 1.5em 1.5em 0}}
figure svg{{max-width:100%;height:auto}} figcaption{{max-width:44em;font-size:90%;color:#333}}
</style></head><body>
<h1>Which metric predicts traversal cost?</h1>
<h2>Best metric (highest mean Spearman rho within a scene)</h2><ul>{best}</ul>
<h2>Correlations</h2><table data-table="correlations"><tr>{head}</tr>
{body}</table>
{figures}
<h2>Every tree</h2><table data-table="rows"><tr>{row_head}</tr>
{row_body}</table>
</body></html>
"""


if __name__ == "__main__":
    raise SystemExit(main())
