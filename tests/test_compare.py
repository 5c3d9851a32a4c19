import json
import re

import numpy as np
import pytest
from matplotlib.colors import to_hex

from bvhlab.cli import main
from bvhlab.lab import compare, plots

ROW_KEYS = {
    "mesh",
    "setting",
    "build_ms",
    "sah_cost",
    "nodes_per_ray",
    "tris_per_ray",
    "mrays_per_s",
    "bytes_per_triangle",
    "agreement",
    "max_rel_t_error",
    "host",
    "cell_host",
    "versions",
}


def test_compare_report_has_every_field_and_one_figure_per_plot_kind(tmp_path):
    out_json, out_html = tmp_path / "c.json", tmp_path / "c.html"
    argv = ["compare", "icosphere:2000", "--size", "32", "--frames", "2"]
    assert main([*argv, "--json", str(out_json), "--html", str(out_html)]) == 0
    rows = json.loads(out_json.read_text())
    ours = [r for r in rows if "sah_cost" in r]
    assert [r["setting"] for r in ours] == [s.label for s in compare.settings(2)]
    for r in ours:
        assert set(r) >= ROW_KEYS
        assert r["agreement"] == 1.0
        assert set(r["mrays_per_s"]) == set(r["max_rel_t_error"]) == {"numpy", "warp-cpu"}
        assert r["versions"]["numpy"] == np.__version__ and r["host"]
    page = out_html.read_text()
    kinds = re.findall(r'<figure data-plot="([a-z-]+)">', page)
    assert sorted(kinds) == sorted(["build-sah", "speed-sah", "speed-error", "heatmap", "levels"])
    assert page.count("<svg") == 3  # the three plots, inline
    assert page.count("data:image/png;base64,") == 2  # heat maps and level view
    assert "<?xml" not in page and "<!DOCTYPE svg" not in page
    for r in ours:  # every setting is named in the legends
        assert re.sub("&", "&amp;", r["setting"]) in page


def _rows(points):
    """Hand-made rows: (setting, build ms, SAH cost, Mrays/s)."""
    return [
        {
            "setting": name,
            "build_ms": ms,
            "sah_cost": cost,
            "mrays_per_s": {"numpy": speed},
            "max_rel_t_error": {"numpy": 1e-7},
        }
        for name, ms, cost, speed in points
    ]


HAND_MADE = [
    ("a", 1.0, 40.0, 1.0),  # fastest build
    ("b", 2.0, 35.0, 3.0),
    ("c", 3.0, 36.0, 2.0),  # beaten by b in both
    ("d", 4.0, 30.0, 2.5),  # cheapest tree
    ("e", 5.0, 30.0, 4.0),  # as cheap as d, slower build, fastest trace
    ("f", 8.0, 33.0, 3.5),
]


def test_pareto_fronts_of_the_page_on_a_hand_made_set():
    rows = _rows(HAND_MADE)
    style = plots.styles([r["setting"] for r in rows])
    build = compare.plot_build_against_sah(rows, style)
    (front,) = build.axes[0].lines
    assert front.get_xdata().tolist() == [1.0, 2.0, 4.0]  # a, b, d: build time against cost
    assert front.get_ydata().tolist() == [40.0, 35.0, 30.0]
    speed = compare.plot_speed_against_sah(rows, ["numpy"], style)
    (front,) = speed.axes[0].lines
    # low cost and high speed: e (30, 4.0) beats d, and nothing else is cheaper than e or faster
    assert front.get_xdata().tolist() == [30.0]
    assert front.get_ydata().tolist() == [4.0]
    assert plots.pareto_front(
        [r["sah_cost"] for r in rows], [r["build_ms"] for r in rows]
    ).tolist() == [3, 1, 0]


def test_every_setting_has_its_own_colour_and_marker_on_every_plot():
    labels = [s.label for s in compare.settings(5)] + ["wp.Mesh sah (reference)"]
    rows = _rows([(name, 1.0 + i, 30.0 + i, 1.0 + i) for i, name in enumerate(labels)])
    rows[-1] = {
        "setting": labels[-1],
        "build_ms": 1.0,
        "wp_mesh_cpu_mrays_per_s": 2.0,
        "max_rel_t_error": {"wp.Mesh query": 2e-7},
    }
    style = plots.styles(labels)
    assert len({c for c, _ in style.values()}) == len({m for _, m in style.values()}) == len(labels)
    for fig, shown in (
        (compare.plot_build_against_sah(rows, style), labels[:-1]),  # wp.Mesh has no SAH cost
        (compare.plot_speed_against_sah(rows, ["numpy"], style), labels[:-1]),
        (compare.plot_speed_against_error(rows, ["numpy"], style), labels),
    ):
        colours = [
            tuple(c.get_facecolors()[0][:3])
            for c in fig.axes[0].collections
            if len(c.get_facecolors())
        ]  # not the front's rings
        assert len(set(colours)) == len(colours) == len(shown)  # one point a setting, distinct
        wanted = [plots.COLOURS[labels.index(name)] for name in shown]
        assert [to_hex(c) for c in colours] == wanted  # the page's one style, plot after plot
        named = [t.get_text() for t in fig.legends[0].get_texts()]
        assert [n for n in named if n in labels] == shown


def test_the_grid_on_joblib_workers_and_on_a_dask_cluster_gives_the_serial_rows():
    distributed = pytest.importorskip(
        "dask.distributed", reason="dask[distributed] is not installed"
    )
    options = dict(
        size=16,
        refit_frames=2,
        backends=("numpy",),
        pictures=False,
        warp_references=False,
        progress=False,
    )
    meshes = ["icosphere:300", "terrain:200"]
    serial = compare.run(meshes, **options)
    assert len(serial) == 2 * len(compare.settings(2))
    assert {r["mesh"] for r in serial} == set(meshes)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        on_dask = compare.run(meshes, scheduler=cluster.scheduler_address, **options)
    assert compare.without_timings(on_dask) == compare.without_timings(serial)
    assert all(set(r) >= ROW_KEYS for r in on_dask)
    two_jobs = compare.run(meshes, n_jobs=2, **options)
    assert compare.without_timings(two_jobs) == compare.without_timings(serial)
