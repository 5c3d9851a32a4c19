"""Meshes in: the series' ``.tri`` format, files trimesh reads, registered data files, built-in
shapes by name, and in-memory meshes (``trimesh.Trimesh``, ``pyvista.PolyData``, arrays).

:func:`load` takes any of them and returns a :class:`~bvhlab.core.mesh.Mesh`.
"""

from __future__ import annotations

import io
import os
import re
import warnings

import numpy as np

from bvhlab import data
from bvhlab.core import shapes
from bvhlab.core.mesh import TRI_SENTINEL, Mesh

#: Formats whose trimesh loader returns one mesh's arrays (no scene graph): read through
#: ``trimesh.exchange``, which tells which arrays the file itself holds (normals in particular).
FLAT_FORMATS = ("obj", "ply", "off", "stl")

# An OBJ face line, and an index token of it that is zero or negative (OBJ indices start at 1;
# a negative index counts back from the last vertex defined *before* that line).
_OBJ_ZERO_INDEX = re.compile(rb"^f[ \t][^\n]*?(?<=[ \t/])-?0+(?=[ \t/\r\n]|$)", re.M)
_OBJ_NEGATIVE_INDEX = re.compile(rb"^f[ \t][^\n]*?(?<=[ \t/])-[0-9]", re.M)
_OBJ_VERTEX_LINE = re.compile(rb"^v[tn]?[ \t]", re.M)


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
            values = np.loadtxt(path, dtype=np.float64, ndmin=2)
    except ValueError as err:
        raise ValueError(f"{path}: not a .tri file (nine floats a line): {err}") from None
    if values.size == 0:
        raise ValueError(f"{path}: holds no triangle")
    if values.shape[1] != 9:
        raise ValueError(f"{path}: a .tri line holds 9 floats, found {values.shape[1]}")
    values = values[~np.all(values == TRI_SENTINEL, axis=1)]
    if len(values) == 0:
        raise ValueError(f"{path}: holds no triangle (only the 999 sentinel)")
    name = os.path.basename(path)
    try:
        return Mesh.from_triangles(values.reshape(-1, 3, 3), name=name)
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def check_obj_indices(text: bytes, path: str = "OBJ") -> None:
    """Refuse OBJ face indices that trimesh would read as other triangles than the format means.

    * ``0`` (or ``-0``) is no index in OBJ (they start at 1): refused.
    * A negative index counts back from the last vertex defined before its face line. trimesh
      counts from the end of the file instead, which is the same only when no ``v``/``vt``/``vn``
      line follows the first face with a negative index; such files are read, others refused.

    Raises
    ------
    ValueError
        Naming the line (1-based) and the rule.
    """
    zero = _OBJ_ZERO_INDEX.search(text)
    if zero:
        line = text.count(b"\n", 0, zero.start()) + 1
        end = text.find(b"\n", zero.start())
        face = text[zero.start() : end if end >= 0 else len(text)].decode(errors="replace")
        raise ValueError(
            f"{path}, line {line}: face index 0 ({face.strip()!r}); OBJ indices start at 1"
        )
    negative = _OBJ_NEGATIVE_INDEX.search(text)
    if negative and _OBJ_VERTEX_LINE.search(text, negative.end()):
        line = text.count(b"\n", 0, negative.start()) + 1
        raise ValueError(
            f"{path}, line {line}: relative (negative) face indices followed by more vertices; "
            "bvhlab reads relative indices only when every vertex is defined before the first "
            "face that uses them (rewrite the file with absolute indices, e.g. by exporting it "
            "from trimesh or Blender)"
        )


def _flat_kwargs(path: str, file_type: str) -> dict | None:
    """The arrays trimesh's exchange loader finds in a one-mesh file, or ``None`` for several."""
    import trimesh

    with open(path, "rb") as f:
        raw = f.read()
    if file_type == "obj":
        check_obj_indices(raw, path)
    loader = trimesh.exchange.load.mesh_loaders[file_type]
    resolver = trimesh.resolvers.FilePathResolver(path)
    result = loader(io.BytesIO(raw), file_type=file_type, resolver=resolver)
    if isinstance(result, dict) and "geometry" in result:
        geometries = list(result["geometry"].values())
        if len(geometries) != 1 or not isinstance(geometries[0], dict):
            return None
        result = geometries[0]
    if not isinstance(result, dict) or "vertices" not in result or "faces" not in result:
        return None
    return result


