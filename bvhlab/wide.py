"""Layouts: a binary BVH collapsed into 4-wide and 8-wide trees, and the compressed 8-wide node.

The series ends with a binary tree of 32-byte nodes. A wide tree tests 4 or 8 child boxes at
each node, so a ray visits fewer nodes and each fetch does more work; the compressed node of
Ylitie, Karras and Laine ("Efficient Incoherent Ray Traversal on GPUs Through Compressed Wide
BVHs", HPG 2017) stores the 8 child boxes in 8 bits an axis, so a node is 80 bytes.

**The collapse** is the greedy top-down one of Wald, Benthin and Boulos ("Getting rid of packets",
2008; Embree's BVH4 collapse): a wide node starts with the two children of a binary node and
repeatedly *opens* the interior child of largest surface area (replaces it by its two children)
until it has ``width`` children or only leaves. Why greedy and not the paper's dynamic programme:
in the wide tree's SAH cost every binary interior node that is opened drops out of the sum, so
opening the largest box is the step that lowers the cost most, and the greedy step is one
``argmax`` per wide node, so a whole level of the tree is collapsed in a few vectorized numpy
steps; the dynamic programme needs a cost table of ``width`` entries per binary node and a
distribute step that is a small knapsack per node (about 10x the work), and on the series'
SAH trees it changes the cost by a few percent (the paper's figure). Leaves: a binary subtree
of at most ``max_leaf`` triangles becomes one wide leaf when its SAH cost as a leaf is no more
than its cost as a binary subtree whose own subtrees are merged the same way (the one DP-like
decision kept: computed bottom-up, one level at a time). A leaf's cost counts *blocks* of
``leaf_block`` triangles, ``C_INT * ceil(n / leaf_block) * A``, as Embree's SAH builders count
their four-triangle leaf blocks: the ``bvh4`` layout's vector kernel tests a leaf's triangles
four at a time in packed lanes, so a leaf of four costs it about what a leaf of one does, and
the 4-wide collapse merges subtrees of up to four triangles into one leaf
(:data:`LEAF_BLOCK`, :data:`MAX_LEAF`); the 8-wide layouts' kernels test triangles one by one
(``leaf_block = 1``, the paper's leaves of at most 3).

**Child order.** In the 8-wide layouts a node's children are placed in slots by the octant rule
of the paper: slot ``s`` (bits x, y, z) takes the child lying furthest towards the corner of
``s`` (bit set: the high side), by a greedy assignment on ``dot(centroid - node centre, corner)``.
A ray of octant ``q`` (bit k set when direction k is negative) visits slots in the order
``i ^ q``, i = 0..7: roughly near to far, without sorting (``order="octant"``). The default
sorts the hit children by entry distance instead (``order="distance"``), which visits fewer
nodes (see :func:`default_order`).

**Arrays** (what the kernels read, and nothing else; :meth:`WideBVH.arrays`):

* ``nodes``: :func:`wide_node_dtype` (``bvh4``: 128 bytes, ``bvh8``: 256 bytes: the child boxes
  as structure-of-arrays, then ``child`` (node id, or first triangle of a leaf, -1 empty) and
  ``count`` (0 interior, else the leaf's triangles)), or :data:`CWBVH_DTYPE` (80 bytes);
* ``tris``: the 48-byte ``Tri`` records in *wide leaf order* (the triangles of one node's leaf
  children in slot order, one after the other: one node's leaves are one contiguous read);
* ``tri_index``: (F,) uint32, the mesh triangle of each slot (read once per ray, at the end);
* ``root_box``: (2, 3) float32, the root's box (the ray's first test);
* ``cwbvh`` only: ``exp2``: (256,) float32, ``2**(e - 127)`` for each exponent byte (warp has no
  bit cast from integer to float, so the kernel looks the scale up).

The traversal (:func:`intersect`, and the kernels in :mod:`bvhlab.kernels.wide`): pop a node,
slab-test all its children against the closest hit so far, test the hit leaf children's
triangles at once in visit order, push the hit interior children (with their entry distance)
in reverse visit order; a popped entry that starts beyond the closest hit is skipped. The ray's
interval ``t_min <= t <= t_max`` is that of :mod:`bvhlab.traverse` (inclusive ends, then
strictly nearer hits only). Robust by default: watertight triangles and Ize's conservative slab test.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import InitVar, dataclass, field

import numpy as np

from bvhlab.core.bvh import (
    BVH,
    C_INT,
    C_TRAV,
    MAX_TREE_DEPTH,
    ROOT,
    _tri_index_array,
    box_area,
    ensure_checked,
    frozen,
    is_frozen,
    sah_cost,
)
from bvhlab.core.intersection import NO_HIT, TraceOptions, options_from
from bvhlab.core.rays import MISS, Hits, Rays
from bvhlab.traverse import improves, intersect_boxes, inverse_directions, test_leaf

#: The layouts by name: the binary tree itself, and the collapsed ones (width, compressed?).
LAYOUTS = ("bvh2", "bvh4", "bvh8", "cwbvh")
WIDTH = {"bvh4": 4, "bvh8": 8, "cwbvh": 8}
#: Largest triangle count of a leaf made by merging a binary subtree, per layout (the paper's 3;
#: one packed group of four for ``bvh4``); binary leaves keep their size.
MAX_LEAF = {"bvh4": 4, "bvh8": 3, "cwbvh": 3}
#: Triangles a leaf test handles as one step, per layout (the collapse's leaf cost counts blocks
#: of this many): four for ``bvh4``, whose vector kernel tests a leaf four triangles at a time.
LEAF_BLOCK = {"bvh4": 4, "bvh8": 1, "cwbvh": 1}
#: Entries of the per-ray stack (== kernels.wide.STACK_SIZE); the collapse checks that the
#: tree's worst path fits (each node pushes at most width - 1 entries more than it pops).
STACK_SIZE = 128
#: Bits per quantized child coordinate of the compressed node, and its largest value.
QUANT_BITS = 8
QUANT_MAX = (1 << QUANT_BITS) - 1
#: Bias of the exponent byte (as in IEEE float32): scale = 2**(e - EXP_BIAS).
EXP_BIAS = 127
#: Never-hit child box of an empty slot (explicitly skipped too).
EMPTY = -1

CWBVH_DTYPE = np.dtype(
    [
        ("p", "<f4", 3),  # the quantization origin (the node box's low corner, rounded down)
        ("e", "u1", 3),  # exponent bytes: scale of axis k is 2**(e[k] - 127)
        ("imask", "u1"),  # bit s set: slot s is an interior child
        ("child_base", "<u4"),  # first interior child's node id; the others follow in slot order
        ("tri_base", "<u4"),  # first triangle of the leaf children; they follow in slot order
        ("meta", "u1", 8),  # leaf: triangle count; interior and empty: 0
        ("q_lo", "u1", (3, 8)),  # quantized child boxes, per axis, per slot
        ("q_hi", "u1", (3, 8)),
    ]
)
assert CWBVH_DTYPE.itemsize == 80


def wide_node_dtype(width: int) -> np.dtype:
    """The uncompressed ``width``-wide node: child boxes as structure of arrays (``lo[axis][slot]``,
    so a kernel reads one axis of all children as one vector), child ids and leaf counts."""
    return np.dtype(
        [
            ("lo", "<f4", (3, width)),
            ("hi", "<f4", (3, width)),
            ("child", "<i4", width),
            ("count", "<u4", width),
        ]
    )


@dataclass(eq=False)
class WideBVH:
    """A collapsed BVH in one of :data:`LAYOUTS` (not ``"bvh2"``), as flat arrays.

    Attributes
    ----------
    bvh : BVH
        The binary tree it was collapsed from.
    layout : str
        ``"bvh4"``, ``"bvh8"`` or ``"cwbvh"``.
    width : int
    nodes : (W,) wide_node_dtype(width) or CWBVH_DTYPE
        Node 0 is the root; nodes are in breadth-first order, a node's interior children
        consecutive.
    tri_order : (F,) uint32
        Mesh triangle of every slot, in wide leaf order.
    root_box : (2, 3) float32
    child_lo, child_hi : (W, width, 3) float32
        The exact child boxes (for checks and statistics; the kernels do not read them).
    child_kind : (W, width) int8
        1 interior, 2 leaf, 0 empty (checks, statistics).
    child_count : (W, width) int64
        Triangles of each leaf child (0 otherwise).
    stack_bound : int
        Most entries the traversal stack can hold on this tree.
    collapse_seconds : float

    Raises
    ------
    ValueError
        For a tree not made by :func:`collapse` whose arrays a traversal could not walk safely
        (:func:`check_structure`, naming the first bad node).

    Notes
    -----
    Like a :class:`~bvhlab.core.bvh.BVH`, a WideBVH owns read-only copies of its arrays, and
    they cannot be replaced: the device arrays cached for it stay right.
    """

    bvh: BVH
    layout: str
    width: int
    nodes: np.ndarray
    tri_order: np.ndarray
    root_box: np.ndarray
    child_lo: np.ndarray
    child_hi: np.ndarray
    child_kind: np.ndarray
    child_count: np.ndarray
    node_depth: np.ndarray
    stack_bound: int
    collapse_seconds: float = 0.0
    params: dict = field(default_factory=dict)
    #: Set only by :func:`collapse`: its trees skip the structural check.
    _built_here: InitVar[bool] = False

    def __post_init__(self, _built_here: bool = False):
        if not isinstance(self.bvh, BVH):
            raise ValueError(f"bvh must be a bvhlab BVH, got {type(self.bvh).__name__}")
        for key in _WIDE_DATA[1:]:
            object.__setattr__(
                self, key, frozen(np.asarray(getattr(self, key)), copy=not _built_here)
            )
        # not under the InitVar's name: dataclasses.replace would pass it on to the new tree
        object.__setattr__(self, "_trusted", bool(_built_here))
        object.__setattr__(self, "_version", next(_VERSIONS))
        object.__setattr__(self, "_checked", None)
        if not _built_here:
            check_structure(self)

    def __setattr__(self, key, value):
        if key in _WIDE_DATA and "_version" in self.__dict__:
            raise AttributeError(
                f"WideBVH.{key} is read-only: caches of this tree depend on it; collapse the "
                "tree again (bvhlab.wide.collapse) or make a new WideBVH"
            )
        object.__setattr__(self, key, value)

    def __setstate__(self, state: dict) -> None:
        """Unpickled or deep-copied: read-only again, with a version of its own."""
        self.__dict__.update(state)
        for key in _WIDE_DATA[1:]:
            self.__dict__[key] = frozen(self.__dict__[key], copy=False)
        self.__dict__["_version"] = next(_VERSIONS)
        self.__dict__["_checked"] = None
        ensure_wide_checked(self)

    @property
    def version(self) -> int:
        """A number no other wide tree in this process has (device caches are keyed by it)."""
        return self._version

    @property
    def mesh(self):
        return self.bvh.mesh

    def arrays(self) -> dict:
        """Only what a traversal reads (see the module docstring)."""
        out = {
            "nodes": self.nodes,
            "tris": self.mesh.tri[self.tri_order],
            "tri_index": self.tri_order,
            "root_box": self.root_box,
        }
        if self.layout == "cwbvh":
            out["exp2"] = EXP2_TABLE
        return out

    def stats(self) -> dict:
        """Like :meth:`BVH.stats`: nodes, leaves, depth, SAH cost, bytes (and per triangle)."""
        leaf = self.child_kind == 2
        sizes = self.child_count[leaf]
        arrays = self.arrays()
        nbytes = {k: int(v.nbytes) for k, v in arrays.items()}
        n_tri = len(self.mesh)
        return {
            "layout": self.layout,
            "width": self.width,
            "method": self.bvh.method,
            "triangles": n_tri,
            "nodes": len(self.nodes),
            "node_bytes": self.nodes.dtype.itemsize,
            "leaves": int(leaf.sum()),
            "depth": int(self.node_depth.max()) + 1,
            "mean_children": float((self.child_kind > 0).sum(axis=1).mean()),
            "leaf_size_histogram": np.bincount(sizes).tolist(),
            "sah_cost": wide_sah_cost(self),
            # the collapse's objective: a leaf costs one test per block of leaf_block triangles
            "leaf_block": int(self.params.get("leaf_block", 1)),
            "block_sah_cost": wide_sah_cost(self, leaf_block=int(self.params.get("leaf_block", 1))),
            "binary_sah_cost": float(_binary_sah(self.bvh)),
            "stack_bound": self.stack_bound,
            "collapse_ms": 1e3 * self.collapse_seconds,
            "build_ms": 1e3 * self.bvh.build_seconds,
            "bytes": nbytes,
            "bytes_per_triangle": sum(nbytes.values()) / max(n_tri, 1),
            "node_bytes_per_triangle": nbytes["nodes"] / max(n_tri, 1),
        }


#: 2**(e - 127) for every exponent byte e (0 and 255 map to the smallest and largest normal).
EXP2_TABLE = np.ldexp(np.float32(1), np.clip(np.arange(256) - EXP_BIAS, -126, 127)).astype(
    np.float32
)


def _binary_sah(bvh: BVH) -> float:
    return sah_cost(bvh)


def collapse(
    bvh: BVH, layout: str = "bvh8", *, max_leaf: int | None = None, leaf_block: int | None = None
) -> WideBVH:
    """Collapse the binary ``bvh`` into the wide ``layout`` (see the module docstring).

    Parameters
    ----------
    bvh : BVH
        From any of bvhlab's builders.
    layout : {"bvh4", "bvh8", "cwbvh"}
    max_leaf : int, optional
        Largest wide leaf made by merging a binary subtree (binary leaves keep their size);
        default :data:`MAX_LEAF` of the layout.
    leaf_block : int, optional
        The leaf cost counts blocks of this many triangles (``C_INT * ceil(n / leaf_block) *
        area``); default :data:`LEAF_BLOCK` of the layout.

    Raises
    ------
    ValueError
        On an unknown layout, ``max_leaf`` or ``leaf_block`` below 1, or a tree whose stack
        bound exceeds :data:`STACK_SIZE`.
    """
    if layout not in WIDTH:
        raise ValueError(f"layout must be one of {tuple(WIDTH)}, got {layout!r}")
    if not isinstance(bvh, BVH):
        raise ValueError(f"bvh must be a bvhlab BVH, got {type(bvh).__name__}")
    max_leaf = MAX_LEAF[layout] if max_leaf is None else max_leaf
    leaf_block = LEAF_BLOCK[layout] if leaf_block is None else leaf_block
    for name, value in (("max_leaf", max_leaf), ("leaf_block", leaf_block)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    start = time.perf_counter()
    width = WIDTH[layout]
    nodes = bvh.nodes
    lo_all = nodes["aabb_min"].astype(np.float32)
    hi_all = nodes["aabb_max"].astype(np.float32)
    area = box_area(lo_all, hi_all)
    as_leaf = _wide_leaves(bvh, area, int(max_leaf), int(leaf_block))
    left = nodes["left_first"].astype(np.int64)

    # greedy top-down, one level of wide nodes at a time
    level_parents = []  # per level: (W_l, width) binary node in each slot, -1 empty
    level = np.array([ROOT], np.int64)
    while len(level):  # a loop over levels of the wide tree
        w = len(level)
        slots = np.full((w, width), EMPTY, np.int64)
        if as_leaf[ROOT] and len(level_parents) == 0:
            slots[:, 0] = ROOT  # a tree of one leaf: a root with one leaf child
        else:
            slots[:, 0], slots[:, 1] = left[level], left[level] + 1
        used = (slots >= 0).sum(axis=1)
        rows = np.arange(w)
        for _ in range(width - 2):  # open the largest interior child, width - 2 times at most
            openable = (slots >= 0) & ~as_leaf[np.maximum(slots, 0)]
            score = np.where(openable, area[np.maximum(slots, 0)], -1.0)
            best = np.argmax(score, axis=1)
            go = openable[rows, best] & (used < width)
            if not go.any():
                break
            r, b = rows[go], best[go]
            opened = slots[r, b]
            slots[r, b] = left[opened]
            slots[r, used[go]] = left[opened] + 1
            used[go] += 1
        if width == 8:
            slots = _octant_order(slots, lo_all, hi_all)
        level_parents.append(slots)
        inner = (slots >= 0) & ~as_leaf[np.maximum(slots, 0)]
        level = slots[inner]  # row-major: by parent, then slot

    # node ids: breadth first, so each node's interior children are consecutive
    slots = np.concatenate(level_parents)
    n_wide = len(slots)
    valid = slots >= 0
    kind = np.where(valid, np.where(as_leaf[np.maximum(slots, 0)], 2, 1), 0).astype(np.int8)
    inner = kind == 1
    child_id = np.full(slots.shape, EMPTY, np.int64)
    child_id[inner] = 1 + np.arange(int(inner.sum()))
    depth = np.concatenate([np.full(len(s), d, np.int32) for d, s in enumerate(level_parents)])

    # triangles in wide leaf order: each leaf child (in node, slot order) gathers the binary
    # leaves of its subtree
    leaf_bin = slots[kind == 2]  # binary node of each wide leaf, in order
    tri_order, counts = _gather_triangles(bvh, leaf_bin)
    first = np.cumsum(counts) - counts
    child_first = np.zeros(slots.shape, np.int64)
    child_first[kind == 2] = first
    child_count = np.zeros(slots.shape, np.int64)
    child_count[kind == 2] = counts

    safe = np.maximum(slots, 0)
    child_lo = np.where(valid[..., None], lo_all[safe], np.float32(0)).astype(np.float32)
    child_hi = np.where(valid[..., None], hi_all[safe], np.float32(0)).astype(np.float32)
    root_box = np.stack([lo_all[ROOT], hi_all[ROOT]]).astype(np.float32)

    parent = np.zeros(n_wide, np.int64)
    parent[child_id[inner]] = np.repeat(np.arange(n_wide), inner.sum(axis=1))
    bound = _stack_bound(inner.sum(axis=1), parent, depth)
    if bound > STACK_SIZE:
        raise ValueError(
            f"the {layout} tree needs a stack of {bound} entries, more than {STACK_SIZE}"
        )

    if layout == "cwbvh":
        packed = _compress(child_lo, child_hi, kind, child_id, child_first, child_count)
    else:
        packed = np.zeros(n_wide, wide_node_dtype(width))
        packed["lo"] = child_lo.transpose(0, 2, 1)
        packed["hi"] = child_hi.transpose(0, 2, 1)
        packed["child"] = np.where(inner, child_id, np.where(kind == 2, child_first, EMPTY))
        packed["count"] = child_count
    return WideBVH(
        bvh=bvh,
        layout=layout,
        width=width,
        nodes=packed,
        tri_order=tri_order.astype(np.uint32),
        root_box=root_box,
        child_lo=child_lo,
        child_hi=child_hi,
        child_kind=kind,
        child_count=child_count,
        node_depth=depth,
        stack_bound=int(bound),
        collapse_seconds=time.perf_counter() - start,
        params={"max_leaf": int(max_leaf), "leaf_block": int(leaf_block)},
        _built_here=True,
    )


def _wide_leaves(bvh: BVH, area: np.ndarray, max_leaf: int, leaf_block: int) -> np.ndarray:
    """(N,) bool: binary nodes that are leaves of the wide tree (the highest of the subtrees
    that are cheaper as one leaf, and all binary leaves below none of those)."""
    nodes = bvh.nodes
    depth = bvh.depths()
    count = nodes["tri_count"].astype(np.int64)
    leaf = count > 0
    left = nodes["left_first"].astype(np.int64)
    subtree_count = count.copy()

    def leaf_cost(n, a):
        return C_INT * -(-n // leaf_block) * a  # ceil(n / leaf_block) blocks

    # cost: the subtree's SAH cost with its own subtrees merged where cheaper
    cost = np.where(leaf, leaf_cost(count, area), 0.0)
    for d in range(int(depth.max()) - 1, -1, -1):  # bottom-up, a loop over levels
        at = np.flatnonzero((depth == d) & ~leaf)
        kids = left[at]
        subtree_count[at] = subtree_count[kids] + subtree_count[kids + 1]
        as_inner = C_TRAV * area[at] + cost[kids] + cost[kids + 1]
        mergeable = subtree_count[at] <= max_leaf
        as_one = leaf_cost(subtree_count[at], area[at])
        cost[at] = np.where(mergeable, np.minimum(as_one, as_inner), as_inner)
    cheaper = (subtree_count <= max_leaf) & (leaf_cost(subtree_count, area) <= cost) | leaf
    # keep the highest: a node is a wide leaf if cheaper and no ancestor is
    as_leaf = np.zeros(len(nodes), bool)
    below = np.zeros(len(nodes), bool)  # some ancestor is a wide leaf
    for d in range(int(depth.max()) + 1):  # top-down
        at = np.flatnonzero(depth == d)
        as_leaf[at] = cheaper[at] & ~below[at]
        inner = at[~leaf[at]]
        for k in (0, 1):
            below[left[inner] + k] = below[inner] | as_leaf[inner]
    as_leaf[ROOT + 1 :] &= depth[ROOT + 1 :] >= 0
    return as_leaf


def _gather_triangles(bvh: BVH, roots: np.ndarray):
    """Mesh triangles under each binary node of ``roots`` (in order), concatenated; and the
    count for each root."""
    nodes = bvh.nodes
    left = nodes["left_first"].astype(np.int64)
    count = nodes["tri_count"].astype(np.int64)
    owner_parts, node_parts = [], []
    frontier, owner = roots.astype(np.int64), np.arange(len(roots))
    while len(frontier):  # a loop over levels below the wide leaves
        is_leaf = count[frontier] > 0
        owner_parts.append(owner[is_leaf])
        node_parts.append(frontier[is_leaf])
        inner = frontier[~is_leaf]
        inner_owner = owner[~is_leaf]
        frontier = np.concatenate([left[inner], left[inner] + 1])
        owner = np.concatenate([inner_owner, inner_owner])
    leaf_owner = np.concatenate(owner_parts)
    leaf_node = np.concatenate(node_parts)
    order = np.lexsort((leaf_node, leaf_owner))
    leaf_owner, leaf_node = leaf_owner[order], leaf_node[order]
    n = count[leaf_node]
    starts = np.cumsum(n) - n
    slot = np.repeat(left[leaf_node] - starts, n) + np.arange(n.sum())
    per_root = np.bincount(leaf_owner, weights=n, minlength=len(roots)).astype(np.int64)
    return bvh.tri_index[slot], per_root


def _octant_order(slots: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Reorder each row of 8 children so that slot s holds the child furthest towards corner s
    (greedy assignment: the best remaining (child, slot) pair first)."""
    w = len(slots)
    valid = slots >= 0
    safe = np.maximum(slots, 0)
    centre = (lo[safe].astype(np.float64) + hi[safe]) / 2  # (w, 8, 3)
    node_centre = (
        np.where(valid[..., None], centre, 0).sum(axis=1)
        / np.maximum(valid.sum(axis=1), 1)[:, None]
    )
    corner = np.array([[1 if s >> k & 1 else -1 for k in range(3)] for s in range(8)], float)
    score = np.einsum("wck,sk->wcs", centre - node_centre[:, None], corner)  # (w, child, slot)
    score[~valid] = -np.inf
    out = np.full_like(slots, EMPTY)
    taken_child = ~valid
    taken_slot = np.zeros((w, 8), bool)
    rows = np.arange(w)
    for _ in range(8):  # one assignment per round
        masked = np.where(taken_child[:, :, None] | taken_slot[:, None, :], -np.inf, score)
        flat = np.argmax(masked.reshape(w, 64), axis=1)
        c, s = flat // 8, flat % 8
        go = np.isfinite(masked.reshape(w, 64)[rows, flat])
        out[rows[go], s[go]] = slots[rows[go], c[go]]
        taken_child[rows[go], c[go]] = True
        taken_slot[rows[go], s[go]] = True
    return out


