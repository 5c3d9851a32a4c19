import numpy as np
import pytest
from conftest import shared

from bvhlab.core.loaders import load, read_tri
from bvhlab.core.mesh import TRI_DTYPE, TRI_EX_DTYPE, Mesh


def test_tri_layout_and_centroid():
    m = Mesh([[0, 0, 0], [3, 0, 0], [0, 3, 0]], [[0, 1, 2]])
    assert m.tri.dtype == TRI_DTYPE and TRI_DTYPE.itemsize == 48
    assert m.tri_ex is None and m.uv is None and m.normals is None
    np.testing.assert_allclose(m.tri["centroid"][0], [1, 1, 0])
    np.testing.assert_array_equal(m.corners[0], [[0, 0, 0], [3, 0, 0], [0, 3, 0]])


def test_tri_ex_only_with_uv_or_normals():
    v = np.eye(3)
    m = Mesh(v, [[0, 1, 2]], uv=[[0, 0], [1, 0], [0, 1]])
    assert m.tri_ex.dtype == TRI_EX_DTYPE and TRI_EX_DTYPE.itemsize == 64
    np.testing.assert_array_equal(m.tri_ex["uv1"][0], [1, 0])


@pytest.mark.parametrize(
    "vertices, faces, message",
    [
        ([[0, 0, np.nan], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], "NaN or inf"),
        ([[0, 0, np.inf], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], "NaN or inf"),
        ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], r"shape \(N, 3\)"),
        (np.eye(3), [[0, 1, 3]], "out of range"),
        (np.eye(3), [[0, 1, -1]], "out of range"),
        (np.eye(3), [[0, 1, 2, 0]], "must be triangles"),
        (np.eye(3), np.zeros((0, 3), int), "empty"),
        (np.zeros((0, 3)), [[0, 1, 2]], "empty"),
        (np.eye(3), [[0.5, 1, 2]], "integer"),
        (np.array([["a", "b", "c"]] * 3), [[0, 1, 2]], "numeric"),
    ],
)
def test_bad_arrays_raise(vertices, faces, message):
    with pytest.raises(ValueError, match=message):
        Mesh(vertices, faces)


def test_degenerate_triangles_are_kept():
    m = Mesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2], [0, 0, 0]])
    assert len(m) == 2


def test_read_tri_drops_sentinel(tmp_path):
    p = tmp_path / "two.tri"
    p.write_text("0 0 0 1 0 0 0 1 0\n1 1 1 2 1 1 1 2 1\n" + " ".join(["999"] * 9) + "\n")
    m = read_tri(p)
    assert len(m) == 2 and m.name == "two.tri"


@pytest.mark.parametrize(
    "text, message",
    [
        ("0 0 0 1 0 0 0 1\n", "9 floats"),
        ("0 0 0 1 0 0 0 1 x\n", "not a .tri file"),
        ("", "no triangle"),
        (" ".join(["999"] * 9) + "\n", "only the 999 sentinel"),
        ("0 0 0 1 0 0 0 1 nan\n", "NaN or inf"),
    ],
)
def test_bad_tri_files(tmp_path, text, message):
    p = tmp_path / "bad.tri"
    p.write_text(text)
    with pytest.raises(ValueError, match=message):
        load(p)


def test_unreadable_mesh_file(tmp_path):
    p = tmp_path / "bad.obj"
    p.write_text("this is not an obj\n")
    with pytest.raises(ValueError, match="bad.obj"):
        load(p)


def test_unknown_name():
    with pytest.raises(ValueError, match="neither a mesh file nor a built-in scene"):
        load("no-such-thing.obj")


def test_shared_tri_counts():
    for name, n in [("armadillo.tri", 30000), ("bigben.tri", 20944), ("unity.tri", 12582)]:
        assert len(load(shared(name))) == n


def test_obj_with_uv_and_normals_keeps_them():
    teapot = load(shared("teapot.obj"))
    assert len(teapot) == 1024
    assert teapot.uv is not None and teapot.normals is not None and teapot.tri_ex is not None
    zero_area = (
        np.linalg.norm(
            np.cross(
                teapot.corners[:, 1] - teapot.corners[:, 0],
                teapot.corners[:, 2] - teapot.corners[:, 0],
            ),
            axis=1,
        )
        == 0
    )
    assert zero_area.sum() == 32  # degenerate faces are kept


def test_obj_without_uv_or_normals_stores_none():
    bunny = load(shared("bunny.obj"))
    assert len(bunny) == 4968
    assert bunny.uv is None and bunny.normals is None and bunny.tri_ex is None
    assert "tri_ex" not in bunny.nbytes


def test_ply_through_trimesh(tmp_path):
    import trimesh

    box = trimesh.creation.box()
    path = tmp_path / "box.ply"
    box.export(path)
    m = load(path)
    assert len(m) == 12
