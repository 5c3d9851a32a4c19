"""Issue 14 items 1-4: scale-free ray intervals, face-plane rays, huge coordinates, bounded memory."""

import tracemalloc
import warnings

import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, oracle, traverse
from bvhlab.core.bvh import BVH, NODE_DTYPE
from bvhlab.core.mesh import MAX_COORDINATE, Mesh, PrecisionWarning
from bvhlab.core.rays import Rays
from bvhlab.trace import trace

CPU_BACKENDS = ["numpy", "warp-cpu"]


def traced(tree, rays, backend, **kw):
    if backend != "numpy":
        pytest.importorskip("warp", reason="warp-lang is not installed")
    return trace(tree, rays, backend=backend, **kw)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
@pytest.mark.parametrize("name", ["armadillo.tri", "bunny.obj"])
def test_direction_length_does_not_change_the_hits(backend, name):
    mesh = mesh_named(name)
    tree = binned.build(mesh)
    rays = Rays.random(mesh.bounds, 4000, seed=11)
    ref = traced(tree, rays, backend)
    assert ref.hit.sum() > 200
    for factor in (1e-3, 1e-1, 10.0, 1e3):
        got = traced(tree, Rays(rays.origins, rays.directions * factor), backend)
        assert np.array_equal(got.hit, ref.hit), factor
        # t is in units of the direction's length: divided by the factor
        assert oracle.agreement(got.t * factor, ref.t.astype(np.float64)).all(), factor
        assert np.mean(got.prim == ref.prim) > 0.999


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_scene_scale_does_not_change_the_hits(backend):
    base = mesh_named("bunny.obj")
    rays = Rays.random(base.bounds, 4000, seed=12)
    ref = traced(binned.build(base), rays, backend)
    assert ref.hit.sum() > 200
    for scale in (1e-6, 1e-3, 1e3, 1e6):
        mesh = Mesh(base.vertices.astype(np.float64) * scale, base.faces)
        scaled = Rays(rays.origins.astype(np.float64) * scale, rays.directions)
        got = traced(binned.build(mesh), scaled, backend)
        assert np.array_equal(got.hit, ref.hit), scale
        assert oracle.agreement(got.t / scale, ref.t.astype(np.float64)).all(), scale
        # the oracle follows the same rule
        _, t_ref = oracle.intersect_brute(mesh, scaled[:500])
        assert oracle.agreement(got.t[:500], t_ref).all(), scale


def unit_cube() -> Mesh:
    v = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], np.float64)
    f = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]  # fmt: skip
    return Mesh(v, f, name="unit cube")


@pytest.mark.parametrize("backend", CPU_BACKENDS)
@pytest.mark.parametrize("intersection", list(traverse.INTERSECTIONS))
def test_a_ray_in_a_box_face_plane_counts_as_inside(backend, intersection):
    if intersection.startswith("mt-series"):
        pytest.skip("the series' |det| < 1e-4 is another matter (scale-dependent)")
    tree = binned.build(unit_cube())
    # in the max-face plane z = 1 and the min-face plane z = 0, with +0.0 and -0.0 in z
    origins = [[0.5, 0.5, 1.0]] * 2 + [[0.5, 0.5, 0.0]] * 2
    directions = [[1, 0, 0.0], [1, 0, -0.0]] * 2
    rays = Rays(origins, directions)
    hits = traced(tree, rays, backend, intersection=intersection)
    _, t_ref = oracle.intersect_brute(tree.mesh, rays)
    assert np.allclose(t_ref, 0.5)
    assert hits.hit.all(), hits.t
    np.testing.assert_allclose(hits.t, 0.5)
    # starting outside the box along x too: the face plane still counts
    rays = Rays([[-0.5, 0.5, 1.0], [-0.5, 0.5, 0.0]], [[1, 0, -0.0], [1, 0, 0.0]])
    _, t_ref = oracle.intersect_brute(tree.mesh, rays)
    assert np.allclose(t_ref, 0.5)  # the edge of the face x = 0
    np.testing.assert_allclose(traced(tree, rays, backend, intersection=intersection).t, 0.5)