def _stack_bound(n_inner: np.ndarray, parent: np.ndarray, depth: np.ndarray) -> int:
    """Most stack entries on any path: along a path each node pushes its interior children and
    the next pop takes one, so the stack holds at most sum(n_inner - 1) + 1 over the path."""
    along = np.maximum(n_inner - 1, 0).astype(np.int64)
    total = along.copy()
    for d in range(1, int(depth.max()) + 1):  # top-down
        at = np.flatnonzero(depth == d)
        total[at] += total[parent[at]]
    return int(total.max()) + 1


def quantize(child_lo, child_hi, valid):
    """The paper's quantization of each node's child boxes.

    Parameters
    ----------
    child_lo, child_hi : (W, 8, 3) float32
    valid : (W, 8) bool

    Returns
    -------
    p : (W, 3) float32
        Origin of the grid (the low corner of the children's union).
    e : (W, 3) uint8
        Exponent bytes; the grid step of axis k is ``2**(e - 127)``, a power of two, so
        ``q * step`` is exact and a decoded coordinate ``p + q * step`` has one rounding.
    q_lo, q_hi : (W, 8, 3) uint8
        Conservative: the decoded box (:func:`dequantize`, in float32 as the kernels compute
        it) contains the exact child box (``q_lo`` rounded down, ``q_hi`` up, then corrected
        where the float32 addition rounded the wrong way).
    """
    big = np.float32(np.finfo(np.float32).max)
    lo = np.where(valid[..., None], child_lo, big).min(axis=1)
    hi = np.where(valid[..., None], child_hi, -big).max(axis=1)
    lo = np.where(np.isfinite(lo) & (lo <= hi), lo, 0).astype(np.float32)
    hi = np.maximum(np.where(np.isfinite(hi), hi, 0), lo).astype(np.float32)
    p = lo
    extent = hi.astype(np.float64) - p
    with np.errstate(divide="ignore"):
        exponent = np.ceil(np.log2(np.maximum(extent, 1e-38) / QUANT_MAX))
    exponent = np.clip(exponent, -126, 127).astype(np.int64)
    # grow the step where the rounded top of the grid still falls short of the box
    for _ in range(2):
        step = np.ldexp(np.float32(1), exponent).astype(np.float32)
        short = (p + np.float32(QUANT_MAX) * step) < hi
        exponent = np.where(short, exponent + 1, exponent)
    step = np.ldexp(np.float32(1), exponent).astype(np.float32)[:, None, :]
    p3 = p[:, None, :]
    q_lo = np.floor((child_lo.astype(np.float64) - p3) / step)
    q_hi = np.ceil((child_hi.astype(np.float64) - p3) / step)
    q_lo = np.clip(q_lo, 0, QUANT_MAX)
    q_hi = np.clip(q_hi, 0, QUANT_MAX)
    for _ in range(3):  # float32 rounding of p + q * step: nudge outwards until it contains
        q_lo = np.where(
            (p3 + q_lo.astype(np.float32) * step > child_lo) & (q_lo > 0), q_lo - 1, q_lo
        )
        q_hi = np.where(
            (p3 + q_hi.astype(np.float32) * step < child_hi) & (q_hi < QUANT_MAX), q_hi + 1, q_hi
        )
    q_lo = np.where(valid[..., None], q_lo, 0).astype(np.uint8)
    q_hi = np.where(valid[..., None], q_hi, 0).astype(np.uint8)
    return p, (exponent + EXP_BIAS).astype(np.uint8), q_lo, q_hi


