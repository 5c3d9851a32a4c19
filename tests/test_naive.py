import pytest
from builders_common import DEGENERATE, check_against_oracle, check_degenerate, check_invariants
from conftest import SCENES, SHARED_MESHES

from bvhlab import naive


@pytest.mark.parametrize("name", SHARED_MESHES + SCENES)
def test_invariants(name):
    check_invariants(naive.build, name)


@pytest.mark.parametrize("name", list(DEGENERATE))
def test_degenerate_input_terminates_with_a_valid_tree(name):
    check_degenerate(naive.build, name)


@pytest.mark.parametrize("name", SHARED_MESHES + SCENES)
def test_traversal_matches_oracle(name):
    check_against_oracle(naive.build, name)


def test_leaves_hold_at_most_two_unless_inseparable():
    from conftest import mesh_named

    tree = naive.build(mesh_named("soup:3000"))
    assert tree.nodes["tri_count"].max() <= naive.LEAF_SIZE
    assert tree.method == "naive" and tree.params == {"leaf_size": 2}


def test_depth_is_capped_by_the_stack():
    from bvhlab.core.bvh import MAX_TREE_DEPTH

    tree = naive.build(DEGENERATE["exponential"])
    # the cap, not the 120 levels the data asks for
    assert tree.depths().max() == MAX_TREE_DEPTH - 1
