"""Check cells of notebook 12 ("Which metric predicts traversal cost?"), kept apart from
``checks.py``: ``check(name, value)`` works as there and returns the same :class:`checks.Result`.

The hands-on cell asks for ``epo_node_area(tree, node)``: the end-point overlap area of one
node, ``A((S \\ Q(n)) & box(n))``. The check compares it with :func:`bvhlab.metrics.epo_areas`
on nodes of its own choosing and, when the answer is wrong, names the mistake it matches (the
node's own triangles counted, whole triangles instead of their parts inside the box, ...).
"""

from __future__ import annotations

import numpy as np
from checks import Result, run_check

from bvhlab import metrics
from bvhlab.builders import build_bvh
from bvhlab.core.shapes import make as make_shape

#: name -> (what it checks, checker(value) -> (ok, why))
CHECKS: dict = {}


def check(name: str, value) -> Result:
    """Check ``value`` against check ``name`` (as :func:`checks.check`)."""
    return run_check(CHECKS, name, value)


def _register(name: str, about: str):
    def wrap(checker):
        CHECKS[name] = (about, checker)
        return checker

    return wrap


# ---------------------------------------------------------------------------------------------
# the mistakes the check recognises: each returns the area a student making it would get


def _others(tree, node):
    own = tree.tri_index[metrics.subtree_slots(tree, node)]
    others = np.ones(len(tree.mesh), bool)
    others[own] = False
    return others


def _clip_sum(tree, node, keep):
    c = tree.mesh.corners[keep]
    box = tree.nodes[node]
    lo = np.broadcast_to(box["aabb_min"], (len(c), 3))
    hi = np.broadcast_to(box["aabb_max"], (len(c), 3))
    return float(metrics.clipped_areas(c[:, 0], c[:, 1], c[:, 2], lo, hi).sum())


def _overlapping(tree, node):
    c = tree.mesh.corners
    box = tree.nodes[node]
    return np.all((c.min(axis=1) <= box["aabb_max"]) & (c.max(axis=1) >= box["aabb_min"]), axis=1)


def _tri_area(tree):
    c = tree.mesh.corners
    return metrics.triangle_areas(c[:, 0], c[:, 1], c[:, 2])


MISTAKES = {
    "own_included": (
        lambda tree, node: _clip_sum(tree, node, np.ones(len(tree.mesh), bool)),
        "it counts the node's own triangles too: EPO is the surface inside the box that the "
        "subtree does NOT hold (S minus Q(n)), so leave out the triangles of the subtree",
    ),
    "whole_triangles": (
        lambda tree, node: float(
            _tri_area(tree)[_others(tree, node) & _overlapping(tree, node)].sum()
        ),
        "it adds whole triangles whose box overlaps the node's box: only the part of each "
        "triangle inside the box counts, so clip each triangle to the box (metrics.clipped_areas)",
    ),
    "centroids": (
        lambda tree, node: float(
            _tri_area(tree)[
                _others(tree, node)
                & np.all(
                    (tree.mesh.corners.mean(axis=1) >= tree.nodes[node]["aabb_min"])
                    & (tree.mesh.corners.mean(axis=1) <= tree.nodes[node]["aabb_max"]),
                    axis=1,
                )
            ].sum()
        ),
        "it counts the whole area of triangles whose centroid lies in the box: a triangle can "
        "reach into the box with its centroid outside, and stick out with it inside: clip it",
    ),
    "weighted": (
        lambda tree, node: (
            metrics.epo_areas(tree)[node]
            * float(metrics.node_table(tree).cost()[node])
            / metrics.surface_area(tree.mesh)
        ),
        "it returns the node's share of the EPO cost (weighted by c(n) and divided by A(S)): "
        "the cell asks for the area itself, A((S minus Q(n)) & box(n)), unweighted",
    ),
}


def _cases():
    """(tree, node) pairs: interior nodes and leaves with overlap, on two meshes."""
    out = []
    for mesh in (make_shape("icosphere:320"), make_shape("spiky:500")):
        tree = build_bvh(mesh, "binned", bins=8)
        area = metrics.epo_areas(tree)
        leaf = tree.nodes["tri_count"] > 0
        depth = tree.depths()
        for pick in (~leaf & (depth == 1), ~leaf & (depth >= 3), leaf):
            candidates = np.flatnonzero(pick & (area > 0))
            if len(candidates):
                out.append((tree, int(candidates[len(candidates) // 2]), area))
    return out


@_register("epo_node", "epo_node_area(tree, node): the end-point overlap area of one node")
def _check_epo_node(f):
    for tree, node, area in _cases():
        want = float(area[node])
        got = float(f(tree, node))
        if np.isclose(got, want, rtol=1e-6, atol=1e-12):
            continue
        for _, (mistake, why) in MISTAKES.items():
            if np.isclose(got, mistake(tree, node), rtol=1e-6, atol=1e-12):
                return False, f"node {node} of {tree.mesh.name}: {got:.6g}, not {want:.6g}: {why}"
        return False, (
            f"node {node} of {tree.mesh.name} ({'leaf' if tree.nodes['tri_count'][node] else 'interior'}): "
            f"yours {got:.6g}, bvhlab's metrics.epo_areas {want:.6g}"
        )
    return (
        True,
        "the same areas as bvhlab.metrics.epo_areas on interior nodes and leaves of two meshes",
    )
