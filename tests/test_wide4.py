"""The 4-wide vector kernel (bvhlab.kernels.wide4): the generic wide kernel's hits and counters bit
for bit (the same arithmetic, the same child order), the numpy reference's, and the oracle's."""

import numpy as np
import pytest
from conftest import SCENES, mesh_named, oracle_answers

from bvhlab import oracle, wide
from bvhlab.builders import build_bvh
from bvhlab.core.intersection import INTERSECTIONS
from bvhlab.core.rays import Rays
from bvhlab.trace import trace

pytest.importorskip("warp", reason="warp-lang is not installed")
from bvhlab.backends import warp_trace, warp_wide  # noqa: E402

_trees = {}


def tree(name):
    if name not in _trees:
        _trees[name] = wide.layout_of(build_bvh(mesh_named(name), "binned"), "bvh4")
    return _trees[name]


def _same(got, ref, where):
    assert np.array_equal(got.record, ref.record), where
    assert np.array_equal(got.nodes_visited, ref.nodes_visited), where
    assert np.array_equal(got.tris_tested, ref.tris_tested), where


@pytest.mark.parametrize("name", SCENES)
def test_equals_the_generic_kernel_and_the_oracle(name):
    w = tree(name)
    for key, (rays, t_ref) in oracle_answers(name).items():
        for intersection in ("watertight-conservative", "mt"):
            for any_hit in (False, True):
                opts = dict(intersection=intersection, any_hit=any_hit, counters=True)
                ref = warp_wide.intersect(w, rays, kernel="generic", **opts)
                got = warp_wide.intersect(w, rays, kernel="vector", **opts)
                _same(got, ref, f"{name}/{key}/{intersection}/any_hit={any_hit}")
        got = warp_wide.intersect(w, rays)  # the default for a 4-wide tree
        assert oracle.agreement(got, t_ref).all(), f"{name}/{key}"
        shadow = warp_wide.intersect(w, rays, any_hit=True)
        assert np.array_equal(shadow.hit, np.isfinite(t_ref)), f"{name}/{key}"


def test_a_scanned_mesh_equals_the_generic_kernel():
    # (test_wide compares the default kernel with numpy on this mesh, every ray set)
    w = tree("armadillo.tri")
    for key in ("camera", "random"):
        rays, t_ref = oracle_answers("armadillo.tri")[key]
        for intersection in ("watertight-conservative", "mt"):
            opts = dict(intersection=intersection, counters=True)
            ref = warp_wide.intersect(w, rays, kernel="generic", **opts)
            got = warp_wide.intersect(w, rays, kernel="vector", **opts)
            _same(got, ref, f"{key}/{intersection}")
        assert oracle.agreement(got, t_ref).all(), key


def test_equals_numpy():
    # (test_wide compares the default kernel, this one, with numpy on four meshes too)
    name = "spiky:2000"
    w = tree(name)
    for key, (rays, _) in oracle_answers(name).items():
        for any_hit in (False, True):
            ref = wide.intersect(w, rays, any_hit=any_hit, counters=True)
            got = warp_wide.intersect(w, rays, kernel="vector", any_hit=any_hit, counters=True)
            _same(got, ref, f"{name}/{key}/any_hit={any_hit}")


@pytest.mark.parametrize("intersection", list(INTERSECTIONS))
def test_every_variant_is_bit_identical(intersection):
    w = tree("spiky:2000")
    for key, (rays, _) in oracle_answers("spiky:2000").items():
        ref = wide.intersect(w, rays, intersection=intersection, counters=True)
        got = warp_wide.intersect(
            w, rays, kernel="vector", intersection=intersection, counters=True
        )
        _same(got, ref, f"{key}/{intersection}")


def test_rays_in_face_planes_and_along_axes():
    """Zero direction components (an infinite reciprocal) and origins on a box's face plane give
    NaN slab distances, which the lanes skip as the generic test does."""
    w = tree("article1")
    lo, hi = (np.asarray(b, np.float64) for b in w.root_box)
    corners = np.array([lo, hi, [lo[0], hi[1], lo[2]], [hi[0], lo[1], hi[2]]])
    # origins on the root's planes and on child planes, along each axis and its negative
    planes = np.concatenate([corners, w.child_lo[w.child_kind > 0][:40]])
    axes = np.concatenate([np.eye(3), -np.eye(3), [[0.0, -0.0, 1.0], [-0.0, 0.0, -1.0]]])
    origins = np.repeat(planes, len(axes), axis=0)
    directions = np.tile(axes, (len(planes), 1))
    rays = Rays(origins, directions)
    ref = wide.intersect(w, rays, counters=True)
    got = warp_wide.intersect(w, rays, kernel="vector", counters=True)
    _same(got, ref, "planes")
    t_ref = oracle.intersect_brute(w.mesh, rays)[1]
    assert oracle.agreement(got, t_ref).all()


