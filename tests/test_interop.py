"""bvhlab.interop: trimesh's intersector interface (against trimesh's own, Embree and the oracle)
and pyvista's ray queries (against pyvista's own)."""

from __future__ import annotations

import copy
import importlib.util
import pickle
import warnings

import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import oracle
from bvhlab.core.rays import Rays, random_directions
from bvhlab.interop import RayMeshIntersector, all_hits, multi_ray_trace, ray_trace
from bvhlab.interop.hit_engine import HitEngine, watertight

trimesh = pytest.importorskip("trimesh")
N_RAYS = 800
HAS_WARP = importlib.util.find_spec("warp") is not None
BACKENDS = [
    "numpy",
    pytest.param("warp-cpu", marks=pytest.mark.skipif(not HAS_WARP, reason="warp")),
]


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
    return np.linalg.norm(locations - origins[index_ray], axis=1)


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
    """Float64 brute-force distances along the unit directions."""
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    _, t = oracle.intersect_brute(mesh_of(tm), Rays(origins, unit))
    return t


def mesh_of(tm):
    from bvhlab.core.loaders import load

    return load(tm)


def square():
    """Two triangles sharing the diagonal (0,0,0)-(1,1,0) of the unit square."""
    return trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])


# ---- answers ------------------------------------------------------------------------------------


def test_first_hits_agree_with_the_oracle_and_trimesh(named_mesh):
    origins, directions = random_rays(named_mesh)
    t_ref = oracle_t(named_mesh, origins, directions)
    for backend in ["numpy", "warp-cpu"] if HAS_WARP else ["numpy"]:
        ours = RayMeshIntersector(named_mesh, backend=backend)
        t = first_distances(ours, origins, directions)
        assert oracle.agreement(t.astype(np.float32), t_ref).all()
        first = ours.intersects_first(origins, directions)
        assert first.shape == (len(origins),) and first.dtype == np.int64
        assert np.array_equal(first >= 0, np.isfinite(t_ref))
        hit_any = ours.intersects_any(origins, directions)
        assert hit_any.dtype == bool and np.array_equal(hit_any, np.isfinite(t_ref))
    reference = trimesh.ray.ray_triangle.RayMeshIntersector(named_mesh)
    t_trimesh = first_distances(reference, origins, directions)
    agree = oracle.agreement(t_trimesh.astype(np.float32), t_ref)
    assert agree.mean() >= 0.99  # trimesh's tolerances let it differ on a few grazing rays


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
    assert locations.dtype == np.float64 and index_ray.dtype == index_tri.dtype == np.int64
    per_ray = np.bincount(index_ray, minlength=len(origins))
    # the nearest of all hits is the first hit
    t = distances(origins, directions, index_ray, locations)
    first = np.full(len(origins), np.inf)
    np.minimum.at(first, index_ray, t)
    assert oracle.agreement(
        first.astype(np.float32), first_distances(ours, origins, directions)
    ).all()
    # trimesh's exact (pure Python) intersector finds as many distinct points on nearly every ray
    reference = trimesh.ray.ray_triangle.RayMeshIntersector(named_mesh)
    _, ref_ray, _ = reference.intersects_location(origins, directions)
    ref_per_ray = np.bincount(ref_ray, minlength=len(origins))
    assert (per_ray == ref_per_ray).mean() >= 0.98
    if named_mesh.is_watertight:
        outside = ~named_mesh.contains(origins)
        assert np.all(per_ray[outside] % 2 == 0)  # a closed surface is entered and left


