"""Stage 1 (article 1): split at the midpoint of the node box's longest axis.

A triangle goes left when its centroid lies below the plane. A node with at most
:data:`LEAF_SIZE` triangles, or whose triangles all fall on one side, becomes a leaf.
"""

from __future__ import annotations

import numpy as np

from bvhlab import build as _build
from bvhlab.core.bvh import BVH
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh

#: Article 1 stops splitting at two triangles.
LEAF_SIZE = 2


def build(mesh: Mesh | str) -> BVH:
    """Build a BVH by midpoint splits (article 1).

    Parameters
    ----------
    mesh : Mesh or str
        The mesh, or anything :func:`bvhlab.core.loaders.load` takes.

    Returns
    -------
    BVH
        ``method="naive"``.
    """
    return _build.build(
        load(mesh),
        choose_split,
        "naive",
        {"leaf_size": LEAF_SIZE},
        presorted=False,
        centers="triangle",
    )


def choose_split(level: _build.Level):
    """Per node: split at the midpoint of the longest axis; ``(split, goes_left)``."""
    extent = level.box_max - level.box_min
    axis = np.argmax(extent, axis=1)
    rows = np.arange(len(axis))
    plane = level.box_min[rows, axis] + np.float32(0.5) * extent[rows, axis]
    seg = level.segment
    goes_left = level.centroid[axis[seg], np.arange(len(seg))] < plane[seg]
    return level.count > LEAF_SIZE, goes_left
