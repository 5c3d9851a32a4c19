import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, naive, oracle, traverse
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Rays


def test_single_triangle_hit_and_barycentrics():
    m = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    rays = Rays([[0.25, 0.5, 1]], [[0, 0, -1]])
    h = traverse.intersect(binned.build(m), rays)
    assert h.t[0] == pytest.approx(1)
    assert (h.u[0], h.v[0]) == pytest.approx((0.25, 0.5))
    assert h.prim[0] == 0


def test_thresholds_are_the_series():
    assert traverse.SERIES_DET_EPSILON == 1e-4 and traverse.T_MIN == 1e-4
    # the series' absolute det threshold misses a small triangle that det == 0 keeps
    small = Mesh([[0, 0, 0], [0.005, 0, 0], [0, 0.005, 0]], [[0, 1, 2]])
    ray = Rays([[0.001, 0.001, 1]], [[0, 0, -1]])
    assert traverse.intersect(binned.build(small), ray).hit[0]
    assert not traverse.intersect(
        binned.build(small), ray, det_epsilon=traverse.SERIES_DET_EPSILON
    ).hit[0]
    # a hit closer than T_MIN is ignored
    m = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    h = traverse.intersect(binned.build(m), Rays([[0.2, 0.2, 5e-5]], [[0, 0, -1]]))
    assert not h.hit[0]


def test_ordered_visits_fewer_nodes_than_unordered():
    tree = binned.build(mesh_named("spiky:5000"))
    rays = Rays.looking_at(tree.mesh.bounds, 48, 48)
    near = traverse.intersect(tree, rays, order="near", counters=True)
    unordered = traverse.intersect(tree, rays, order="unordered", counters=True)
    np.testing.assert_array_equal(near[0].t, unordered[0].t)
    assert near[1].sum() < unordered[1].sum()
    assert near[2].sum() < unordered[2].sum()


def test_threads_give_identical_hits():
    tree = naive.build(mesh_named("soup:3000"))
    rays = Rays.random(tree.mesh.bounds, 5000, seed=3)
    old = traverse.CHUNK
    traverse.CHUNK = 512
    try:
        one = traverse.intersect(tree, rays, threads=1)
        many = traverse.intersect(tree, rays, threads=4)
    finally:
        traverse.CHUNK = old
    np.testing.assert_array_equal(one.record, many.record)


def test_t_max_is_exclusive_upper_bound():
    m = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    tree = binned.build(m)
    rays = Rays([[0.2, 0.2, 1]] * 2, [[0, 0, -1]] * 2, t_max=[0.999, 1.001])
    h = traverse.intersect(tree, rays)
    assert list(h.hit) == [False, True]


def test_bad_arguments():
    tree = binned.build(mesh_named("article1"))
    with pytest.raises(ValueError, match="order"):
        traverse.intersect(tree, Rays([[0, 0, 0]], [[1, 0, 0]]), order="sideways")
    with pytest.raises(ValueError, match="Rays"):
        traverse.intersect(tree, np.zeros((3, 3)))


def test_oracle_agreement_helper_compares_distance_not_id():
    m = Mesh.from_triangles(np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 2))  # coplanar twins
    rays = Rays([[0.2, 0.2, 1]], [[0, 0, -1]])
    hits, t = oracle.intersect_brute(m, rays)
    mine = traverse.intersect(binned.build(m), rays)
    assert oracle.agreement(mine, t).all()
    rec = mine.record.copy()
    rec["t"] *= 1.01
    from bvhlab.core.rays import Hits

    assert not oracle.agreement(Hits(rec), t).any()
