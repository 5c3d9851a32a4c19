"""Triangle meshes: the input of every builder.

A :class:`Mesh` holds what the series keeps per triangle, split the way article 7 splits it:

* ``tri`` (:data:`TRI_DTYPE`, 48 bytes a triangle): the three vertices and the centroid, the only
  data that BVH construction and ray intersection read;
* ``tri_ex`` (:data:`TRI_EX_DTYPE`, 64 bytes a triangle): per-vertex uv and normals for shading,
  present only when the source has them (a mesh without uv or normals stores ``None``).

Keeping the two apart means traversal never drags shading data through the cache.
"""

from __future__ import annotations

import logging
import warnings
import weakref
from dataclasses import dataclass, field

import numpy as np

#: Article 7's ``Tri``: three vertices and a centroid, float32 (48 bytes).
TRI_DTYPE = np.dtype(
    [("vertex0", "<f4", 3), ("vertex1", "<f4", 3), ("vertex2", "<f4", 3), ("centroid", "<f4", 3)]
)
#: Article 7's ``TriEx``: uv and normal per corner, float32, padded to 64 bytes like the series.
TRI_EX_DTYPE = np.dtype(
    [
        ("uv0", "<f4", 2),
        ("uv1", "<f4", 2),
        ("uv2", "<f4", 2),
        ("N0", "<f4", 3),
        ("N1", "<f4", 3),
        ("N2", "<f4", 3),
        ("pad", "<f4"),
    ]
)
assert TRI_DTYPE.itemsize == 48 and TRI_EX_DTYPE.itemsize == 64

#: The ``.tri`` format ends with a line of nine of these.
TRI_SENTINEL = 999.0
#: Coordinates past this magnitude are refused: the float32 ray-triangle tests multiply two
#: coordinate differences and a direction, which overflows float32 (3.4e38) from about 1e19.
MAX_COORDINATE = 1e18
#: A :class:`PrecisionWarning` is given when the float32 spacing at the mesh's largest coordinate
#: is more than this fraction of its median triangle edge: float32 can no longer tell the
#: triangles' corners apart, so hits get lost or land on the wrong triangle.
RESOLUTION_FRACTION = 1e-2

log = logging.getLogger(__name__)


class PrecisionWarning(UserWarning):
    """The geometry is past what float32 resolves (see :data:`RESOLUTION_FRACTION`)."""


#: The read-only arrays handed out by :func:`frozen`, by ``id``: passing one of them to another
#: Mesh or BVH shares it without a copy (nobody can write it), anything else is copied.
_FROZEN: weakref.WeakValueDictionary = weakref.WeakValueDictionary()


def frozen(a: np.ndarray, *, copy: bool = True) -> np.ndarray:
    """A read-only C-contiguous view of ``a`` that nothing else can write.

    ``a`` is copied (``copy=True``, for arrays that came from outside: the caller keeps its own
    array and may change it) unless it is already a view handed out by this function. The view's
    base is a private copy, so ``view.flags.writeable = True`` raises. ``copy=False`` is for
    arrays a builder just made and hands over (no one else holds them).
    """
    if _FROZEN.get(id(a)) is a:
        return a
    owner = np.asarray(a)
    if copy or not (owner.flags.owndata and owner.flags.c_contiguous):
        # a view is copied too: its base could still be written through
        owner = np.array(owner, order="C", copy=True)
    owner.flags.writeable = False
    view = owner.view()
    view.flags.writeable = False
    _FROZEN[id(view)] = view
    return view


def is_frozen(a) -> bool:
    """True for a view handed out by :func:`frozen` that is still read-only all the way down."""
    if _FROZEN.get(id(a)) is not a or a.flags.writeable:
        return False
    base = a.base
    return isinstance(base, np.ndarray) and not base.flags.writeable


#: Mesh attributes that the trees built over a mesh depend on: set once, in the constructor.
_MESH_DATA = ("vertices", "faces", "uv", "normals", "tri", "tri_ex")


