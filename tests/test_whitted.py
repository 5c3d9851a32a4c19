import html

import numpy as np
import pytest

from bvhlab import shading, whitted
from bvhlab.backends.warp_trace import cuda_available
from bvhlab.binned import build
from bvhlab.core.instances import Instances, translation
from bvhlab.core.rays import Rays
from bvhlab.tlas import build as build_tlas

CUDA = pytest.mark.skipif(not cuda_available(), reason="no CUDA GPU")
BACKENDS = ["numpy", "warp-cpu", pytest.param("warp-cuda", marks=CUDA)]


def scene_of(
    meshes, transforms, albedo=(0.5, 0.5, 0.5), mirror=0.0, ior=0.0, lights=(), environment=None
):
    top = build_tlas(Instances([build(m) for m in meshes], np.arange(len(meshes)), transforms))
    textures = [] if environment is None else [shading.Texture(environment)]
    sh = shading.Scene(top, albedo, -1, textures, environment=-1 if environment is None else 0)
    lp = np.array([p for p, _ in lights], np.float64).reshape(-1, 3)
    lc = np.array([c for _, c in lights], np.float64).reshape(-1, 3)
    return whitted.Scene(sh, mirror, ior, lp, lc)


def colours(scene, rays, depth, backend):
    if backend == "numpy":
        return whitted.trace_paths(scene, rays, depth)
    from bvhlab.backends.warp_render import trace_paths_warp

    return trace_paths_warp(scene, rays, depth, backend=backend)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_mirror_reflects_a_known_colour(backend):
    env = np.tile(np.array([0.2, 0.5, 0.7], np.float32), (8, 16, 1))
    mirror = whitted.quad((-1, -1, 0), (2, 0, 0), (0, 2, 0))  # faces +z
    scene = scene_of([mirror], np.eye(4)[None], mirror=0.8, environment=env)
    rays = Rays([[0.1, 0.2, 3.0], [0.1, 0.2, 3.0]], [[0, 0, -1], [0.1, -0.1, -1]])
    rgb, cast = colours(scene, rays, 1, backend)
    diffuse = 0.2 * 0.5 * whitted.AMBIENT  # (1 - mirror) * albedo * ambient, no lights
    np.testing.assert_allclose(rgb, 0.8 * np.array([[0.2, 0.5, 0.7]] * 2) + diffuse, atol=2e-6)
    assert cast == 4  # two primary rays, two reflections, no light: no shadow rays
    rgb0, _ = colours(scene, rays, 0, backend)  # depth 0: only the diffuse part
    np.testing.assert_allclose(rgb0, diffuse, atol=1e-7)


