"""Reference solution of notebook 9's warp kernel: one GPU thread per ray.

Kept apart from ``solutions.py`` so that the other notebooks do not import warp, and so that
this module (a warp module of its own: warp compiles every kernel of a Python module together)
holds one small kernel and compiles quickly.
"""

import warp as wp

# no gradients through a slab test: skip the adjoint code (half the compile time)
wp.set_module_options({"enable_backward": False})


@wp.kernel
def nearest_box(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    box_min: wp.array(dtype=wp.vec3),
    box_max: wp.array(dtype=wp.vec3),
    t_entry: wp.array(dtype=wp.float32),
    box_id: wp.array(dtype=wp.int32),
):
    """Per ray (one thread each): the nearest of the boxes it enters, by the slab test.

    Writes ``t_entry[ray]`` (inf where the ray enters no box) and ``box_id[ray]`` (-1 there).
    """
    ray = wp.tid()  # this thread's ray
    origin = origins[ray]
    inv = wp.cw_div(wp.vec3(1.0, 1.0, 1.0), directions[ray])  # 1 / d, once per ray
    t_best = wp.float32(wp.inf)  # warp: a variable the loop changes needs its type
    best = wp.int32(-1)
    for b in range(box_min.shape[0]):
        t1 = wp.cw_mul(box_min[b] - origin, inv)  # the three min planes
        t2 = wp.cw_mul(box_max[b] - origin, inv)  # the three max planes
        near = wp.min(t1, t2)  # per axis: where the ray enters the slab
        far = wp.max(t1, t2)  # and where it leaves
        t_near = wp.max(wp.max(near[0], near[1]), near[2])  # inside all three: the latest entry
        t_far = wp.min(wp.min(far[0], far[1]), far[2])  # until the earliest exit
        if t_far >= t_near and t_near < t_best and t_far > 0.0:
            t_best = t_near  # later boxes must start nearer than this one
            best = b
    t_entry[ray] = t_best
    box_id[ray] = best