@dataclass(eq=False)
class Mesh:
    """An indexed triangle mesh with the series' per-triangle intersection data.

    Parameters
    ----------
    vertices : (V, 3) float array
        Vertex positions; stored as float32. NaN or inf is rejected.
    faces : (F, 3) integer array
        Vertex indices per triangle; stored as int32. Zero-area triangles are legal and kept.
    uv : (V, 2) float array, optional
        Per-vertex texture coordinates, stored only when given.
    normals : (V, 3) float array, optional
        Per-vertex normals, stored only when given.
    name : str
        Where the mesh came from (a file name or a scene name).

    Attributes
    ----------
    tri : (F,) TRI_DTYPE
        Vertices and centroid per triangle (48 bytes each).
    tri_ex : (F,) TRI_EX_DTYPE or None
        uv and normals per corner (64 bytes each), ``None`` without uv and normals.

    Notes
    -----
    A Mesh owns its arrays: the constructor copies what it is given (the caller may go on
    changing its own arrays) and every array attribute is read-only, and cannot be replaced,
    afterwards, so a tree built over the mesh, and anything cached for that tree, stays right.
    For moved vertices make a new Mesh (:func:`bvhlab.refit.with_vertices`).
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray | None = None
    normals: np.ndarray | None = None
    name: str = "mesh"
    tri: np.ndarray = field(init=False, repr=False)
    tri_ex: np.ndarray | None = field(init=False, repr=False)

    def __post_init__(self):
        given = self.vertices  # as given: the resolution check needs the unrounded corners
        self.vertices = _check_float_array(self.vertices, 3, "vertices")
        _check_magnitude(self.vertices, self.name)
        self.faces = _check_faces(self.faces, len(self.vertices))
        if self.uv is not None:
            self.uv = _check_float_array(self.uv, 2, "uv", rows=len(self.vertices))
        if self.normals is not None:
            self.normals = _check_float_array(self.normals, 3, "normals", rows=len(self.vertices))
        corners = np.take(self.vertices, self.faces, axis=0)  # (F, 3, 3); take: faster than []
        # TRI_DTYPE is 12 packed float32s: the corners fill the first 9 of each row in one copy
        self.tri = np.empty(len(self.faces), TRI_DTYPE)
        rows = self.tri.view(np.float32).reshape(-1, 12)
        rows[:, :9] = corners.reshape(-1, 9)
        # centroid in float64 then rounded, so it does not depend on the corner order (the
        # sum written out is the mean's own, (c0 + c1) + c2, without a reduction over an axis
        # of 3, which numpy runs slowly); on (coordinate, corner, face) arrays, whose rows are
        # contiguous, as numpy runs strided columns slowly too
        by_face = np.ascontiguousarray(self.faces.T)  # (3, F)
        columns = np.ascontiguousarray(self.vertices.T, np.float64)  # (3, V)
        c64 = np.take(columns, by_face, axis=1)  # (3, 3, F)
        rows[:, 9:12] = ((c64[:, 0] + c64[:, 1] + c64[:, 2]) / 3).T
        self.tri_ex = None
        if self.uv is not None or self.normals is not None:
            self.tri_ex = np.zeros(len(self.faces), TRI_EX_DTYPE)
            for k in range(3):
                if self.uv is not None:
                    self.tri_ex[f"uv{k}"] = self.uv[self.faces[:, k]]
                if self.normals is not None:
                    self.tri_ex[f"N{k}"] = self.normals[self.faces[:, k]]

        _check_resolution(given, by_face, self.name)
        self._freeze()

    def _freeze(self) -> None:
        for key in _MESH_DATA:
            value = getattr(self, key)
            if value is not None:
                # the checks above already made fresh arrays of everything but shared frozen ones
                object.__setattr__(self, key, frozen(value, copy=False))
        object.__setattr__(self, "_sealed", True)

    def __setattr__(self, key, value):
        if key in _MESH_DATA and getattr(self, "_sealed", False):
            raise AttributeError(
                f"Mesh.{key} is read-only: trees built over this mesh depend on it; make a new "
                "Mesh (for moved vertices: bvhlab.refit.with_vertices)"
            )
        object.__setattr__(self, key, value)

    def __setstate__(self, state: dict) -> None:
        """Unpickled or deep-copied: the arrays are fresh copies, made read-only again."""
        self.__dict__.update(state)
        self.__dict__["_sealed"] = False
        self._freeze()

    def __len__(self) -> int:
        return len(self.faces)

    @property
    def corners(self) -> np.ndarray:
        """(F, 3, 3) float32: the three corners of every triangle."""
        return np.stack([self.tri["vertex0"], self.tri["vertex1"], self.tri["vertex2"]], axis=1)

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float32: the mesh's axis-aligned box, min row then max row."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def nbytes(self) -> dict:
        """Bytes used per stored array."""
        out = {"vertices": self.vertices.nbytes, "faces": self.faces.nbytes, "tri": self.tri.nbytes}
        for key in ("uv", "normals", "tri_ex"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value.nbytes
        return out

    @classmethod
    def from_triangles(cls, corners, name: str = "triangles") -> Mesh:
        """A triangle soup: ``corners`` is (F, 3, 3), every triangle with its own three vertices."""
        corners = np.asarray(corners)
        if corners.ndim != 3 or corners.shape[1:] != (3, 3):
            raise ValueError(f"triangle corners must have shape (F, 3, 3), got {corners.shape}")
        n = len(corners)
        return cls(
            corners.reshape(-1, 3), np.arange(3 * n, dtype=np.int32).reshape(n, 3), name=name
        )

    @classmethod
    def from_trimesh(cls, tm, *, normals: bool = False, name: str | None = None) -> Mesh:
        """A :class:`Mesh` from a ``trimesh.Trimesh`` (vertices and faces as they are).

        Parameters
        ----------
        tm : trimesh.Trimesh
            The mesh; a ``trimesh.Scene`` is flattened by its transforms first.
        normals : bool, optional
            Keep ``tm.vertex_normals``. trimesh computes them on demand when the source had none, so
            the default stores none (a public Trimesh cannot tell file normals from computed ones):
            pass ``True`` to store trimesh's ``vertex_normals``.
        name : str, optional
            Default: ``tm.metadata["file_name"]`` or ``"trimesh"``.
        """
        import trimesh

        if isinstance(tm, trimesh.Scene):
            geoms = [g for g in tm.dump() if isinstance(g, trimesh.Trimesh)]
            if not geoms:
                raise ValueError("the trimesh.Scene holds no triangle mesh")
            tm = geoms[0] if len(geoms) == 1 else trimesh.util.concatenate(geoms)
        if not isinstance(tm, trimesh.Trimesh):
            raise ValueError(f"expected a trimesh.Trimesh, got {type(tm).__name__}")
        uv = getattr(tm.visual, "uv", None)
        label = name or tm.metadata.get("file_name") or "trimesh"
        return cls(
            np.asarray(tm.vertices),
            np.asarray(tm.faces),
            uv=None if uv is None or len(uv) != len(tm.vertices) else np.asarray(uv),
            normals=np.asarray(tm.vertex_normals) if normals else None,
            name=str(label),
        )

    @classmethod
    def from_pyvista(cls, poly, *, name: str = "pyvista") -> Mesh:
        """A :class:`Mesh` from a triangulated ``pyvista.PolyData``.

        Point normals (``poly.point_data["Normals"]``) and texture coordinates
        (``poly.active_texture_coordinates``) are kept when present.

        Raises
        ------
        ValueError
            When the PolyData holds cells other than triangles (run ``poly.triangulate()`` first),
            or no cells at all.
        """
        import pyvista as pv

        if not isinstance(poly, pv.PolyData):
            raise ValueError(f"expected a pyvista.PolyData, got {type(poly).__name__}")
        if poly.n_cells == 0:
            raise ValueError("the PolyData holds no cells: a mesh needs at least one triangle")
        if poly.n_verts or poly.n_lines or poly.n_strips:
            raise ValueError(
                f"the PolyData holds {poly.n_verts} vertex, {poly.n_lines} line and {poly.n_strips} "
                "strip cells besides its faces; bvhlab needs triangles only (use "
                "poly.extract_surface().triangulate())"
            )
        if not poly.is_all_triangles:
            raise ValueError(
                "the PolyData holds faces that are not triangles; triangulate it first: "
                "poly.triangulate()"
            )
        faces = np.asarray(poly.faces).reshape(-1, 4)[:, 1:]
        uv = poly.active_texture_coordinates
        point_normals = poly.point_data.get("Normals")
        return cls(
            np.asarray(poly.points),
            faces,
            uv=None if uv is None else np.asarray(uv),
            normals=None if point_normals is None else np.asarray(point_normals),
            name=name,
        )


def _check_float_array(a, width: int, what: str, rows: int | None = None) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype.kind not in "fiu":
        raise ValueError(f"{what} must be a numeric array, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != width:
        raise ValueError(f"{what} must have shape (N, {width}), got {a.shape}")
    if rows is not None and len(a) != rows:
        raise ValueError(f"{what} has {len(a)} rows but the mesh has {rows} vertices")
    if len(a) == 0:
        raise ValueError(f"{what} is empty: a mesh needs at least one triangle")
    if not is_frozen(a) or a.dtype != np.float32:
        a = np.array(a, dtype=np.float32, order="C", copy=True)  # ours, not the caller's
    if np.isfinite(a).all():  # the whole array at once; rows only to name a bad one
        return a
    bad = ~np.isfinite(a).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{what} holds NaN or inf in {int(bad.sum())} rows (first: row {first})")
    return a


def _check_magnitude(vertices: np.ndarray, name: str) -> None:
    largest = float(np.abs(vertices).max())
    if largest > MAX_COORDINATE:
        raise ValueError(
            f"{name}: coordinates up to {largest:.3g} are past what float32 intersection can "
            f"handle (|x| <= {MAX_COORDINATE:g}: products of coordinates overflow); scale or "
            "recentre the geometry"
        )


def _check_resolution(vertices, by_face: np.ndarray, name: str) -> None:
    """A :class:`PrecisionWarning` when float32 cannot resolve the mesh's typical triangle (its
    median longest edge, from the vertices as given) at its largest coordinate. ``by_face``:
    (3, F) the faces' corner indices, corner by corner."""
    # (coordinate, corner, face): every operand below a contiguous row of F numbers
    columns = np.ascontiguousarray(np.asarray(vertices, np.float64).T)  # (3, V)
    c = np.take(columns, by_face, axis=1)

    def squared_length(edge):  # written out: numpy reduces an axis of 3 slowly
        return edge[0] * edge[0] + edge[1] * edge[1] + edge[2] * edge[2]

    a, b, d = c[:, 0], c[:, 1], c[:, 2]
    longest_squared = np.maximum(
        np.maximum(squared_length(b - a), squared_length(d - b)), squared_length(a - d)
    )
    # the median longest edge: the square root keeps order, so the middle lengths are the
    # roots of the middle squares (np.median of every root, without taking every root)
    n = len(longest_squared)
    middle = sorted({(n - 1) // 2, n // 2})
    median_edge = float(np.mean(np.sqrt(np.partition(longest_squared, middle)[middle])))
    largest = np.float32(np.abs(c).max())
    spacing = float(np.spacing(largest))
    if median_edge > 0 and spacing > RESOLUTION_FRACTION * median_edge:
        message = (
            f"{name}: float32 spacing at the largest coordinate ({float(largest):.3g}) is "
            f"{spacing:.3g}, {spacing / median_edge:.2g} of the median triangle edge "
            f"({median_edge:.3g}): float32 cannot resolve this scene, hits may be lost or "
            "wrong; recentre it near the origin or split it"
        )
        warnings.warn(message, PrecisionWarning, stacklevel=4)


def _check_faces(faces, n_vertices: int) -> np.ndarray:
    faces = np.asarray(faces)
    if faces.ndim != 2:
        raise ValueError(f"faces must have shape (F, 3), got {faces.shape}")
    if faces.shape[1] != 3:
        raise ValueError(
            f"faces must be triangles, shape (F, 3); got {faces.shape[1]} indices a face "
            "(triangulate first, e.g. with trimesh)"
        )
    if len(faces) == 0:
        raise ValueError("faces is empty: a mesh needs at least one triangle")
    if faces.dtype.kind == "f":
        faces = _integral_faces(faces)
    elif faces.dtype.kind not in "iu":
        raise ValueError(f"faces must be integer indices, got dtype {faces.dtype}")
    lo, hi = int(faces.min()), int(faces.max())
    if lo < 0 or hi >= n_vertices:
        raise ValueError(f"face indices out of range: found {lo}..{hi} for {n_vertices} vertices")
    if n_vertices > np.iinfo(np.int32).max:
        raise ValueError("more than 2**31 - 1 vertices are not supported")
    if is_frozen(faces) and faces.dtype == np.int32:
        return faces
    return np.array(faces, dtype=np.int32, order="C", copy=True)  # ours, not the caller's


def _integral_faces(faces: np.ndarray) -> np.ndarray:
    """Float face indices as int64, when every one is an integer the float type holds exactly.

    A float type holds every integer only below ``2**(mantissa bits + 1)`` (float32: 2**24 =
    16,777,216): past it, neighbouring indices round to the same value, so an index there may
    already be another vertex's. Such arrays, and any non-integral or non-finite value, are
    refused rather than rounded.
    """
    exact = 2 ** (np.finfo(faces.dtype).nmant + 1)
    finite = np.isfinite(faces)
    if not finite.all() or np.any(faces != np.round(faces)):
        raise ValueError(
            f"faces must be integer indices; the {faces.dtype} array holds values that are not "
            "whole numbers (or NaN / inf)"
        )
    largest = float(np.abs(faces).max())
    if largest >= exact:
        raise ValueError(
            f"faces are {faces.dtype} with values up to {largest:.0f}: {faces.dtype} holds every "
            f"integer exactly only below {exact:,}, so these indices may already be rounded to "
            "another vertex; pass an integer array"
        )
    return faces.astype(np.int64)