def test_hits_come_in_embrees_order_and_max_hits_keeps_the_nearest():
    tm = trimesh.creation.box()
    ours = RayMeshIntersector(tm)
    origins = np.array([[-2.0, 0.1, 0.2], [-2.0, 5.0, 0.0], [0.1, 0.2, -3.0]])
    directions = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 0, 3.0]])
    index_tri, index_ray = ours.intersects_id(origins, directions)
    # all first hits (by ray), then all second hits: Embree's re-cast order
    assert index_ray.tolist() == [0, 2, 0, 2]
    assert np.all(tm.face_normals[index_tri[[0, 2]], 0] == [-1, 1])  # in by -x, out by +x
    index_tri, index_ray, locations = ours.intersects_id(
        origins, directions, return_locations=True, max_hits=1
    )
    assert index_ray.tolist() == [0, 2]
    np.testing.assert_allclose(locations, [[-0.5, 0.1, 0.2], [0.1, 0.2, -0.5]])
    _, ray = ours.intersects_id(origins, directions, multiple_hits=False)
    assert ray.tolist() == [0, 2]
    assert ours.intersects_first(np.zeros((0, 3)), np.zeros((0, 3))).shape == (0,)
    empty = ours.intersects_location(np.zeros((0, 3)), np.zeros((0, 3)))
    assert empty[0].shape == (0, 3) and empty[1].shape == empty[2].shape == (0,)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_shared_edge_is_one_hit(backend):
    ours = RayMeshIntersector(square(), backend=backend)
    origins, directions = np.array([[0.5, 0.5, 1.0]]), np.array([[0, 0, -1.0]])
    index_tri, index_ray = ours.intersects_id(origins, directions)
    assert len(index_tri) == 1 and index_tri[0] in (0, 1)  # both touch it; one crossing
    locations, index_ray, _ = ours.intersects_location(origins, directions)
    np.testing.assert_allclose(locations, [[0.5, 0.5, 0]])
    assert ours.intersects_first(origins, directions)[0] in (0, 1)


def test_rays_through_a_cylinders_cap_edges_cross_it_twice():
    # rays straight along the axis, many through the cap's radial edges and its centre vertex
    tm = trimesh.creation.cylinder(radius=1.0, height=4.0, sections=32)
    xy = np.linspace(-0.6, 0.6, 16)
    origins = np.array([[x, y, -5.0] for x in xy for y in xy])
    directions = np.tile([0.0, 0.0, 1.0], (len(origins), 1))
    _, index_ray = RayMeshIntersector(tm).intersects_id(origins, directions)
    assert np.array_equal(np.bincount(index_ray, minlength=len(origins)), np.full(256, 2))
    # the pure-Python intersector reports every triangle at an edge
    _, ref_ray = trimesh.ray.ray_triangle.RayMeshIntersector(tm).intersects_id(origins, directions)
    assert np.bincount(ref_ray, minlength=len(origins)).max() > 2


@pytest.mark.parametrize("scale", [1e-4, 1.0, 1e8])
def test_an_origin_on_the_surface_hits_it_at_zero(scale):
    # from the centre of a face, on a vertex shared by several triangles, straight through
    tm = trimesh.creation.box().subdivide().subdivide()
    tm.apply_scale(scale)
    ours = RayMeshIntersector(tm, scale_to_box=False, backend="numpy")
    origin, direction = np.array([[0.0, 0.0, scale / 2]]), np.array([[0.0, 0.0, -1.0]])
    locations, index_ray, index_tri = ours.intersects_location(origin, direction)
    np.testing.assert_allclose(locations, [[0, 0, scale / 2], [0, 0, -scale / 2]])
    assert np.all(np.isin(index_tri[0], np.flatnonzero(tm.face_normals[:, 2] > 0.5)))
    assert ours.intersects_first(origin, direction)[0] == index_tri[0]


def test_an_origin_on_the_surface_hits_it_at_zero_on_warp():
    tm = trimesh.creation.box().subdivide()
    ours = RayMeshIntersector(tm, backend="warp-cpu")
    origin, direction = np.array([[0.0, 0.0, 0.5]]), np.array([[0.0, 0.0, -1.0]])
    first = ours.intersects_first(origin, direction)[0]
    assert tm.face_normals[first, 2] > 0.5  # the top face, at t = 0, not the bottom one
    locations, _, _ = ours.intersects_location(origin, direction, multiple_hits=False)
    np.testing.assert_allclose(locations, [[0, 0, 0.5]])


def test_a_point_just_inside_an_edge_is_inside():
    # the ray-parity rule starts rays at the point itself: no hit may be dropped near t = 0
    tm = trimesh.creation.box(extents=(2, 2, 2))
    tm.ray = RayMeshIntersector(tm)
    points = [[0, -1 + 1e-4, 0.0], [0, 0, -1 + 1e-9], [0, 0, -1 - 1e-9], [3, 0, 0]]
    assert tm.ray.contains_points(points).tolist() == [True, True, False, False]


# ---- following the mesh --------------------------------------------------------------------------


