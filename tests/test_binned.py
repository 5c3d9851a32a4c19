import pytest
from builders_common import DEGENERATE, check_against_oracle, check_degenerate, check_invariants
from conftest import SCENES, SHARED_MESHES

from bvhlab import binned


@pytest.mark.parametrize("name", SHARED_MESHES + SCENES)
def test_invariants(name):
    check_invariants(binned.build, name)


@pytest.mark.parametrize("name", list(DEGENERATE))
def test_degenerate_input_terminates_with_a_valid_tree(name):
    check_degenerate(binned.build, name)


@pytest.mark.parametrize("name", SHARED_MESHES + SCENES)
def test_traversal_matches_oracle(name):
    check_against_oracle(binned.build, name)


def test_more_bins_approach_the_full_sweep():
    from conftest import mesh_named

    from bvhlab import sah

    m = mesh_named("bunny.obj")
    full = sah.build(m).stats()["sah_cost"]
    costs = [binned.build(m, bins=b).stats()["sah_cost"] for b in (4, 32)]
    assert full <= costs[1] <= costs[0] * 1.001
    assert costs[1] <= 1.02 * full  # measured 1.3% on bunny; see the README's build table


@pytest.mark.parametrize("bins", [1, 2.7, 10**6, "8", True, None])
def test_bad_bins_are_refused(bins):
    with pytest.raises(ValueError, match="bins must be an integer in 2..1024"):
        binned.build("article1", bins=bins)


def test_bad_rule_is_refused():
    with pytest.raises(ValueError, match="cost rule"):
        binned.build("article1", rule="tinybvh")


def test_article3_rule_makes_smaller_leaves():
    from conftest import mesh_named

    m = mesh_named("bunny.obj")
    consistent, article = binned.build(m), binned.build(m, rule="article3")
    assert article.stats()["mean_leaf_size"] < consistent.stats()["mean_leaf_size"]
    # the consistent rule minimises what is reported
    assert consistent.stats()["sah_cost"] < article.stats()["sah_cost"]
