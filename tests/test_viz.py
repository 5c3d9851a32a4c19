import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, naive
from bvhlab.cli import main
from bvhlab.lab import plots, viz


def test_heatmap_has_the_counts_and_a_labelled_colour_bar():
    tree = binned.build(mesh_named("bunny.obj"))
    img, counts = viz.traversal_heatmap(tree, 64, 48, "nodes", vmax=40)
    assert counts.shape == (64 * 48,) and counts.max() > 40
    assert img.ndim == 3 and img.shape[2] == 3 and img.shape[1] > img.shape[0]
    assert img.std() > 0.05  # not blank
    fig = viz.heatmap_figure(counts, 64, 48, vmax=40, label=viz.MEASURES["nodes"])
    picture, bar = fig.axes
    assert picture.images[0].get_array().shape == (48, 64)
    assert bar.get_ylabel() == "nodes visited per ray"
    assert bar.get_ylim() == (0.0, 40.0)
    labels = [t.get_text() for t in bar.get_yticklabels()]
    assert labels[0] == "0" and labels[-1] == "40"  # the range, labelled at both ends
    top = picture.images[0].cmap(1.0)[:3]
    assert sum(top) > sum(picture.images[0].cmap(0.0)[:3])  # bright means many
    with pytest.raises(ValueError, match="what"):
        viz.traversal_heatmap(tree, 8, 8, "leaves")
    with pytest.raises(ValueError, match="shape"):
        viz.heatmap_figure(counts[:-1], 64, 48)


def test_log_ticks_are_round_numbers():
    assert plots.log_ticks(4.11, 30.1) == [5.0, 10.0, 20.0]
    assert plots.log_ticks(0.3, 2000) == [1, 10, 100, 1000]
    assert plots.log_ticks(0.3, 60) == [0.5, 1, 2, 5, 10, 20, 50]
    assert plots.log_ticks(1e-3, 1e4) == [1e-3, 1e-2, 0.1, 1, 10, 100, 1000, 1e4]
    narrow = plots.log_ticks(4.11, 4.9)
    assert len(narrow) >= 2 and all(len(plots.format_tick(t)) <= 4 for t in narrow)
    with pytest.raises(ValueError):
        plots.log_ticks(0, 1)


def test_pareto_front_on_a_hand_made_set():
    #        a  b  c  d   e   f (nan)  g (ties with c)
    x = [1, 2, 3, 4, 5, np.nan, 3]
    y = [9, 5, 6, 1, 1, 0, 4]
    # a: best x; b beats c and g ties c in x with a smaller y; d beats e (same y, smaller x)
    assert plots.pareto_front(x, y).tolist() == [0, 1, 6, 3]
    # larger y is better: only the points no one beats in (small x, large y) remain
    assert plots.pareto_front(x, y, minimize_y=False).tolist() == [0]
    assert plots.pareto_front(x, y, minimize_x=False, minimize_y=False).tolist() == [4, 2, 0]
    assert plots.pareto_front([], []).tolist() == []
    with pytest.raises(ValueError):
        plots.pareto_front([1, 2], [1])


def test_scatter_gives_every_series_its_own_colour_and_marker(tmp_path):
    names = [f"setting {i}" for i in range(9)]
    style = plots.styles(names + names[:2])
    assert list(style) == names
    assert len({c for c, _ in style.values()}) == len({m for _, m in style.values()}) == 9
    fig = plots.scatter(
        [("", [(1.0 + i, 10.0 - i, n, "") for i, n in enumerate(names)])],
        xlabel="build ms",
        ylabel="SAH cost",
        log_x=True,
        front=(True, True),
    )
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == [*names, "Pareto front"]
    ax = fig.axes[0]
    colours = {tuple(c.get_facecolors()[0]) for c in ax.collections if len(c.get_facecolors())}
    assert len(colours) == 9
    assert ax.get_xscale() == "log"
    assert all(len(t.get_text()) <= 4 for t in ax.get_xticklabels())
    plots.save(fig, tmp_path / "s.svg")
    plots.save(fig, tmp_path / "s.png")
    assert "setting 8" in (tmp_path / "s.svg").read_text()
    assert (tmp_path / "s.png").read_bytes()[:4] == b"\x89PNG"


def test_better_trees_visit_fewer_nodes():
    mesh = mesh_named("armadillo.tri")
    _, naive_counts = viz.traversal_heatmap(naive.build(mesh), 48, 48, "tris")
    _, binned_counts = viz.traversal_heatmap(binned.build(mesh), 48, 48, "tris")
    assert binned_counts.mean() < naive_counts.mean()


def test_level_lines_have_twelve_edges_per_box():
    pytest.importorskip("pyvista", reason="pyvista is not installed")
    tree = binned.build(mesh_named("bunny.obj"))
    depth = tree.depths()
    for d in (0, 3, 7):
        lines = viz.level_lines(tree, [d])
        assert lines.n_cells == 12 * int((depth == d).sum())
        assert set(np.unique(lines.cell_data["depth"])) == {d}


def test_level_view_writes_a_picture_headless(tmp_path):
    pytest.importorskip("pyvista", reason="pyvista is not installed")
    from bvhlab.core.image import read_image

    out = tmp_path / "levels.png"
    assert (
        main(
            [
                "viz",
                "icosphere:2000",
                "levels",
                "--depths",
                "0:4",
                "--size",
                "160",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    img = read_image(out)
    assert img.shape[:2] == (160, 160) and img.std() > 0.02


def test_single_ray_visits_and_views_of_leaves_and_tlas(tmp_path):
    pytest.importorskip("pyvista", reason="pyvista is not installed")
    from bvhlab import tlas, traverse
    from bvhlab.core.rays import Rays
    from bvhlab.scenes import worlds

    tree = binned.build(mesh_named("bunny.obj"))
    rays = Rays.looking_at(tree.mesh.bounds, 8, 8)
    visits = traverse.visited_nodes(tree, rays)
    counted = traverse.intersect(tree, rays, counters=True).nodes_visited
    assert [len(v) for v in visits] == list(counted)
    assert all(v[0] == 0 for v in visits if len(v))  # every walk starts at the root
    lines = viz.level_lines(tree, nodes=visits[27])
    assert lines.n_cells == 12 * len(set(visits[27].tolist()))
    leaves = viz.level_lines(tree, leaves_only=True)
    assert leaves.n_cells == 12 * int((tree.nodes["tri_count"] > 0).sum())
    top = tlas.build(worlds.article6(0.0, count=16, mesh="icosphere:200"))
    viz.plot_levels(top, out=str(tmp_path / "tlas.png"), size=96)
    assert (tmp_path / "tlas.png").stat().st_size > 0


def test_level_view_fits_its_frame():
    pytest.importorskip("pyvista", reason="pyvista is not installed")
    tree = binned.build(mesh_named("bunny.obj"))
    image = viz.levels_image(tree, range(0, 5), size=(200, 160))
    assert image.shape == (160, 200, 3) and image.dtype == np.uint8
    drawn = (image < 250).any(axis=2)  # anything not the white background
    assert drawn.sum() > 0.05 * drawn.size
    border = np.concatenate([drawn[:3].ravel(), drawn[-3:].ravel(), drawn[:, :3].ravel()])
    assert not border.any()  # the root box stays inside the top, bottom and left edges
    # and left of the depth bar's strip, which starts at 84% of the width
    assert not drawn[:, int(0.80 * 200) : int(0.84 * 200)].any()
