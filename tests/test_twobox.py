"""The two-box layout (bvhlab.twobox) and its warp kernels (bvhlab.kernels.twobox): the same tree
as the binary one, the same hits bit for bit as the numpy reference, agreeing with the oracle."""

import numpy as np
import pytest
from conftest import SCENES, mesh_named, oracle_answers

from bvhlab import binned, oracle, traverse, twobox
from bvhlab.core.bvh import BVH, NODE_DTYPE
from bvhlab.core.intersection import INTERSECTIONS
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Rays

pytest.importorskip("warp", reason="warp-lang is not installed")
from bvhlab.backends import warp_trace, warp_twobox  # noqa: E402

# the scenes, and the shared meshes the wide layouts' and the any-hit tests read too
MESHES = [*SCENES, "armadillo.tri", "bunny.obj"]
_trees = {}


def tree(name):
    if name not in _trees:
        _trees[name] = binned.build(mesh_named(name))
    return _trees[name]


def test_each_node_holds_its_childrens_boxes_and_references():
    bvh = tree("spiky:2000")
    two = twobox.from_bvh(bvh)
    nodes, src = two.nodes, bvh.nodes
    interior = np.flatnonzero(src["tri_count"] == 0)
    interior = interior[interior != 1]  # node 1 is the unused padding node
    assert len(nodes) == len(interior)
    assert (two.root_ref, two.root_count) == (0, 0)
    np.testing.assert_array_equal(two.root_box[0], src["aabb_min"][0])
    # walk both layouts side by side from the root: same boxes, same leaves
    pairs = [(0, 0)]  # (two-box node, binary node)
    seen = 0
    while pairs:  # a loop over this small test tree's interior nodes
        k, b = pairs.pop()
        seen += 1
        for side, child in (("left", src["left_first"][b]), ("right", src["left_first"][b] + 1)):
            np.testing.assert_array_equal(nodes[f"{side}_min"][k], src["aabb_min"][child])
            np.testing.assert_array_equal(nodes[f"{side}_max"][k], src["aabb_max"][child])
            assert nodes[f"{side}_count"][k] == src["tri_count"][child]
            if src["tri_count"][child]:
                assert nodes[f"{side}_ref"][k] == src["left_first"][child]
            else:
                pairs.append((int(nodes[f"{side}_ref"][k]), int(child)))
    assert seen == len(nodes)
    # depth-first order: an interior left child is the next record
    inner_left = np.flatnonzero(nodes["left_count"] == 0)
    np.testing.assert_array_equal(nodes["left_ref"][inner_left], inner_left + 1)
    assert twobox.from_bvh(bvh) is two  # cached per tree
    twobox.check_structure(two)
    assert two.nodes.dtype.itemsize == 64 and not two.nodes.flags.writeable


def test_triangle_records_are_the_tests_inputs():
    bvh = tree("spiky:2000")
    two = twobox.from_bvh(bvh)
    tri = bvh.mesh.tri[bvh.tri_index]
    corners = two.arrays(watertight=True)["tris"]
    np.testing.assert_array_equal(corners[:, 1], tri["vertex1"])
    edges = two.arrays(watertight=False)["tris"]
    np.testing.assert_array_equal(edges[:, 0], tri["vertex0"])
    np.testing.assert_array_equal(edges[:, 2], tri["vertex2"] - tri["vertex0"])


def test_a_changed_node_is_refused_before_any_launch():
    two = twobox.from_bvh(tree("spiky:2000"))
    with pytest.raises(AttributeError, match="read-only"):
        two.nodes = two.nodes.copy()
    assert not two.nodes.flags.writeable
    nodes = two.nodes.copy()
    nodes["right_ref"][3] = len(nodes) + 5
    bad = twobox.TwoBoxBVH(two.bvh, nodes, two.root_ref, two.root_count)
    with pytest.raises(ValueError, match="node 3: right_ref"):
        twobox.check_structure(bad)
    with pytest.raises(ValueError, match="node 3"):
        warp_twobox.intersect(bad, Rays([[0, 0, 5]], [[0, 0, -1]]))
    with pytest.raises(ValueError, match="TwoBoxBVH"):
        warp_twobox.intersect(two.bvh, Rays([[0, 0, 5]], [[0, 0, -1]]))
    # the same nodes, handed over from outside: checked once, then launched
    good = twobox.TwoBoxBVH(two.bvh, two.nodes.copy(), two.root_ref, two.root_count)
    rays = Rays.random(two.mesh.bounds, 50, seed=3)
    ref = warp_twobox.intersect(two, rays)
    assert np.array_equal(warp_twobox.intersect(good, rays).record, ref.record)


@pytest.mark.parametrize("name", MESHES)
def test_warp_cpu_equals_the_binary_kernel_and_oracle(name):
    # the 32-byte layout's kernel is bit for bit numpy's (test_kernels); the numpy reference
    # itself is compared below on the small scenes
    bvh = tree(name)
    two = twobox.from_bvh(bvh)
    for key, (rays, t_ref) in oracle_answers(name).items():
        for intersection in ("watertight-conservative", "mt"):
            for order in traverse.ORDERS:
                opts = dict(intersection=intersection, order=order, counters=True)
                ref = warp_trace.intersect(bvh, rays, **opts)
                got = warp_twobox.intersect(two, rays, **opts)
                where = f"{name}/{key}/{intersection}/{order}"
                assert np.array_equal(got.record, ref.record), where
                assert np.array_equal(got.nodes_visited, ref.nodes_visited), where
                assert np.array_equal(got.tris_tested, ref.tris_tested), where
        got = warp_twobox.intersect(two, rays)
        assert oracle.agreement(got, t_ref).all(), f"{name}/{key}"