def dequantize(p, e, q_lo, q_hi):
    """(W, 8, 3) float32 boxes decoded as the kernels decode them: ``p + q * 2**(e - 127)``."""
    step = EXP2_TABLE[e][:, None, :]
    p3 = np.asarray(p, np.float32)[:, None, :]
    return p3 + q_lo.astype(np.float32) * step, p3 + q_hi.astype(np.float32) * step


def _compress(child_lo, child_hi, kind, child_id, child_first, child_count) -> np.ndarray:
    n = len(kind)
    if np.any(child_count > 255):
        raise ValueError("a cwbvh leaf holds more than 255 triangles (its count is one byte)")
    packed = np.zeros(n, CWBVH_DTYPE)
    p, e, q_lo, q_hi = quantize(child_lo, child_hi, kind > 0)
    packed["p"], packed["e"] = p, e
    packed["q_lo"] = q_lo.transpose(0, 2, 1)
    packed["q_hi"] = q_hi.transpose(0, 2, 1)
    inner, leaf = kind == 1, kind == 2
    packed["imask"] = (inner * (1 << np.arange(8))).sum(axis=1).astype(np.uint8)
    big = np.iinfo(np.int64).max
    packed["child_base"] = np.where(
        inner.any(axis=1), np.where(inner, child_id, big).min(axis=1), 0
    ).astype(np.uint32)
    packed["tri_base"] = np.where(
        leaf.any(axis=1), np.where(leaf, child_first, big).min(axis=1), 0
    ).astype(np.uint32)
    packed["meta"] = np.where(leaf, child_count, 0).astype(np.uint8)
    return packed


