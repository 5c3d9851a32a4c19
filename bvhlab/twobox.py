"""The two-box layout: a binary BVH with both children's boxes stored in the parent.

bvhlab's binary tree stores a node's own box in its 32-byte node, so a traversal step reads the
node, then both children, to decide where to go. Aila and Laine ("Understanding the Efficiency
of Ray Traversal on GPUs", HPG 2009; tinybvh's ``BVH_GPU``) store the tree the other way round:
one 64-byte node per *interior* node, holding the boxes of its two children and, for each, a
reference: another node, or a leaf's first triangle and triangle count. A step is then one
fetch, both child boxes tested at once, and only the far child pushed; a leaf is never read as
a node. The tree is the same tree: the same boxes, the same leaves, the same triangle order, so
a traversal visits the same nodes and finds the same hits (bit for bit: the numpy reference of
this layout is :func:`bvhlab.traverse.intersect` on the binary tree).

**Arrays** (what the kernels read, and nothing else; :meth:`TwoBoxBVH.arrays`):

* ``nodes``: (I,) :data:`TWOBOX_DTYPE`, one per interior node of the binary tree, in the binary
  tree's order (node 0 is the root when the root is interior). ``left_ref`` / ``right_ref``:
  a node index when the ``*_count`` is 0, else the leaf's first triangle slot;
* ``tris``: (F, 3, 3) float32, the triangles in leaf order in the record the kernel's test
  reads: the three corners for the watertight test, vertex 0 and the edges ``v1 - v0``,
  ``v2 - v0`` for Möller–Trumbore (the float32 differences the binary kernel computes);
* ``tri_index``: (F,) uint32, the mesh triangle of each slot (read once per ray, at the end);
* ``root_box``: (2, 3) float32 and ``root_ref``, ``root_count``: the root, tested first (a
  root that is a leaf needs no node at all).

The traversal is :mod:`bvhlab.kernels.twobox` (warp, CPU and CUDA).
"""

from __future__ import annotations

import weakref

import numpy as np

from bvhlab import traverse
from bvhlab.core.bvh import BVH, ROOT, ensure_checked
from bvhlab.core.intersection import TraceOptions, options_from
from bvhlab.core.mesh import frozen, is_frozen
from bvhlab.core.rays import Hits, Rays

#: The 64-byte node: the left child's box and reference, then the right child's.
TWOBOX_DTYPE = np.dtype(
    [
        ("left_min", "<f4", 3),
        ("left_ref", "<i4"),
        ("left_max", "<f4", 3),
        ("left_count", "<i4"),
        ("right_min", "<f4", 3),
        ("right_ref", "<i4"),
        ("right_max", "<f4", 3),
        ("right_count", "<i4"),
    ]
)
assert TWOBOX_DTYPE.itemsize == 64

_layouts: weakref.WeakKeyDictionary[BVH, tuple] = weakref.WeakKeyDictionary()


class TwoBoxBVH:
    """A binary BVH in the two-box layout (make one with :func:`from_bvh`).

    Attributes
    ----------
    bvh : BVH
        The binary tree it stores.
    nodes : (I,) TWOBOX_DTYPE
        Read-only.
    root_box : (2, 3) float32
    root_ref, root_count : int
        The root as a reference: a node index (count 0) or a leaf's slots.
    """

    def __init__(
        self, bvh: BVH, nodes: np.ndarray, root_ref: int, root_count: int, *, _built_here=False
    ):
        if not isinstance(bvh, BVH):
            raise ValueError(f"bvh must be a bvhlab BVH, got {type(bvh).__name__}")
        state = self.__dict__
        state["bvh"] = bvh
        state["nodes"] = frozen(np.asarray(nodes), copy=not _built_here)
        root = np.stack([bvh.nodes["aabb_min"][ROOT], bvh.nodes["aabb_max"][ROOT]])
        state["root_box"] = frozen(root.astype(np.float32), copy=False)
        state["root_ref"] = int(root_ref)
        state["root_count"] = int(root_count)
        state["_version"] = bvh.version
        # from_bvh's trees need no check; any other is checked once, before its first launch
        state["_checked"] = bool(_built_here)

    def __setattr__(self, key, value):
        raise AttributeError(
            f"TwoBoxBVH.{key} is read-only: caches of this tree depend on it; make a new one "
            "(bvhlab.twobox.from_bvh)"
        )

    @property
    def version(self) -> int:
        """The binary tree's :attr:`BVH.version` (device caches are keyed by it)."""
        return self._version

    @property
    def mesh(self):
        return self.bvh.mesh

    def arrays(self, watertight: bool) -> dict:
        """Only what a traversal with the watertight test (``watertight=True``) or with
        Möller–Trumbore reads (see the module docstring)."""
        tri = self.mesh.tri[self.bvh.tri_index]  # leaf order
        a, b, c = (np.asarray(tri[f"vertex{k}"], np.float32) for k in range(3))
        if not watertight:
            b, c = b - a, c - a  # the float32 edges the binary kernel computes
        tris = np.ascontiguousarray(np.stack([a, b, c], axis=1))  # (F, 3, 3)
        return {
            "nodes": self.nodes,
            "tris": tris,
            "tri_index": self.bvh.tri_index,
            "root_box": self.root_box,
            "root_ref": self.root_ref,
            "root_count": self.root_count,
        }

    def stats(self) -> dict:
        """Nodes, bytes of nodes, and bytes of nodes a triangle."""
        size = int(self.nodes.nbytes)
        return {
            "nodes": len(self.nodes),
            "node_bytes": size,
            "node_bytes_per_triangle": size / max(len(self.bvh.tri_index), 1),
        }


