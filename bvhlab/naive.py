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
    return _build.build(load(mesh), choose_split, "naive", {"leaf_size": LEAF_SIZE})


def choose_split(level: _build.Level):
    """Per node: the longest axis, and how many centroids lie below its midpoint."""
    extent = level.box_max - level.box_min
    axis = np.argmax(extent, axis=1)
    plane = level.box_min[np.arange(len(axis)), axis] + 0.5 * extent[np.arange(len(axis)), axis]
    seg = level.segment
    centroid = level.payload[axis[seg], _build.CENTROID, np.arange(len(seg))]
    below = centroid < plane[seg]
    n_left = np.add.reduceat(below.astype(np.int64), level.starts)
    split = level.count > LEAF_SIZE
    return split, axis, n_left
