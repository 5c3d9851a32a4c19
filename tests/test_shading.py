import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, shading, tlas, traverse
from bvhlab.core.image import read_image, write_exr
from bvhlab.core.instances import Instances, rotation, scaling, translation
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Rays
from bvhlab.core.shapes import torus
from bvhlab.scenes.shaded import article7, globe


def hits_on(mesh, n=400, seed=0):
    tree = binned.build(mesh)
    rays = Rays.looking_at(mesh.bounds, 32, 32)
    return rays, traverse.intersect(tree, rays)


def test_interpolation_matches_trimesh():
    import trimesh

    teapot = mesh_named("teapot.obj")
    rays, hits = hits_on(teapot)
    s = shading.surface(teapot, hits, rays)
    assert len(s.ray) > 100
    prim = hits.prim[s.ray]
    corners = teapot.corners[prim].astype(np.float64)
    bary = trimesh.triangles.points_to_barycentric(corners, s.point.astype(np.float64))
    ok = np.isfinite(bary).all(axis=1) & (np.abs(bary.sum(axis=1) - 1) < 1e-6)
    np.testing.assert_allclose(s.barycentric[ok], bary[ok], atol=2e-3)
    uv = np.einsum("nk,nkc->nc", bary[ok], teapot.uv[teapot.faces[prim[ok]]])
    np.testing.assert_allclose(s.uv[ok], uv, atol=2e-3)
    n = np.einsum("nk,nkc->nc", bary[ok], teapot.normals[teapot.faces[prim[ok]]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    cos = np.abs(np.einsum("ij,ij->i", n, s.normal[ok]))
    assert np.all(cos > 0.999)


def test_texture_lookup_at_known_uv_and_trimesh_convention():
    import trimesh
    from PIL import Image

    pixels = np.zeros((4, 8, 3), np.uint8)
    pixels[0, 0] = (255, 0, 0)  # top left
    pixels[3, 0] = (0, 255, 0)  # bottom left
    pixels[3, 7] = (0, 0, 255)  # bottom right
    tex = shading.Texture(pixels)
    uv = np.array([[0.01, 0.99], [0.01, 0.01], [0.99, 0.01]])
    np.testing.assert_allclose(tex.sample(uv, nearest=True), np.eye(3), atol=1e-6)
    theirs = trimesh.visual.color.uv_to_color(uv, Image.fromarray(pixels))[:, :3] / 255
    np.testing.assert_allclose(tex.sample(uv, nearest=True), theirs, atol=1e-6)
    # bilinear at a texel centre is the texel
    np.testing.assert_allclose(
        tex.sample(np.array([[0.5 / 8, 1 - 0.5 / 4]])), [[1, 0, 0]], atol=1e-6
    )


def test_barycentric_mode_colours_sum_to_one(tmp_path):
    m = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    rays = Rays([[0.2, 0.3, 1]], [[0, 0, -1]])
    hits = traverse.intersect(binned.build(m), rays)
    rgb = shading.shade(m, hits, rays, "barycentric")
    np.testing.assert_allclose(rgb[0], [0.5, 0.2, 0.3], atol=1e-6)
    with pytest.raises(ValueError, match="no uv"):
        shading.shade(m, hits, rays, "uv")
    exr = tmp_path / "x.exr"
    write_exr(exr, np.tile(rgb, (4, 1)).reshape(2, 2, 3))
    np.testing.assert_allclose(read_image(exr)[0, 0], [0.5, 0.2, 0.3], atol=1e-6)


def test_textured_teapot_with_the_shared_bricks(tmp_path):
    from conftest import shared

    tex = shading.Texture.read(shared("bricks.png"))
    teapot = mesh_named("teapot.obj")
    rays, hits = hits_on(teapot)
    rgb = shading.shade(teapot, hits, rays, "textured", texture=tex)
    assert rgb[hits.hit].std() > 0.02 and np.all(rgb[~hits.hit] == 0)


def test_instanced_normals_follow_the_inverse_transpose_like_trimesh():
    import trimesh

    mesh = torus(n_major=24, n_minor=12)
    m = translation([0.3, -0.2, 0.5]) @ rotation([1, 2, 0.5], 0.7) @ scaling([2.0, 0.5, 1.0])
    scene = shading.Scene(tlas.build(Instances.of(binned.build(mesh), m)), (1, 1, 1), -1)
    rays = Rays.looking_at(scene.instances.world_bounds[0], 40, 40)
    hits = tlas.intersect(scene.tlas, rays)
    s = shading.surface_at(scene, hits, rays.origins, rays.directions, np.float64)
    assert len(s.ray) > 200
    theirs = trimesh.Trimesh(mesh.vertices, mesh.faces, vertex_normals=mesh.normals, process=False)
    theirs.apply_transform(m)  # trimesh moves vertex normals by the inverse transpose too
    world = theirs.vertices[theirs.faces[hits.prim[s.ray]]]
    bary = trimesh.triangles.points_to_barycentric(world, s.point)
    np.testing.assert_allclose(s.barycentric, bary, atol=1e-4)
    # trimesh's own rule for the vertex normals is the inverse transpose
    inv_t = np.linalg.inv(m)[:3, :3].T
    ours = mesh.normals @ inv_t.T
    np.testing.assert_allclose(
        theirs.vertex_normals, ours / np.linalg.norm(ours, axis=1, keepdims=True), atol=1e-5
    )
    # a hit's normal: the object-space interpolation, moved by it (then normalised)
    n = np.einsum("nk,nkc->nc", bary, mesh.normals[mesh.faces[hits.prim[s.ray]]]) @ inv_t.T
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    assert np.all(np.abs(np.einsum("ij,ij->i", n, s.normal)) > 1 - 1e-6)
    uv = np.einsum("nk,nkc->nc", bary, mesh.uv[mesh.faces[hits.prim[s.ray]]])
    np.testing.assert_allclose(s.uv, uv, atol=1e-4)
    # the geometric normal points out of the torus (its winding is outward)
    face = theirs.face_normals[hits.prim[s.ray]]
    assert np.all(np.einsum("ij,ij->i", face, s.outward) > 0.999)


def test_srgb_textures_decode_to_linear_and_equirect_directions():
    tex = shading.Texture(np.full((2, 2, 3), 188, np.uint8), srgb=True)  # sRGB 188 ~ linear 0.5
    np.testing.assert_allclose(tex.pixels, 0.5029, atol=1e-3)
    uv = shading.equirect_uv(np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0], [0, -2.0, 0]]))
    np.testing.assert_allclose(uv[[0, 2]], [[0.5, 0.5], [0.75, 0.5]], atol=1e-12)
    np.testing.assert_allclose(uv[[1, 3], 1], [1, 0], atol=1e-12)
    np.testing.assert_allclose(
        shading.sky(np.array([[0, 1.0, 0], [1.0, 0, 0], [0, -1.0, 0]])),
        [shading.SKY_ZENITH, shading.SKY_HORIZON, shading.SKY_GROUND],
        atol=1e-6,
    )
    with pytest.raises(ValueError, match="NaN"):
        shading.Texture(np.full((2, 2), np.nan))


