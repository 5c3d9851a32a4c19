"""The level-by-level build engine shared by the top-down builders.

The builders differ only in how they choose a split (a *split policy*); this module does
everything else, one tree level at a time, with no Python loop over nodes or triangles:

1. The nodes of a level own consecutive ranges ``first .. first + count`` of the working
   arrays ("slots"): ``tri`` (the primitive in each slot) and the slot rows (centroid and box of
   that primitive, float32).
2. For all nodes of a level at once the engine computes the node boxes, asks the policy for a
   split, and partitions every node's slots *stably* into its two children.
3. Leaves leave the working arrays (their primitives go to ``tri_index``), so the next level's
   arrays hold only what is still to split, in order: the policies read plain slices.

Two layouts of the working arrays:

* ``presorted=True`` (the full-sweep SAH of stage 2): before the first level the primitives are
  sorted by centroid once per axis, ``order[k]``, with a payload (centroid ``k`` and box) in the
  same order. A stable partition keeps each child sorted in all three orders, so nothing is
  sorted again. A policy may then answer "the first ``n_left`` of ``order[axis]`` go left".
* ``presorted=False`` (binned SAH, SBVH): one unsorted slot order; the policy says for every slot
  whether it goes left. Half the data moves per level.

The split-policy hook
---------------------
A policy is any function ``choose_split(level) -> split`` where ``level`` is a :class:`Level`
(``S`` nodes) and the answer is either

* ``(split, goes_left)``: ``split`` (S,) bool (split this node?) and ``goes_left`` (m,) bool per
  slot in ``level.tri`` order; or
* ``(split, axis, n_left)`` (presorted levels only): (S,) each; the first ``n_left[s]`` slots of
  node ``s`` in ``order[axis[s]]`` go left.

Pass it to :func:`build_tree`; :func:`root_level` gives the root's Level to try a policy on.

Guarantees
----------
A split that would leave a child empty is not made. No leaf holds more than
:data:`MAX_LEAF_SIZE` primitives and no node is deeper than ``MAX_TREE_DEPTH - 1``
(:data:`bvhlab.core.bvh.MAX_TREE_DEPTH`), whatever the policy answers and whatever the input
(duplicates, equal centroids, slivers): where a policy declines to split a node that is too big,
or its split would leave a child too big for the depth that remains, the engine halves the node
by slot order instead.

Every scale a :class:`~bvhlab.core.mesh.Mesh` accepts builds, from float32's denormal range
(coordinates down to 1.4e-45) up to :data:`~bvhlab.core.mesh.MAX_COORDINATE`, with no overflow
and no invalid value: policies take areas in a per-node power-of-two scale
(:meth:`Level.node_scale`), and the binned policies scale tiny centroid ranges up by a power of
two before they bin. Nothing is refused for being small: geometry that float32 cannot resolve
(the :class:`~bvhlab.core.mesh.PrecisionWarning` of :mod:`bvhlab.core.precision`, which in the
denormal range is triangles only a few multiples of 1.4e-45 across) still gets a valid tree.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from bvhlab.core.bvh import BVH, MAX_TREE_DEPTH, NODE_DTYPE, ROOT
from bvhlab.core.mesh import Mesh

#: Rows of the per-axis payload that travels with each presorted order: the centroid along that
#: axis, then the primitive's box (min x, y, z, max x, y, z).
CENTROID, BOX_MIN, BOX_MAX = 0, slice(1, 4), slice(4, 7)
#: Rows of the slot rows (9, m): centroid x, y, z, box min x, y, z, box max x, y, z.
ROW_CENTROID, ROW_MIN, ROW_MAX = slice(0, 3), slice(3, 6), slice(6, 9)
#: The most primitives one leaf may hold, on any input: it bounds the traversal's work per leaf.
MAX_LEAF_SIZE = 16


@dataclass(eq=False)
class Level:
    """The nodes of one tree level, handed to a split policy.

    ``S`` nodes, each with at least two primitives, own the ``m`` working slots in order: node
    ``s`` owns ``first[s] .. first[s] + count[s]``.

    Attributes
    ----------
    depth : int
        Depth of these nodes (root 0).
    first, count : (S,) int64
        First slot and primitive count of each node (``count >= 2``).
    segment : (m,) int64
        Which node (0..S-1) owns each slot.
    box_min, box_max : (S, 3) float32
        Node boxes.
    tri : (m,) int32
        The primitive in each slot.
    rows : (9, m) float32
        Per slot: centroid (rows 0-2), box min (3-5), box max (6-8), in ``tri`` order.
    order : (3, m) int32 or None
        Presorted levels only: the primitives of every node sorted by centroid per axis.
    payload : (3, 7, m) float32 or None
        Presorted levels only: per axis, the CENTROID/BOX_MIN/BOX_MAX rows in that order.
    """

    depth: int
    first: np.ndarray
    count: np.ndarray
    segment: np.ndarray
    box_min: np.ndarray
    box_max: np.ndarray
    tri: np.ndarray
    prim_rows: np.ndarray = field(repr=False)  # (9, P) rows of every primitive
    order: np.ndarray | None = None
    payload: np.ndarray | None = None
    _rows: np.ndarray | None = field(default=None, repr=False)
    #: A policy may set this to ``(lo, hi)``, (S, 2, 3) float32 each: the boxes of each node's
    #: left and right child under its answer, so the engine need not compute them.
    child_boxes: tuple | None = field(default=None, repr=False)

    @property
    def presorted(self) -> bool:
        return self.order is not None

    @property
    def starts(self) -> np.ndarray:
        """(S,) first slot of each node (the same as ``first``: slots are consecutive)."""
        return self.first

    @property
    def rows(self) -> np.ndarray:
        """(9, m) float32 slot rows (gathered once on presorted levels)."""
        if self._rows is None:
            self._rows = self.prim_rows[:, self.tri]
        return self._rows

    @property
    def centroid(self) -> np.ndarray:
        """(3, m) float32: centroid of each slot's primitive."""
        return self.rows[ROW_CENTROID]

    @property
    def lo(self) -> np.ndarray:
        """(3, m) float32: box min of each slot's primitive."""
        return self.rows[ROW_MIN]

    @property
    def hi(self) -> np.ndarray:
        """(3, m) float32: box max of each slot's primitive."""
        return self.rows[ROW_MAX]

    def node_slots(self, node: int) -> slice:
        """The slots of node ``node`` (0..S-1)."""
        if not 0 <= node < len(self.count):
            raise IndexError(f"node {node} out of range: this level has {len(self.count)} nodes")
        return slice(int(self.first[node]), int(self.first[node] + self.count[node]))

    def node_scale(self) -> np.ndarray:
        """(S,) float32 powers of two that bring every node's largest extent into [0.5, 1).

        Policies multiply extents by it before taking areas, so SAH areas stay finite and
        positive for any float32 box (extents from the smallest denormal, 1.4e-45, up to 3e38)
        and comparisons within a node are unchanged (a power of two scales exactly). See
        :func:`extent_scale` for the ends of the range.
        """
        return extent_scale(self.box_max - self.box_min)

    def subset(self, nodes: np.ndarray) -> tuple[Level, np.ndarray]:
        """The level of nodes ``nodes`` (sorted indices) alone, and the slots it holds.

        Unsorted layout (the slot rows are gathered); boxes and depth carried over.
        """
        nodes = np.asarray(nodes, np.int64)
        count = self.count[nodes]
        member = np.zeros(len(self.count), bool)
        member[nodes] = True
        slots = np.flatnonzero(member[self.segment])
        first = np.cumsum(count) - count
        sub = Level(self.depth, first, count, np.repeat(np.arange(len(nodes)), count),
                    self.box_min[nodes], self.box_max[nodes], self.tri[slots], self.prim_rows,
                    None, None, self.rows[:, slots])  # fmt: skip
        return sub, slots

    def sorted_along(self, axis: int) -> np.ndarray:
        """(m,) int32: the primitives of every node, sorted by centroid ``axis`` (presorted)."""
        return self.order[axis]

    def payload_along(self, axis: int) -> np.ndarray:
        """(7, m) float32: centroid ``axis`` and box of every primitive, in ``order[axis]``."""
        return self.payload[axis]


