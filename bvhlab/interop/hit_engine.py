"""Every hit along many rays, in float64, over a bvhlab tree: the engine behind the interop's
answers on numpy and behind every ``multiple_hits=True`` query.

A ray keeps all the hits in its interval ``t_min <= t <= t_max`` (both ends inclusive), not only
the nearest, so the traversal visits every box the ray touches. It walks the tree a few levels
per step for small batches: each interior node lists its descendants up to
:data:`LEVELS_PER_STEP` levels down (:func:`descendant_table`), and a step tests all of them at
once. A child's box lies inside its parent's, so skipping the boxes in between culls nothing
that testing them would have; a one-ray query, whose cost is the number of numpy calls, takes a
third of the steps. Large batches, whose cost is the number of box tests, step one level. A
single ray meeting a few dozen boxes is walked in Python floats instead, with the same float64
operations (:meth:`HitEngine._leaves_of_one_ray_scalar`), and so are its few triangles. The
(ray, leaf) pairs of all steps are collected and their triangles are tested at the end in one
float64 watertight test (:func:`bvhlab.traverse.intersect_triangles_watertight`).

Boxes come from the tree (float32) and are widened by one float32 step, so they hold triangles
given in float64 (a float32 box rounds each float64 corner by at most half a step); the triangles
come in float64 from the caller, so the answer is as exact as the caller's geometry. The
triangle test is Woop, Benthin and Wald's watertight test (JCGT 2013) in float64: every corner is
moved into the ray's frame once per (ray, corner), so two triangles sharing an edge compute the
same edge function with opposite signs, exactly, and a ray through the edge cannot slip between
them (edges count as inside). The loops run over chunks of rays and over tree levels only.
"""

from __future__ import annotations

import numpy as np

from bvhlab.core.bvh import BVH

#: Binary levels one traversal step descends for a small batch of rays (a step then tests up to
#: 2**LEVELS_PER_STEP boxes a ray); larger batches step one level at a time, where the boxes the
#: skipped levels would have culled cost more than the numpy calls saved.
LEVELS_PER_STEP = 3
#: A batch of at most this many rays steps LEVELS_PER_STEP levels at a time.
SMALL_BATCH = 64
#: Rays walked together (bounds the memory of the (ray, node) pair arrays).
RAYS_PER_CHUNK = 1 << 14
#: Relative slack on a box's exit distance, so float64 rounding never drops a box a ray touches.
BOX_SLACK = 1e-12
#: A direction component below this is treated as this (keeps 0 * inf out of the slab test).
TINY_COMPONENT = 1e-300
#: A one-ray walk in Python floats stops after this many box tests and hands the ray to the
#: numpy walk (a ray grazing a flat mesh may meet many boxes; the numpy walk's cost then is the
#: smaller); a typical ray meets a few dozen.
SCALAR_BOX_TESTS = 256
#: A one-ray query with at most this many (leaf, triangle) pairs tests them in Python floats.
SCALAR_PAIRS = 32


def descendant_table(left_first: np.ndarray, is_leaf: np.ndarray, levels: int) -> np.ndarray:
    """(N, 2**levels) int64: for each node, its descendants ``levels`` levels down, where a leaf
    met on the way stands for itself; -1 pads. Rows of leaves are unused."""
    table = np.arange(len(left_first), dtype=np.int64)[:, None]
    for _ in range(levels):  # a loop over tree levels
        valid = table >= 0
        node = np.where(valid, table, 0)
        opens = valid & ~is_leaf[node]
        left = left_first[node]
        wider = np.empty((len(table), 2 * table.shape[1]), np.int64)  # each entry's two
        wider[:, 0::2] = np.where(opens, left, table)  # children side by side (a leaf: itself
        wider[:, 1::2] = np.where(opens, left + 1, -1)  # and a pad)
        table = wider
    return table