def test_moved_vertices_refit_and_changed_faces_rebuild():
    tm = trimesh.creation.icosphere(subdivisions=2)
    tm.ray = RayMeshIntersector(tm)
    origin, direction = np.array([[10.0, 0, -5]]), np.array([[0, 0, 1.0]])
    assert not tm.ray.intersects_any(origin, direction)[0]
    assert (tm.ray.builds, tm.ray.refits) == (1, 0)
    tm.apply_translation([10, 0, 0])
    assert tm.ray.intersects_any(origin, direction)[0]
    assert not tm.ray.intersects_any([[0.0, 0, -5]], direction)[0]
    assert (tm.ray.builds, tm.ray.refits) == (1, 1)
    tm.ray.intersects_first(origin, direction)  # nothing moved: nothing runs
    assert (tm.ray.builds, tm.ray.refits) == (1, 1)
    tm.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0], [10, 0, 0]))
    locations, _, _ = tm.ray.intersects_location(origin, direction, multiple_hits=False)
    np.testing.assert_allclose(locations, [[10, 0, -1]], atol=2e-2)  # a faceted sphere
    assert (tm.ray.builds, tm.ray.refits) == (1, 2)
    tm.vertices[:, 0] += 100  # an edit in place
    assert not tm.ray.intersects_any(origin, direction)[0]
    assert (tm.ray.builds, tm.ray.refits) == (1, 3)
    tm.update_faces(np.arange(len(tm.faces)) % 2 == 0)
    assert tm.ray.intersects_first([[110.0, 0, -5]], direction)[0] < len(tm.faces)
    assert (tm.ray.builds, tm.ray.refits) == (2, 3)


def test_a_refit_answers_as_a_fresh_build():
    tm = trimesh.creation.icosphere(subdivisions=3)
    ours = RayMeshIntersector(tm)
    ours.intersects_location([[0, 0, -5.0]], [[0, 0, 1.0]])
    table = ours._tree().engine.table
    tm.vertices = tm.vertices * [1.0, 2.0, 0.5] + [0.3, 0, 0]
    origins, directions = random_rays(tm, n=300, seed=2)
    refitted = ours.intersects_location(origins, directions)
    assert ours.refits == 1 and ours.builds == 1
    assert ours._tree().engine.table is table  # the topology's tables outlive a refit
    fresh = RayMeshIntersector(tm).intersects_location(origins, directions)
    np.testing.assert_allclose(refitted[0], fresh[0])
    assert np.array_equal(refitted[1], fresh[1])


# ---- trimesh's constructors and conventions --------------------------------------------------


def test_both_trimesh_constructors_are_taken():
    tm = trimesh.creation.box()
    origins, directions = [[0, 0, -5.0]], [[0, 0, 1.0]]
    answers = [
        RayMeshIntersector(tm),  # ray_triangle's
        RayMeshIntersector(tm, scale_to_box=False),  # Embree's
        RayMeshIntersector(geometry=tm, scale_to_box=True),
        RayMeshIntersector(tm, False),
    ]
    firsts = {int(a.intersects_first(origins, directions)[0]) for a in answers}
    assert len(firsts) == 1 and firsts != {-1}
    with pytest.raises(TypeError):
        RayMeshIntersector(tm, bins=8)  # builder options go in build_params
    assert RayMeshIntersector(tm, method="binned", build_params={"bins": 8}).bvh is not None
    with pytest.raises(ValueError, match="unknown backend"):
        RayMeshIntersector(tm, backend="cuda")
    with pytest.raises(ValueError, match="unknown method"):
        RayMeshIntersector(tm, method="octree")
    with pytest.raises(ValueError, match="needs a mesh"):
        RayMeshIntersector()
    with pytest.raises(ValueError, match="same shape"):
        RayMeshIntersector(tm).intersects_first([[0, 0, 0]], [[0, 0, 1.0], [0, 1.0, 0]])


def test_zero_directions_get_no_hit_and_a_warning():
    tm = trimesh.creation.box()
    ours = RayMeshIntersector(tm)
    origins = np.array([[0, 0, -5.0], [0, 0, -5.0], [np.nan, 0, 0]])
    directions = np.array([[0, 0, 0.0], [0, 0, 1.0], [0, 0, 1.0]])
    with pytest.warns(RuntimeWarning, match="2 of 3 rays"):
        first = ours.intersects_first(origins, directions)
    assert first[0] == -1 and first[1] >= 0 and first[2] == -1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        _, index_ray, _ = ours.intersects_location(origins, directions)
        hit_any = ours.intersects_any(origins, directions)
    assert index_ray.tolist() == [1, 1] and hit_any.tolist() == [False, True, False]