def _convert(bvh: BVH) -> tuple[np.ndarray, int, int]:
    """(nodes, root_ref, root_count) of the two-box layout of a checked ``bvh``."""
    src = bvh.nodes
    n = len(src)
    count = src["tri_count"].astype(np.int64)
    first = src["left_first"].astype(np.int64)
    # the interior nodes reached from the root, a level at a time (the tree is checked)
    levels = []
    level = np.array([ROOT], np.int64)
    while len(level):  # a loop over tree levels
        parents = level[count[level] == 0]
        if len(parents):
            levels.append(parents)
        level = np.concatenate([first[parents], first[parents] + 1])
    interior = np.zeros(n, bool)
    # interior nodes in each subtree, bottom-up ...
    size = np.zeros(n, np.int64)
    for parents in reversed(levels):  # a loop over tree levels
        interior[parents] = True
        size[parents] = 1 + size[first[parents]] + size[first[parents] + 1]
    # ... then depth-first order, top-down: a node, its left subtree, its right subtree, so the
    # left child's node is the next record (the cache line after its parent's)
    rank = np.zeros(n, np.int64)
    for parents in levels:  # a loop over tree levels
        left, right = first[parents], first[parents] + 1
        rank[left] = rank[parents] + 1
        rank[right] = rank[parents] + 1 + size[left]
    parents = np.flatnonzero(interior)
    parents = parents[np.argsort(rank[parents])]
    out = np.zeros(len(parents), TWOBOX_DTYPE)
    for side, child in (("left", first[parents]), ("right", first[parents] + 1)):
        out[f"{side}_min"] = src["aabb_min"][child]
        out[f"{side}_max"] = src["aabb_max"][child]
        leaf = count[child] > 0
        out[f"{side}_ref"] = np.where(leaf, first[child], rank[child])
        out[f"{side}_count"] = count[child]
    if count[ROOT] > 0:
        return out, int(first[ROOT]), int(count[ROOT])
    return out, int(rank[ROOT]), 0


def from_bvh(bvh: BVH) -> TwoBoxBVH:
    """The two-box layout of ``bvh`` (checked first; cached per tree and :attr:`BVH.version`).

    Raises
    ------
    ValueError
        When ``bvh`` is not a BVH, or fails :func:`bvhlab.core.bvh.check_structure`.
    """
    ensure_checked(bvh)
    cached = _layouts.get(bvh)
    if cached is not None and cached[0] == bvh.version:
        return cached[1]
    two = TwoBoxBVH(bvh, *_convert(bvh), _built_here=True)
    _layouts[bvh] = (bvh.version, two)
    return two


def check_structure(two: TwoBoxBVH) -> None:
    """Check a two-box tree before its arrays reach a kernel: its binary tree passes the
    binary tree's own check, and every node is the one :func:`from_bvh` makes of it (the
    references in bounds, the boxes those of the children). ValueError naming the first bad
    node or field."""
    if not isinstance(two, TwoBoxBVH):
        raise ValueError(f"expected a TwoBoxBVH (twobox.from_bvh), got {type(two).__name__}")
    ensure_checked(two.bvh)
    if two.version != two.bvh.version:
        raise ValueError("the two-box tree was made from other arrays than its BVH's")
    nodes, root_ref, root_count = _convert(two.bvh)
    if (root_ref, root_count) != (two.root_ref, two.root_count):
        raise ValueError(
            f"root reference ({two.root_ref}, {two.root_count}) is not the tree's "
            f"({root_ref}, {root_count})"
        )
    got = np.asarray(two.nodes)
    if got.dtype != TWOBOX_DTYPE or got.shape != nodes.shape:
        raise ValueError(
            f"nodes must be {nodes.shape[0]} TWOBOX_DTYPE records, got {got.shape} {got.dtype}"
        )
    for name in TWOBOX_DTYPE.names if len(got) else ():
        a, b = got[name].reshape(len(got), -1), nodes[name].reshape(len(nodes), -1)
        bad = ~((a == b) | (np.isnan(a) & np.isnan(b)) if a.dtype.kind == "f" else a == b)
        bad = bad.any(axis=1)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(f"node {k}: {name} is not its binary tree's")


def ensure_twobox_checked(two: TwoBoxBVH) -> None:
    """Make sure ``two`` is safe to launch: free for trees from :func:`from_bvh` and trees
    already checked, else :func:`check_structure` (once)."""
    if not isinstance(two, TwoBoxBVH):
        raise ValueError(f"expected a TwoBoxBVH (twobox.from_bvh), got {type(two).__name__}")
    ensure_checked(two.bvh)
    state = two.__dict__
    if state.get("_checked") and is_frozen(state.get("nodes")) and two.version == two.bvh.version:
        return
    check_structure(two)
    state["_checked"] = True


def intersect(
    two: TwoBoxBVH,
    rays: Rays,
    *,
    options: TraceOptions | None = None,
    **kwargs,
) -> Hits:
    """Closest (or any) hits of ``rays`` against the two-box tree, in numpy: the traversal of
    its binary tree (:func:`bvhlab.traverse.intersect`), the readable reference of
    :mod:`bvhlab.kernels.twobox` (the same steps; the warp path is
    :func:`bvhlab.backends.warp_twobox.intersect`).

    Parameters
    ----------
    two : TwoBoxBVH
    rays : Rays
    options : TraceOptions, optional
    **kwargs
        TraceOptions fields (``any_hit``, ``order``, ``intersection``, ``counters``,
        ``threads``), replacing those of ``options``.

    Returns
    -------
    Hits
    """
    if not isinstance(two, TwoBoxBVH):
        raise ValueError(f"expected a TwoBoxBVH (twobox.from_bvh), got {type(two).__name__}")
    return traverse.intersect(two.bvh, rays, options=options_from(options, kwargs))
