import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, oracle, refit, traverse
from bvhlab.core import bvh as bvh_module
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays


def fresh_boxes(tree, mesh):
    """Boxes recomputed from scratch for the same topology, node by node from the triangles."""
    corners = mesh.corners[tree.tri_index]
    lo = np.full((len(tree.nodes), 3), np.inf, np.float32)
    hi = np.full((len(tree.nodes), 3), -np.inf, np.float32)
    # every slot's triangle box propagates to all its ancestors: walk up via a parent array
    parent = np.full(len(tree.nodes), -1)
    inner = np.flatnonzero((tree.nodes["tri_count"] == 0) & (tree.depths() >= 0))
    kids = tree.nodes["left_first"][inner].astype(int)
    parent[kids], parent[kids + 1] = inner, inner
    leaf = np.flatnonzero(tree.nodes["tri_count"] > 0)
    first, count = (
        tree.nodes["left_first"][leaf].astype(int),
        tree.nodes["tri_count"][leaf].astype(int),
    )
    owner = np.repeat(leaf, count)
    slots = np.repeat(first - (np.cumsum(count) - count), count) + np.arange(count.sum())
    node = owner.copy()
    tri_lo, tri_hi = corners[slots].min(axis=1), corners[slots].max(axis=1)
    while (node >= 0).any():  # a loop over tree depth
        ok = node >= 0
        np.minimum.at(lo, node[ok], tri_lo[ok])
        np.maximum.at(hi, node[ok], tri_hi[ok])
        node = np.where(ok, parent[np.maximum(node, 0)], -1)
    return lo, hi


@pytest.mark.parametrize("animation", ["twist", "wave", "explode"])
def test_refit_bounds_equal_fresh_and_traversal_matches_oracle(animation):
    base = mesh_named("spiky:5000")
    if animation == "explode":
        base = refit.explode(base, 0.0)
    tree = binned.build(base)
    moved = {
        "twist": lambda: refit.twist(base, 1.5),
        "wave": lambda: refit.wave(base, 0.7),
        "explode": lambda: refit.explode(base, 0.3),
    }[animation]()
    fitted = refit.refit(tree, moved)
    bvh_module.check(fitted)
    lo, hi = fresh_boxes(fitted, moved)
    used = fitted.depths() >= 0
    np.testing.assert_array_equal(fitted.nodes["aabb_min"][used], lo[used])
    np.testing.assert_array_equal(fitted.nodes["aabb_max"][used], hi[used])
    rays = Rays.random(moved.bounds, 300, seed=4)
    _, t_ref = oracle.intersect_brute(moved, rays)
    assert oracle.agreement(traverse.intersect(fitted, rays), t_ref).all()


def test_refit_degrades_and_policy_rebuilds():
    base = refit.explode(mesh_named("soup:3000"), 0.0)
    policy = refit.RefitPolicy(binned.build, threshold=1.5)
    for k in range(6):  # a loop over animation frames
        policy.update(refit.explode(base, 0.2 * k))
    actions = [entry["action"] for entry in policy.log]
    assert actions[0] == "build" and "rebuild" in actions
    assert all(e["cost_ratio"] <= 1.5 for e in policy.log if e["action"] == "refit")


def test_refit_rejects_other_faces():
    tree = binned.build(mesh_named("article1"))
    with pytest.raises(ValueError, match="same faces"):
        refit.refit(tree, load("soup:65"))
    with pytest.raises(ValueError, match="threshold"):
        refit.RefitPolicy(binned.build, threshold=0.5)