def test_unit_and_scaled_directions_answer_alike():
    tm = trimesh.creation.icosphere()
    ours = RayMeshIntersector(tm)
    origins, directions = random_rays(tm, n=200, seed=8)
    a = ours.intersects_location(origins, directions)
    b = ours.intersects_location(origins, directions * 1e-3)
    np.testing.assert_allclose(a[0], b[0])
    assert np.array_equal(a[2], b[2])


def test_pickle_and_copy_keep_the_mesh_not_the_tree():
    tm = trimesh.creation.icosphere()
    tm.ray = RayMeshIntersector(tm, method="binned", backend="numpy")
    hits = tm.ray.intersects_first([[0, 0, -5.0]], [[0, 0, 1.0]])
    again = pickle.loads(pickle.dumps(tm))
    assert np.array_equal(again.ray.intersects_first([[0, 0, -5.0]], [[0, 0, 1.0]]), hits)
    duplicate = copy.copy(tm.ray)
    assert duplicate.mesh is tm and duplicate.method == "binned" and duplicate._state is None


def test_one_line_switch_and_contains():
    tm = trimesh.creation.icosphere(subdivisions=3)
    tm.ray = RayMeshIntersector(tm)
    points = np.random.default_rng(0).normal(size=(300, 3)) * 0.8
    inside = np.linalg.norm(points, axis=1)
    clear = np.abs(inside - 1) > 0.02  # away from the faceted surface
    assert np.array_equal(tm.contains(points)[clear], (inside < 1)[clear])


# ---- backends and the small-query path --------------------------------------------------------


@pytest.mark.skipif(not HAS_WARP, reason="needs warp-lang")
def test_backends_answer_the_same_and_one_ray_at_a_time():
    tm = trimesh.creation.icosphere(subdivisions=3)
    origins, directions = random_rays(tm, n=500)
    numpy_first = RayMeshIntersector(tm, backend="numpy").intersects_first(origins, directions)
    warp = RayMeshIntersector(tm, backend="warp-cpu")
    assert np.array_equal(warp.intersects_first(origins, directions), numpy_first)
    # one ray a call (the recorded launch) answers as the batch (the chunked launch)
    one_by_one = [
        warp.intersects_first(o[None], d[None])[0] for o, d in zip(origins[:40], directions[:40])
    ]
    assert np.array_equal(one_by_one, numpy_first[:40])
    batch_any = warp.intersects_any(origins[:40], directions[:40])
    assert np.array_equal(batch_any, numpy_first[:40] >= 0)
    small = warp._tree().warp._small
    assert small[False] is not None and small[True] is not None  # the recorded launches exist
    assert small[False]._forward is not None  # and replay through the packed arguments


@pytest.mark.parametrize("backend", BACKENDS)
def test_small_queries_follow_an_edit_and_leave_the_callers_arrays_alone(backend):
    # the one-ray path keeps a packed launch (warp) and tables (numpy) per tree: an edit
    # between two calls must still move the answer, and the caller's arrays are read only
    tm = trimesh.creation.icosphere(subdivisions=2)
    ours = RayMeshIntersector(tm, backend=backend)
    origin, direction = np.array([[0.0, 0, -5]]), np.array([[0, 0, 2.0]])
    kept = origin.copy(), direction.copy()
    before = ours.intersects_location(origin, direction, multiple_hits=False)[0]
    np.testing.assert_allclose(before, [[0, 0, -1]], atol=2e-2)
    tm.vertices[:, 2] += 0.5  # in place, between two one-ray calls
    after = ours.intersects_location(origin, direction, multiple_hits=False)[0]
    np.testing.assert_allclose(after, before + [0, 0, 0.5], atol=1e-9)
    assert ours.intersects_first(origin + [5, 0, 0], direction).tolist() == [-1]
    assert np.array_equal(origin, kept[0]) and np.array_equal(direction, kept[1])
    # sizes changing from call to call answer as one batch does (a batch past the small path)
    origins, directions = random_rays(tm, n=70, seed=5)
    batch = ours.intersects_first(origins, directions)
    for lo, hi in ((0, 1), (1, 4), (4, 5), (5, 70)):
        assert np.array_equal(
            ours.intersects_first(origins[lo:hi], directions[lo:hi]), batch[lo:hi]
        )
    with pytest.warns(RuntimeWarning, match="1 of 1 rays"):  # the whole-array check falls back
        assert ours.intersects_any([[np.inf, 0, -5]], direction).tolist() == [False]