def read_trimesh(path) -> Mesh:
    """Read any mesh file that trimesh reads (OBJ, PLY, STL, GLB, OFF, ...).

    Vertices are kept as stored (no merging, degenerate faces kept). uv and normals are kept only
    when the file holds them: for OBJ, PLY, OFF and STL the arrays come from trimesh's exchange
    loaders, which return exactly what the file holds; for scene formats (GLB, glTF, DAE, ...)
    every geometry is placed by its scene transform and per-vertex normals are not read.
    OBJ indices are checked first (:func:`check_obj_indices`).
    """
    import trimesh

    path = os.fspath(path)
    file_type = os.path.splitext(path)[1].lower().lstrip(".")
    name = os.path.basename(path)
    try:
        kwargs = _flat_kwargs(path, file_type) if file_type in FLAT_FORMATS else None
        if kwargs is not None:
            loaded = trimesh.Trimesh(
                vertices=kwargs["vertices"], faces=kwargs["faces"], process=False
            )
            normals = kwargs.get("vertex_normals")
            visual = kwargs.get("visual")
        else:
            loaded = trimesh.load(path, process=False)
            if isinstance(loaded, trimesh.Scene):
                geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
                if not geoms:
                    raise ValueError("holds no triangle mesh")
                loaded = geoms[0] if len(geoms) == 1 else trimesh.util.concatenate(geoms)
            normals, visual = None, getattr(loaded, "visual", None)
    except ValueError as err:
        if str(err).startswith(path):
            raise
        raise ValueError(f"{path}: {err}") from None
    except Exception as err:  # trimesh raises many types for unreadable files
        raise ValueError(f"{path}: trimesh cannot read it: {err}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ValueError(f"{path}: holds no triangles")
    uv = getattr(visual, "uv", None)
    try:
        return Mesh(
            np.asarray(loaded.vertices),
            np.asarray(loaded.faces),
            uv=None if uv is None or len(uv) != len(loaded.vertices) else np.asarray(uv),
            normals=None if normals is None else np.asarray(normals),
            name=name,
        )
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None


def _registered(name: str):
    """The local path of a registered data file (fetched when missing), or ``None``."""
    if not data.is_registered(name):
        return None
    return data.fetch(name)


def load(source, *, name: str | None = None) -> Mesh:
    """A :class:`Mesh` from about anything that describes one.

    Parameters
    ----------
    source
        * a :class:`Mesh` (returned as is);
        * a file path: ``.tri`` goes to :func:`read_tri`, others to :func:`read_trimesh`;
        * a built-in scene name of :mod:`bvhlab.core.shapes` (``"icosphere:100000"``);
        * a registered data file, by name or file name (``"armadillo"``, ``"armadillo.tri"``):
          found in ``BVHLAB_DATA`` or the cache, or downloaded (:func:`bvhlab.data.fetch`);
        * a ``trimesh.Trimesh`` or ``trimesh.Scene`` (:meth:`Mesh.from_trimesh`);
        * a triangulated ``pyvista.PolyData`` (:meth:`Mesh.from_pyvista`);
        * a ``(vertices, faces)`` pair of arrays, (V, 3) floats and (F, 3) integers.
    name : str, optional
        The mesh's name for in-memory sources.

    Raises
    ------
    ValueError
        For anything else, or a file that cannot be read (naming the file and the problem);
        :class:`bvhlab.data.DataUnavailable` (a ``ValueError``) for a registered file that is
        neither local nor downloadable.
    """
    if isinstance(source, Mesh):
        return source
    if isinstance(source, (str, os.PathLike)):
        path = os.fspath(source)
        if os.path.isfile(path):
            return read_tri(path) if path.lower().endswith(".tri") else read_trimesh(path)
        if shapes.is_scene_name(path):
            return shapes.make(path)
        local = _registered(path)
        if local is not None:
            return load(local)
        raise ValueError(
            f"{path!r} is neither a mesh file nor a built-in scene nor a registered data file "
            f"(scenes: {', '.join(shapes.SCENES)}; data: {', '.join(f.name for f in data.FILES)})"
        )
    kind = type(source)
    module = kind.__module__.split(".")[0]
    if module == "trimesh":
        return Mesh.from_trimesh(source, name=name)
    if module == "pyvista":
        return Mesh.from_pyvista(source, name=name or "pyvista")
    if isinstance(source, (tuple, list)) and len(source) == 2:
        vertices, faces = source
        return Mesh(np.asarray(vertices), np.asarray(faces), name=name or "arrays")
    raise ValueError(
        f"cannot load a mesh from {kind.__name__} (give a path, a scene or data name, a Mesh, "
        "a trimesh.Trimesh, a pyvista.PolyData or (vertices, faces))"
    )
