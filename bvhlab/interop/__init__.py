"""bvhlab behind other libraries' interfaces.

:class:`RayMeshIntersector` answers trimesh's ray queries with a bvhlab BVH:
``mesh.ray = bvhlab.interop.RayMeshIntersector(mesh)``.
"""

from bvhlab.interop.trimesh_ray import RayMeshIntersector, all_hits

__all__ = ["RayMeshIntersector", "all_hits"]
