import numpy as np
import pytest

from bvhlab import scenes, shading, tlas
from bvhlab.core import shapes
from bvhlab.core.instances import Instances, rotation
from bvhlab.core.loaders import load
from bvhlab.core.mesh import Mesh
from bvhlab.scenes.hardcases import Case


@pytest.mark.parametrize("name", list(shapes.SHAPES))
def test_every_shape_builds_deterministically(name):
    a, b = shapes.make(name), shapes.make(name)
    assert len(a) > 0
    np.testing.assert_array_equal(a.vertices, b.vertices)


def small(name):
    """A registry name at a size a test can afford."""
    entry = scenes.SCENES[name]
    return f"{name}:2000" if entry.default_size else name


RETURNS = {"mesh": Mesh, "world": Instances, "shaded": shading.Scene, "hard case": Case}


@pytest.mark.parametrize("name", [n for n in scenes.SCENES if n not in ("article10",)])
def test_every_registry_entry_builds_what_its_kind_says(name):
    if name == "globe":
        pytest.importorskip("pyvista")
    entry = scenes.SCENES[name]
    assert entry.kind in scenes.KINDS and entry.summary
    assert scenes.is_scene_name(small(name))
    built = scenes.make(small(name))
    assert isinstance(built, RETURNS[entry.kind])
    again = scenes.make(small(name))
    if entry.kind == "mesh":
        np.testing.assert_array_equal(built.vertices, again.vertices)
    elif entry.kind == "world":
        np.testing.assert_array_equal(built.transforms, again.transforms)
    elif entry.kind == "hard case":
        np.testing.assert_array_equal(built.rays.origins, again.rays.origins)
    else:
        np.testing.assert_array_equal(built.corners, again.corners)


def test_the_registry_lists_every_shape_that_load_resolves():
    for name in shapes.SHAPES:
        assert scenes.SCENES[name].kind == "mesh"
        np.testing.assert_array_equal(scenes.make(name).vertices, load(name).vertices)


@pytest.mark.parametrize("name", ["icosphere:200", "article5", "whitted", "degenerate"])
def test_make_scene_gives_every_kind_a_shaded_lit_scene(name):
    scene = scenes.make_scene(name)
    assert isinstance(scene, shading.Scene) and len(scene.light_position) >= 1
    rays = scene.default_rays(24, 16)
    hits = tlas.intersect(scene.tlas, rays)
    assert 0 < hits.hit.mean() < 1
    rgb = shading.shade_scene(scene, hits, rays, "textured")
    assert np.isfinite(rgb).all() and rgb[hits.hit].std() > 0.01


def test_registry_names_and_their_errors():
    assert scenes.make("whitted+250").name == "whitted+250"
    assert len(scenes.make("soup:1234")) == 1234
    for bad in ("globe+3", "article5:100", "cornell", "whitted:10"):
        assert not scenes.is_scene_name(bad)
    with pytest.raises(ValueError, match="unknown scene"):
        scenes.make("cornell")
    with pytest.raises(ValueError, match="takes no size"):
        scenes.make("article5:100")
    with pytest.raises(ValueError, match="only the whitted"):
        scenes.make("article7+5")
    with pytest.raises(ValueError, match="must be a number"):
        scenes.make("whitted+far")
    with pytest.raises(ValueError, match="integer"):
        scenes.make("soup:many")


def test_rotation_of_many_angles_is_each_angle_s_rotation():
    angles = np.array([0.0, 0.3, -2.0, np.pi])
    many = rotation([0, 1, 0], angles)
    assert many.shape == (4, 4, 4)
    for angle, m in zip(angles, many):
        np.testing.assert_array_equal(m, rotation([0, 1, 0], angle))
        c, s = np.cos(angle), np.sin(angle)
        turn = np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1]])
        np.testing.assert_allclose(m, turn, atol=1e-15)
    # counter-clockwise seen from the tip of the axis: +x turns towards -z about +y
    np.testing.assert_allclose(rotation([0, 1, 0], np.pi / 2)[:3, 0], [0, 0, -1], atol=1e-15)
    with pytest.raises(ValueError, match="axis"):
        rotation([0, 0, 0], 1.0)


def test_article1_has_64_triangles_in_its_cube():
    m = load("article1")
    assert len(m) == 64
    assert m.vertices.min() >= -5 and m.vertices.max() <= 5


@pytest.mark.parametrize(
    "name, n",
    [
        ("soup:1234", 1234),
        ("sphere:20000", 20000),
        ("terrain:5000", 5000),
        ("icosphere:80000", 80000),
    ],
)
def test_sizes_are_close_to_asked(name, n):
    assert abs(len(shapes.make(name)) - n) / n < 0.05


def test_sphere_is_closed():
    m = shapes.make("icosphere:2000")
    edges = np.sort(
        np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]]]), axis=1
    )
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)  # every edge shared by exactly two triangles


def test_bad_scene_names():
    with pytest.raises(ValueError, match="integer"):
        shapes.make("soup:many")
    with pytest.raises(ValueError, match=">= 1"):
        shapes.make("soup:0")
    with pytest.raises(ValueError, match=">= 1"):
        scenes.make("soup:0")
