"""The data model every stage shares: meshes, BVH node arrays, rays and hits, instances, images.

Nothing here imports a stage; stages, scenes and the lab tools import from here.
"""