def test_the_engine_walks_one_ray_as_it_walks_many():
    tm = trimesh.creation.icosphere(subdivisions=3)
    engine = RayMeshIntersector(tm, backend="numpy")._tree().hit_engine()
    origins, directions = random_rays(tm, n=40, seed=6)
    t_min, t_max = np.full(40, -1e-9), np.full(40, np.inf)
    together = engine.hits(origins, directions, t_min, t_max)
    alone = [
        engine.hits(origins[i : i + 1], directions[i : i + 1], t_min[:1], t_max[:1])
        for i in range(40)
    ]
    assert np.array_equal(
        together[0], np.concatenate([np.full(len(a[0]), i) for i, a in enumerate(alone)])
    )
    assert np.array_equal(together[1], np.concatenate([a[1] for a in alone]))
    assert np.array_equal(together[2], np.concatenate([a[2] for a in alone]))  # bit for bit


def test_the_one_ray_walk_in_python_floats_finds_the_numpy_walks_leaves(monkeypatch):
    from bvhlab.interop import hit_engine

    tm = trimesh.creation.icosphere(subdivisions=3)
    engine = RayMeshIntersector(tm, backend="numpy")._tree().hit_engine()
    origins, directions = random_rays(tm, n=30, seed=8)
    directions[0] = [0.0, 0.0, 1.0]  # zero components: the tiny stand-in's huge 1 / d
    origins[0] = [0.0, 0.0, -3.0]
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for o, d in zip(origins, directions):
        inverse = 1.0 / np.where(
            np.abs(d) < hit_engine.TINY_COMPONENT, hit_engine.TINY_COMPONENT, d
        )
        ray_data = np.concatenate([o, inverse, [-1e-9, np.inf]])[None]
        leaves = engine._leaves_of_one_ray_scalar(ray_data[0].tolist())
        assert leaves is not None
        expected = engine._leaves_of_one_ray(ray_data, engine.table)[1]
        assert sorted(leaves) == sorted(expected.tolist())
        slots = engine.left_first[expected]
        alone = hit_engine.watertight_one_ray(o.tolist(), d.tolist(), engine.corners, slots)
        pair_ray = np.zeros(len(slots), np.int64)
        together = hit_engine.watertight(o[None], d[None], engine.corners, pair_ray, slots)
        assert np.array_equal(alone, together)  # bit for bit, misses (inf) included
    # a ray that meets more boxes than the Python walk takes goes to the numpy walk, same answer
    t_min, t_max = np.full(3, -1e-9), np.full(3, np.inf)
    before = engine.hits(origins[:3], directions[:3], t_min, t_max)
    monkeypatch.setattr(hit_engine, "SCALAR_BOX_TESTS", 3)
    assert engine._leaves_of_one_ray_scalar([0, 0, -3, 1e300, 1e300, 1, -1e-9, np.inf]) is None
    for i in range(3):
        one = engine.hits(origins[i : i + 1], directions[i : i + 1], t_min[:1], t_max[:1])
        assert np.array_equal(one[1], before[1][before[0] == i])
        assert np.array_equal(one[2], before[2][before[0] == i])
    # leaves of several triangles (the naive tree's), one ray a call: the batch's answers
    from bvhlab import naive
    from bvhlab.core.mesh import Mesh

    mesh = Mesh(tm.vertices, tm.faces)
    several = HitEngine(naive.build(mesh), tm.triangles)
    assert not several.one_per_leaf and several._scalar_tree() is not None
    o, d = random_rays(tm, n=12, seed=4)
    lo, hi = np.full(12, -1e-9), np.full(12, np.inf)
    batch = several.hits(o, d, lo, hi)
    assert len(batch[0]) >= 12
    for i in range(12):
        one = several.hits(o[i : i + 1], d[i : i + 1], lo[:1], hi[:1])
        assert np.array_equal(one[1], batch[1][batch[0] == i])
        assert np.array_equal(one[2], batch[2][batch[0] == i])
    # a child's box that sticks out of its parent's: the Python walk stands aside
    loose = hit_engine.HitEngine(RayMeshIntersector(tm, backend="numpy").bvh)
    leaf = int(np.flatnonzero(loose.is_leaf)[0])
    loose.boxes[leaf, 1] += 10.0
    assert loose._scalar_tree() is None


