"""The teaching functions the tutorials use: root level, the split-policy hook, plane costs, bins."""

import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, build, naive, sah
from bvhlab.core import bvh as bvh_module
from bvhlab.core.shapes import make as make_shape


def _mesh():
    return mesh_named("spiky:500")


def test_root_level_holds_every_triangle():
    mesh = _mesh()
    level = build.root_level(mesh)
    assert level.depth == 0 and list(level.count) == [len(mesh)]
    assert np.array_equal(np.sort(level.tri), np.arange(len(mesh)))
    np.testing.assert_array_equal(level.box_min[0], mesh.corners.min(axis=(0, 1)))
    for k in range(3):  # presorted: every order sorted by its centroid
        assert np.all(np.diff(level.payload_along(k)[build.CENTROID]) >= 0)


def test_student_policy_through_the_hook_equals_the_builder():
    mesh = _mesh()

    def midpoint(level):  # a student's article-1 policy, (split, goes_left)
        extent = level.box_max - level.box_min
        axis = np.argmax(extent, axis=1)
        rows = np.arange(len(axis))
        plane = level.box_min[rows, axis] + np.float32(0.5) * extent[rows, axis]
        seg = level.segment
        left = level.centroid[axis[seg], np.arange(len(seg))] < plane[seg]
        return level.count > naive.LEAF_SIZE, left

    mine = build.build_tree(mesh, midpoint, presorted=False, centers="triangle")
    ref = naive.build(mesh)
    bvh_module.check(mine)
    assert np.array_equal(mine.nodes, ref.nodes) and np.array_equal(mine.tri_index, ref.tri_index)


def test_hook_rejects_a_malformed_answer():
    with pytest.raises(ValueError, match="goes_left"):
        build.build_tree(_mesh(), lambda level: (level.count > 1, np.ones(3, bool)))
    with pytest.raises(ValueError, match="presorted"):
        build.build_tree(
            _mesh(),
            lambda lv: (lv.count > 1, np.zeros(len(lv.count), int), lv.count // 2),
            presorted=False,
        )


def test_engine_caps_leaves_on_a_refusing_policy():
    mesh = mesh_named("soup:3000")
    tree = build.build_tree(mesh, lambda lv: (np.zeros(len(lv.count), bool), lv.tri < 0))
    bvh_module.check(tree)
    assert tree.nodes["tri_count"].max() <= build.MAX_LEAF_SIZE


def test_plane_costs_pick_the_builders_plane():
    mesh = _mesh()
    pc = sah.plane_costs(mesh)
    n = len(mesh)
    assert pc.cost.shape == (3, n - 1) and pc.position.shape == (3, n - 1)
    assert pc.best_cost == pytest.approx(np.nanmin(pc.cost), rel=1e-6)
    tree = sah.build(mesh)
    left = tree.nodes["left_first"][0]
    assert tree.nodes["tri_count"][left] + tree.nodes["tri_count"][left + 1] >= 0
    # the root's left child holds exactly best_index + 1 triangles
    sizes = _subtree_sizes(tree)
    assert sizes[left] == pc.best_index + 1
    one = sah.plane_costs(mesh, axis=pc.best_axis)
    assert one.cost.shape == (1, n - 1)
    np.testing.assert_array_equal(one.cost[0], pc.cost[pc.best_axis])
    assert pc.split and pc.best_cost < pc.leaf_cost


def test_plane_costs_match_the_article_brute_force():
    mesh = make_shape("soup:40")
    level = build.root_level(mesh)
    pc = sah.plane_costs(level, axis=0)
    order = level.sorted_along(0)
    lo, hi = mesh.corners.min(axis=1), mesh.corners.max(axis=1)
    area = bvh_module.box_area(lo.min(0), hi.max(0))
    for i in (0, 7, 20, 38):
        L, R = order[: i + 1], order[i + 1 :]
        a_l = bvh_module.box_area(lo[L].min(0), hi[L].max(0))
        a_r = bvh_module.box_area(lo[R].min(0), hi[R].max(0))
        expected = bvh_module.C_TRAV + bvh_module.C_INT * (len(L) * a_l + len(R) * a_r) / area
        assert pc.cost[0, i] == pytest.approx(expected, rel=1e-5)


def test_node_bins_count_every_triangle_and_pick_the_builders_plane():
    mesh = _mesh()
    nb = binned.node_bins(mesh, bins=8)
    assert nb.count.shape == (3, 8) and np.all(nb.count.sum(axis=1) == len(mesh))
    assert nb.cost.shape == (3, 7) and nb.plane.shape == (3, 7)
    assert nb.best_cost == pytest.approx(np.min(nb.cost), rel=1e-6)
    # every non-empty bin box lies inside the root box
    full = nb.count > 0
    assert np.all(nb.box_min[full] >= mesh.corners.min(axis=(0, 1)))
    tree = binned.build(mesh)
    sizes = _subtree_sizes(tree)
    left = tree.nodes["left_first"][0]
    assert sizes[left] == nb.n_left[nb.best_axis, nb.best_plane]
    lv = build.root_level(mesh)  # the presorted level bins the same
    nb2 = binned.node_bins(lv, bins=8)
    np.testing.assert_array_equal(nb2.count, nb.count)


def test_node_bins_refuses_bad_input():
    lv = build.root_level(_mesh())
    with pytest.raises(ValueError, match="bins"):
        binned.node_bins(lv, bins=2.7)
    with pytest.raises(IndexError):
        binned.node_bins(lv, node=3)


def _subtree_sizes(tree):
    nodes = tree.nodes
    depth = tree.depths()
    size = nodes["tri_count"].astype(np.int64).copy()
    for d in range(depth.max() - 1, -1, -1):
        ids = np.flatnonzero((depth == d) & (nodes["tri_count"] == 0))
        kids = nodes["left_first"][ids].astype(np.int64)
        size[ids] = size[kids] + size[kids + 1]
    return size
