"""bvhlab: bounding volume hierarchies for ray tracing, stage by stage after Jacco Bikker's
"How to build a BVH" series.

Data flows one way: :class:`~bvhlab.mesh.Mesh` -> :class:`~bvhlab.bvh.BVH` (flat arrays) ->
:class:`~bvhlab.rays.Rays` -> :class:`~bvhlab.rays.Hits`.
"""

from .bvh import BVH, NODE_DTYPE
from .mesh import Mesh, load
from .rays import HIT_DTYPE, Hits, Rays

__version__ = "0.1.0"
__all__ = ["BVH", "NODE_DTYPE", "Mesh", "load", "HIT_DTYPE", "Hits", "Rays", "__version__"]
