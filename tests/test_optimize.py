import numpy as np
import pytest
from builders_common import DEGENERATE, check_against_oracle
from conftest import mesh_named

from bvhlab import binned, naive, optimize, sah
from bvhlab.core import bvh as bvh_module


def _leaves(tree):
    leaf = tree.leaf_mask
    pairs = np.stack([tree.nodes["left_first"][leaf], tree.nodes["tri_count"][leaf]], axis=1)
    return pairs[np.lexsort(pairs.T[::-1])]


@pytest.mark.parametrize("build", [naive.build, sah.build, binned.build])
def test_same_leaves_lower_cost_valid_tree(build):
    tree = build(mesh_named("spiky:3000"))
    result = optimize.optimize(tree)
    new = result.bvh
    bvh_module.check(new)
    assert np.array_equal(_leaves(new), _leaves(tree))
    assert np.array_equal(new.tri_index, tree.tri_index)
    costs = result.costs
    assert costs[0] == pytest.approx(bvh_module.sah_cost(tree))
    assert costs[-1] == pytest.approx(bvh_module.sah_cost(new))
    assert all(b < a for a, b in zip(costs, costs[1:]))
    assert len(costs) == len(result.moves) + 1
    assert new.params["optimized"] is True


def test_naive_tree_improves_a_lot():
    tree = naive.build(mesh_named("bunny.obj"))
    result = optimize.optimize(tree)
    assert result.costs[-1] < 0.95 * result.costs[0]


@pytest.mark.parametrize("name", ["bunny.obj", "spiky:2000"])
def test_optimized_tree_agrees_with_the_oracle(name):
    check_against_oracle(lambda m: optimize.optimize(binned.build(m)).bvh, name)


@pytest.mark.parametrize("name", list(DEGENERATE))
def test_degenerate_input(name):
    tree = binned.build(DEGENERATE[name])
    new = optimize.optimize(tree).bvh
    bvh_module.check(new)
    assert new.depths().max() < bvh_module.MAX_TREE_DEPTH


def test_bad_rounds():
    with pytest.raises(ValueError, match="rounds"):
        optimize.optimize(binned.build("article1"), rounds=-1)


def test_cost_curve_plot(tmp_path):
    pytest.importorskip("matplotlib")
    result = optimize.optimize(binned.build(mesh_named("spiky:1000")))
    path = tmp_path / "curve.png"
    optimize.plot_costs({"spiky": result.costs}, path)
    assert path.stat().st_size > 1000 and path.read_bytes()[:4] == b"\x89PNG"
