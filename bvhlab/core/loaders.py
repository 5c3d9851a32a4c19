"""Reading meshes: the series' ``.tri`` text format, anything trimesh reads, built-in shapes by name."""

from __future__ import annotations

import os
import warnings

import numpy as np

from bvhlab.core import shapes
from bvhlab.core.mesh import TRI_SENTINEL, Mesh


def read_tri(path) -> Mesh:
    """Read the series' ``.tri`` text format.

    One triangle a line as nine floats (v0 xyz, v1 xyz, v2 xyz); a closing line of nine 999s is a
    sentinel and is dropped.

    Raises
    ------
    ValueError
        When a line does not hold nine numbers, or the file holds no triangle.
    """
    path = os.fspath(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an empty file is reported below, not as a warning
            data = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as err:
        raise ValueError(f"{path}: not a .tri file (nine floats a line): {err}") from None
    if data.size == 0:
        raise ValueError(f"{path}: holds no triangle")
    if data.shape[1] != 9:
        raise ValueError(f"{path}: a .tri line holds 9 floats, found {data.shape[1]}")
    data = data[~np.all(data == TRI_SENTINEL, axis=1)]
    if len(data) == 0:
        raise ValueError(f"{path}: holds no triangle (only the 999 sentinel)")
    name = os.path.basename(path)
    try:
        return Mesh.from_triangles(data.reshape(-1, 3, 3), name=name)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def read_trimesh(path) -> Mesh:
    """Read any mesh file that trimesh reads (OBJ, PLY, STL, GLB, OFF, ...).

    Vertices are kept as stored (``process=False``: no merging, degenerate faces kept). uv and
    normals are kept only when the file holds them: trimesh would otherwise compute normals on
    demand, and a mesh without them should store none.
    """
    import trimesh

    path = os.fspath(path)
    try:
        loaded = trimesh.load(path, process=False)
    except Exception as err:  # trimesh raises many types for unreadable files
        raise ValueError(f"{path}: trimesh cannot read it: {err}") from None
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        if not geoms:
            raise ValueError(f"{path}: holds no triangle mesh")
        loaded = geoms[0] if len(geoms) == 1 else trimesh.util.concatenate(geoms)
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"{path}: holds no triangles")
    uv = getattr(loaded.visual, "uv", None)
    # file normals sit in trimesh's cache; asking for .vertex_normals would invent them
    normals = loaded._cache.cache.get("vertex_normals") if hasattr(loaded, "_cache") else None
    try:
        return Mesh(
            np.asarray(loaded.vertices),
            np.asarray(loaded.faces),
            uv=None if uv is None or len(uv) != len(loaded.vertices) else np.asarray(uv),
            normals=None if normals is None else np.asarray(normals),
            name=os.path.basename(path),
        )
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def load(source) -> Mesh:
    """A mesh from a file path, a built-in scene name, or a :class:`Mesh` (returned as is).

    ``.tri`` files go to :func:`read_tri`, other files to :func:`read_trimesh`; a string that is
    not an existing file is looked up in :mod:`bvhlab.core.shapes` (``"icosphere:100000"``).
    """
    if isinstance(source, Mesh):
        return source
    if isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        if os.path.isfile(path):
            return read_tri(path) if path.lower().endswith(".tri") else read_trimesh(path)
        if shapes.is_shape_name(path):
            return shapes.make(path)
        raise ValueError(
            f"{path!r} is neither a mesh file nor a built-in scene "
            f"(scenes: {', '.join(shapes.SHAPES)})"
        )
    raise ValueError(f"cannot load a mesh from {type(source).__name__}")