class HitEngine:
    """All hits of rays against one tree, with the triangles' corners in float64.

    Parameters
    ----------
    bvh : BVH
        The tree (any bvhlab builder's).
    corners : (F, 3, 3) float64, optional
        The triangles' corners in mesh order (default: the tree's float32 mesh).
    topology : HitEngine, optional
        An engine over a tree of the same topology (the tree ``bvh`` was refitted from): its
        descendant tables are reused.
    """

    def __init__(
        self, bvh: BVH, corners: np.ndarray | None = None, topology: HitEngine | None = None
    ):
        nodes = bvh.nodes
        lo32 = np.asarray(nodes["aabb_min"], np.float32)
        hi32 = np.asarray(nodes["aabb_max"], np.float32)
        box_lo = np.nextafter(lo32, np.float32(-np.inf)).astype(np.float64)
        box_hi = np.nextafter(hi32, np.float32(np.inf)).astype(np.float64)
        self.boxes = np.stack([box_lo, box_hi], axis=1)  # (N, 2, 3): one gather per test
        self.left_first = nodes["left_first"].astype(np.int64)
        self.count = nodes["tri_count"].astype(np.int64)
        self.is_leaf = self.count > 0
        self.one_per_leaf = bool((self.count[self.is_leaf] == 1).all())
        same = topology is not None and np.array_equal(topology.left_first, self.left_first)
        if same and np.array_equal(topology.count, self.count):
            self.table, self.children = topology.table, topology.children
        else:
            self.table = descendant_table(self.left_first, self.is_leaf, LEVELS_PER_STEP)
            self.children = descendant_table(self.left_first, self.is_leaf, 1)
        self._scalar = None
        self.tri_index = bvh.tri_index.astype(np.int64)
        if corners is None:
            corners = bvh.mesh.corners
        self.corners = np.take(np.asarray(corners, np.float64), self.tri_index, axis=0)

    def _boxes_hit(self, ray_data: np.ndarray, node: np.ndarray) -> np.ndarray:
        """Slab test of (ray, node) pairs; ``ray_data`` (k, 8): origin, 1 / direction, t_min,
        t_max of each pair's ray."""
        t = (self.boxes[node] - ray_data[:, None, 0:3]) * ray_data[:, None, 3:6]
        # elementwise minima and maxima: numpy's reductions over axes of 2 or 3 are slow
        enter, leave = np.minimum(t[:, 0], t[:, 1]), np.maximum(t[:, 0], t[:, 1])
        near = np.maximum(np.maximum(enter[:, 0], enter[:, 1]), enter[:, 2])
        far = np.minimum(np.minimum(leave[:, 0], leave[:, 1]), leave[:, 2])
        far += BOX_SLACK * np.abs(far)
        # the box's span clipped to the ray's interval, non-empty: near <= far, far >= t_min
        # and near <= t_max in two calls fewer (it also drops every box of a ray whose
        # t_min > t_max, which has no hit to find)
        return np.maximum(near, ray_data[:, 6]) <= np.minimum(far, ray_data[:, 7])

    def hits(
        self, origins: np.ndarray, directions: np.ndarray, t_min: np.ndarray, t_max: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every hit with ``t_min <= t <= t_max``, sorted by ray, then ``t``, then triangle.

        Parameters
        ----------
        origins, directions : (n, 3) float64
            Directions need not be unit length but must be nonzero.
        t_min, t_max : (n,) float64

        Returns
        -------
        index_ray : (h,) int64
        index_tri : (h,) int64
            Mesh triangle ids.
        t : (h,) float64
        """
        if len(origins) == 1:
            one = self._one_ray(
                origins[0].tolist(), directions[0].tolist(), float(t_min[0]), float(t_max[0])
            )
            if one is not None:
                return one
        found = [], [], []
        for start in range(0, len(origins), RAYS_PER_CHUNK):  # a loop over chunks of rays
            stop = start + RAYS_PER_CHUNK
            ray, slot, t = self._chunk(
                origins[start:stop], directions[start:stop], t_min[start:stop], t_max[start:stop]
            )
            found[0].append(ray + start)
            found[1].append(slot)
            found[2].append(t)
        if not found[0]:
            empty = np.zeros(0, np.int64)
            return empty, empty, np.zeros(0)
        if len(found[0]) == 1:  # one chunk (every small query): nothing to join
            index_ray, slot, t = (f[0] for f in found)
        else:
            index_ray, slot, t = (np.concatenate(f) for f in found)
        index_tri = self.tri_index[slot]
        order = np.lexsort((index_tri, t, index_ray))
        return index_ray[order], index_tri[order], t[order]

    def _leaves_of_rays(self, ray_data, table):
        """(ray, leaf) pairs whose leaf box the ray meets, walking ``table``'s steps."""
        ray = np.arange(len(ray_data))
        node = np.zeros(len(ray_data), np.int64)
        keep = self._boxes_hit(ray_data, node)
        ray, node = ray[keep], node[keep]
        leaf_rays, leaf_nodes = [], []
        width = table.shape[1]
        while len(ray):  # a loop over traversal steps (at most the tree's depth)
            leaf = self.is_leaf[node]
            leaf_rays.append(ray[leaf])
            leaf_nodes.append(node[leaf])
            ray, node = ray[~leaf], node[~leaf]
            if not len(ray):
                break
            below = table[node].ravel()
            ray = np.repeat(ray, width)
            valid = below >= 0
            ray, node = ray[valid], below[valid]
            keep = self._boxes_hit(ray_data[ray], node)
            ray, node = ray[keep], node[keep]
        ray = np.concatenate(leaf_rays) if leaf_rays else np.zeros(0, np.int64)
        node = np.concatenate(leaf_nodes) if leaf_nodes else np.zeros(0, np.int64)
        return ray, node

    def _leaves_of_one_ray(self, ray_data, table):
        """:meth:`_leaves_of_rays` for one ray: the same leaves, in fewer numpy calls a step. The
        ray's row broadcasts against every node (no per-pair ray index), and a leaf is not set
        aside when met: its table row holds only itself, so it is carried (and its box tested
        again, with the same answer) until every node left is a leaf."""
        node = np.zeros(1, np.int64)
        node = node[self._boxes_hit(ray_data, node)]
        while len(node) and not self.is_leaf[node].all():  # a loop over traversal steps
            below = table[node].ravel()
            below = below[below >= 0]
            node = below[self._boxes_hit(ray_data, below)]
        return np.zeros(len(node), np.int64), node

    def _scalar_tree(self):
        """The tree as Python lists for :meth:`_leaves_of_one_ray_scalar` (made on its first
        use), or ``None`` where a child's box is not inside its parent's (there, testing every
        box on the path could cull a leaf that the table's steps keep)."""
        if self._scalar is None:
            inside = True
            node = np.zeros(1, np.int64)
            while len(node) and inside:  # a loop over tree levels, from the root (the nodes
                node = node[~self.is_leaf[node]]  # a tree's layout leaves unused hold any box)
                parent = self.boxes[node]
                for side in (0, 1):  # a loop over a node's two children
                    child = self.boxes[self.left_first[node] + side]
                    inside &= bool(
                        (child[:, 0] >= parent[:, 0]).all()
                        and (child[:, 1] <= parent[:, 1]).all()
                        and (child[:, 0] <= child[:, 1]).all()
                    )
                node = (self.left_first[node][:, None] + np.arange(2)).ravel()
            self._scalar = (
                (
                    self.boxes.reshape(-1, 6).tolist(),
                    self.left_first.tolist(),
                    self.is_leaf.tolist(),
                    self.count.tolist(),
                    self.tri_index.tolist(),
                )
                if inside
                else False
            )
        return self._scalar or None

    def _leaves_of_one_ray_scalar(self, ray: list):
        """:meth:`_leaves_of_one_ray` in Python floats, depth first over the binary tree: the
        same float64 operations as :meth:`_boxes_hit` on the few boxes on the ray's path, where
        a numpy call each would cost more than the arithmetic. Every box on a leaf's path is
        tested, not only the table's steps: a child's box lies inside its parent's (checked by
        :meth:`_scalar_tree`) and the slab test is monotone under rounding, so a leaf whose box
        the ray meets has every ancestor's met too, and the leaves are the table walk's. ``None``
        where the tree is not of that kind or the ray meets more than :data:`SCALAR_BOX_TESTS`
        boxes."""
        tree = self._scalar_tree()
        if tree is None:
            return None
        boxes, left_first, is_leaf = tree[:3]
        ox, oy, oz, ix, iy, iz, t_min, t_max = ray
        # a box's lower corner is ahead of its upper one along a positive component: the slab
        # test's minimum and maximum of the two plane distances are known before computing them
        # (rounding keeps order, and every box has lower <= upper, checked by _scalar_tree)
        near_x, far_x = (0, 3) if ix > 0 else (3, 0)
        near_y, far_y = (1, 4) if iy > 0 else (4, 1)
        near_z, far_z = (2, 5) if iz > 0 else (5, 2)
        leaves = []
        stack = [0]
        for _ in range(SCALAR_BOX_TESTS):  # a bounded loop over the boxes on the ray's path
            if not stack:
                return leaves
            node = stack.pop()
            box = boxes[node]
            near = (box[near_x] - ox) * ix
            far = (box[far_x] - ox) * ix
            enter = (box[near_y] - oy) * iy
            leave = (box[far_y] - oy) * iy
            if enter > near:
                near = enter
            if leave < far:
                far = leave
            enter = (box[near_z] - oz) * iz
            leave = (box[far_z] - oz) * iz
            if enter > near:
                near = enter
            if leave < far:
                far = leave
            far += BOX_SLACK * (far if far > 0 else -far)
            if t_min > near:
                near = t_min
            if t_max < far:
                far = t_max
            if near <= far:
                if is_leaf[node]:
                    leaves.append(node)
                else:
                    first = left_first[node]
                    stack.append(first + 1)
                    stack.append(first)
        return leaves if not stack else None

    def _one_ray(self, origin: list, direction: list, t_min: float, t_max: float):
        """:meth:`hits` for one ray in Python floats (:meth:`_leaves_of_one_ray_scalar`,
        :func:`watertight_one_ray`): the same numbers in the same order, or ``None`` where this
        ray is not for that path (a non-finite number, more boxes or triangles than the bounds,
        a tree whose boxes do not nest)."""
        inverse = [1.0 / (c if abs(c) >= TINY_COMPONENT else TINY_COMPONENT) for c in direction]
        ray = [*origin, *inverse, t_min, t_max]
        if not all(abs(v) < np.inf for v in ray[:7]):  # Python's min and max skip no NaN
            return None
        leaves = self._leaves_of_one_ray_scalar(ray)
        if leaves is None:
            return None
        _, left_first, _, count, tri_index = self._scalar_tree()
        if self.one_per_leaf:
            slots = [left_first[node] for node in leaves]
        else:
            slots = [s for n in leaves for s in range(left_first[n], left_first[n] + count[n])]
        if len(slots) > SCALAR_PAIRS:
            return None
        distances = watertight_one_ray(origin, direction, self.corners, slots)
        if distances is None:
            return None
        found = sorted(
            (t, tri_index[slot])  # by t, then triangle
            for t, slot in zip(distances, slots)
            if t_min <= t <= t_max and abs(t) < np.inf
        )
        index_tri = np.array([tri for _, tri in found], np.int64)
        t = np.array([t for t, _ in found], np.float64)
        return np.zeros(len(found), np.int64), index_tri, t

    def _chunk(self, o_all, d_all, t_min, t_max):
        d_safe = np.where(np.abs(d_all) < TINY_COMPONENT, TINY_COMPONENT, d_all)
        ray_data = np.empty((len(o_all), 8))  # one gather per step instead of four
        ray_data[:, 0:3] = o_all
        ray_data[:, 3:6] = 1.0 / d_safe
        ray_data[:, 6] = t_min
        ray_data[:, 7] = t_max
        table = self.table if len(o_all) <= SMALL_BATCH else self.children
        if len(o_all) == 1:
            ray, node = self._leaves_of_one_ray(ray_data, table)
        else:
            ray, node = self._leaves_of_rays(ray_data, table)
        if self.one_per_leaf:  # every leaf holds one triangle: a pair a leaf
            pair_ray, pair_slot = ray, self.left_first[node]
        else:
            sizes = self.count[node]
            pair_ray = np.repeat(ray, sizes)
            firsts = np.repeat(self.left_first[node] - (np.cumsum(sizes) - sizes), sizes)
            pair_slot = firsts + np.arange(int(sizes.sum()))
        t = watertight(o_all, d_all, self.corners, pair_ray, pair_slot)
        hit = np.isfinite(t) & (t >= t_min[pair_ray]) & (t <= t_max[pair_ray])
        return pair_ray[hit], pair_slot[hit], t[hit]


def watertight(origins, directions, corners, pair_ray, pair_slot) -> np.ndarray:
    """(k,) float64 ``t`` of the (ray, triangle) pairs, inf where the ray misses the triangle's
    line (any ``t``, also negative, is returned: the caller applies the interval).

    ``origins``, ``directions`` (n, 3) float64; ``corners`` (F, 3, 3) float64; ``pair_ray``,
    ``pair_slot`` (k,) int64 index them.
    """
    d = directions
    if len(d) == 1:  # one ray, one frame: set up in Python floats (the same float64 numbers)
        axes, shear_x, shear_y, d_z = _ray_frame(d[0].tolist())
        rel = np.take(corners, pair_slot, axis=0)[:, :, axes] - origins[0, axes]
        z = rel[:, :, 2]
        x = rel[:, :, 0] - shear_x * z
        y = rel[:, :, 1] - shear_y * z
    else:
        kz = np.abs(d).argmax(axis=1)
        kx = (kz + 1) % 3
        ky = (kx + 1) % 3
        flip = d[np.arange(len(d)), kz] < 0  # keep the winding: swap x and y
        kx, ky = np.where(flip, ky, kx), np.where(flip, kx, ky)
        axes = np.stack([kx, ky, kz], axis=1)  # (n, 3): the ray's frame
        frame_d = np.take_along_axis(d, axes, axis=1)
        shear = np.stack([frame_d[:, 0] / frame_d[:, 2], frame_d[:, 1] / frame_d[:, 2]], axis=1)
        rel = np.take(corners, pair_slot, axis=0) - origins[pair_ray][:, None, :]  # (k, 3, 3)
        rel = np.take_along_axis(rel, axes[pair_ray][:, None, :], axis=2)
        s = shear[pair_ray]
        d_z = frame_d[pair_ray, 2]
        z = rel[:, :, 2]
        x = rel[:, :, 0] - s[:, :1] * z
        y = rel[:, :, 1] - s[:, 1:] * z
    # edge functions: each edge's value is the same, sign flipped, for both its triangles
    u = x[:, 2] * y[:, 1] - y[:, 2] * x[:, 1]
    v = x[:, 0] * y[:, 2] - y[:, 0] * x[:, 2]
    w = x[:, 1] * y[:, 0] - y[:, 1] * x[:, 0]
    # all three >= 0 or all three <= 0 (edges count as inside), as the smallest and largest
    inside = (np.minimum(np.minimum(u, v), w) >= 0) | (np.maximum(np.maximum(u, v), w) <= 0)
    det = u + v + w
    ok = inside & (det != 0)
    det = np.where(ok, det, 1.0)
    with np.errstate(over="ignore", invalid="ignore"):
        t = (u * z[:, 0] + v * z[:, 1] + w * z[:, 2]) / (det * d_z)
    return np.where(ok, t, np.inf)


def watertight_one_ray(origin: list, direction: list, corners, pair_slot) -> list | None:
    """:func:`watertight` for one ray (``origin``, ``direction``: 3 floats each) and a few
    triangles, in Python floats: the same float64 operations in the same order, so the same
    numbers, without a numpy call each. ``None`` where a denominator underflows to zero (Python
    raises there, numpy answers inf or nan): the caller then uses :func:`watertight`."""
    (kx, ky, kz), shear_x, shear_y, d_z = _ray_frame(direction)
    ox, oy, oz = origin[kx], origin[ky], origin[kz]
    out = []
    for a, b, c in np.take(corners, pair_slot, axis=0).tolist():  # a few triangles (bounded)
        ax, ay, az = a[kx] - ox, a[ky] - oy, a[kz] - oz
        bx, by, bz = b[kx] - ox, b[ky] - oy, b[kz] - oz
        cx, cy, cz = c[kx] - ox, c[ky] - oy, c[kz] - oz
        ax, ay = ax - shear_x * az, ay - shear_y * az
        bx, by = bx - shear_x * bz, by - shear_y * bz
        cx, cy = cx - shear_x * cz, cy - shear_y * cz
        u = cx * by - cy * bx
        v = ax * cy - ay * cx
        w = bx * ay - by * ax
        # a NaN fails both, as it fails numpy's minimum and maximum
        inside = (u >= 0 and v >= 0 and w >= 0) or (u <= 0 and v <= 0 and w <= 0)
        det = u + v + w
        if not (inside and det != 0):
            out.append(np.inf)
            continue
        denominator = det * d_z
        if denominator == 0:
            return None
        out.append((u * az + v * bz + w * cz) / denominator)
    return out


def _ray_frame(d: list) -> tuple[list, float, float, float]:
    """:func:`watertight`'s frame of one direction ``d`` (3 floats): the axes (x, y, z of the
    frame; z the largest component, the first on a tie, as ``argmax``; x and y swapped where that
    component is negative, to keep the winding), the two shears and the z component."""
    kz = 0
    if abs(d[1]) > abs(d[kz]):
        kz = 1
    if abs(d[2]) > abs(d[kz]):
        kz = 2
    kx = (kz + 1) % 3
    ky = (kx + 1) % 3
    if d[kz] < 0:
        kx, ky = ky, kx
    return [kx, ky, kz], d[kx] / d[kz], d[ky] / d[kz], d[kz]


def all_hits(bvh: BVH, rays) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every hit of every ray in its interval ``rays.t_min <= t <= rays.t_max``.

    Parameters
    ----------
    bvh : BVH
    rays : bvhlab.core.rays.Rays

    Returns
    -------
    index_ray, index_tri : (h,) int64
    t : (h,) float64
        Sorted by ray, then ``t``, then triangle; the float64 watertight test on the tree's
        (float32) triangles.
    """
    return HitEngine(bvh).hits(
        rays.origins.astype(np.float64),
        rays.directions.astype(np.float64),
        rays.t_min.astype(np.float64),
        rays.t_max.astype(np.float64),
    )