def test_trace_uses_it_and_bad_kernels_are_refused():
    bvh = build_bvh(mesh_named("spiky:2000"), "binned")
    rays, t_ref = oracle_answers("spiky:2000")["camera"]
    w = wide.layout_of(bvh, "bvh4")
    assert warp_wide.check_kernel(w, None) == "vector"
    assert warp_wide.check_kernel(w, None, "cuda:0") == "generic"  # asked for by name there
    assert warp_wide.check_kernel(w, "vector", "cuda:0") == "vector"
    got = trace(bvh, rays, backend="warp-cpu", layout="bvh4")
    assert np.array_equal(got.record, warp_wide.intersect(w, rays, kernel="vector").record)
    assert oracle.agreement(got, t_ref).all()
    w8 = wide.layout_of(bvh, "bvh8")
    assert warp_wide.check_kernel(w8, None) == "generic"
    with pytest.raises(ValueError, match="4-wide"):
        warp_wide.intersect(w8, rays, kernel="vector")
    with pytest.raises(ValueError, match="kernel"):
        warp_wide.intersect(w, rays, kernel="simd")


def test_a_tree_deeper_than_its_stack_goes_to_the_generic_kernel(monkeypatch):
    from bvhlab.kernels import wide4

    w = tree("spiky:2000")
    monkeypatch.setattr(wide4, "STACK_SIZE", w.stack_bound - 1)
    assert warp_wide.check_kernel(w, None) == "generic"
    with pytest.raises(ValueError, match="stack bound"):
        warp_wide.check_kernel(w, "vector")


def test_threads_are_bit_identical_to_one_launch(monkeypatch):
    w = tree("armadillo.tri")
    rays = Rays.looking_at(w.mesh.bounds, 64, 64)
    monkeypatch.setattr(warp_trace, "CPU_CHUNK", 1000)
    one = warp_wide.intersect(w, rays, threads=1)
    many = warp_wide.intersect(w, rays, threads=4)
    assert np.array_equal(one.record, many.record)


# --- the bounded slab test (slab="bounded") ---------------------------------------------------


def _lanes_kernel():
    """A kernel that runs the vector kernel's box test (``wide4.enter_children``) on node i of a
    word array, for ray i, with the bounded test's ray constants: the four lanes' entries."""
    import warp as wp

    from bvhlab.kernels import twobox as k
    from bvhlab.kernels import wide4

    def run(
        boxes: wp.array(dtype=float),
        refs: wp.array(dtype=wp.int32),
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        root_min: wp.vec3,
        root_max: wp.vec3,
        t_min: float,
        t_best: float,
        out: wp.array(dtype=wp.vec4),
    ):
        i = wp.tid()
        origin = origins[i]
        d = directions[i]
        inv = wp.vec3(1.0 / d[0], 1.0 / d[1], 1.0 / d[2])
        negative = wp.vec3i(int(inv[0] < 0.0), int(inv[1] < 0.0), int(inv[2] < 0.0))
        near, far, usable = k.bounded_offsets(origin, inv, root_min, root_max)
        out[i] = wide4.enter_children(
            boxes, refs, i, origin, near, far, inv, negative, 1.0, t_min, t_best, usable
        )

    return wp.kernel(run, module="test_wide4_lanes")


