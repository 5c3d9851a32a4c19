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