#: The exponents of :func:`extent_scale`'s powers of two stay in the normal float32 range, so a
#: scale is never inf (extents below 2**-127, in the denormal range, are scaled by 2**127: their
#: areas stay positive) nor a denormal that would lose the extents' digits.
SCALE_EXPONENTS = (-126, 127)


def extent_scale(extent: np.ndarray) -> np.ndarray:
    """(...,) float32 powers of two ``s`` that bring ``max(extent)`` into [0.5, 1).

    1 for a zero extent. The power stays within ``2**SCALE_EXPONENTS``: a largest extent below
    ``2**-128`` (denormal float32) scales to less than 0.5, one past ``2**126`` to less than 4;
    never overflow, never a lost extent.
    """
    return power_of_two_scale(np.max(np.asarray(extent, np.float32), axis=-1))


def power_of_two_scale(length: np.ndarray) -> np.ndarray:
    """Elementwise :func:`extent_scale` of lengths ``length`` (...,): float32 powers of two."""
    e = np.asarray(length, np.float32)
    _, exponent = np.frexp(np.where(e > 0, e, np.float32(1)))
    power = np.clip(-exponent, *SCALE_EXPONENTS)
    return np.ldexp(np.float32(1), power).astype(np.float32)


def run_boxes(payload: np.ndarray, run: np.ndarray):
    """Boxes ((R, 3) min, (R, 3) max) of the runs of ``payload`` (7, m) starting at ``run``."""
    lo = np.stack([np.minimum.reduceat(payload[1 + k], run) for k in range(3)], axis=1)
    hi = np.stack([np.maximum.reduceat(payload[4 + k], run) for k in range(3)], axis=1)
    return lo, hi


