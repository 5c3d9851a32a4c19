"""Checks that every builder must pass; each builder's test file runs them with its own build."""

from __future__ import annotations

import numpy as np
from conftest import mesh_named, oracle_answers

from bvhlab import oracle, traverse
from bvhlab.core import bvh as bvh_module
from bvhlab.core.bvh import MAX_TREE_DEPTH
from bvhlab.core.mesh import Mesh

DEGENERATE = {
    "identical": Mesh.from_triangles(np.tile([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], (300, 1, 1))),
    "same_centroid": Mesh.from_triangles(
        np.array(
            [[[-s, -s, 0], [2 * s, -s, 0], [-s, 2 * s, 0]] for s in np.geomspace(1e-3, 1e3, 200)]
        )
    ),
    "slivers": Mesh.from_triangles(
        np.stack(
            [
                np.stack([np.linspace(0, 1, 500), np.zeros(500), np.zeros(500)], 1),
                np.stack([np.linspace(0, 1, 500) + 1e-6, np.zeros(500), np.zeros(500)], 1),
                np.stack([np.linspace(0, 1, 500), np.full(500, 1e-7), np.zeros(500)], 1),
            ],
            axis=1,
        )
    ),
    # centroids at 2^-k: a midpoint split peels one triangle a level, far deeper than the stack
    "exponential": Mesh.from_triangles(
        (2.0 ** -np.arange(120))[:, None, None] * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]])[None]
        + (2.0 ** -np.arange(120))[:, None, None] * np.array([1, 0, 0])
    ),
    "single": Mesh.from_triangles([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]]),
    "flat_line": Mesh.from_triangles(
        np.zeros((50, 3, 3)) + np.arange(50)[:, None, None] * [1, 0, 0]
    ),
}


def check_invariants(build, name):
    tree = build(mesh_named(name))
    bvh_module.check(tree)
    assert tree.nodes.dtype.itemsize == 32
    return tree


def check_degenerate(build, name):
    tree = build(DEGENERATE[name])
    bvh_module.check(tree)
    assert tree.depths().max() < MAX_TREE_DEPTH
    return tree


def check_against_oracle(build, name):
    tree = build(mesh_named(name))
    for key, (rays, t_ref) in oracle_answers(name).items():
        for order in traverse.ORDERS:
            hits = traverse.intersect(tree, rays, order=order)
            ok = oracle.agreement(hits, t_ref)
            assert ok.all(), (
                f"{name}/{key}/{order}: {int((~ok).sum())} of {len(ok)} rays "
                f"disagree with the oracle, e.g. ray {int(np.flatnonzero(~ok)[0])}"
            )
