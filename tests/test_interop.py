"""bvhlab.interop.RayMeshIntersector against trimesh's own intersector, Embree and the oracle."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import oracle
from bvhlab.core.rays import Rays, random_directions
from bvhlab.interop import RayMeshIntersector, all_hits

trimesh = pytest.importorskip("trimesh")
N_RAYS = 800


def random_rays(tm, n=N_RAYS, seed=3):
    """Rays from around the mesh's box towards random points inside it (many hit, some miss);
    fewer on large meshes, where trimesh's pure-Python intersector and the oracle are slow."""
    n = n if len(tm.faces) < 10_000 else n // 5
    rng = np.random.default_rng(seed)
    lo, hi = tm.bounds
    size = hi - lo
    origins = lo - 0.5 * size + rng.random((n, 3)) * 2 * size
    targets = lo + rng.random((n, 3)) * size
    return origins, targets - origins


def distances(origins, directions, index_ray, locations):
    return np.linalg.norm(locations - origins[index_ray], axis=1) / np.linalg.norm(
        directions[index_ray], axis=1
    )


def first_distances(intersector, origins, directions):
    """(n,) float64: distance of each ray's first hit, inf on a miss (through trimesh's API)."""
    locations, index_ray, _ = intersector.intersects_location(
        origins, directions, multiple_hits=False
    )
    t = np.full(len(origins), np.inf)
    t[index_ray] = distances(origins, directions, index_ray, locations)
    return t


BUILT_IN = {
    "icosphere": lambda: trimesh.creation.icosphere(subdivisions=4),
    "box": lambda: trimesh.creation.box(extents=(1, 2, 3)),
}


@pytest.fixture(params=["icosphere", "box", "bunny.obj", "armadillo.tri"])
def named_mesh(request):
    """Closed built-in meshes, and two real ones (skipped with the fetch command when missing)."""
    if request.param in BUILT_IN:
        return BUILT_IN[request.param]()
    mesh = mesh_named(request.param)
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)


def oracle_t(tm, origins, directions):
    _, t = oracle.intersect_brute(mesh_of(tm), Rays(origins, directions))
    return t


def mesh_of(tm):
    from bvhlab.core.loaders import load

    return load(tm)


def test_first_hits_agree_with_the_oracle_and_trimesh(named_mesh):
    origins, directions = random_rays(named_mesh)
    ours = RayMeshIntersector(named_mesh)
    t_ref = oracle_t(named_mesh, origins, directions)
    t = first_distances(ours, origins, directions)
    assert oracle.agreement(t.astype(np.float32), t_ref).all()
    first = ours.intersects_first(origins, directions)
    assert first.shape == (len(origins),) and first.dtype == np.int64
    assert np.array_equal(first >= 0, np.isfinite(t_ref))
    reference = trimesh.ray.ray_triangle.RayMeshIntersector(named_mesh)
    t_trimesh = first_distances(reference, origins, directions)
    agree = oracle.agreement(t_trimesh.astype(np.float32), t_ref)
    assert agree.mean() >= 0.99  # trimesh's tolerances let it differ on a few grazing rays
    hit_any = ours.intersects_any(origins, directions)
    assert hit_any.dtype == bool and np.array_equal(hit_any, np.isfinite(t_ref))


def test_first_hits_agree_with_embree(named_mesh):
    pytest.importorskip("embreex")
    from trimesh.ray.ray_pyembree import RayMeshIntersector as EmbreeIntersector

    origins, directions = random_rays(named_mesh, seed=11)
    t_embree = first_distances(EmbreeIntersector(named_mesh), origins, directions)
    t_ours = first_distances(RayMeshIntersector(named_mesh), origins, directions)
    t_ref = oracle_t(named_mesh, origins, directions)
    ours_ok = oracle.agreement(t_ours.astype(np.float32), t_ref)
    embree_ok = oracle.agreement(t_embree.astype(np.float32), t_ref)
    assert ours_ok.all()
    # where Embree agrees with the oracle, it agrees with us at the same tolerance
    both = oracle.agreement(t_ours.astype(np.float32), t_embree)
    assert both[embree_ok].all()
    assert embree_ok.mean() >= 0.99