def segment_boxes(lo_rows, hi_rows, segment, S: int):
    """Boxes ((S, 3) min, (S, 3) max) of the slots of each segment; rows are (3, m)."""
    box_min = np.full((3, S), np.inf, np.float32)
    box_max = np.full((3, S), -np.inf, np.float32)
    for k in range(3):
        np.minimum.at(box_min[k], segment, lo_rows[k])
        np.maximum.at(box_max[k], segment, hi_rows[k])
    return box_min.T, box_max.T


#: What a primitive's "centroid" is for the split policies, by name: the centre of its box
#: (tinybvh's and Embree's choice: it bins and sorts boxes by where they are, which gives
#: cheaper trees on long, thin triangles) or the triangle's centroid (articles 1-3).
CENTERS = ("box", "triangle")


def _prim_rows(mesh: Mesh, centers: str = "box"):
    if centers not in CENTERS:
        raise ValueError(f"centers must be one of {', '.join(CENTERS)}, got {centers!r}")
    corners = mesh.corners
    # + 0 turns -0.0 into +0.0: which of two equal zeros a min or max keeps depends on the order
    # it meets them, so every builder's boxes (numpy or warp, any reduction order) hold the
    # same bytes where a corner coordinate is a signed zero
    zero = np.float32(0)
    lo, hi = corners.min(axis=1) + zero, corners.max(axis=1) + zero
    if centers == "triangle":
        return lo, hi, mesh.tri["centroid"]
    return lo, hi, np.float32(0.5) * lo + np.float32(0.5) * hi


def build_tree(
    mesh: Mesh,
    choose_split,
    *,
    presorted: bool = True,
    centers: str = "box",
    method: str = "custom",
    params: dict | None = None,
) -> BVH:
    """Build a BVH over ``mesh`` level by level with the split policy ``choose_split(level)``.

    Parameters
    ----------
    mesh : Mesh
        The triangles.
    choose_split : callable
        ``choose_split(level: Level)`` returning ``(split, goes_left)`` or, on presorted levels,
        ``(split, axis, n_left)`` (see the module docstring).
    presorted : bool
        Keep the three centroid orders (needed for the ``n_left`` answer).
    centers : str
        What the policies see as a primitive's centroid (:data:`CENTERS`).
    method, params
        Recorded in the BVH.

    Returns
    -------
    BVH
    """
    start_time = time.perf_counter()
    lo, hi, centroid = _prim_rows(mesh, centers)
    nodes, index = build_boxes(lo, hi, centroid, choose_split, presorted=presorted)
    return BVH.built(
        mesh, nodes, index, method, dict(params or {}), time.perf_counter() - start_time
    )


def build(
    mesh: Mesh, choose_split, method: str, params: dict, *, presorted=True, centers="box"
) -> BVH:
    """:func:`build_tree` with the method name and parameters given positionally."""
    return build_tree(
        mesh, choose_split, presorted=presorted, centers=centers, method=method, params=params
    )


def root_level(mesh: Mesh, *, presorted: bool = True, centers: str = "box") -> Level:
    """The engine's root :class:`Level` of ``mesh``: one node holding every triangle.

    Handy to try a split policy by hand: ``choose_split(root_level(mesh))``.
    """
    if len(mesh) < 2:
        raise ValueError("a root level needs at least two triangles")
    lo, hi, centroid = _prim_rows(mesh, centers)
    return _first_level(lo, hi, centroid, presorted)


