import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, naive
from bvhlab.cli import main
from bvhlab.lab import viz


def test_heatmap_has_the_counts_and_a_colour_bar():
    tree = binned.build(mesh_named("bunny.obj"))
    img, counts = viz.traversal_heatmap(tree, 64, 48, "nodes")
    assert img.shape == (48, 64 + 48, 3) and counts.shape == (64 * 48,)
    assert img[:, :64].std() > 0.05  # not blank
    bar = img[:, 64 + 8 : 64 + 20].mean(axis=(1, 2))
    assert bar[0] > bar[-1]  # bright at the top, dark at the bottom
    with pytest.raises(ValueError, match="what"):
        viz.traversal_heatmap(tree, 8, 8, "leaves")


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