def test_multiple_hits_against_trimesh_and_parity(named_mesh):
    origins, directions = random_rays(named_mesh, n=600, seed=5)
    ours = RayMeshIntersector(named_mesh)
    locations, index_ray, index_tri = ours.intersects_location(origins, directions)
    assert locations.shape == (len(index_ray), 3) and index_tri.shape == index_ray.shape
    assert np.all(np.diff(index_ray) >= 0)  # sorted by ray, then distance
    per_ray = np.bincount(index_ray, minlength=len(origins))
    # the nearest of all hits is the first hit
    t = distances(origins, directions, index_ray, locations)
    first = np.full(len(origins), np.inf)
    np.minimum.at(first, index_ray, t)
    assert oracle.agreement(
        first.astype(np.float32), first_distances(ours, origins, directions)
    ).all()
    # trimesh's exact (pure Python) intersector finds the same number of hits on nearly every ray
    reference = trimesh.ray.ray_triangle.RayMeshIntersector(named_mesh)
    _, ref_ray, _ = reference.intersects_location(origins, directions)
    ref_per_ray = np.bincount(ref_ray, minlength=len(origins))
    assert (per_ray == ref_per_ray).mean() >= 0.98
    if named_mesh.is_watertight:
        outside = ~named_mesh.contains(origins)
        assert np.all(per_ray[outside] % 2 == 0)  # a closed surface is entered and left


def test_multiple_hits_ids_and_max_hits():
    tm = trimesh.creation.box()
    ours = RayMeshIntersector(tm)
    origins = np.array([[-2.0, 0.1, 0.2], [-2.0, 5.0, 0.0], [0.1, 0.2, 0.0]])
    directions = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 0, 3.0]])
    index_tri, index_ray = ours.intersects_id(origins, directions)
    assert index_ray.tolist() == [0, 0, 2]
    assert np.all(tm.face_normals[index_tri[:2], 0] == [-1, 1])  # enters by -x, leaves by +x
    index_tri, index_ray, locations = ours.intersects_id(
        origins, directions, return_locations=True, max_hits=1
    )
    assert index_ray.tolist() == [0, 2]
    np.testing.assert_allclose(locations, [[-0.5, 0.1, 0.2], [0.1, 0.2, 0.5]])
    tri, ray = ours.intersects_id(origins, directions, multiple_hits=False)
    assert ray.tolist() == [0, 2]
    assert ours.intersects_first(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)


def test_edge_hit_reports_one_location_and_both_triangles():
    # a ray straight through the shared diagonal of a square's two triangles
    tm = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    ours = RayMeshIntersector(tm)
    origins, directions = np.array([[0.5, 0.5, 1.0]]), np.array([[0, 0, -1.0]])
    index_tri, index_ray = ours.intersects_id(origins, directions)
    assert sorted(index_tri.tolist()) == [0, 1]
    locations, index_ray, _ = ours.intersects_location(origins, directions)
    assert len(locations) == 1 and np.allclose(locations, [[0.5, 0.5, 0]])


def test_one_line_switch_and_contains():
    tm = trimesh.creation.icosphere(subdivisions=3)
    tm.ray = RayMeshIntersector(tm)
    points = np.random.default_rng(0).normal(size=(300, 3)) * 0.8
    inside = np.linalg.norm(points, axis=1)
    clear = np.abs(inside - 1) > 0.02  # away from the faceted surface
    assert np.array_equal(tm.contains(points)[clear], (inside < 1)[clear])


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_backends_answer_the_same(backend):
    if backend != "numpy":
        pytest.importorskip("warp")
    tm = trimesh.creation.icosphere(subdivisions=3)
    origins, directions = random_rays(tm, n=500)
    numpy_first = RayMeshIntersector(tm).intersects_first(origins, directions)
    other = RayMeshIntersector(tm, backend=backend)
    assert np.array_equal(other.intersects_first(origins, directions), numpy_first)


def test_bad_input_is_refused():
    tm = trimesh.creation.box()
    with pytest.raises(ValueError, match="unknown backend"):
        RayMeshIntersector(tm, backend="cuda")
    with pytest.raises(ValueError, match="zero direction"):
        RayMeshIntersector(tm).intersects_first([[0, 0, 0]], [[0, 0, 0]])


def test_all_hits_are_every_triangle_crossed():
    mesh = mesh_named("soup:3000")
    from bvhlab import binned

    tree = binned.build(mesh)
    rng = np.random.default_rng(1)
    rays = Rays(rng.random((200, 3)) * 0.2 - 0.1, random_directions(rng, 200))
    index_ray, index_tri, t = all_hits(tree, rays)
    # the same pairs by brute force over every triangle (float64 watertight)
    from bvhlab.core.intersection import interval_start
    from bvhlab.traverse import intersect_triangles_watertight, root_scale

    tri = mesh.tri
    corners = [tri[k].astype(np.float64)[None] for k in ("vertex0", "vertex1", "vertex2")]
    t_all, _, _ = intersect_triangles_watertight(
        rays.origins[:, None].astype(np.float64),
        rays.directions[:, None].astype(np.float64),
        *corners,
        dtype=np.float64,
    )
    t_min = interval_start(rays.directions, root_scale(tree.nodes))[:, None]
    ray_ref, tri_ref = np.nonzero(np.isfinite(t_all) & (t_all > t_min))
    assert sorted(zip(index_ray.tolist(), index_tri.tolist())) == sorted(
        zip(ray_ref.tolist(), tri_ref.tolist())
    )
