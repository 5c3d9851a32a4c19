"""warp's own ``wp.Mesh`` ray query, as a benchmark peer of bvhlab's kernels (same rays, same
hit record)."""

import warp as wp

from .traverse import MISS, NO_HIT, Hit

wp.set_module_options({"enable_backward": False})


@wp.kernel
def mesh_closest_hit(
    mesh: wp.uint64,
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    t_max: wp.array(dtype=float),
    any_hit: int,
    hits: wp.array(dtype=Hit),
):
    i = wp.tid()
    hit = Hit()
    hit.t = NO_HIT
    hit.u = 0.0
    hit.v = 0.0
    hit.inst_prim = MISS
    if any_hit != 0:
        if wp.mesh_query_ray_anyhit(mesh, origins[i], directions[i], t_max[i]):
            hit.t = 0.0
            hit.inst_prim = wp.uint32(0)
    else:
        q = wp.mesh_query_ray(mesh, origins[i], directions[i], t_max[i])
        if q.result:
            hit.t = q.t
            hit.u = q.u
            hit.v = q.v
            hit.inst_prim = wp.uint32(q.face)
    hits[i] = hit