def test_slab_test_face_planes_directly():
    lo, hi = np.zeros(3, np.float32), np.ones(3, np.float32)
    for z in (0.0, 1.0):
        for dz in (0.0, -0.0):
            for x in (0.5, -0.5):
                o = np.array([[x, 0.5, z]], np.float32)
                inv = traverse.inverse_directions(np.array([[1.0, 0.0, dz]]))
                for far_scale in (1.0, traverse.CONSERVATIVE_FAR):
                    t = traverse.intersect_boxes(o, inv, np.float32(np.inf), lo, hi, far_scale)
                    assert t[0] == pytest.approx(-0.5 if x > 0 else 0.5), (x, z, dz)
    # just outside the face plane: a miss, whatever the sign of the zero
    o = np.array([[0.5, 0.5, 1.0 + 1e-6]], np.float32)
    for dz in (0.0, -0.0):
        inv = traverse.inverse_directions(np.array([[1.0, 0.0, dz]]))
        assert traverse.intersect_boxes(o, inv, np.float32(np.inf), lo, hi)[0] == np.inf


def test_huge_coordinates_are_refused_and_unresolvable_scenes_warn():
    base = mesh_named("bunny.obj")
    v = base.vertices.astype(np.float64)
    with pytest.raises(ValueError, match="float32"):
        Mesh(v * 1e19, base.faces)
    with pytest.raises(ValueError, match="float32"):
        Mesh(np.concatenate([v, [[2 * MAX_COORDINATE, 0, 0]]]), base.faces)
    with pytest.warns(PrecisionWarning, match="cannot resolve"):
        Mesh(v + 1e7, base.faces)  # bunny's 0.007 edges under a float32 spacing of 1
    with pytest.warns(PrecisionWarning):  # one huge ground triangle next to the bunny
        ground = np.array([[-1e12, 0, -1e12], [1e12, 0, -1e12], [0, 0, 1e12]])
        Mesh.from_triangles(np.concatenate([v[base.faces], ground[None]]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning where float32 holds the scene
        for scale in (1e-6, 1.0, 1e15):
            Mesh(v * scale, base.faces)


@pytest.mark.parametrize("backend", CPU_BACKENDS)
def test_a_big_scene_that_float32_holds_gives_every_hit(backend):
    base = mesh_named("bunny.obj")
    mesh = Mesh(base.vertices.astype(np.float64) * 1e15, base.faces)
    rays = Rays.looking_at(mesh.bounds, 32, 32)
    _, t_ref = oracle.intersect_brute(mesh, rays)
    hits = traced(binned.build(mesh), rays, backend)
    assert np.isfinite(t_ref).sum() > 300
    assert oracle.agreement(hits, t_ref).all()


def test_numpy_memory_per_step_is_bounded_on_one_huge_leaf():
    n = 2_000_000  # identical triangles, all in the root leaf
    corners = np.tile(np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], np.float32), (n, 1, 1))
    mesh = Mesh.from_triangles(corners, name="2M identical triangles")
    nodes = np.zeros(2, NODE_DTYPE)
    nodes["aabb_min"][0], nodes["aabb_max"][0] = (0, 0, 0), (1, 1, 0)
    nodes["tri_count"][0] = n
    bvh = BVH(mesh, nodes, np.arange(n, dtype=np.uint32), "one leaf")
    rays = Rays(np.tile([[0.2, 0.2, 1.0]], (10, 1)), np.tile([[0, 0, -1.0]], (10, 1)))
    tracemalloc.start()
    try:
        hits = traverse.intersect(bvh, rays, threads=1, counters=True)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert hits.hit.all() and np.allclose(hits.t, 1.0)
    assert (hits.prim == 0).all()  # the first of equal hits, as the kernels pick it
    assert (hits.tris_tested == n).all()
    # the corners in leaf order (3 x 12 bytes a triangle) plus one step of bounded pairs; all
    # pairs at once would take rays x triangles x ~170 bytes (3.4 GB)
    assert peak < 3 * 12 * n + 400 * traverse.PAIRS_PER_STEP, f"{peak / 1e6:.0f} MB"
