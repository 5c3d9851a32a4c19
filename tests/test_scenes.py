import numpy as np
import pytest

from bvhlab.core import shapes as scenes
from bvhlab.core.loaders import load


@pytest.mark.parametrize("name", list(scenes.SCENES))
def test_every_scene_builds_deterministically(name):
    a, b = scenes.make(name), scenes.make(name)
    assert len(a) > 0
    np.testing.assert_array_equal(a.vertices, b.vertices)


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
    assert abs(len(scenes.make(name)) - n) / n < 0.05


def test_sphere_is_closed():
    m = scenes.make("icosphere:2000")
    edges = np.sort(
        np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]], m.faces[:, [2, 0]]]), axis=1
    )
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)  # every edge shared by exactly two triangles


def test_bad_scene_names():
    with pytest.raises(ValueError, match="integer"):
        scenes.make("soup:many")
    with pytest.raises(ValueError, match=">= 1"):
        scenes.make("soup:0")
