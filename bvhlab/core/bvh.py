"""The flat BVH: the contract between builders, traversal and the kernels.

Nodes use the series' 32-byte layout (:data:`NODE_DTYPE`)::

    aabb_min   float32 x 3   12 bytes
    left_first uint32         4 bytes   interior: index of the left child; leaf: first triangle
    aabb_max   float32 x 3   12 bytes
    tri_count  uint32         4 bytes   0 for an interior node, else the leaf's triangle count

A node is a leaf iff ``tri_count > 0``. The root is node 0; the children of an interior node are
``left_first`` and ``left_first + 1``. Node 1 is never used (as in article 1), so that every
sibling pair starts on a 64-byte boundary and shares one cache line. A leaf's triangles are
``tri_index[left_first : left_first + tri_count]``, indices into ``mesh.tri``.

The node is exactly two float4 (min + left_first, max + tri_count), which is how the kernels fetch it.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field

import numpy as np

from bvhlab.core.mesh import Mesh

NODE_DTYPE = np.dtype(
    [("aabb_min", "<f4", 3), ("left_first", "<u4"), ("aabb_max", "<f4", 3), ("tri_count", "<u4")]
)
assert NODE_DTYPE.itemsize == 32

#: Tree depth cap: builders turn a node at this depth into a leaf, whatever its size. The
#: traversal stack (numpy and kernels) holds MAX_TREE_DEPTH entries, and a traversal never holds
#: more than the tree's depth. (Not the path depth of :mod:`bvhlab.whitted`.)
MAX_TREE_DEPTH = 64
#: Cost of one traversal step and of one triangle test in the tree's SAH cost (tinybvh's defaults).
#: The builders' split and leaf tests use the same two numbers (cost rule ``"sah"``), so what a
#: builder minimises is what :func:`sah_cost` reports.
C_TRAV = 1.0
C_INT = 1.0
#: Cost rules by name, ``(c_trav, c_int)`` as a builder's split and leaf tests use them:
#: ``"sah"`` is the tree's reported cost (split while ``C_TRAV A + C_INT (n_L A_L + n_R A_R)``
#: beats ``C_INT n A``); ``"article3"`` is article 3's rule, C_trav = 0 in the split (split
#: while ``n_L A_L + n_R A_R < n A``: leaves of about one triangle, twice the nodes).
COST_RULES = {"sah": (C_TRAV, C_INT), "article3": (0.0, C_INT)}


def cost_rule(name: str) -> tuple[float, float]:
    """``(c_trav, c_int)`` of the cost rule ``name`` (a key of :data:`COST_RULES`)."""
    try:
        return COST_RULES[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown cost rule {name!r}; choose from {', '.join(COST_RULES)}"
        ) from None


#: Index of the root; node ROOT + 1 is the unused padding slot.
ROOT = 0
#: Version of the npz layout written by :meth:`BVH.save`; :meth:`BVH.load` refuses others.
SAVE_FORMAT = 1


@dataclass(eq=False)
class BVH:
    """A bounding volume hierarchy over one mesh, as flat arrays.

    Attributes
    ----------
    mesh : Mesh
        The mesh it was built over.
    nodes : (N,) NODE_DTYPE
        The node array (32 bytes a node); node 1 is padding.
    tri_index : (F,) uint32
        Triangle indices in leaf order.
    method : str
        The builder (``"naive"``, ``"sah"``, ``"binned"``).
    params : dict
        The builder's parameters (for example ``{"bins": 8}``).
    build_seconds : float
        Wall time of the build.
    """

    mesh: Mesh
    nodes: np.ndarray
    tri_index: np.ndarray
    method: str
    params: dict = field(default_factory=dict)
    build_seconds: float = 0.0

    @property
    def leaf_mask(self) -> np.ndarray:
        """(N,) bool: True for leaves (the padding slot is not a leaf)."""
        return self.nodes["tri_count"] > 0

    @property
    def node_count(self) -> int:
        """Nodes in use (the padding slot not counted)."""
        return len(self.nodes) - 1 if len(self.nodes) > 1 else 1

    def depths(self) -> np.ndarray:
        """(N,) int32: depth of every node (root 0; the padding slot -1), one pass per level."""
        return node_depths(self.nodes)

    def stats(self) -> dict:
        """Node count, leaves, depth, leaf-size histogram, SAH cost and bytes per array."""
        leaves = self.leaf_mask
        sizes = self.nodes["tri_count"][leaves]
        return {
            "method": self.method,
            "params": dict(self.params),
            "triangles": len(self.mesh),
            "references": len(self.tri_index),
            "duplicated_references": len(self.tri_index) - len(self.mesh),
            "nodes": self.node_count,
            "leaves": int(leaves.sum()),
            "depth": int(self.depths().max()),
            "leaf_size_histogram": np.bincount(sizes).tolist(),
            "mean_leaf_size": float(sizes.mean()),
            "sah_cost": sah_cost(self),
            "build_ms": 1e3 * self.build_seconds,
            "bytes": {
                "nodes": self.nodes.nbytes,
                "tri_index": self.tri_index.nbytes,
                **{f"mesh.{k}": v for k, v in self.mesh.nbytes.items()},
            },
        }

    def save(self, path) -> None:
        """Write the tree and its mesh to ``path`` as an uncompressed ``.npz`` of the flat arrays.

        Holds ``nodes`` (the 32-byte NODE_DTYPE records as they are), ``tri_index``, the mesh's
        ``vertices`` and ``faces`` (and ``uv`` / ``normals`` when present) and a JSON header
        (method, params, build time, mesh name, :data:`SAVE_FORMAT`). Written to a temporary file
        in the same folder and renamed, so a failed write never leaves a partial file at ``path``.
        """
        path = os.fspath(path)
        arrays = {
            "nodes": self.nodes,
            "tri_index": self.tri_index,
            "vertices": self.mesh.vertices,
            "faces": self.mesh.faces,
        }
        for key in ("uv", "normals"):
            if getattr(self.mesh, key) is not None:
                arrays[key] = getattr(self.mesh, key)
        header = {
            "format": SAVE_FORMAT,
            "method": self.method,
            "params": self.params,
            "build_seconds": self.build_seconds,
            "mesh_name": self.mesh.name,
        }
        arrays["header"] = np.array(json.dumps(header, default=_json_scalar))
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".bvh-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise

    @classmethod
    def load(cls, path) -> BVH:
        """Read a tree written by :meth:`save`; the arrays come back bit for bit.

        Raises
        ------
        ValueError
            When the file is not a bvhlab BVH file, has another format version, or its arrays
            do not fit together (node layout, ``tri_index`` length).
        """
        path = os.fspath(path)
        try:
            with np.load(path, allow_pickle=False) as f:
                arrays = {key: f[key] for key in f.files}
        except (OSError, ValueError) as err:
            raise ValueError(f"{path}: not a BVH file written by BVH.save: {err}") from None
        missing = {"header", "nodes", "tri_index", "vertices", "faces"} - set(arrays)
        if missing:
            raise ValueError(f"{path}: not a BVH file, missing {', '.join(sorted(missing))}")
        header = json.loads(str(arrays["header"]))
        if header.get("format") != SAVE_FORMAT:
            raise ValueError(
                f"{path}: BVH file format {header.get('format')}, this bvhlab reads {SAVE_FORMAT}"
            )
        if arrays["nodes"].dtype != NODE_DTYPE:
            raise ValueError(f"{path}: nodes have dtype {arrays['nodes'].dtype}, not NODE_DTYPE")
        try:
            mesh = Mesh(
                arrays["vertices"],
                arrays["faces"],
                uv=arrays.get("uv"),
                normals=arrays.get("normals"),
                name=header.get("mesh_name", "mesh"),
            )
        except ValueError as err:
            raise ValueError(f"{path}: {err}") from None
        if len(arrays["tri_index"]) != len(mesh):
            raise ValueError(
                f"{path}: tri_index has {len(arrays['tri_index'])} entries for {len(mesh)} triangles"
            )
        return cls(
            mesh,
            arrays["nodes"],
            arrays["tri_index"],
            header["method"],
            params=header.get("params", {}),
            build_seconds=float(header.get("build_seconds", 0.0)),
        )


def node_depths(nodes: np.ndarray) -> np.ndarray:
    """(N,) int32: depth of every node of a flat node array (root 0, unreachable -1)."""
    depth = np.full(len(nodes), -1, np.int32)
    depth[ROOT] = 0
    level = np.array([ROOT])
    d = 0
    while len(level):  # a loop over tree levels
        interior = level[nodes["tri_count"][level] == 0]
        children = nodes["left_first"][interior].astype(np.int64)
        level = np.concatenate([children, children + 1])
        d += 1
        depth[level] = d
    return depth


def box_area(lo: np.ndarray, hi: np.ndarray, *, scale=None, dtype=np.float64) -> np.ndarray:
    """Surface areas of boxes ``lo``..``hi`` (..., 3); an empty box (lo > hi) has 0.

    The one box area of the package: float64 for the tree's reported cost, ``dtype=np.float32``
    for the split policies' working precision, where ``scale`` (...,) multiplies the extents
    first so that areas of huge or tiny nodes neither overflow nor underflow
    (:meth:`bvhlab.build.Level.node_scale`).
    """
    dtype = np.dtype(dtype).type
    e = np.maximum(np.asarray(hi).astype(dtype) - np.asarray(lo).astype(dtype), dtype(0))
    if scale is not None:
        e = e * np.asarray(scale, dtype)[..., None]
    x, y, z = e[..., 0], e[..., 1], e[..., 2]
    return dtype(2) * (x * y + y * z + z * x)


def sah_cost(bvh: BVH, c_trav: float = C_TRAV, c_int: float = C_INT) -> float:
    """The tree's SAH cost.

    ``c_trav * sum(A_interior) / A_root + c_int * sum(n_leaf * A_leaf) / A_root``, with A the
    surface area of a node's box.
    """
    nodes = bvh.nodes
    used = np.ones(len(nodes), bool)
    if len(nodes) > 1:
        used[ROOT + 1] = False
    area = box_area(nodes["aabb_min"], nodes["aabb_max"])
    root_area = area[ROOT]
    if root_area <= 0:  # a flat or point-like scene: fall back to counts
        area = np.ones_like(area)
        root_area = 1.0
    count = nodes["tri_count"].astype(np.float64)
    interior = used & (count == 0)
    return float((c_trav * area[interior].sum() + c_int * (count * area).sum()) / root_area)


def check(bvh: BVH) -> None:
    """Assert the BVH invariants; raise ``AssertionError`` naming the first that fails.

    Every triangle sits in exactly one leaf; every node's box contains its children's boxes and,
    for a leaf, its triangles; every node is reachable from the root exactly once.

    A tree with spatial splits (``params["spatial_splits"]``, :mod:`bvhlab.sbvh`) holds
    *references*: a triangle may sit in several leaves, each holding the part of it inside the
    leaf box, so there every triangle sits in at least one leaf and each reference's triangle
    box overlaps its leaf box.
    """
    nodes, mesh = bvh.nodes, bvh.mesh
    n_tri = len(mesh)
    references = bool(bvh.params.get("spatial_splits"))
    assert nodes.dtype == NODE_DTYPE and nodes.dtype.itemsize == 32, "node layout"
    if references:
        assert len(bvh.tri_index) >= n_tri, "tri_index length"
        assert bvh.tri_index.max(initial=0) < max(n_tri, 1), "tri_index in range"
        held = np.bincount(bvh.tri_index, minlength=n_tri)
        assert np.all(held >= 1), "every triangle has a reference"
    else:
        assert len(bvh.tri_index) == n_tri, "tri_index length"
        assert np.array_equal(np.sort(bvh.tri_index), np.arange(n_tri)), (
            "tri_index is a permutation"
        )
    n_ref = len(bvh.tri_index)
    depth = bvh.depths()
    reached = depth >= 0
    assert reached[ROOT], "root reachable"
    if len(nodes) > 1:
        assert not reached[ROOT + 1], "padding node 1 is unused"
        assert reached[ROOT + 2 :].all(), "every node but 1 reachable"
    assert depth.max() < MAX_TREE_DEPTH, f"depth {depth.max()} fits the traversal stack"
    leaf = bvh.leaf_mask
    interior = reached & ~leaf
    kids = nodes["left_first"][interior].astype(np.int64)
    assert np.all(kids >= ROOT + 2) and np.all(kids + 1 < len(nodes)), "child indices in range"
    children = np.concatenate([kids, kids + 1])
    assert len(np.unique(children)) == len(children), "every node has one parent"
    for child in (kids, kids + 1):
        assert np.all(nodes["aabb_min"][child] >= nodes["aabb_min"][interior]), "child box inside"
        assert np.all(nodes["aabb_max"][child] <= nodes["aabb_max"][interior]), "child box inside"
    first = nodes["left_first"][leaf].astype(np.int64)
    count = nodes["tri_count"][leaf].astype(np.int64)
    covered = np.zeros(n_ref + 1, np.int64)
    np.add.at(covered, first, 1)
    np.add.at(covered, first + count, -1)
    assert np.all(np.cumsum(covered)[:n_ref] == 1), "leaf ranges cover every slot exactly once"
    # slot i of tri_index belongs to the leaf whose range holds it
    slot_owner = np.empty(n_ref, np.int64)
    slots = np.repeat(first - (np.cumsum(count) - count), count) + np.arange(count.sum())
    slot_owner[slots] = np.repeat(np.flatnonzero(leaf), count)
    corners = mesh.corners[bvh.tri_index]
    tri_lo, tri_hi = corners.min(axis=1), corners.max(axis=1)
    if references:
        assert np.all(tri_lo <= nodes["aabb_max"][slot_owner]), "reference overlaps its leaf"
        assert np.all(tri_hi >= nodes["aabb_min"][slot_owner]), "reference overlaps its leaf"
        return
    assert np.all(tri_lo >= nodes["aabb_min"][slot_owner]), "leaf box contains its triangles"
    assert np.all(tri_hi <= nodes["aabb_max"][slot_owner]), "leaf box contains its triangles"


def _json_scalar(value):
    """numpy scalars in builder params (``np.int64(8)``) as plain JSON numbers."""
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{type(value).__name__} in BVH params is not JSON-serialisable")
