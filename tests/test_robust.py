"""Hard cases: rays aimed exactly at the shared vertices and edges of closed meshes."""

import html

import numpy as np
import pytest

from bvhlab import binned, oracle, traverse
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Rays
from bvhlab.trace import trace as trace_on

BACKENDS = ["numpy", "warp-cpu"]


def aimed_rays(mesh, at="vertices"):
    """From outside a unit-ish closed mesh centred at the origin, straight at its vertices or
    at the midpoints of its edges."""
    v = mesh.vertices.astype(np.float64)
    if at == "vertices":
        target = v
    else:
        e = np.concatenate([mesh.faces[:, [0, 1]], mesh.faces[:, [1, 2]], mesh.faces[:, [2, 0]]])
        target = (v[e[:, 0]] + v[e[:, 1]]) / 2
    away = target / np.linalg.norm(target, axis=1, keepdims=True)
    return Rays(target + 3 * away, -3 * away)


def trace(tree, rays, backend, **kw):
    if backend != "numpy":
        pytest.importorskip("warp", reason="warp-lang is not installed")
    return trace_on(tree, rays, backend=backend, **kw)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", ["icosphere:2000", "sphere:20000", "spiky:5000"])
@pytest.mark.parametrize("at", ["vertices", "edges"])
def test_watertight_and_conservative_never_leak(backend, name, at):
    mesh = load(name)
    tree = binned.build(mesh)
    rays = aimed_rays(mesh, at)
    hits = trace(tree, rays, backend, intersection="watertight-conservative")
    assert hits.hit.all(), f"{int((~hits.hit).sum())} leaks"
    # and it is the default
    np.testing.assert_array_equal(trace(tree, rays, backend).record, hits.record)


def test_moller_trumbore_leaks_where_watertight_does_not():
    mesh = load("sphere:20000")
    tree = binned.build(mesh)
    rays = aimed_rays(mesh, "vertices")
    leaks = int((~traverse.intersect(tree, rays, intersection="mt").hit).sum())
    assert leaks > 0  # the float32 test slips between triangles at shared vertices


@pytest.mark.parametrize("backend", BACKENDS)
def test_watertight_agrees_with_oracle_and_backends_agree(backend):
    mesh = load("spiky:2000")
    tree = binned.build(mesh)
    rays = Rays.random(mesh.bounds, 1500, seed=8)
    _, t_ref = oracle.intersect_brute(mesh, rays)
    hits = trace(tree, rays, backend, intersection="watertight-conservative")
    assert oracle.agreement(hits, t_ref).all()
    ref = traverse.intersect(tree, rays, intersection="watertight-conservative")
    np.testing.assert_array_equal(hits.record, ref.record)


def test_watertight_barycentrics_match_moller_trumbore():
    m = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    o, d = np.array([[0.2, 0.3, 1.0]]), np.array([[0.0, 0.0, -1.0]])
    t1, u1, v1 = traverse.intersect_triangles(o, d, *m.corners.transpose(1, 0, 2))
    t2, u2, v2 = traverse.intersect_triangles_watertight(o, d, *m.corners.transpose(1, 0, 2))
    np.testing.assert_allclose([t1[0], u1[0], v1[0]], [t2[0], u2[0], v2[0]], rtol=1e-6)


def test_robustness_report_runs_and_targets_hold(tmp_path):
    from bvhlab.lab import robust

    rows = robust.run(
        quick=True, backends=("numpy",), json_path=tmp_path / "r.json", svg_path=tmp_path / "r.svg"
    )
    svg = (tmp_path / "r.svg").read_text()
    assert "<svg" in svg and all(html.escape(variant) in svg for variant in robust.VARIANTS)
    for r in rows:
        assert set(r) >= {
            "case",
            "variant",
            "backend",
            "mrays_per_s",
            "leak_rate",
            "false_hit_rate",
            "max_rel_t_error",
        }
    robust_rows = [
        r for r in rows if r["variant"] == "watertight-conservative" and "1e+07" not in r["case"]
    ]
    assert robust_rows and all(r["leak_rate"] == 0 for r in robust_rows)
    series = [r for r in rows if r["variant"].startswith("mt-series") and "x0.001" in r["case"]]
    assert series[0]["leak_rate"] == 1.0  # the absolute epsilon rejects every tiny triangle


def test_two_sided_parallel_test_is_the_same_predicate():
    mesh = load("spiky:2000")
    tree = binned.build(mesh)
    rays = Rays.random(mesh.bounds, 2000, seed=5)
    a = trace(tree, rays, "warp-cpu", intersection="mt-series")
    b = trace(tree, rays, "warp-cpu", intersection="mt-series-two-sided")
    np.testing.assert_array_equal(a.record, b.record)


@pytest.mark.parametrize("case", ["one spot", "huge over tiny"])
def test_adversarial_builder_inputs_give_valid_shallow_trees(case):
    from bvhlab import naive, sah
    from bvhlab.core import bvh as bvh_module
    from bvhlab.core.bvh import MAX_TREE_DEPTH
    from bvhlab.scenes import hardcases

    # 20,000 triangles take the same paths as the million of `bvhlab robustness` (all centroids
    # equal, one triangle a million times larger) at a fiftieth of the time
    mesh = hardcases.builder_cases(n=20_000)[case]
    for build in (naive.build, binned.build, sah.build):
        tree = build(mesh)
        bvh_module.check(tree)  # every triangle in one leaf, boxes nested
        assert tree.depths().max() < MAX_TREE_DEPTH


@pytest.mark.parametrize("backend", BACKENDS)
def test_rays_in_box_face_planes_hit_with_every_variant(backend):
    from bvhlab.core.intersection import INTERSECTIONS
    from bvhlab.scenes import hardcases

    case = hardcases.face_plane_case(3)
    tree = binned.build(case.mesh)
    _, t_ref = oracle.intersect_brute(case.mesh, case.rays)
    assert np.isfinite(t_ref).all()
    for name in INTERSECTIONS:  # the slab test is the same in all; the series' clamp lost half
        hits = trace(tree, case.rays, backend, intersection=name)
        assert hits.hit.all(), f"{name}: {int((~hits.hit).sum())} of {len(hits)} leak"
        assert oracle.agreement(hits, t_ref).all(), name


def test_hard_cases_past_float32_resolution_warn():
    from bvhlab.core.mesh import PrecisionWarning
    from bvhlab.scenes import hardcases

    with pytest.warns(PrecisionWarning, match="cannot resolve"):
        hardcases.closed_mesh_case("edges", offset=1e7, n=2000)
