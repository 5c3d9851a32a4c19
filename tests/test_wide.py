"""The wide layouts: collapse invariants, quantization containment, oracle agreement of the
numpy reference and the warp kernels (warp-cpu; warp-cuda where a GPU is present)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import mesh_named, oracle_answers

from bvhlab import oracle, wide
from bvhlab.builders import build_bvh
from bvhlab.core.rays import Rays
from bvhlab.trace import trace

MESHES = ["article1", "spiky:2000", "terrain:2000", "armadillo.tri"]
WIDE = ("bvh4", "bvh8", "cwbvh")


def _tree(name, layout, method="binned"):
    return wide.layout_of(build_bvh(mesh_named(name), method), layout)


@pytest.mark.parametrize("layout", WIDE)
@pytest.mark.parametrize("name", MESHES)
def test_collapse_invariants(name, layout):
    w = _tree(name, layout)
    wide.check(w)
    s = w.stats()
    assert s["nodes"] == len(w.nodes) and s["triangles"] == len(mesh_named(name))
    assert (w.child_kind > 0).sum(axis=1).max() <= w.width
    # opening interior children only removes terms from the SAH sum, and a subtree is merged
    # into one leaf only where that lowers the collapse's (block-counted) cost
    assert s["block_sah_cost"] <= s["binary_sah_cost"] + 1e-9
    assert s["leaf_block"] == wide.LEAF_BLOCK[layout]
    if s["leaf_block"] == 1:
        assert s["block_sah_cost"] == s["sah_cost"]
    assert s["node_bytes"] == (80 if layout == "cwbvh" else 32 * w.width)


def test_check_catches_a_broken_box():
    w = _tree("spiky:2000", "bvh8")
    child_lo = w.child_lo.copy()
    child_lo[0, 0] += 1.0  # the exact box no longer inside the decoded one
    broken = dataclasses.replace(w, child_lo=child_lo)  # a tree's arrays are read-only
    with pytest.raises(AssertionError):
        wide.check(broken)


@pytest.mark.parametrize("name", MESHES + ["soup:3000"])
def test_quantized_boxes_contain_exact_boxes(name):
    w = _tree(name, "cwbvh")
    lo, hi = wide.decoded_boxes(w)  # float32, decoded as the kernels decode them
    valid = w.child_kind > 0
    assert np.all(lo[valid] <= w.child_lo[valid])
    assert np.all(hi[valid] >= w.child_hi[valid])
    assert np.all(np.isfinite(lo[valid])) and np.all(np.isfinite(hi[valid]))
    # and the grid is not trivially loose: the median slack is within one grid step
    step = np.broadcast_to(wide.EXP2_TABLE[w.nodes["e"]][:, None, :], lo.shape)[valid]
    slack = np.concatenate([(w.child_lo - lo)[valid] / step, (hi - w.child_hi)[valid] / step])
    assert np.median(slack) <= 1.0


def test_quantize_random_boxes_far_from_origin():
    rng = np.random.default_rng(3)
    centre = rng.normal(size=(500, 1, 3)) * 1e4
    a = (centre + rng.normal(size=(500, 8, 3)) * rng.uniform(1e-6, 10, (500, 1, 1))).astype(
        np.float32
    )
    b = (a + rng.uniform(0, 1, (500, 8, 3)).astype(np.float32) * 1e-3).astype(np.float32)
    valid = rng.random((500, 8)) < 0.8
    p, e, q_lo, q_hi = wide.quantize(a, b, valid)
    lo, hi = wide.dequantize(p, e, q_lo, q_hi)
    assert np.all(lo[valid] <= a[valid]) and np.all(hi[valid] >= b[valid])


def test_octant_slots_order_children():
    """Slot s of an 8-wide node holds children towards corner s: on average over the tree, the
    child in slot 7 lies higher on x + y + z than the one in slot 0."""
    w = _tree("armadillo.tri", "bvh8")
    full = (w.child_kind > 0).all(axis=1)
    centre = (w.child_lo + w.child_hi).sum(axis=2)[full]
    assert (centre[:, 7] > centre[:, 0]).mean() > 0.9


@pytest.mark.parametrize("layout", WIDE)
@pytest.mark.parametrize("name", MESHES)
def test_numpy_agrees_with_oracle(name, layout):
    w = _tree(name, layout)
    for key, (rays, t_ref) in oracle_answers(name).items():
        hits = wide.intersect(w, rays)
        ok = oracle.agreement(hits, t_ref)
        assert ok.all(), f"{key}: {(~ok).sum()} rays disagree"
        shadow = wide.intersect(w, rays, any_hit=True)
        assert np.array_equal(shadow.hit, np.isfinite(t_ref)), key


@pytest.mark.parametrize("layout", WIDE)
def test_numpy_orders_agree(layout):
    w = _tree("spiky:2000", layout)
    rays, t_ref = oracle_answers("spiky:2000")["random"]
    for order in ("distance",) + (("octant",) if w.width == 8 else ()):
        assert oracle.agreement(wide.intersect(w, rays, child_order=order), t_ref).all()
    if w.width == 4:
        with pytest.raises(ValueError):
            wide.intersect(w, rays, child_order="octant")


def _two_groups_apart(k=2):
    """A root over two leaves of ``k`` small triangles each (a unit square's two halves, then
    repeats), a gap between them. In units of box area (flat boxes: root 6, leaves 2): for
    ``k = 2``, per triangle the split (6 + 2 * 2 + 2 * 2 = 14) is cheaper than one leaf of four
    (4 * 6 = 24), counted in blocks of four one leaf (6) is cheaper than the split (6 + 2 + 2);
    for ``k = 3`` in blocks of four the split (6 + 2 + 2) is cheaper than two blocks (12)."""
    from bvhlab.core.bvh import BVH, NODE_DTYPE, check
    from bvhlab.core.mesh import Mesh

    halves = [[(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(1, 0, 0), (1, 1, 0), (0, 1, 0)]]
    left = np.array([halves[i % 2] for i in range(k)], np.float32)
    corners = np.concatenate([left, left + np.float32([2, 0, 0])])
    mesh = Mesh.from_triangles(corners)
    nodes = np.zeros(4, NODE_DTYPE)
    nodes[0]["aabb_min"], nodes[0]["aabb_max"] = (0, 0, 0), (3, 1, 0)
    nodes[0]["left_first"] = 2
    nodes[2]["aabb_min"], nodes[2]["aabb_max"] = (0, 0, 0), (1, 1, 0)
    nodes[3]["aabb_min"], nodes[3]["aabb_max"] = (2, 0, 0), (3, 1, 0)
    nodes[2]["left_first"], nodes[2]["tri_count"] = 0, k
    nodes[3]["left_first"], nodes[3]["tri_count"] = k, k
    tree = BVH(mesh, nodes, np.arange(2 * k, dtype=np.uint32), "hand")
    check(tree)
    return tree


def test_leaves_counted_in_blocks_merge_what_one_packed_test_covers():
    tree = _two_groups_apart(2)
    merged = wide.collapse(tree, "bvh4")  # bvh4: blocks of four, leaves of up to four
    assert merged.params == {"max_leaf": 4, "leaf_block": 4}
    assert merged.child_kind[0].tolist() == [2, 0, 0, 0]
    assert merged.child_count[0].tolist() == [4, 0, 0, 0]
    # the root's visit (6) and one test of the leaf, or four
    assert merged.stats()["block_sah_cost"] == pytest.approx((6 + 6) / 6)
    assert merged.stats()["sah_cost"] == pytest.approx((6 + 24) / 6)
    for kept in (
        wide.collapse(tree, "bvh4", leaf_block=1),  # per triangle: the split is cheaper
        wide.collapse(tree, "bvh4", max_leaf=3),  # four triangles are over the limit
        wide.collapse(tree, "bvh8"),  # the 8-wide kernels test triangles one by one
    ):
        assert sorted(kept.child_count[0].tolist())[-2:] == [2, 2]
        assert kept.stats()["block_sah_cost"] == pytest.approx(
            wide.wide_sah_cost(kept, leaf_block=kept.params["leaf_block"])
        )
    # six triangles are two blocks of four: the split is cheaper, unless a block holds eight
    triples = _two_groups_apart(3)
    assert wide.collapse(triples, "bvh4", max_leaf=8).child_count[0].tolist() == [3, 3, 0, 0]
    assert wide.collapse(triples, "bvh4", max_leaf=8, leaf_block=8).child_count[0][0] == 6
    # the two trees answer alike, through numpy and the vector kernel
    rays = Rays.looking_at(tree.mesh.bounds, 16, 16)
    rays_t = oracle.intersect_brute(tree.mesh, rays)[1]
    for w in (merged, wide.collapse(tree, "bvh4", leaf_block=1)):
        assert oracle.agreement(wide.intersect(w, rays), rays_t).all()
        assert wide.intersect(w, rays).hit.sum() > 50  # the view sees both pairs


@pytest.mark.parametrize("name", MESHES)
def test_block_leaves_lower_the_block_cost(name):
    bvh = build_bvh(mesh_named(name), "binned")
    blocks = wide.collapse(bvh, "bvh4")
    single = wide.collapse(bvh, "bvh4", leaf_block=1)
    assert wide.wide_sah_cost(blocks, leaf_block=4) <= wide.wide_sah_cost(single, leaf_block=4)
    assert len(blocks.nodes) < len(single.nodes)  # the series' trees have leaves of 1-2
    # leaves over max_leaf are the binary tree's own leaves, untouched
    binary_sizes = np.bincount(bvh.nodes["tri_count"][bvh.nodes["tri_count"] > 0])
    sizes = np.bincount(blocks.child_count[blocks.child_kind == 2])
    assert np.array_equal(sizes[5:], binary_sizes[5:])
    # the 8-wide layouts keep the per-triangle rule: the trees of leaf_block=1, max_leaf=3
    for layout in ("bvh8", "cwbvh"):
        a = wide.collapse(bvh, layout)
        b = wide.collapse(bvh, layout, leaf_block=1, max_leaf=3)
        assert np.array_equal(a.nodes, b.nodes) and np.array_equal(a.tri_order, b.tri_order)


@pytest.mark.parametrize("name", MESHES)
def test_bigger_block_leaves_agree_with_the_oracle(name):
    """Leaves of up to eight triangles (two packed groups: blocks of eight make them cheap)
    through numpy and the vector kernel, both slab tests."""
    pytest.importorskip("warp")
    from bvhlab.backends import warp_wide

    w = wide.collapse(build_bvh(mesh_named(name), "binned"), "bvh4", max_leaf=8, leaf_block=8)
    assert (w.child_count > 4).sum() > 5
    for key, (rays, t_ref) in oracle_answers(name).items():
        ref = wide.intersect(w, rays, counters=True)
        assert oracle.agreement(ref, t_ref).all(), key
        hits = warp_wide.intersect(w, rays, kernel="vector", counters=True)
        assert np.array_equal(hits.record, ref.record), key
        assert np.array_equal(hits.nodes_visited, ref.nodes_visited), key
        bounded = warp_wide.intersect(w, rays, kernel="vector", slab="bounded")
        assert oracle.agreement(bounded, t_ref).all(), key


def test_bad_input():
    bvh = build_bvh(mesh_named("article1"), "binned")
    with pytest.raises(ValueError):
        wide.collapse(bvh, "bvh16")
    with pytest.raises(ValueError):
        wide.layout_of(bvh, "nope")
    with pytest.raises(ValueError):
        wide.intersect(bvh, oracle_answers("article1")["random"][0])
    assert wide.layout_of(bvh, "bvh2") is bvh
    for bad in (0, -1, 1.5, True, "4"):
        with pytest.raises(ValueError, match="leaf_block"):
            wide.collapse(bvh, "bvh4", leaf_block=bad)
        with pytest.raises(ValueError, match="max_leaf"):
            wide.collapse(bvh, "bvh4", max_leaf=bad)
    with pytest.raises(ValueError, match="leaf_block"):
        wide.wide_sah_cost(wide.collapse(bvh, "bvh4"), leaf_block=0)


def _warp_backends():
    from bvhlab.backends import warp_trace

    backends = [pytest.param("warp-cpu")]
    try:
        has_cuda = warp_trace.cuda_available()
    except Exception:
        has_cuda = False
    backends.append(
        pytest.param("warp-cuda", marks=pytest.mark.skipif(not has_cuda, reason="no CUDA GPU"))
    )
    return backends


@pytest.mark.parametrize("backend", _warp_backends())
@pytest.mark.parametrize("layout", WIDE)
@pytest.mark.parametrize("name", MESHES)
def test_warp_agrees_with_oracle_and_numpy(name, layout, backend):
    pytest.importorskip("warp")
    from bvhlab.backends import warp_wide

    w = _tree(name, layout)
    for key, (rays, t_ref) in oracle_answers(name).items():
        hits = warp_wide.intersect(w, rays, backend=backend, counters=True)
        ok = oracle.agreement(hits, t_ref)
        assert ok.all(), f"{key}: {(~ok).sum()} rays disagree"
        ref = wide.intersect(w, rays, counters=True)
        if backend == "warp-cpu":  # CUDA may fuse multiply-adds: compare hits, not steps
            assert np.array_equal(hits.nodes_visited, ref.nodes_visited)
            assert np.array_equal(hits.tris_tested, ref.tris_tested)
            assert np.array_equal(hits.prim, ref.prim)
        shadow = warp_wide.intersect(w, rays, backend=backend, any_hit=True)
        assert np.array_equal(shadow.hit, np.isfinite(t_ref)), key


@pytest.mark.parametrize("layout", ["bvh2", *WIDE])
def test_trace_entry_point(layout):
    bvh = build_bvh(mesh_named("spiky:2000"), "binned")
    rays, t_ref = oracle_answers("spiky:2000")["camera"]
    assert oracle.agreement(trace(bvh, rays, layout=layout), t_ref).all()


@pytest.mark.parametrize("layout", ["bvh8", "cwbvh"])
def test_warp_octant_order_matches_numpy(layout):
    pytest.importorskip("warp")
    from bvhlab.backends import warp_wide

    w = _tree("armadillo.tri", layout)
    rays, t_ref = oracle_answers("armadillo.tri")["random"]
    hits = warp_wide.intersect(w, rays, counters=True, child_order="octant")
    ref = wide.intersect(w, rays, counters=True, child_order="octant")
    assert oracle.agreement(hits, t_ref).all()
    assert np.array_equal(hits.nodes_visited, ref.nodes_visited)
    assert np.array_equal(hits.tris_tested, ref.tris_tested)
