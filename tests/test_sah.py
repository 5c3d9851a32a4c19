import pytest
from builders_common import DEGENERATE, check_against_oracle, check_degenerate, check_invariants
from conftest import SCENES, SHARED_MESHES

from bvhlab import sah


@pytest.mark.parametrize("name", SHARED_MESHES + SCENES)
def test_invariants(name):
    check_invariants(sah.build, name)


@pytest.mark.parametrize("name", list(DEGENERATE))
def test_degenerate_input_terminates_with_a_valid_tree(name):
    check_degenerate(sah.build, name)


@pytest.mark.parametrize("name", SHARED_MESHES + SCENES)
def test_traversal_matches_oracle(name):
    check_against_oracle(sah.build, name)


def test_float_keys_keep_order_and_round_trip():
    import numpy as np

    x = np.array([-np.inf, -3.5, -1e-30, -0.0, 0.0, 1e-30, 2.0, np.inf], np.float32)
    k = sah.float_to_key(x)
    assert np.all(np.diff(k.astype(np.int64)) > 0)
    np.testing.assert_array_equal(sah.key_to_float(k), x)


def test_sweep_finds_the_obvious_split():
    import numpy as np

    from bvhlab.core.mesh import Mesh

    tri = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]])
    m = Mesh.from_triangles(
        np.stack([tri, tri + [0.2, 0, 0], tri + [10, 0, 0], tri + [10.2, 0, 0]])
    )
    tree = sah.build(m)
    left = tree.nodes[tree.nodes["left_first"][0]]
    assert (
        left["aabb_max"][0] < 1 and tree.nodes[tree.nodes["left_first"][0] + 1]["aabb_min"][0] > 9
    )


def test_cost_is_no_worse_than_binned():
    from conftest import mesh_named

    from bvhlab import binned

    for name in ("bunny.obj", "spiky:2000"):
        m = mesh_named(name)
        assert sah.build(m).stats()["sah_cost"] <= binned.build(m).stats()["sah_cost"] * 1.0001