def test_the_engine_steps_several_levels_without_losing_a_box():
    mesh = mesh_named("soup:3000")
    from bvhlab import binned

    tree = binned.build(mesh)
    rng = np.random.default_rng(1)
    rays = Rays(rng.random((60, 3)) * 0.2 - 0.1, random_directions(rng, 60))
    index_ray, index_tri, t = all_hits(tree, rays)
    # the same pairs by brute force over every triangle
    corners = mesh.corners.astype(np.float64)
    pair_ray = np.repeat(np.arange(60), len(corners))
    pair_tri = np.tile(np.arange(len(corners)), 60)
    t_all = watertight(
        rays.origins.astype(np.float64),
        rays.directions.astype(np.float64),
        corners,
        pair_ray,
        pair_tri,
    )
    hit = np.isfinite(t_all) & (t_all >= 0)
    assert sorted(zip(index_ray.tolist(), index_tri.tolist())) == sorted(
        zip(pair_ray[hit].tolist(), pair_tri[hit].tolist())
    )
    engine = HitEngine(tree)
    assert engine.table.shape[1] == 8 and np.all(engine.table[0, :2] >= 0)


# ---- pyvista --------------------------------------------------------------------------------------


def test_multi_ray_trace_answers_as_pyvistas():
    pv = pytest.importorskip("pyvista")
    sphere = pv.Sphere(theta_resolution=24, phi_resolution=24)
    rng = np.random.default_rng(4)
    origins = rng.normal(size=(100, 3)) * 0.1
    directions = rng.normal(size=(100, 3))
    points, rays, cells = multi_ray_trace(sphere, origins, directions)
    assert points.shape == (100, 3) and np.array_equal(rays, np.arange(100))
    assert points.dtype == np.float64 and rays.dtype == cells.dtype == np.int64
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), 0.5, atol=0.01)
    first, first_rays, _ = multi_ray_trace(
        sphere, origins, directions, first_point=True, retry=True
    )
    np.testing.assert_allclose(first, points)
    through = multi_ray_trace(sphere, [[0, 0, -2.0]], [[0.01, 0.02, 1.0]])
    assert len(through[0]) == 2 and through[1].tolist() == [0, 0]
    if importlib.util.find_spec("embreex"):  # pyvista's own needs trimesh with Embree
        theirs = sphere.multi_ray_trace(origins, directions)
        np.testing.assert_allclose(points, theirs[0], atol=1e-5)
        assert np.array_equal(rays, theirs[1])
    with pytest.raises(ValueError, match="all triangles"):
        multi_ray_trace(pv.Cube(), origins, directions)


def test_ray_trace_answers_as_pyvistas():
    pv = pytest.importorskip("pyvista")
    sphere = pv.Sphere()
    for start, end in [
        ((-1, 0.01, 0.02), (1, 0.01, 0.02)),
        ((0, 0, 0), (1, 0.1, 0)),
        ((2, 2, 2), (3, 3, 3)),
    ]:
        points, cells = ray_trace(sphere, start, end)
        theirs_points, theirs_cells = sphere.ray_trace(start, end)
        assert points.dtype == theirs_points.dtype and cells.dtype == np.int64
        np.testing.assert_allclose(points, theirs_points, atol=1e-5)
        assert np.array_equal(cells, theirs_cells)
        one, all_cells = ray_trace(sphere, start, end, first_point=True)
        theirs_one, _ = sphere.ray_trace(start, end, first_point=True)
        np.testing.assert_allclose(one, theirs_one, atol=1e-5)
        assert np.array_equal(all_cells, theirs_cells)
    short, _ = ray_trace(sphere, (0, 0, 0), (0.3, 0, 0))  # the segment ends before the surface
    assert short.shape == (0, 3)