@pytest.mark.parametrize("backend", BACKENDS)
def test_total_internal_reflection_at_the_critical_angle(backend):
    scene = scene_of([whitted.smooth_sphere()], np.eye(4)[None], albedo=(1, 1, 1), ior=1.5)
    # from inside, travelling along z at distance x from the axis: sin(incidence) = x
    critical = 1 / 1.5
    x = np.array([0.0, critical - 0.05, critical + 0.05, 0.9])
    rays = Rays(np.stack([x, 0 * x, 0 * x], 1), np.tile([0.0, 0.0, 1.0], (4, 1)))
    rgb, _ = colours(scene, rays, 1, backend)
    # beyond the critical angle all light is reflected back inside: nothing leaves at depth 1
    np.testing.assert_allclose(rgb[2:], 0, atol=1e-7)
    assert (rgb[:2] > 0.1).all()
    # head on: (1 - F0) of the sky straight ahead (+z: the horizon colour)
    f0 = (0.5 / 2.5) ** 2
    np.testing.assert_allclose(rgb[0], (1 - f0) * np.array(shading.SKY_HORIZON), rtol=2e-3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_shadow_rays_darken_what_a_blocker_hides(backend):
    floor = whitted.quad((-5, 0, 5), (10, 0, 0), (0, 0, -10))
    blocker = whitted.box((1.0, 0.2, 1.0))
    scene = scene_of(
        [floor, blocker],
        np.stack([np.eye(4), translation([0, 2, 0])]),
        albedo=[(0.5, 0.5, 0.5), (0.5, 0.5, 0.5)],
        lights=[((0.0, 5.0, 0.0), (10.0, 10.0, 10.0))],
    )
    # straight down onto the floor: under the blocker, and 3 units to the side
    rays = Rays([[0.0, 1.0, 0.0], [3.0, 1.0, 0.0]], [[0, -1, 0], [0, -1, 0]])
    rgb, cast = colours(scene, rays, 0, backend)
    np.testing.assert_allclose(rgb[0], 0.5 * whitted.AMBIENT, rtol=1e-5)
    to_light = np.array([-3.0, 5.0, 0.0])
    lit = 10.0 * (5.0 / np.linalg.norm(to_light)) / (to_light @ to_light)
    np.testing.assert_allclose(rgb[1], 0.5 * (whitted.AMBIENT + lit), rtol=1e-4)
    assert cast == 4


@pytest.mark.parametrize("backend", ["warp-cpu", pytest.param("warp-cuda", marks=CUDA)])
@pytest.mark.parametrize("name", ["whitted", "globe", "article7"])
def test_numpy_and_warp_renders_agree_on_the_built_in_scenes(name, backend):
    if name == "globe":
        pytest.importorskip("pyvista")
    scene = whitted.load_scene(name)
    a = whitted.render(scene, 48, 32, backend="numpy", progress=False)
    b = whitted.render(scene, 48, 32, backend=backend, progress=False)
    diff = np.abs(a.image - b.image)
    assert diff.max() < 0.02 and diff.mean() < 1e-3, name
    assert abs(a.rays_cast - b.rays_cast) <= 0.002 * a.rays_cast, name
    assert a.image.std() > 0.05  # a picture, not a flat colour


def test_float32_path_is_close_to_the_float64_reference():
    from skimage.metrics import peak_signal_noise_ratio

    scene = whitted.load_scene("whitted")
    ref = whitted.render(scene, 64, 36, dtype=np.float64, progress=False).image
    got = whitted.render(scene, 64, 36, dtype=np.float32, progress=False).image
    assert 40 < peak_signal_noise_ratio(ref, got, data_range=1.0) < np.inf


def test_scaled_offset_avoids_the_self_hits_of_a_fixed_one_far_from_the_origin():
    scene = whitted.whitted_scene(far=10_000.0)
    counts = {}
    for label, offset in (("none", 0.0), ("fixed", 1e-4), ("scaled", "scaled")):
        stats = {}
        whitted.render(scene, 48, 27, offset=offset, progress=False, stats=stats)
        counts[label] = stats["self_hits"]
    assert counts["none"] > 20 * max(counts["scaled"], 1)
    assert counts["fixed"] > 10 * max(counts["scaled"], 1)


def test_jittered_samples_stay_in_their_pixel_and_average():
    scene = whitted.load_scene("globe")
    rays = whitted.primary_rays(scene, 8, 6, spp=4, seed=3)
    centre = whitted.primary_rays(scene, 8, 6, spp=1)
    assert len(rays) == 4 * 48
    cos = np.einsum("ij,ij->i", rays.directions.reshape(4, 48, 3)[1], centre.directions)
    pixel_angle = np.radians(40.0) / 6
    assert np.all(np.arccos(np.clip(cos, -1, 1)) < pixel_angle)
    assert not np.allclose(rays.directions[:48], rays.directions[48:96])


def test_bad_arguments_are_clear():
    scene = whitted.load_scene("globe")
    with pytest.raises(ValueError, match="depth"):
        whitted.render(scene, 8, 8, depth=whitted.MAX_DEPTH + 1, progress=False)
    with pytest.raises(ValueError, match="spp"):
        whitted.render(scene, 8, 8, spp=0, progress=False)
    with pytest.raises(ValueError, match="float32"):
        whitted.render(scene, 8, 8, backend="warp-cpu", dtype=np.float64, progress=False)
    with pytest.raises(ValueError, match="unknown scene"):
        whitted.load_scene("cornell")
    with pytest.raises(ValueError, match="offset"):
        whitted.offset_parameters(-1.0)
    with pytest.raises(ValueError, match="mirror"):
        whitted.Scene(scene.shaded, 2.0, 0.0, [], [])
    with pytest.raises(ValueError, match="light"):
        whitted.Scene(scene.shaded, 0.0, 0.0, [(0, 0, 0)], [])


def test_render_command_writes_png_and_exr(tmp_path):
    from bvhlab.cli import main
    from bvhlab.core.image import read_image

    out = tmp_path / "w.png"
    assert (
        main(
            [
                "render",
                "whitted",
                "-o",
                str(out),
                "--width",
                "32",
                "--height",
                "18",
                "--backend",
                "numpy",
            ]
        )
        == 0
    )
    png, exr = read_image(out), read_image(tmp_path / "w.exr")
    assert png.shape == (18, 32, 3) and exr.shape == (18, 32, 3) and exr.std() > 0.01
    assert (
        main(
            [
                "render",
                "globe",
                "-o",
                str(tmp_path / "b.png"),
                "--mode",
                "barycentric",
                "--width",
                "16",
                "--height",
                "12",
            ]
        )
        == 0
    )
    assert main(["render", "whitted", "-o", str(tmp_path / "x.jpg")]) == 2
    assert main(["render", "whitted", "-o", str(out), "--precision", "float64"]) == 2


def test_error_benchmark_reports_every_path_and_offset(tmp_path):
    import argparse
    import json

    from bvhlab.lab import bench

    out = tmp_path / "e.json"
    args = argparse.Namespace(
        width=24, height=14, depth=2, far=[0.0], json=str(out), svg=str(tmp_path / "e.svg")
    )
    assert bench.bench_whitted_error(args) == 0
    rows = json.loads(out.read_text())
    assert len(rows) == 3 * len(bench.ERROR_OFFSETS)
    assert sum(r["reference"] for r in rows) == 1
    keys = {
        "scene",
        "far",
        "path",
        "offset",
        "seconds",
        "rays",
        "psnr_db",
        "ssim",
        "rms",
        "self_hits",
        "reference",
    }
    assert all(keys <= set(r) for r in rows)
    assert all(r["psnr_db"] > 20 for r in rows if not r["reference"])
    svg = (tmp_path / "e.svg").read_text()
    assert "<svg" in svg and all(
        html.escape(label.split(" (")[0]) in svg for label in bench.ERROR_OFFSETS
    )


@pytest.mark.parametrize("backend", BACKENDS)
def test_an_hdr_environment_map_read_from_exr(tmp_path, backend):
    pytest.importorskip("OpenImageIO")
    # an equirectangular map with values above 1 (HDR), through OpenImageIO's EXR writer/reader
    env = np.zeros((8, 16, 3), np.float32)
    env[:, :8] = (4.0, 2.0, 1.0)  # u < 0.5: directions with x < 0
    env[:, 8:] = (0.5, 0.25, 0.125)
    shading.write_images(env, str(tmp_path / "env"))
    texture = shading.Texture.read(tmp_path / "env.exr")
    assert texture.pixels.max() == 4.0  # a float file is not sRGB-decoded
    scene = scene_of([whitted.box((1, 1, 1))], translation([0, -50, 0])[None])
    scene.shaded.textures.append(texture)
    scene.shaded.environment = 0
    rays = Rays(np.zeros((2, 3)), [[-1.0, 0.2, -0.3], [1.0, 0.2, -0.3]])
    rgb, _ = colours(scene, rays, 0, backend)
    np.testing.assert_allclose(rgb, [[4.0, 2.0, 1.0], [0.5, 0.25, 0.125]], rtol=1e-5)
