"""Built-in shaded scenes of stages 7 and 8, each a :class:`bvhlab.shading.Scene` (no download).

* :func:`globe`: pyvista's textured globe (its wheel ships the mesh and a 2k earth texture);
* :func:`article7`: article 7's grid of 16 textured instances of one torus;
* :func:`whitted_scene`: a brick floor, a mirror, a glass sphere, the textured torus and two
  lights under the procedural sky (``whitted+D`` in :mod:`bvhlab.scenes` moves it D units).

The textures are scikit-image's bundled photographs (brick, grass); the geometry comes from
:mod:`bvhlab.core.shapes`. Every scene carries its camera and lights, so stage 7's shading and
stage 8's ray tracer both render it as it is.
"""

from __future__ import annotations

import os

import numpy as np

from bvhlab.binned import build
from bvhlab.core.instances import Instances, rotation, scaling, translation
from bvhlab.core.mesh import Mesh
from bvhlab.core.shapes import box, quad, smooth_sphere, torus
from bvhlab.shading import Scene, Texture
from bvhlab.tlas import build as build_tlas


def globe_mesh() -> tuple[Mesh, Texture]:
    """pyvista's textured globe (980 triangles) scaled to unit radius, with smooth normals, and
    its 2k earth texture (sRGB JPEG, read with OpenImageIO). Needs pyvista."""
    try:
        import pyvista as pv
        from pyvista import examples
    except ImportError:
        raise ValueError("the globe scene needs pyvista: pip install 'bvhlab[viz]'") from None
    folder = os.path.dirname(examples.__file__)
    data = pv.read(os.path.join(folder, "globe.vtk")).triangulate()
    points = np.asarray(data.points, np.float64)
    points /= np.linalg.norm(points, axis=1).max()  # the file holds 6.4e9: millimetres
    faces = np.asarray(data.faces).reshape(-1, 4)[:, 1:]
    uv = np.asarray(data.active_texture_coordinates, np.float64)
    mesh = Mesh(
        points,
        faces,
        uv=uv,
        normals=points / np.linalg.norm(points, axis=1, keepdims=True),
        name="globe",
    )
    return mesh, Texture.read(os.path.join(folder, "2k_earth_daymap.jpg"))


def globe() -> Scene:
    """pyvista's textured globe on the procedural sky, turned so its north (+z in the file)
    points up (+y), lit by one white light."""
    mesh, texture = globe_mesh()
    return Scene.of_mesh(
        mesh,
        (1.0, 1.0, 1.0),
        texture,
        rotation([1.0, 0.0, 0.0], -np.pi / 2),
        name="globe",
        camera={"eye": (0.0, 1.2, 3.2), "target": (0.0, 0.0, 0.0), "fov": 40.0},
        light_position=(3.0, 5.0, 6.0),
        light_color=(50.0, 50.0, 50.0),
    )


def skimage_texture(name: str) -> Texture:
    """One of scikit-image's bundled images (``"brick"``, ``"grass"``, ...) as a texture."""
    try:
        from skimage import data
    except ImportError:
        raise ValueError(
            "the built-in textures need scikit-image: pip install 'bvhlab[images]'"
        ) from None
    return Texture(getattr(data, name)(), srgb=True)


def article7(side: int = 4) -> Scene:
    """Article 7's grid: ``side`` x ``side`` textured instances (16 by default) of one mesh, each
    turned its own way, alternating scikit-image's brick and grass textures."""
    blas = build(torus())
    k = np.arange(side * side)
    x, z = (k % side - (side - 1) / 2) * 3.0, (k // side - (side - 1) / 2) * 3.0
    m = rotation([0.0, 1.0, 0.0], 0.4 * k) @ rotation([1.0, 0.0, 0.0], 0.6)  # a tilt, then a turn
    m[:, :3, 3] = np.stack([x, np.zeros_like(x), z], axis=1)
    hue = np.stack([0.6 + 0.4 * np.sin(k), 0.6 + 0.4 * np.sin(k + 2), 0.6 + 0.4 * np.sin(k + 4)], 1)
    return Scene(
        build_tlas(Instances.of(blas, m)),
        hue,
        k % 2,
        [skimage_texture("brick"), skimage_texture("grass")],
        name="article7",
        camera={"eye": (0.0, 9.0, 13.0), "target": (0.0, 0.0, 0.0), "fov": 45.0},
        light_position=(2.0, 14.0, 10.0),
        light_color=(260.0, 260.0, 250.0),
    )


def whitted_scene(far: float = 0.0) -> Scene:
    """The built-in Whitted scene: a brick floor, a mirror, a glass sphere, the textured torus
    and two lights under the procedural sky. ``far`` moves all of it (camera and lights too)
    along x, for the self-intersection study."""
    blas = [
        build(quad((-6, 0, 6), (12, 0, 0), (0, 0, -12), repeat=(6, 6))),  # floor, normal +y
        build(box((3.2, 2.4, 0.12))),
        build(smooth_sphere()),
        build(torus()),
    ]
    move = translation([far, 0, 0])
    transforms = np.stack(
        [
            move,
            move @ translation([0.4, 1.25, -2.2]) @ rotation([0, 1, 0], -0.35),
            move @ translation([0.5, 0.9, 0.9]) @ scaling(0.9),
            move @ translation([-1.6, 0.55, 0.1]) @ rotation([1, 0, 0], 1.1) @ scaling(0.75),
            move @ translation([2.4, 0.7, 0.3]) @ scaling(0.7),
        ]
    )
    albedo = [
        (0.95, 0.8, 0.65),
        (0.95, 0.95, 0.95),
        (0.95, 0.97, 1.0),
        (0.55, 0.9, 0.45),
        (0.9, 0.25, 0.2),
    ]
    return Scene(
        build_tlas(Instances(blas, np.array([0, 1, 2, 3, 2]), transforms)),
        albedo,
        [0, -1, -1, 1, -1],
        [skimage_texture("brick"), skimage_texture("grass")],
        mirror=[0.0, 0.9, 0.0, 0.0, 0.35],
        ior=[0.0, 0.0, 1.5, 0.0, 0.0],
        light_position=[(far - 3.0, 6.0, 4.0), (far + 4.0, 5.0, 2.0)],
        light_color=[(30.0, 28.0, 25.0), (14.0, 16.0, 20.0)],
        name="whitted" if not far else f"whitted+{far:g}",
        camera={"eye": (far + 0.8, 2.6, 6.2), "target": (far + 0.2, 0.9, -0.4), "fov": 48.0},
    )
