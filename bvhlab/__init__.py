"""bvhlab: bounding volume hierarchies for ray tracing, stage by stage after Jacco Bikker's
"How to build a BVH" series.

Data flows one way: :class:`~bvhlab.core.mesh.Mesh` -> :class:`~bvhlab.core.bvh.BVH` (flat arrays) ->
:class:`~bvhlab.core.rays.Rays` -> :class:`~bvhlab.core.rays.Hits`.
"""

from bvhlab import data
from bvhlab._version import __version__
from bvhlab.core.bvh import BVH, NODE_DTYPE
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import HIT_DTYPE, Hits, Rays

__all__ = ["data", "BVH", "NODE_DTYPE", "Mesh", "load", "HIT_DTYPE", "Hits", "Rays", "__version__"]