@pytest.mark.parametrize("name", SCENES)
def test_warp_cpu_equals_numpy(name):
    bvh = tree(name)
    two = twobox.from_bvh(bvh)
    for key, (rays, _) in oracle_answers(name).items():
        for order in traverse.ORDERS:
            ref = traverse.intersect(bvh, rays, order=order, counters=True)
            got = warp_twobox.intersect(two, rays, order=order, counters=True)
            assert np.array_equal(got.record, ref.record), f"{name}/{key}/{order}"
            assert np.array_equal(got.nodes_visited, ref.nodes_visited), f"{name}/{key}/{order}"


@pytest.mark.parametrize("name", list(INTERSECTIONS))
def test_every_variant_is_bit_identical_to_numpy(name):
    bvh = tree("spiky:2000")
    two = twobox.from_bvh(bvh)
    for key, (rays, _) in oracle_answers("spiky:2000").items():
        ref = traverse.intersect(bvh, rays, intersection=name, counters=True)
        got = warp_twobox.intersect(two, rays, intersection=name, counters=True)
        assert np.array_equal(got.record, ref.record), key
        assert np.array_equal(got.nodes_visited, ref.nodes_visited), key
        # the numpy path of the layout is the binary tree's traversal
        assert np.array_equal(twobox.intersect(two, rays, intersection=name).record, ref.record)


def test_any_hit_matches_reference():
    bvh = tree("bunny.obj")
    two = twobox.from_bvh(bvh)
    for key, (rays, t_ref) in oracle_answers("bunny.obj").items():
        ref = traverse.intersect(bvh, rays, any_hit=True)
        got = warp_twobox.intersect(two, rays, any_hit=True)
        assert np.array_equal(got.record, ref.record), key
        assert np.array_equal(got.hit, np.isfinite(t_ref)), key


def test_a_root_leaf_needs_no_node():
    mesh = Mesh.from_triangles(
        [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1], [1, 0, 1], [0, 1, 1]]]
    )
    nodes = np.zeros(1, NODE_DTYPE)
    lo, hi = mesh.bounds
    nodes["aabb_min"], nodes["aabb_max"] = lo, hi
    nodes["left_first"], nodes["tri_count"] = 0, 2
    bvh = BVH(mesh, nodes, np.arange(2, dtype=np.uint32), "one leaf")
    two = twobox.from_bvh(bvh)
    assert len(two.nodes) == 0 and (two.root_ref, two.root_count) == (0, 2)
    rays = Rays([[0.2, 0.2, 5], [0.2, 0.2, -5], [3, 3, 5]], [[0, 0, -1], [0, 0, 1], [0, 0, -1]])
    got = warp_twobox.intersect(two, rays, counters=True)
    ref = traverse.intersect(bvh, rays, counters=True)
    assert np.array_equal(got.record, ref.record)
    np.testing.assert_array_equal(got.t, [4, 5, np.inf])
    np.testing.assert_array_equal(got.prim, [1, 0, -1])


def test_threads_are_bit_identical_to_one_launch(monkeypatch):
    two = twobox.from_bvh(tree("armadillo.tri"))
    rays = Rays.looking_at(two.mesh.bounds, 96, 96)
    monkeypatch.setattr(warp_trace, "CPU_CHUNK", 1000)
    one = warp_twobox.intersect(two, rays, threads=1)
    many = warp_twobox.intersect(two, rays, threads=4)
    assert np.array_equal(one.record, many.record)


@pytest.mark.skipif(not warp_trace.cuda_available(), reason="no CUDA device")
@pytest.mark.parametrize("name", ["spiky:2000", "armadillo.tri"])
def test_cuda_agrees_with_the_oracle_and_counts_the_cpu_kernels_visits(name):
    # the GPU compiler may fuse multiply-adds, so hits need not be the CPU's bit for bit; the
    # contract on CUDA is agreement with the float64 oracle, and the same tree walked
    bvh = tree(name)
    two = twobox.from_bvh(bvh)
    for key, (rays, t_ref) in oracle_answers(name).items():
        got = warp_twobox.intersect(two, rays, backend="warp-cuda", counters=True)
        assert oracle.agreement(got, t_ref).all(), f"{name}/{key}"
        ref = warp_twobox.intersect(two, rays, backend="warp-cpu", counters=True)
        # a rounding difference may send a grazing ray one node further; nearly all agree
        assert (got.nodes_visited == ref.nodes_visited).mean() >= 0.99, f"{name}/{key}"


def test_the_fused_slab_test_of_the_benchmark_traverses_the_tree():
    # benchmarks/twobox_fused.py prices the exact slab test against tinybvh's: its fused kernel
    # must be a working traversal (bunny's rays, near the world's origin: the closest hits of
    # the exact kernel), and it is an experiment that only octant walks compile
    from bvhlab.kernels import twobox as kernels

    with pytest.raises(ValueError, match="per octant"):
        kernels.make_closest_hit(False, SPECIALISE=False, FUSED=True)
    two = twobox.from_bvh(tree("bunny.obj"))
    fused_kernel = kernels.make_closest_hit(False, FUSED=True)
    hits = 0
    for key, (rays, _) in oracle_answers("bunny.obj").items():
        exact = warp_twobox.TwoBoxLaunch(two, rays, backend="warp-cpu", intersection="mt")
        fused = warp_twobox.TwoBoxLaunch(two, rays, backend="warp-cpu", intersection="mt")
        fused.kernel = fused_kernel
        exact(1)
        fused(1)
        a, b = exact.result(), fused.result()
        hits += int(np.isfinite(a.t).sum())
        assert np.array_equal(a.prim, b.prim) and np.allclose(a.t, b.t, rtol=1e-5), key
    assert hits > 1000  # the sets hit the bunny