def decoded_boxes(wide: WideBVH) -> tuple[np.ndarray, np.ndarray]:
    """(W, width, 3) float32 child boxes as a traversal reads them from ``wide.nodes``."""
    nodes = wide.nodes
    if wide.layout == "cwbvh":
        return dequantize(
            nodes["p"],
            nodes["e"],
            nodes["q_lo"].transpose(0, 2, 1),
            nodes["q_hi"].transpose(0, 2, 1),
        )
    return nodes["lo"].transpose(0, 2, 1), nodes["hi"].transpose(0, 2, 1)


def decoded_children(wide: WideBVH) -> tuple[np.ndarray, np.ndarray]:
    """(W, width) int64 child reference and leaf count, as a traversal reads them: for an
    interior child the node id (count 0), for a leaf its first triangle slot, empty: -1."""
    nodes = wide.nodes
    if wide.layout != "cwbvh":
        return nodes["child"].astype(np.int64), nodes["count"].astype(np.int64)
    bit = 1 << np.arange(8)
    inner = (nodes["imask"][:, None].astype(np.int64) & bit) != 0
    meta = nodes["meta"].astype(np.int64)
    rank = np.cumsum(inner, axis=1) - inner  # interior slots before this one
    offset = np.cumsum(meta, axis=1) - meta  # leaf triangles before this one
    ref = np.where(
        inner,
        nodes["child_base"][:, None].astype(np.int64) + rank,
        np.where(meta > 0, nodes["tri_base"][:, None].astype(np.int64) + offset, EMPTY),
    )
    return ref, meta


