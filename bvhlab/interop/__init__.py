"""bvhlab behind other libraries' interfaces (``bvhlab.interop.trimesh``: a ray intersector)."""
