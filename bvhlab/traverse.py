"""Closest-hit traversal in numpy: the readable reference of the warp kernels.

The loop runs once per traversal *step*, for all rays still working at once (a wavefront). In
every step each ray is at one node:

* a leaf: test its triangles (Möller–Trumbore), keep the closest hit, pop the next node;
* an interior node: slab-test both children against the ray and its current closest ``t``;
  ``order="near"`` (article 2) descends into the nearer child and pushes the farther one,
  ``order="unordered"`` (article 1) takes the left child first, whatever the distances;
  with no child hit, pop.

A ray is done when it pops from an empty stack. Each ray has its own stack of
:data:`bvhlab.core.bvh.MAX_DEPTH` entries, which the builders' depth limit guarantees is enough.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from bvhlab.core.bvh import BVH, MAX_DEPTH, ROOT
from bvhlab.core.rays import MISS, Hits, Rays

#: The series' Möller–Trumbore rejects a triangle when ``|det| < 0.0001`` (ray nearly parallel to
#: its plane). ``det`` is ``-dot(direction, e1 x e2)``: twice the triangle's area times the cosine
#: to its normal, so this absolute threshold depends on the mesh's scale. On bunny.obj (twice
#: the median area 2e-5) it rejects almost every triangle; on armadillo.tri every hit steeper
#: than about 84 degrees. Pass ``det_epsilon=SERIES_DET_EPSILON`` to get the series' test.
SERIES_DET_EPSILON = 1e-4
#: The default: reject only ``det == 0`` (a ray exactly parallel to the plane), scale-free.
DET_EPSILON = 0.0
#: A hit must lie at ``t > T_MIN`` (the series' 0.0001), which keeps a ray from hitting the
#: surface it starts on.
T_MIN = 1e-4
#: "No hit" distance of the slab test.
NO_HIT = np.float32(np.inf)
#: Reciprocal direction components are clamped to +-BIG_INVERSE (the series' 1e30), so that an
#: axis-parallel ray starting exactly on a slab plane computes ``0 * 1e30 = 0``, not the NaN of
#: ``0 * inf``: such a ray counts as inside that slab (it touches the box).
BIG_INVERSE = np.float32(1e30)
#: Ize's conservative slab test (JCGT 2013) widens each box's exit distance by this factor,
#: ``1 + 2 gamma(3)`` with ``gamma(n) = n u / (1 - n u)``, ``u = 2**-24``: the worst rounding of
#: the three float32 operations behind a slab distance, so a box is never missed by rounding.
CONSERVATIVE_FAR = np.float32(1 + 2 * (3 * 2.0**-24) / (1 - 3 * 2.0**-24))
#: Rays per chunk when traversing on several threads.
CHUNK = 1 << 16

ORDERS = ("near", "unordered")


def intersect_triangles(
    origins, directions, v0, v1, v2, dtype=np.float32, det_epsilon: float = DET_EPSILON
):
    """Möller–Trumbore for pairs of rays and triangles, elementwise.

    Parameters
    ----------
    origins, directions, v0, v1, v2 : (..., 3) arrays
        Broadcast against each other; computed in ``dtype``.

    Returns
    -------
    t, u, v : (...) arrays of ``dtype``
        ``t`` is inf where the ray misses the triangle (``det == 0`` or ``|det| < det_epsilon``,
        ``u`` or ``v`` outside the triangle, or ``t <= T_MIN``); edges and corners count as
        inside.
    """
    o, d, a, b, c = (_xyz(x, dtype) for x in (origins, directions, v0, v1, v2))
    edge1 = [b[k] - a[k] for k in range(3)]
    edge2 = [c[k] - a[k] for k in range(3)]
    h = _cross(d, edge2)
    det = _dot(edge1, h)
    parallel = (np.abs(det) < det_epsilon) | (det == 0)
    f = dtype(1) / np.where(parallel, dtype(1), det)
    s = [o[k] - a[k] for k in range(3)]
    u = f * _dot(s, h)
    q = _cross(s, edge1)
    v = f * _dot(d, q)
    t = f * _dot(edge2, q)
    miss = parallel | (u < 0) | (u > 1) | (v < 0) | (u + v > 1) | ~(t > T_MIN)
    return np.where(miss, dtype(np.inf), t), u, v


def intersect_triangles_watertight(origins, directions, v0, v1, v2, dtype=np.float32):
    """The watertight ray-triangle test of Woop, Benthin and Wald (JCGT 2013), elementwise.

    The triangle is moved into a frame where the ray runs along +z from the origin (a
    permutation of axes and a shear, no rotation), so the 2D edge functions ``U, V, W`` of the
    three edges are computed the same way for a triangle and its neighbour: a ray through a
    shared edge or vertex cannot slip between them. The sheared 2D corners are float32, as in
    the paper; the edge functions are evaluated in float64, where the products of float32
    values are exact, so their signs are exact (the paper falls back to double only for exact
    zeros, which mixes precisions between neighbours). Edges count as inside. Same outputs as
    :func:`intersect_triangles` (``u``, ``v`` the weights of ``v1``, ``v2``).
    """
    o, d, a, b, c = (np.asarray(x, dtype) for x in (origins, directions, v0, v1, v2))
    shape = np.broadcast_shapes(o.shape, d.shape, a.shape, b.shape, c.shape)
    o, d, a, b, c = (np.broadcast_to(x, shape) for x in (o, d, a, b, c))
    kz = np.argmax(np.abs(d), axis=-1)
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    flip = np.take_along_axis(d, kz[..., None], -1)[..., 0] < 0
    kx, ky = np.where(flip, ky, kx), np.where(flip, kx, ky)  # keep the winding

    def pick(v, k):
        return np.take_along_axis(v, k[..., None], -1)[..., 0]

    dz = pick(d, kz)
    sx, sy = pick(d, kx) / dz, pick(d, ky) / dz
    rel = [v - o for v in (a, b, c)]
    (ax, ay), (bx, by), (cx, cy) = (
        (
            (pick(r, kx) - sx * pick(r, kz)).astype(np.float64),
            (pick(r, ky) - sy * pick(r, kz)).astype(np.float64),
        )
        for r in rel
    )
    # products of float32 values are exact in float64, so each edge function has its exact
    # sign, the same for both triangles of an edge
    U, V, W = cx * by - cy * bx, ax * cy - ay * cx, bx * ay - by * ax
    z = [pick(r, kz) / dz for r in rel]
    outside = ((U < 0) | (V < 0) | (W < 0)) & ((U > 0) | (V > 0) | (W > 0))
    det = U + V + W
    bad = outside | (det == 0)
    det = np.where(bad, 1, det)
    t = ((U * z[0] + V * z[1] + W * z[2]) / det).astype(dtype)
    miss = bad | ~(t > T_MIN)
    return (np.where(miss, dtype(np.inf), t), (V / det).astype(dtype), (W / det).astype(dtype))


def _xyz(x, dtype):
    x = np.asarray(x, dtype)
    return x[..., 0], x[..., 1], x[..., 2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def intersect_boxes(origins, inv_directions, t_best, box_min, box_max, conservative=False):
    """Slab test of rays against boxes, elementwise (float32, as in article 2).

    ``inv_directions`` come from :func:`safe_inverse`. Returns the entry distance, or
    :data:`NO_HIT` where the ray misses the box, the box lies behind the ray, or it starts
    beyond ``t_best``. ``conservative`` multiplies the exit distance by :data:`CONSERVATIVE_FAR`.
    """
    t_near, t_far = -NO_HIT, NO_HIT
    for k in range(3):  # the three slabs
        t1 = (box_min[..., k] - origins[..., k]) * inv_directions[..., k]
        t2 = (box_max[..., k] - origins[..., k]) * inv_directions[..., k]
        t_near = np.maximum(t_near, np.minimum(t1, t2))
        t_far = np.minimum(t_far, np.maximum(t1, t2))
    if conservative:
        t_far = t_far * CONSERVATIVE_FAR
    hit = (t_far >= t_near) & (t_near < t_best) & (t_far > 0)
    return np.where(hit, t_near, NO_HIT)


def safe_inverse(directions: np.ndarray) -> np.ndarray:
    """``1 / directions`` in float32, clamped to ``+-BIG_INVERSE`` (sign of the zero kept)."""
    with np.errstate(divide="ignore", over="ignore"):
        inv = np.float32(1) / directions.astype(np.float32)
    big = ~(np.abs(inv) < BIG_INVERSE)
    return np.where(big, np.copysign(BIG_INVERSE, inv), inv).astype(np.float32)


def intersect(
    bvh: BVH,
    rays: Rays,
    order: str = "near",
    counters: bool = False,
    threads: int | None = 1,
    det_epsilon: float = DET_EPSILON,
    any_hit: bool = False,
    watertight: bool = False,
    conservative: bool = False,
):
    """Closest hits of ``rays`` against ``bvh``.

    Parameters
    ----------
    bvh : BVH
    rays : Rays
    order : {"near", "unordered"}
        Near child first (article 2) or left child first (article 1).
    counters : bool
        Also return per-ray counts of nodes visited and triangles tested.
    threads : int or None
        Threads over chunks of :data:`CHUNK` rays; ``None`` for one per core. numpy releases the
        GIL inside its loops, so threads overlap.
    det_epsilon : float
        Möller–Trumbore's parallel threshold (see :data:`SERIES_DET_EPSILON`).
    any_hit : bool
        Stop a ray after the first leaf that holds a hit (occlusion, shadow rays): the hit is
        some hit below ``t_max``, not necessarily the closest.
    watertight : bool
        Use :func:`intersect_triangles_watertight` instead of Möller–Trumbore
        (``det_epsilon`` then plays no part).
    conservative : bool
        Ize's conservative slab test (:data:`CONSERVATIVE_FAR`).

    Returns
    -------
    Hits
        One record per ray.
    nodes_visited, tris_tested : (N,) int32
        Only with ``counters=True``.
    """
    if order not in ORDERS:
        raise ValueError(f"order must be one of {ORDERS}, got {order!r}")
    if not isinstance(rays, Rays):
        raise ValueError(f"rays must be a bvhlab Rays, got {type(rays).__name__}")
    n = len(rays)
    record = Hits.empty(n).record
    visited = np.zeros(n, np.int32)
    tested = np.zeros(n, np.int32)
    threads = os.cpu_count() if threads is None else int(threads)
    bounds = list(range(0, n, CHUNK)) + [n]
    chunks = list(zip(bounds[:-1], bounds[1:]))

    def run(chunk):
        lo, hi = chunk
        _traverse(
            bvh,
            rays[lo:hi],
            order,
            det_epsilon,
            any_hit,
            watertight,
            conservative,
            record[lo:hi],
            visited[lo:hi],
            tested[lo:hi],
        )

    if threads > 1 and len(chunks) > 1:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(run, chunks))
    else:
        for chunk in chunks:
            run(chunk)
    hits = Hits(record)
    return (hits, visited, tested) if counters else hits


def visited_nodes(bvh: BVH, rays: Rays, **options) -> list[np.ndarray]:
    """The nodes each ray visits, in order: a list of (k,) int64 arrays, one per ray (for
    pictures and teaching; ``options`` as in :func:`intersect`)."""
    log = []
    record = Hits.empty(len(rays)).record
    _traverse(
        bvh,
        rays,
        options.get("order", "near"),
        options.get("det_epsilon", DET_EPSILON),
        options.get("any_hit", False),
        options.get("watertight", False),
        options.get("conservative", False),
        record,
        np.zeros(len(rays), np.int32),
        np.zeros(len(rays), np.int32),
        log,
    )
    if not log:
        return [np.zeros(0, np.int64) for _ in range(len(rays))]
    ray = np.concatenate([r for r, _ in log])
    node = np.concatenate([n for _, n in log])
    order = np.argsort(ray, kind="stable")  # steps stay in order within a ray
    ray, node = ray[order], node[order]
    return np.split(node, np.searchsorted(ray, np.arange(1, len(rays))))


def _traverse(
    bvh: BVH,
    rays: Rays,
    order: str,
    det_epsilon,
    any_hit,
    watertight,
    conservative,
    record,
    visited,
    tested,
    log=None,
) -> None:
    nodes, tri_index = bvh.nodes, bvh.tri_index
    # plain arrays of what the loop reads; sibling boxes side by side, fetched as one pair
    count_of = nodes["tri_count"].astype(np.int64)
    first_of = nodes["left_first"].astype(np.int64)
    is_leaf = count_of > 0
    box = np.concatenate([nodes["aabb_min"], nodes["aabb_max"]], axis=1)
    if len(box) % 2:
        box = np.concatenate([box, box[:1]])
    pair_box = box.reshape(-1, 2, 6)  # children start at even indices
    tri = bvh.mesh.tri
    v0, v1, v2 = (
        np.ascontiguousarray(tri[k][tri_index]) for k in ("vertex0", "vertex1", "vertex2")
    )
    origins, directions = rays.origins, rays.directions
    inv_directions = safe_inverse(directions)
    t_best = rays.t_max.copy()
    hit_u = np.zeros(len(rays), np.float32)
    hit_v = np.zeros(len(rays), np.float32)
    hit_slot = np.full(len(rays), -1, np.int64)
    stack = np.empty((len(rays), MAX_DEPTH), np.uint32)
    depth = np.zeros(len(rays), np.int64)

    # start at the root, for the rays that hit its box
    entry = intersect_boxes(
        origins, inv_directions, t_best, box[ROOT, :3], box[ROOT, 3:], conservative
    )
    ray = np.flatnonzero(entry < NO_HIT)
    node = np.full(len(ray), ROOT, np.int64)
    while len(ray):
        visited[ray] += 1
        if log is not None:
            log.append((ray.copy(), node.copy()))
        leaf = is_leaf[node]
        pop = np.zeros(len(ray), bool)

        # leaves: test every triangle, keep the closest
        if leaf.any():
            lr, ln = ray[leaf], node[leaf]
            count, first = count_of[ln], first_of[ln]
            tested[lr] += count
            pair_ray = np.repeat(lr, count)
            starts = np.cumsum(count) - count
            slot = np.repeat(first - starts, count) + np.arange(count.sum())
            if watertight:
                t, u, v = intersect_triangles_watertight(
                    origins[pair_ray], directions[pair_ray], v0[slot], v1[slot], v2[slot]
                )
            else:
                t, u, v = intersect_triangles(
                    origins[pair_ray],
                    directions[pair_ray],
                    v0[slot],
                    v1[slot],
                    v2[slot],
                    det_epsilon=det_epsilon,
                )
            t_leaf = np.minimum.reduceat(t, starts)
            closer = t_leaf < t_best[lr]
            if closer.any():
                # the first pair of each ray that reaches the minimum
                at = np.minimum.reduceat(
                    np.where(t == np.repeat(t_leaf, count), np.arange(len(t)), len(t)), starts
                )[closer]
                cr = lr[closer]
                t_best[cr], hit_u[cr], hit_v[cr], hit_slot[cr] = t[at], u[at], v[at], slot[at]
            pop[leaf] = True
            if any_hit:  # a ray with a hit is done: it pops into "empty" below
                found = np.zeros(len(ray), bool)
                found[leaf] = hit_slot[lr] >= 0
                pop &= ~found
                done_early = found

        # interior nodes: test both children, go to the first hit, push the other
        inner = ~leaf
        if inner.any():
            ir, left = ray[inner], first_of[node[inner]]
            o, inv, tb = origins[ir, None], inv_directions[ir, None], t_best[ir, None]
            pair = pair_box[left >> 1]  # (k, 2, 6): both children's boxes
            dist = intersect_boxes(o, inv, tb, pair[..., :3], pair[..., 3:], conservative)
            near = np.zeros(len(ir), np.int64)
            if order == "near":
                near = (dist[:, 1] < dist[:, 0]).astype(np.int64)
            else:
                near = (dist[:, 0] == NO_HIT).astype(np.int64)
            d_near = dist[np.arange(len(ir)), near]
            d_far = dist[np.arange(len(ir)), 1 - near]
            go = d_near < NO_HIT
            push = go & (d_far < NO_HIT)
            stack[ir[push], depth[ir[push]]] = left[push] + 1 - near[push]
            depth[ir[push]] += 1
            new_node = node.copy()
            new_node[inner] = np.where(go, left + near, -1)
            node = new_node
            pop[inner] = ~go

        # pop; rays with an empty stack are done
        empty = pop & (depth[ray] == 0)
        if any_hit and leaf.any():
            empty |= done_early
        take = pop & ~empty
        tr = ray[take]
        depth[tr] -= 1
        node[take] = stack[tr, depth[tr]]
        keep = ~empty
        ray, node = ray[keep], node[keep]

    found = hit_slot >= 0
    record["t"] = np.where(found, t_best, np.inf)
    record["u"], record["v"] = hit_u, hit_v
    record["inst_prim"] = np.where(found, tri_index[np.maximum(hit_slot, 0)], MISS)
