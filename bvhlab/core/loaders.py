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
    """Refuse OBJ face index ``0`` (or ``-0``): OBJ indices start at 1.

    Raises
    ------
    ValueError
        Naming the line (1-based) and the face.
    """
    zero = _OBJ_ZERO_INDEX.search(text)
    if zero:
        line = text.count(b"\n", 0, zero.start()) + 1
        end = text.find(b"\n", zero.start())
        face = text[zero.start() : end if end >= 0 else len(text)].decode(errors="replace")
        raise ValueError(
            f"{path}, line {line}: face index 0 ({face.strip()!r}); OBJ indices start at 1"
        )


def _blank(c: np.ndarray) -> np.ndarray:
    return (c == ord(" ")) | (c == ord("\t"))


def resolve_relative_obj_indices(text: bytes, path: str = "OBJ") -> bytes:
    """``text`` with every relative (negative) face index replaced by the absolute index it means.

    In OBJ, ``-k`` in a face names the k-th last ``v`` (``vt``, ``vn`` for the second and third
    slot of ``v/vt/vn``) defined *before that line*; trimesh counts from the end of the file
    instead, so the indices are made absolute before trimesh reads the text. Vectorized over the
    bytes: line kinds, running counts of ``v``/``vt``/``vn`` lines, and the digits of every
    negative token, without a Python loop over lines or faces.

    Raises
    ------
    ValueError
        For a relative index that reaches before the first vertex, naming the line.
    """
    arr = np.frombuffer(text, np.uint8)
    padded = np.concatenate([arr, np.zeros(3, np.uint8)])
    starts = np.concatenate([[0], np.flatnonzero(arr == ord("\n")) + 1])
    c0, c1, c2 = padded[starts], padded[starts + 1], padded[starts + 2]
    kinds = np.stack(  # v, vt, vn lines
        [
            (c0 == ord("v")) & _blank(c1),
            (c0 == ord("v")) & (c1 == ord("t")) & _blank(c2),
            (c0 == ord("v")) & (c1 == ord("n")) & _blank(c2),
        ]
    ).astype(np.int64)
    defined_before = np.cumsum(kinds, axis=1) - kinds
    is_face = (c0 == ord("f")) & _blank(c1)
    minus = np.flatnonzero(arr == ord("-"))
    minus = minus[minus > 0]
    line = np.searchsorted(starts, minus, side="right") - 1
    before = padded[minus - 1]
    keep = is_face[line] & (_blank(before) | (before == ord("/")))
    minus, line = minus[keep], line[keep]
    digit = (arr >= ord("0")) & (arr <= ord("9"))
    stops = np.concatenate([np.flatnonzero(~digit), [len(arr)]])
    end = stops[np.searchsorted(stops, minus + 1)]
    length = end - minus - 1
    keep = length > 0
    minus, line, end, length = minus[keep], line[keep], end[keep], length[keep]
    # each token's value: its digits times powers of ten, summed per token
    token = np.repeat(np.arange(len(minus)), length)
    pos = minus[token] + 1 + np.arange(length.sum()) - (np.cumsum(length) - length)[token]
    value = np.zeros(len(minus), np.int64)
    np.add.at(value, token, (arr[pos] - ord("0")).astype(np.int64) * 10 ** (end[token] - 1 - pos))
    # the slot (v, vt, vn) is the number of slashes between the corner's start and the token
    gaps = np.flatnonzero(_blank(arr))
    corner = gaps[np.searchsorted(gaps, minus) - 1]
    slashes = np.cumsum(arr == ord("/"))
    slot = slashes[minus] - slashes[corner]
    if np.any(slot > 2):
        bad = int(line[np.argmax(slot > 2)]) + 1
        raise ValueError(f"{path}, line {bad}: a face corner with more than v/vt/vn")
    absolute = defined_before[slot, line] - value + 1
    if np.any(absolute < 1):
        bad = int(line[np.argmax(absolute < 1)]) + 1
        raise ValueError(f"{path}, line {bad}: relative face index reaches before the first vertex")
    # splice the absolute indices in place of the tokens
    new = np.char.mod("%d", absolute).astype("S20")
    new_len = np.char.str_len(new)
    new_bytes = new.view(np.uint8).reshape(len(new), 20)[np.arange(20) < new_len[:, None]]
    removed = np.zeros(len(arr) + 1, np.int64)
    np.add.at(removed, minus, 1)
    np.add.at(removed, end, -1)
    kept = arr[np.cumsum(removed)[:-1] == 0]
    old_len = end - minus
    at = minus - (np.cumsum(old_len) - old_len)
    return np.insert(kept, np.repeat(at, new_len), new_bytes).tobytes()


def _flat_kwargs(path: str, file_type: str) -> dict | None:
    """The arrays trimesh's exchange loader finds in a one-mesh file, or ``None`` for several."""
    import trimesh

    with open(path, "rb") as f:
        raw = f.read()
    if file_type == "obj":
        check_obj_indices(raw, path)
        if _OBJ_NEGATIVE_INDEX.search(raw):
            raw = resolve_relative_obj_indices(raw, path)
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
    OBJ face index 0 is refused (:func:`check_obj_indices`); relative (negative) indices are
    read by the format's rule (:func:`resolve_relative_obj_indices`).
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
        if shapes.is_shape_name(path):
            return shapes.make(path)
        local = _registered(path)
        if local is not None:
            return load(local)
        raise ValueError(
            f"{path!r} is neither a mesh file nor a built-in scene nor a registered data file "
            f"(scenes: {', '.join(shapes.SHAPES)}; data: {', '.join(f.name for f in data.FILES)})"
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