def _first_level(box_min, box_max, centroids, presorted) -> Level:
    n = len(centroids)
    rows = np.concatenate([centroids.T, box_min.T, box_max.T]).astype(np.float32)  # (9, P)
    if presorted:
        order = np.stack([np.argsort(rows[k], kind="stable") for k in range(3)]).astype(np.int32)
        payload = np.stack([rows[[k, 3, 4, 5, 6, 7, 8]][:, order[k]] for k in range(3)])
        tri, slot_rows = order[0], None
    else:
        order = payload = None
        tri, slot_rows = np.arange(n, dtype=np.int32), rows
    first = np.array([0], np.int64)
    count = np.array([n], np.int64)
    lo_root = rows[ROW_MIN].min(axis=1)[None]
    hi_root = rows[ROW_MAX].max(axis=1)[None]
    return Level(0, first, count, np.zeros(n, np.int64), lo_root, hi_root, tri, rows, order,
                 payload, slot_rows)  # fmt: skip


def build_boxes(box_min, box_max, centroids, choose_split, *, presorted: bool = True):
    """The engine over any primitives given by their boxes and centroids ((P, 3) float32 each).

    Returns ``(nodes, index)``: the node array and the primitive index per leaf slot.
    """
    n = len(centroids)
    nodes = np.zeros(max(2 * n, 1), NODE_DTYPE)
    tri_index = np.zeros(n, np.uint32)
    if n == 1:  # a single primitive: the root is the only node, a leaf
        nodes["aabb_min"][0], nodes["aabb_max"][0] = box_min[0], box_max[0]
        nodes["tri_count"][0] = 1
        return nodes[:1], tri_index
    level = _first_level(box_min, box_max, centroids, presorted)
    node_id = np.array([ROOT])
    out_first = np.array([0], np.int64)  # in tri_index
    next_free = ROOT + 2  # node 1 stays unused: sibling pairs then share a 64-byte line
    for depth in range(MAX_TREE_DEPTH):
        count, first = level.count, level.first
        if level.box_min is None:
            level.box_min, level.box_max = _level_boxes(level)
        nodes["aabb_min"][node_id] = level.box_min
        nodes["aabb_max"][node_id] = level.box_max
        splits_left = MAX_TREE_DEPTH - 1 - depth  # splits still allowed on a path through here
        if splits_left > 0:
            level.child_boxes = None
            split, goes_left = _ask(level, choose_split)
            split, goes_left, n_left, forced = _enforce_limits(level, split, goes_left, splits_left)
        else:
            split, forced = np.zeros(len(count), bool), True

        leaf = ~split
        _emit_leaves(
            nodes, tri_index, node_id[leaf], first[leaf], out_first[leaf], count[leaf], level.tri
        )
        if not split.any():
            break
        n_split = int(split.sum())
        children = next_free + 2 * np.arange(n_split)
        next_free += 2 * n_split
        nodes["left_first"][node_id[split]] = children
        nl, c, of = n_left[split], count[split], out_first[split]
        child_id = np.stack([children, children + 1], axis=1).reshape(-1)
        child_count = np.stack([nl, c - nl], axis=1).reshape(-1)
        child_out = np.stack([of, of + nl], axis=1).reshape(-1)
        hint = None if forced else level.child_boxes
        level, keep = _partition(
            level, split, goes_left, child_count, child_id, child_out, nodes, tri_index
        )
        if hint is not None:  # the policy knew the children's boxes: no pass over the slots
            lo, hi = (np.asarray(h, np.float32)[split].reshape(-1, 3)[keep] for h in hint)
            level.box_min, level.box_max = lo, hi
        node_id, out_first = child_id[keep], child_out[keep]
        if not len(level.count):
            break
    return nodes[:next_free], tri_index


def _level_boxes(level: Level):
    if level.presorted:
        p = level.payload[0]
        return segment_boxes(p[BOX_MIN], p[BOX_MAX], level.segment, len(level.count))
    return segment_boxes(level.lo, level.hi, level.segment, len(level.count))


def _ask(level: Level, choose_split):
    """The policy's answer as ``(split (S,) bool, goes_left (m,) bool in tri order)``."""
    answer = choose_split(level)
    if len(answer) == 2:
        split, goes_left = answer
        goes_left = np.asarray(goes_left, bool)
        if goes_left.shape != level.tri.shape:
            raise ValueError(
                f"choose_split: goes_left has shape {goes_left.shape}, expected {level.tri.shape}"
            )
    elif len(answer) == 3:
        if not level.presorted:
            raise ValueError("choose_split: (split, axis, n_left) needs a presorted level")
        split, axis, n_left = (np.asarray(a) for a in answer)
        seg = level.segment
        slot = np.arange(len(seg))
        by_tri = np.zeros(len(level.prim_rows[0]), bool)
        by_tri[level.order[axis[seg], slot]] = slot - level.first[seg] < n_left[seg]
        goes_left = by_tri[level.tri]
    else:
        raise ValueError("choose_split must return (split, goes_left) or (split, axis, n_left)")
    split = np.asarray(split, bool)
    if split.shape != level.count.shape:
        raise ValueError(
            f"choose_split: split has shape {split.shape}, expected {level.count.shape}"
        )
    return split, goes_left


