import numpy as np
import pytest
from builders_common import DEGENERATE, check_against_oracle, check_degenerate, check_invariants
from conftest import SCENES, SHARED_MESHES, mesh_named

from bvhlab import binned, build, sbvh
from bvhlab.core.mesh import Mesh


@pytest.mark.parametrize("name", SHARED_MESHES + SCENES)
def test_invariants(name):
    tree = check_invariants(sbvh.build, name)
    assert tree.nodes["tri_count"].max() <= build.MAX_LEAF_SIZE


@pytest.mark.parametrize("name", list(DEGENERATE))
def test_degenerate_input_terminates_with_a_valid_tree(name):
    check_degenerate(sbvh.build, name)


@pytest.mark.parametrize("name", ["bunny.obj", "teapot.obj", "spiky:2000", "soup:3000"])
def test_traversal_matches_oracle(name):
    check_against_oracle(sbvh.build, name)


def _long_thin(n=400, seed=3):
    """Long, thin triangles at random angles: where spatial splits pay."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, (n, 3))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    b = a + d
    c = a + 0.01 * rng.normal(size=(n, 3))
    return Mesh.from_triangles(np.stack([a, b, c], axis=1))


def test_spatial_splits_on_long_triangles_never_cost_more():
    mesh = _long_thin()
    s, b = sbvh.build(mesh), binned.build(mesh)
    st = s.stats()
    assert st["duplicated_references"] > 0
    assert st["references"] == len(s.tri_index) <= 1.3 * len(mesh)
    assert st["sah_cost"] <= b.stats()["sah_cost"] * 1.0001


def test_spatial_splits_lower_the_cost_on_bigben():
    mesh = mesh_named("bigben.tri")
    assert sbvh.build(mesh).stats()["sah_cost"] < 0.985 * binned.build(mesh).stats()["sah_cost"]


def test_alpha_one_is_plain_binning():
    mesh = _long_thin()
    s = sbvh.build(mesh, alpha=1.0)
    b = binned.build(mesh)
    assert s.stats()["duplicated_references"] == 0
    assert s.stats()["sah_cost"] == pytest.approx(b.stats()["sah_cost"])


def test_duplicate_budget_holds():
    mesh = _long_thin()
    for share in (0.0, 0.05):
        s = sbvh.build(mesh, max_duplicates=share)
        assert s.stats()["duplicated_references"] <= share * len(mesh)


def test_clip_to_slab_keeps_the_part_inside():
    tri = np.array([[[0, 0, 0], [4, 0, 0], [0, 2, 0]]], np.float32)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    c_lo, c_hi = sbvh.clip_to_slab(tri, np.array([0]), np.array([2.0]), np.array([3.0]), lo, hi)
    np.testing.assert_allclose(c_lo[0], [2, 0, 0], atol=1e-6)
    np.testing.assert_allclose(c_hi[0], [3, 1, 0], atol=1e-6)
    # a slab the triangle misses leaves an empty box
    c_lo, c_hi = sbvh.clip_to_slab(tri, np.array([0]), np.array([5.0]), np.array([6.0]), lo, hi)
    assert np.any(c_lo > c_hi)


@pytest.mark.parametrize(
    "kw",
    [{"alpha": -1}, {"alpha": 2}, {"max_duplicates": -0.1}, {"spatial_bins": 1}, {"bins": 2.5}],
)
def test_bad_options(kw):
    with pytest.raises(ValueError):
        sbvh.build(mesh_named("article1"), **kw)