def test_the_bounded_lanes_are_the_two_box_kernels_bounded_test():
    # the same multiply-adds and the same min/max folds, four boxes at once: each lane's entry
    # is, bit for bit, the two-box kernels' bounded test on that box (whose pad
    # test_twobox.py checks against exact arithmetic on rays that graze the boxes' edges)
    import warp as wp
    from test_twobox import box_test_kernel, grazing_rays_and_boxes

    n = 8000
    origins, directions, lo, hi = grazing_rays_and_boxes(4 * n, 1e4, seed=5)
    # node i holds boxes 4i .. 4i + 3, the last slot of every eighth node empty; ray i is the
    # one aimed at the edge of box 4i + i % 4 (the other three lanes mostly miss)
    aimed = 4 * np.arange(n) + np.arange(n) % 4
    origins, directions = origins[aimed], directions[aimed]
    words = np.zeros((n, 32), np.float32)
    words[:, 0:12] = lo.reshape(n, 4, 3).transpose(0, 2, 1).reshape(n, 12)
    words[:, 12:24] = hi.reshape(n, 4, 3).transpose(0, 2, 1).reshape(n, 12)
    refs = words.view(np.int32)
    refs[:, 24:28] = 1
    refs[::8, 27] = -1
    root_min = np.minimum(lo.min(axis=0), 0).astype(np.float32)
    root_max = hi.max(axis=0).astype(np.float32)
    root = (wp.vec3(*root_min.tolist()), wp.vec3(*root_max.tolist()))
    lanes = wp.zeros(n, dtype=wp.vec4, device="cpu")
    flat = wp.array(words.ravel(), dtype=float, device="cpu")
    wp.launch(
        _lanes_kernel(),
        dim=n,
        inputs=[
            flat,
            wp.array(refs.ravel(), dtype=wp.int32, device="cpu"),
            wp.array(origins, dtype=wp.vec3, device="cpu"),
            wp.array(directions, dtype=wp.vec3, device="cpu"),
            *root,
            0.0,
            float("inf"),
            lanes,
        ],
        device="cpu",
    )
    single = wp.zeros(4 * n, dtype=float, device="cpu")
    wp.launch(
        box_test_kernel("bounded"),
        dim=4 * n,
        inputs=[
            wp.array(np.repeat(origins, 4, axis=0), dtype=wp.vec3, device="cpu"),
            wp.array(np.repeat(directions, 4, axis=0), dtype=wp.vec3, device="cpu"),
            wp.array(lo, dtype=wp.vec3, device="cpu"),
            wp.array(hi, dtype=wp.vec3, device="cpu"),
            *root,
            0.0,
            float("inf"),
            single,
        ],
        device="cpu",
    )
    got = lanes.numpy().reshape(n, 4)
    want = single.numpy().reshape(n, 4)
    want[::8, 3] = np.inf  # the empty slot
    aimed_lane = want[np.arange(n), np.arange(n) % 4]
    assert 0.2 < np.isfinite(aimed_lane).mean() < 0.99  # the aimed lanes: hits and misses
    assert np.isinf(want).mean() > 0.5
    assert np.array_equal(got, want)


@pytest.mark.parametrize("name", [*SCENES, "armadillo.tri"])
def test_the_bounded_slab_test_agrees_with_the_oracle_and_the_exact_test(name):
    # near the world's origin the widening is a few units in the last place: the conservative
    # variant's hits are the exact test's, bit for bit, with about the same visits; with
    # Möller–Trumbore the bounded walk agrees with the oracle wherever the exact one does on
    # these sets
    w = tree(name)
    visits = {"exact": 0, "bounded": 0}
    for key, (rays, t_ref) in oracle_answers(name).items():
        for any_hit in (False, True):
            opts = dict(any_hit=any_hit, counters=True)
            exact = warp_wide.intersect(w, rays, **opts)
            got = warp_wide.intersect(w, rays, slab="bounded", **opts)
            where = f"{name}/{key}/any_hit={any_hit}"
            if any_hit:
                assert np.array_equal(got.hit, exact.hit), where
            else:
                assert np.array_equal(got.record, exact.record), where
                assert oracle.agreement(got, t_ref).all(), where
                visits["exact"] += int(exact.nodes_visited.sum())
                visits["bounded"] += int(got.nodes_visited.sum())
        exact = warp_wide.intersect(w, rays, intersection="mt")
        got = warp_wide.intersect(w, rays, slab="bounded", intersection="mt")
        agree = oracle.agreement(got, t_ref)
        assert agree[oracle.agreement(exact, t_ref)].all(), f"{name}/{key}/mt"
    assert abs(visits["bounded"] - visits["exact"]) <= 0.02 * visits["exact"], visits


def test_the_bounded_slab_test_loses_no_hit_far_from_the_origin():
    # closed spheres from 1e3 to 1e7 away from the world's origin, rays aimed at their edges:
    # every ray must hit (the two-box kernels' fused test without the pad loses some of them)
    import contextlib

    from bvhlab.scenes import hardcases

    for offset in (1e3, 1e5, 1e7):
        with pytest.warns(Warning) if offset > 1e3 else contextlib.nullcontext():
            case = hardcases.closed_mesh_case("edges", offset=offset, n=4000)
        w = wide.layout_of(build_bvh(case.mesh, "binned"), "bvh4")
        t_ref = oracle.intersect_brute(case.mesh, case.rays)[1]
        must = np.isfinite(t_ref) if case.must_hit is None else case.must_hit
        got = warp_wide.intersect(w, case.rays, slab="bounded")
        assert oracle.agreement(got, t_ref).all(), offset
        assert not (must & ~got.hit).any(), offset