def _enforce_limits(level: Level, split, goes_left, splits_left: int):
    """No empty child, no leaf above MAX_LEAF_SIZE, no child too big for the depth left."""
    count, first, seg = level.count, level.first, level.segment
    n_left = np.add.reduceat(goes_left.astype(np.int64), first)
    split = split & (n_left >= 1) & (n_left < count)
    # a child at the next depth can still be halved splits_left - 1 times
    child_limit = MAX_LEAF_SIZE << min(splits_left - 1, 40)
    biggest = np.maximum(n_left, count - n_left)
    force = (~split & (count > MAX_LEAF_SIZE)) | (split & (biggest > child_limit))
    if force.any():
        halves = (np.arange(len(seg)) - first[seg]) < (count // 2)[seg]
        goes_left = np.where(force[seg], halves, goes_left)
        n_left = np.where(force, count // 2, n_left)
        split = split | force
    return split, goes_left, n_left, bool(force.any())


def _emit_leaves(nodes, tri_index, ids, first, out_first, count, tri) -> None:
    """Make leaves of nodes ``ids``: their primitives go to ``tri_index`` at ``out_first``."""
    nodes["left_first"][ids] = out_first
    nodes["tri_count"][ids] = count
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    tri_index[np.repeat(out_first, count) + local] = tri[np.repeat(first, count) + local]


def _stable_dest(left, seg, first, split, keep_child, child_first, spare):
    """Destination slot of every slot in the next level's arrays (``spare`` for none)."""
    slot = np.arange(len(seg))
    lefts_before = np.cumsum(left) - left
    lefts_before -= lefts_before[first[seg]]  # within the node
    rights_before = (slot - first[seg]) - lefts_before
    child = 2 * (np.cumsum(split) - 1)[seg] + (~left)
    rank = np.where(left, lefts_before, rights_before)
    ok = split[seg] & keep_child[child]
    return np.where(ok, child_first[child] + rank, spare), child, ok


def _partition(level: Level, split, goes_left, child_count, child_id, child_out, nodes, tri_index):
    """Stable partition of the splitting nodes' slots into the next level.

    Returns the next :class:`Level` (boxes still to compute) and which children it holds.
    Children of one primitive become leaves here and get no slot.
    """
    seg, first = level.segment, level.first
    keep_child = child_count > 1
    kept = np.where(keep_child, child_count, 0)
    child_first = np.cumsum(kept) - kept
    m_next = int(kept.sum())
    # single-primitive children: leaves now
    dest, child, ok = _stable_dest(goes_left, seg, first, split, keep_child, child_first, m_next)
    single = np.flatnonzero(split[seg] & ~keep_child[child])
    c = child[single]
    ids = child_id[c]
    tri_index[child_out[c]] = level.tri[single]
    if level.presorted:
        p0 = level.payload[0]
        nodes["aabb_min"][ids] = p0[BOX_MIN, single].T
        nodes["aabb_max"][ids] = p0[BOX_MAX, single].T
    else:
        nodes["aabb_min"][ids] = level.lo[:, single].T
        nodes["aabb_max"][ids] = level.hi[:, single].T
    nodes["left_first"][ids] = child_out[c]
    nodes["tri_count"][ids] = 1

    tri = np.empty(m_next + 1, np.int32)
    tri[dest] = level.tri
    order = payload = rows = None
    if level.presorted:
        by_tri = np.zeros(len(level.prim_rows[0]), bool)
        by_tri[level.tri] = goes_left
        order = np.empty((3, m_next + 1), np.int32)
        payload = np.empty((3, 7, m_next + 1), np.float32)
        for k in range(3):
            tris = level.order[k]
            d = dest if k == 0 else _stable_dest(
                by_tri[tris], seg, first, split, keep_child, child_first, m_next
            )[0]  # fmt: skip
            order[k, d] = tris
            payload[k][:, d] = level.payload[k]
        order, payload = order[:, :m_next], payload[:, :, :m_next]
        tri = order[0]
    else:
        rows = np.empty((9, m_next + 1), np.float32)
        rows[:, dest] = level.rows
        rows, tri = rows[:, :m_next], tri[:m_next]
    count = child_count[keep_child]
    S = len(count)
    segment = np.repeat(np.arange(S), count)
    nxt = Level(level.depth + 1, child_first[keep_child], count, segment, None, None, tri,
                level.prim_rows, order, payload, rows)  # fmt: skip
    return nxt, keep_child