def test_built_in_shaded_scenes_render_their_textures():
    for scene in (globe(), article7()):
        rays = scene.default_rays(48, 32)
        hits = tlas.intersect(scene.tlas, rays)
        rgb = shading.shade_scene(scene, hits, rays, "textured")
        assert 0.1 < hits.hit.mean() < 0.95
        assert rgb[hits.hit].std() > 0.03  # texture detail, not flat albedo
        np.testing.assert_allclose(rgb[~hits.hit], scene.background(rays.directions[~hits.hit]))


def test_transform_normals_inverse_transpose_keeps_them_perpendicular_like_trimesh():
    import trimesh

    mesh = torus(n_major=12, n_minor=8)
    m = translation([1.0, 2.0, 3.0]) @ rotation([1, 1, 0], 0.5) @ scaling([3.0, 0.3, 1.0])
    corners = mesh.corners.astype(np.float64)
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    right = shading.transform_normals(face, m)
    wrong = shading.transform_normals(face, m, rule="matrix")
    np.testing.assert_allclose(np.linalg.norm(right, axis=1), 1, atol=1e-12)
    # the moved triangle's edges: the inverse transpose stays perpendicular, M itself does not
    edges = (corners[:, 1:] - corners[:, :1]) @ m[:3, :3].T
    assert np.abs(np.einsum("tkc,tc->tk", edges, right)).max() < 1e-9
    assert (
        np.abs(
            np.einsum("tkc,tc->tk", edges / np.linalg.norm(edges, axis=2, keepdims=True), wrong)
        ).max()
        > 0.3
    )
    theirs = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    theirs.apply_transform(m)
    np.testing.assert_allclose(right, theirs.face_normals, atol=1e-5)
    # one matrix per normal, or the inverse given, is the same transform
    per_normal = np.broadcast_to(m, (len(face), 4, 4))
    np.testing.assert_allclose(shading.transform_normals(face, per_normal), right, atol=1e-12)
    inverse = np.broadcast_to(np.linalg.inv(m), (len(face), 4, 4))
    given = shading.transform_normals(face, per_normal, inverse=inverse)
    np.testing.assert_allclose(given, right, atol=1e-12)
    # under a rotation and uniform scale the two rules agree
    rigid = rotation([0.3, 1, 0.2], 1.1) @ scaling(2.0)
    np.testing.assert_allclose(
        shading.transform_normals(face, rigid),
        shading.transform_normals(face, rigid, rule="matrix"),
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="rule"):
        shading.transform_normals(face, m, rule="transpose")
    with pytest.raises(ValueError, match="normals"):
        shading.transform_normals(face[:, :2], m)