def test_rays_the_bounded_test_cannot_take_keep_the_exact_test():
    # a direction component 0 makes origin * inv infinite or NaN: such rays keep the exact
    # test, with its hits and its visits (the multiply-adds would let every box in)
    from bvhlab.scenes import hardcases

    case = hardcases.axis_parallel_case(n=2000)
    assert (case.rays.directions == 0).any(axis=1).mean() > 0.9
    w = wide.layout_of(build_bvh(case.mesh, "binned"), "bvh4")
    exact = warp_wide.intersect(w, case.rays, counters=True)
    got = warp_wide.intersect(w, case.rays, slab="bounded", counters=True)
    assert np.array_equal(got.record, exact.record)
    assert np.array_equal(got.nodes_visited, exact.nodes_visited)


def test_the_bounded_slab_test_is_the_vector_kernels_only():
    bvh = build_bvh(mesh_named("spiky:2000"), "binned")
    rays, t_ref = oracle_answers("spiky:2000")["camera"]
    w = wide.layout_of(bvh, "bvh4")
    got = trace(bvh, rays, backend="warp-cpu", layout="bvh4", slab="bounded")
    assert oracle.agreement(got, t_ref).all()
    assert np.array_equal(got.record, trace(w, rays, backend="warp-cpu", slab="bounded").record)
    with pytest.raises(ValueError, match="unknown slab test 'fast'; choose from exact, bounded"):
        warp_wide.intersect(w, rays, slab="fast")
    with pytest.raises(ValueError, match="not of the generic kernel"):
        warp_wide.intersect(w, rays, kernel="generic", slab="bounded")
    with pytest.raises(ValueError, match="4-wide"):
        warp_wide.intersect(wide.layout_of(bvh, "bvh8"), rays, slab="bounded")
    for layout in ("bvh8", "cwbvh"):
        with pytest.raises(ValueError, match="slab 'bounded' is a box test"):
            trace(bvh, rays, backend="warp-cpu", layout=layout, slab="bounded")
    with pytest.raises(ValueError, match="slab 'bounded' is a box test"):
        trace(w, rays, backend="numpy", slab="bounded")


@pytest.mark.skipif(not warp_trace.cuda_available(), reason="no CUDA device")
@pytest.mark.parametrize("name", ["spiky:2000", "armadillo.tri"])
def test_cuda_with_the_bounded_slab_test_agrees_with_the_oracle(name):
    # __fmaf_rn on a GPU, the host's fused multiply-add on the CPU: the same roundings, so the
    # same boxes pass; the triangle tests may be fused differently
    w = tree(name)
    for key, (rays, t_ref) in oracle_answers(name).items():
        got = warp_wide.intersect(
            w, rays, backend="warp-cuda", kernel="vector", slab="bounded", counters=True
        )
        assert oracle.agreement(got, t_ref).all(), f"{name}/{key}"
        ref = warp_wide.intersect(w, rays, slab="bounded", counters=True)
        assert (got.nodes_visited == ref.nodes_visited).mean() >= 0.99, f"{name}/{key}"


@pytest.mark.parametrize("slab", ["exact", "bounded"])
def test_packed_and_one_by_one_leaf_tests_give_the_same_walk(slab):
    # the kernel's leaf children are tested four triangles at a time in packed lanes; the
    # kernel made with PACKED=False (the benchmarks' comparison) tests them one by one
    from bvhlab.kernels import wide4

    w = tree("armadillo.tri")
    for key, (rays, _) in oracle_answers("armadillo.tri").items():
        for watertight, intersection in ((True, "watertight-conservative"), (False, "mt")):
            opts = dict(intersection=intersection, counters=True, slab=slab)
            packed = warp_wide.WideLaunch(w, rays, **opts)
            scalar = warp_wide.WideLaunch(w, rays, **opts)  # its own buffers
            scalar.kernel = wide4.closest_hit_kernel(watertight, slab, packed=False)
            assert scalar.kernel is not packed.kernel
            _same(packed(1).result(), scalar(1).result(), f"{key}/{intersection}/{slab}")