def wide_sah_cost(
    wide: WideBVH, c_trav: float = C_TRAV, c_int: float = C_INT, *, leaf_block: int = 1
) -> float:
    """SAH cost of the wide tree: ``c_trav * sum(A_node) / A_root + c_int * sum(n_leaf *
    A_leaf) / A_root`` (one traversal step per wide node, as a wide node is one fetch; the
    boxes exact, not quantized). With ``leaf_block`` > 1 a leaf counts ``ceil(n_leaf /
    leaf_block)`` tests (the collapse's leaf cost, :data:`LEAF_BLOCK`)."""
    if isinstance(leaf_block, bool) or not isinstance(leaf_block, (int, np.integer)):
        raise ValueError(f"leaf_block must be an integer >= 1, got {leaf_block!r}")
    if leaf_block < 1:
        raise ValueError(f"leaf_block must be an integer >= 1, got {leaf_block!r}")
    kind = wide.child_kind
    root_area = float(box_area(wide.root_box[0], wide.root_box[1]))
    child_area = box_area(wide.child_lo, wide.child_hi)
    if root_area <= 0:
        root_area, child_area = 1.0, np.ones_like(child_area)
    inner_area = root_area + child_area[kind == 1].sum()
    tests = -(-wide.child_count // int(leaf_block))  # ceil(n / leaf_block)
    leaf_area = (tests * child_area)[kind == 2].sum()
    return float((c_trav * inner_area + c_int * leaf_area) / root_area)


def check(wide: WideBVH) -> None:
    """Assert the wide tree's invariants; raise ``AssertionError`` naming the first that fails.

    Every triangle in exactly one leaf; every node reached exactly once from the root; interior
    children consecutive; each child box inside its node's box (exact boxes) and the decoded
    box (what the traversal reads) containing the exact child box; leaf boxes containing their
    triangles; the stack bound within :data:`STACK_SIZE`.
    """
    n = len(wide.nodes)
    kind = wide.child_kind
    ref, count = decoded_children(wide)
    n_tri = len(wide.mesh)
    assert wide.nodes.dtype.itemsize == (80 if wide.layout == "cwbvh" else 32 * wide.width)
    assert np.array_equal(np.sort(wide.tri_order), np.arange(n_tri)), "tri_order a permutation"
    inner, leaf = kind == 1, kind == 2
    kids = ref[inner]
    assert np.array_equal(np.sort(kids), np.arange(1, n)), "every node but the root one parent"
    assert np.array_equal(kids, np.arange(1, n)), "interior children consecutive, breadth first"
    assert np.all(count[leaf] == wide.child_count[leaf]) and np.all(count[leaf] > 0)
    assert np.all(ref[kind == 0] == EMPTY), "empty slots marked"
    first = ref[leaf]
    order = np.argsort(first)
    ends = (first + count[leaf])[order]
    assert first[order][0] == 0 and np.all(first[order][1:] == ends[:-1]) and ends[-1] == n_tri
    # boxes: each node's box (its parent's slot, the root box for the root) holds its children
    node_lo = np.empty((n, 3), np.float32)
    node_hi = np.empty((n, 3), np.float32)
    node_lo[0], node_hi[0] = wide.root_box
    node_lo[kids], node_hi[kids] = wide.child_lo[inner], wide.child_hi[inner]
    valid = kind > 0
    assert np.all((wide.child_lo >= node_lo[:, None]) | ~valid[..., None]), "child inside node"
    assert np.all((wide.child_hi <= node_hi[:, None]) | ~valid[..., None]), "child inside node"
    dlo, dhi = decoded_boxes(wide)
    assert np.all((dlo <= wide.child_lo) | ~valid[..., None]), "decoded box holds the child"
    assert np.all((dhi >= wide.child_hi) | ~valid[..., None]), "decoded box holds the child"
    corners = wide.mesh.corners[wide.tri_order]
    slot_owner = np.empty(n_tri, np.int64)
    slot_owner[np.repeat(first, count[leaf]) + _ranks(count[leaf])] = np.repeat(
        np.flatnonzero(leaf.ravel()), count[leaf]
    )
    lo_flat = wide.child_lo.reshape(-1, 3)
    hi_flat = wide.child_hi.reshape(-1, 3)
    assert np.all(corners.min(axis=1) >= lo_flat[slot_owner]), "leaf box holds its triangles"
    assert np.all(corners.max(axis=1) <= hi_flat[slot_owner]), "leaf box holds its triangles"
    assert wide.stack_bound <= STACK_SIZE, "stack bound"


#: WideBVH attributes set once, in the constructor (the tree, then its arrays).
_WIDE_DATA = (
    "bvh",
    "nodes",
    "tri_order",
    "root_box",
    "child_lo",
    "child_hi",
    "child_kind",
    "child_count",
    "node_depth",
)
_VERSIONS = itertools.count(1)


def check_structure(wide: WideBVH) -> None:
    """Check that the traversals (:func:`intersect`, the kernels of :mod:`bvhlab.kernels.wide`)
    can walk ``wide`` safely and get every hit; ``ValueError`` naming the first bad node.

    Checked on what a traversal reads (:meth:`WideBVH.arrays`, the children decoded as
    :func:`decoded_children` and :func:`decoded_boxes` decode them): the node layout; every
    ``tri_order`` entry a triangle of the mesh, each triangle at least once; interior children
    inside the node array and every node reached from the root exactly once (a pass per level,
    at most :data:`~bvhlab.core.bvh.MAX_TREE_DEPTH` levels, so a cycle cannot loop); leaf
    ranges inside ``tri_order``, covering it once; the stack bound within :data:`STACK_SIZE`;
    finite boxes; and each child's decoded box holding every triangle below it (the root box
    too), exactly, as :func:`bvhlab.core.bvh.check_structure` does (a tree with spatial splits:
    each leaf box overlapping its triangles). The binary tree is checked
    by :func:`bvhlab.core.bvh.ensure_checked`.
    """
    if wide.layout not in WIDTH or wide.width != WIDTH[wide.layout]:
        raise ValueError(f"layout {wide.layout!r} of width {wide.width} is not one of {WIDTH}")
    ensure_checked(wide.bvh)
    width = wide.width
    dtype = CWBVH_DTYPE if wide.layout == "cwbvh" else wide_node_dtype(width)
    nodes = wide.nodes
    if nodes.dtype != dtype or nodes.ndim != 1:
        raise ValueError(f"{wide.layout} nodes must be a 1-D array of {dtype}, got {nodes.dtype}")
    n = len(nodes)
    if n == 0:
        raise ValueError("the wide tree has 0 nodes: it needs at least its root (node 0)")
    n_tri = len(wide.mesh)
    tri_order = _tri_index_array(wide.tri_order, n_tri)
    missing = np.flatnonzero(np.bincount(tri_order, minlength=n_tri) == 0)
    if len(missing):
        raise ValueError(f"triangle {missing[0]} is in no leaf of the wide tree")
    root = np.asarray(wide.root_box)
    if root.shape != (2, 3) or not np.isfinite(root).all() or (root[0] > root[1]).any():
        raise ValueError(f"the root box must be a finite (2, 3) box, got {root.tolist()}")
    ref, count = decoded_children(wide)
    leaf = count > 0
    inner = (ref >= 0) & ~leaf
    bad = leaf & (ref < 0)
    if bad.any():
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        raise ValueError(f"wide node {k}: a leaf child has a negative first triangle")
    bad = inner & ((ref < 1) | (ref >= n))
    if bad.any():
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        raise ValueError(f"wide node {k}: a child index is outside the {n} nodes (or the root)")

    # reach every node once, a level at a time
    depth = np.full(n, -1, np.int64)
    parent = np.zeros(n, np.int64)
    depth[0] = 0
    level = np.array([0], np.int64)
    for d in range(1, MAX_TREE_DEPTH + 1):  # a loop over tree levels, capped
        rows, slots = np.nonzero(inner[level])
        if not len(rows):
            break
        if d == MAX_TREE_DEPTH:
            raise ValueError(
                f"wide node {int(level[rows[0]])} at depth {d - 1} has children: deeper than "
                f"{MAX_TREE_DEPTH} levels, or a cycle"
            )
        kids = ref[level[rows], slots]
        twice = depth[kids] >= 0
        by_id = np.argsort(kids, kind="stable")
        twice[by_id[1:]] |= kids[by_id[1:]] == kids[by_id[:-1]]
        if twice.any():
            k = int(level[rows[twice]].min())
            raise ValueError(
                f"wide node {k}: a child is reached twice from the root (a cycle or sharing)"
            )
        depth[kids], parent[kids] = d, level[rows]
        level = kids
    orphan = np.flatnonzero(depth < 0)
    if len(orphan):
        raise ValueError(f"wide node {orphan[0]} is not reached from the root")
    bound = _stack_bound(inner.sum(axis=1), parent, depth)
    if bound > STACK_SIZE:
        raise ValueError(f"the wide tree needs a stack of {bound} entries, more than {STACK_SIZE}")

    # leaf ranges: inside tri_order, covering it once
    at_node, at_slot = np.nonzero(leaf)
    start, size = ref[leaf], count[leaf]
    past = start + size > len(tri_order)
    if past.any():
        k = int(at_node[past][0])
        raise ValueError(
            f"wide node {k}: a leaf range ends at {int((start + size)[past][0])}, past the "
            f"{len(tri_order)} entries of tri_order"
        )
    order = np.argsort(start, kind="stable")
    ends = (start + size)[order]
    gap = np.flatnonzero(start[order] != np.concatenate([[0], ends[:-1]]))
    if len(gap) or ends[-1] != len(tri_order):
        k = int(at_node[order][gap[0]]) if len(gap) else int(at_node[order][-1])
        raise ValueError(
            f"wide node {k}: the leaves' ranges overlap or leave a gap; together they must "
            f"cover each of the {len(tri_order)} tri_order entries exactly once"
        )

    # boxes: finite, and each holding everything below it (bottom-up content boxes)
    box_lo, box_hi = decoded_boxes(wide)
    used = leaf | inner
    bad = used & ~(np.isfinite(box_lo).all(axis=2) & np.isfinite(box_hi).all(axis=2))
    if bad.any():
        k = int(np.flatnonzero(bad.any(axis=1))[0])
        raise ValueError(f"wide node {k}: a child box is not finite")
    tri = wide.mesh.tri[tri_order]
    v0, v1, v2 = tri["vertex0"], tri["vertex1"], tri["vertex2"]
    tri_lo = np.minimum(np.minimum(v0, v1), v2)
    tri_hi = np.maximum(np.maximum(v0, v1), v2)
    if wide.bvh.params.get("spatial_splits"):
        # references: a leaf holds only the part of a triangle inside its box, so each leaf box
        # need only overlap its triangles' boxes (the binary tree's own rule)
        slot_box = np.repeat(np.flatnonzero(leaf.ravel())[order], size[order])
        lo_of, hi_of = box_lo.reshape(-1, 3)[slot_box], box_hi.reshape(-1, 3)[slot_box]
        apart = (tri_lo > hi_of).any(axis=1) | (tri_hi < lo_of).any(axis=1)
        if apart.any():
            k = int(slot_box[apart].min()) // width
            raise ValueError(f"wide node {k}: a leaf box does not overlap all of its triangles")
        object.__setattr__(wide, "_checked", wide._version)
        return
    content_lo = np.full((n, width, 3), np.inf, np.float32)
    content_hi = np.full((n, width, 3), -np.inf, np.float32)
    sorted_start = start[order]
    content_lo[at_node[order], at_slot[order]] = np.minimum.reduceat(tri_lo, sorted_start)
    content_hi[at_node[order], at_slot[order]] = np.maximum.reduceat(tri_hi, sorted_start)
    node_lo = np.full((n, 3), np.inf, np.float32)
    node_hi = np.full((n, 3), -np.inf, np.float32)
    for d in range(int(depth.max()), -1, -1):  # bottom-up, a loop over levels
        at = np.flatnonzero(depth == d)
        rows, slots = np.nonzero(inner[at])
        kids = ref[at[rows], slots]
        content_lo[at[rows], slots] = node_lo[kids]
        content_hi[at[rows], slots] = node_hi[kids]
        node_lo[at] = content_lo[at].min(axis=1)
        node_hi[at] = content_hi[at].max(axis=1)
    outside = used & ((box_lo > content_lo).any(axis=2) | (box_hi < content_hi).any(axis=2))
    if outside.any():
        k = int(np.flatnonzero(outside.any(axis=1))[0])
        raise ValueError(f"wide node {k}: a child's box does not hold all the triangles below it")
    if (root[0] > node_lo[0]).any() or (root[1] < node_hi[0]).any():
        raise ValueError("the root box does not hold all the triangles")
    object.__setattr__(wide, "_checked", wide._version)


def ensure_wide_checked(wide: WideBVH) -> None:
    """:func:`bvhlab.core.bvh.ensure_checked` for a wide tree: call before a launch. Free for
    trees from :func:`collapse` and trees already checked; a tree whose arrays were swapped
    behind the API's back gets read-only copies, a new version and the full check."""
    if not isinstance(wide, WideBVH):
        raise ValueError(f"expected a WideBVH, got {type(wide).__name__}")
    state = wide.__dict__
    intact = "_version" in state and all(is_frozen(state.get(k)) for k in _WIDE_DATA[1:])
    if intact and isinstance(state.get("bvh"), BVH):
        ensure_checked(state["bvh"])
        if state.get("_trusted") or state.get("_checked") == state["_version"]:
            return
    if not intact:
        for key in _WIDE_DATA[1:]:
            state[key] = frozen(np.asarray(state.get(key)))
        state["_version"] = next(_VERSIONS)
        state["_trusted"] = False
    check_structure(wide)


def _ranks(counts: np.ndarray) -> np.ndarray:
    """0..c-1 for each count c, concatenated."""
    starts = np.cumsum(counts) - counts
    return np.arange(counts.sum()) - np.repeat(starts, counts)


def layout_of(bvh: BVH, layout: str, **params) -> BVH | WideBVH:
    """``bvh`` itself for ``"bvh2"``, else its collapse (cached on the BVH, per layout)."""
    if layout == "bvh2":
        return bvh
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose from {', '.join(LAYOUTS)}")
    cache = bvh.__dict__.setdefault("_wide_layouts", {})
    # keyed by the tree's version too: a tree that carries another's cache (copied attributes)
    # or had its arrays swapped never gets a layout of other arrays
    key = (bvh.version, layout, tuple(sorted(params.items())))
    if key not in cache:
        for old in [k for k in cache if k[0] != bvh.version]:
            del cache[old]
        cache[key] = collapse(bvh, layout, **params)
    return cache[key]


def intersect(
    wide: WideBVH,
    rays: Rays,
    *,
    options: TraceOptions | None = None,
    child_order: str | None = None,
    **kwargs,
) -> Hits:
    """Closest (or any) hits of ``rays`` against the wide tree, in numpy (the readable
    reference of :mod:`bvhlab.kernels.wide`).

    Parameters
    ----------
    wide : WideBVH
    rays : Rays
    options : TraceOptions, optional
        As for :func:`bvhlab.trace.trace` (``any_hit``, ``intersection``, ``counters``; the
        binary tree's ``order`` plays no part here). Default intersection: watertight +
        conservative slabs.
    child_order : {"distance", "octant"} or None
        Child visit order (octant: 8-wide only); default :func:`default_order`.
    **kwargs
        TraceOptions fields, replacing those of ``options``.

    Returns
    -------
    Hits
        With ``counters=True`` also ``nodes_visited`` (wide nodes) and ``tris_tested``.
    """
    if not isinstance(wide, WideBVH):
        raise ValueError(f"wide must be a WideBVH (wide.collapse), got {type(wide).__name__}")
    if not isinstance(rays, Rays):
        raise ValueError(f"rays must be a bvhlab Rays, got {type(rays).__name__}")
    options = options_from(options, kwargs)
    child_order = check_order(wide, child_order)
    n = len(rays)
    record = Hits.empty(n).record
    visited = np.zeros(n, np.int32)
    tested = np.zeros(n, np.int32)
    _traverse(wide, rays, child_order, options.any_hit, options.variant, record, visited, tested)
    if options.counters:
        return Hits(record, nodes_visited=visited, tris_tested=tested)
    return Hits(record)


ORDERS = ("distance", "octant")


def default_order(wide: WideBVH) -> str:
    """``"distance"``: on armadillo the octant slots (greedy assignment) cost 13% more nodes
    and 20% more triangles a ray than sorting the hit children by entry distance."""
    return "distance"


def check_order(wide: WideBVH, child_order: str | None) -> str:
    """The child order to use (``None``: :func:`default_order`); ValueError on a bad one."""
    child_order = default_order(wide) if child_order is None else child_order
    if child_order not in ORDERS or (child_order == "octant" and wide.width != 8):
        raise ValueError(
            f"child_order must be one of {ORDERS} (octant for 8-wide), got {child_order!r}"
        )
    return child_order


def octant(directions: np.ndarray) -> np.ndarray:
    """(N,) int64: bit k set where direction component k is negative (-0.0 counts as positive,
    as the kernels' ``d < 0`` test does)."""
    d = np.asarray(directions)
    return ((d[:, 0] < 0) * 1 + (d[:, 1] < 0) * 2 + (d[:, 2] < 0) * 4).astype(np.int64)


def _traverse(wide, rays, child_order, any_hit, variant, record, visited, tested):
    width = wide.width
    box_lo, box_hi = decoded_boxes(wide)  # (W, width, 3) float32, as the kernels decode them
    ref, leaf_count = decoded_children(wide)  # (W, width)
    is_inner = (ref >= 0) & (leaf_count == 0)
    tri = wide.mesh.tri[wide.tri_order]
    v0, v1, v2 = (np.ascontiguousarray(tri[k]) for k in ("vertex0", "vertex1", "vertex2"))
    far_scale = variant.far_scale
    origins = rays.origins.astype(np.float32)
    directions = rays.directions.astype(np.float32)
    inv_directions = inverse_directions(directions)
    ray_octant = octant(directions)
    t_min = variant.start(rays.t_min)
    t_best = rays.t_max.astype(np.float32).copy()
    hit_u = np.zeros(len(rays), np.float32)
    hit_v = np.zeros(len(rays), np.float32)
    hit_slot = np.full(len(rays), -1, np.int64)
    stack_node = np.empty((len(rays), STACK_SIZE), np.int64)
    stack_t = np.empty((len(rays), STACK_SIZE), np.float32)
    depth = np.zeros(len(rays), np.int64)
    lanes = np.arange(width)

    entry = intersect_boxes(
        origins, inv_directions, t_best, wide.root_box[0], wide.root_box[1], far_scale, t_min
    )
    ray = np.flatnonzero(entry < NO_HIT)
    node = np.zeros(len(ray), np.int64)
    while len(ray):  # one traversal step for every working ray
        visited[ray] += 1
        o, inv = origins[ray, None], inv_directions[ray, None]
        dist = intersect_boxes(
            o, inv, t_best[ray, None], box_lo[node], box_hi[node], far_scale, t_min[ray, None]
        )  # (R, width)
        child_ref, count = ref[node], leaf_count[node]
        dist = np.where(child_ref >= 0, dist, NO_HIT)
        if child_order == "octant":
            visit = lanes[None, :] ^ ray_octant[ray, None]
        else:
            visit = np.argsort(dist, axis=1, kind="stable")
        rows = np.arange(len(ray))
        done = np.zeros(len(ray), bool)
        # leaf children: their triangles, in visit order, each while it is still nearer
        for i in range(width):  # a loop over the node's slots
            s = visit[:, i]
            d_i = dist[rows, s]
            c_i = count[rows, s]
            go = (c_i > 0) & (d_i < NO_HIT) & (d_i <= t_best[ray]) & ~done
            if go.any():
                lr = ray[go]
                t, u, v, slot = test_leaf(
                    origins[lr],
                    directions[lr],
                    t_min[lr],
                    v0,
                    v1,
                    v2,
                    child_ref[rows[go], s[go]],
                    c_i[go],
                    variant,
                )
                tested[lr] += c_i[go].astype(np.int32)
                closer = improves(t, t_best[lr], hit_slot[lr] >= 0)
                cr = lr[closer]
                t_best[cr], hit_u[cr], hit_v[cr] = t[closer], u[closer], v[closer]
                hit_slot[cr] = slot[closer]
                if any_hit:
                    done |= hit_slot[ray] >= 0
        # interior children: push in reverse visit order, so the first pops first
        for i in range(width - 1, -1, -1):
            s = visit[:, i]
            d_i = dist[rows, s]
            go = is_inner[node, s] & (d_i < NO_HIT) & ~done
            r = ray[go]
            stack_node[r, depth[r]] = child_ref[rows[go], s[go]]
            stack_t[r, depth[r]] = d_i[go]
            depth[r] += 1
        # pop the next entry the interval still reaches; empty stack: the ray is done
        next_node = np.full(len(ray), -1, np.int64)
        if any_hit:
            depth[ray[done]] = 0
        searching = depth[ray] > 0
        while searching.any():  # a loop over stack entries skipped
            r = ray[searching]
            depth[r] -= 1
            t_entry = stack_t[r, depth[r]]
            keep = t_entry <= t_best[r]
            idx = np.flatnonzero(searching)
            next_node[idx[keep]] = stack_node[r[keep], depth[r[keep]]]
            searching[idx[keep]] = False
            searching[idx[~keep]] = depth[r[~keep]] > 0
        alive = next_node >= 0
        ray, node = ray[alive], next_node[alive]

    found = hit_slot >= 0
    record["t"] = np.where(found, t_best, np.inf)
    record["u"], record["v"] = hit_u, hit_v
    record["inst_prim"] = np.where(found, wide.tri_order[np.maximum(hit_slot, 0)], MISS)


__all__ = [
    "CWBVH_DTYPE",
    "LAYOUTS",
    "WideBVH",
    "check",
    "check_structure",
    "collapse",
    "decoded_boxes",
    "dequantize",
    "ensure_wide_checked",
    "intersect",
    "layout_of",
    "quantize",
    "wide_node_dtype",
    "wide_sah_cost",
]
