import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, oracle, tlas
from bvhlab.core.instances import Instances, rotation, scaling, translation
from bvhlab.core.rays import Rays


def random_scene(n, seed=0, mesh="spiky:500", mirror=True):
    rng = np.random.default_rng(seed)
    tree = binned.build(mesh_named(mesh))
    m = [
        translation(rng.uniform(-4, 4, 3))
        @ rotation(rng.standard_normal(3), rng.uniform(0, 6))
        @ scaling(rng.uniform(0.3, 1.6, 3) * (rng.choice([-1, 1], 3) if mirror else 1))
        for _ in range(n)
    ]  # building a test scene
    return Instances.of(tree, np.array(m))


def scene_rays(inst, n=1500, seed=1):
    lo, hi = inst.world_bounds[:, 0].min(axis=0), inst.world_bounds[:, 1].max(axis=0)
    return Rays.random(np.stack([lo, hi]), n, seed=seed)


def test_world_bounds_hold_every_instanced_triangle():
    inst = random_scene(30)
    flat = inst.flatten().corners.reshape(30, -1, 3)
    assert np.all(flat.min(axis=1) >= inst.world_bounds[:, 0] - 1e-5)
    assert np.all(flat.max(axis=1) <= inst.world_bounds[:, 1] + 1e-5)


@pytest.mark.parametrize("method", tlas.METHODS)
def test_instanced_traversal_matches_oracle_on_flattened_scene(method):
    inst = random_scene(25)
    assert (np.linalg.det(inst.transforms[:, :3, :3]) < 0).any()  # mirrored instances included
    t = tlas.build(inst, method)
    rays = scene_rays(inst)
    hits = tlas.intersect(t, rays)
    flat_hits, t_ref = oracle.intersect_brute(inst.flatten(), rays)
    assert oracle.agreement(hits, t_ref).all()
    # the packed ids name the same triangle as the flattened soup (ties aside)
    per = len(inst.blas[0].mesh)
    same_t = np.isclose(hits.t, t_ref, rtol=1e-6) & hits.hit
    flat_id = hits.inst[same_t] * per + hits.prim[same_t]
    assert np.mean(flat_id == flat_hits.prim[same_t]) > 0.99
    any_hits = tlas.intersect(t, rays, any_hit=True)
    assert np.array_equal(any_hits.hit, np.isfinite(t_ref))


def test_tlas_invariants():
    inst = random_scene(200, seed=3, mirror=False)
    for method in tlas.METHODS:
        t = tlas.build(inst, method)
        leaf = t.nodes["tri_count"] > 0
        assert np.array_equal(np.sort(t.inst_index), np.arange(len(inst)))
        # each leaf box holds its instances' world boxes; children inside parents
        first, count = (
            t.nodes["left_first"][leaf].astype(int),
            t.nodes["tri_count"][leaf].astype(int),
        )
        owner = np.repeat(np.flatnonzero(leaf), count)
        slots = np.repeat(first - (np.cumsum(count) - count), count) + np.arange(count.sum())
        wb = inst.world_bounds[t.inst_index[slots]]
        assert np.all(wb[:, 0] >= t.nodes["aabb_min"][owner] - 1e-4)
        assert np.all(wb[:, 1] <= t.nodes["aabb_max"][owner] + 1e-4)
        inner = np.flatnonzero(~leaf)
        inner = inner[inner != 1]
        kids = t.nodes["left_first"][inner].astype(int)
        for k in (kids, kids + 1):
            assert np.all(t.nodes["aabb_min"][k] >= t.nodes["aabb_min"][inner])
            assert np.all(t.nodes["aabb_max"][k] <= t.nodes["aabb_max"][inner])


def test_agglomerative_cost_is_close_to_binned():
    inst = random_scene(300, seed=5, mirror=False)
    agg, binned_cost = tlas.build(inst).sah_cost(), tlas.build(inst, "binned").sah_cost()
    assert agg <= 1.5 * binned_cost  # measured 1.1 to 1.3 (see the README)


def test_bit_split_follows_the_scene_and_overflow_is_an_error():
    inst = random_scene(3)  # 500 triangles: 9 bits
    assert tlas.prim_bits(inst) == 9
    assert tlas.split_bits(11_042, 19_332) == 15  # article 10 fits 15 + 17 bits
    assert tlas.split_bits(1 << 23, 500) == 9
    with pytest.raises(ValueError, match="do not fit"):
        tlas.split_bits((1 << 23) + 1, 500)
    with pytest.raises(ValueError, match="do not fit"):
        tlas.split_bits(1 << 23, 512)  # the last id would be the miss marker


def test_bad_transforms():
    tree = binned.build(mesh_named("article1"))
    with pytest.raises(ValueError, match="singular"):
        Instances.of(tree, np.diag([1.0, 0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="affine"):
        Instances.of(tree, np.ones((4, 4)))
    with pytest.raises(ValueError, match="NaN"):
        Instances.of(tree, np.full((4, 4), np.nan))


def test_warp_instanced_matches_numpy_and_oracle():
    pytest.importorskip("warp", reason="warp-lang is not installed")
    from bvhlab.backends import warp_trace

    inst = random_scene(25)
    t = tlas.build(inst)
    rays = scene_rays(inst)
    ref = tlas.intersect(t, rays)
    got = warp_trace.intersect_instanced(t, rays)
    _, t_ref = oracle.intersect_brute(inst.flatten(), rays)
    assert oracle.agreement(got, t_ref).all()
    assert np.mean(got.record["inst_prim"] == ref.record["inst_prim"]) > 0.99
    occluded = warp_trace.intersect_instanced(t, rays, any_hit=True).hit
    assert np.array_equal(occluded, np.isfinite(t_ref))


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
@pytest.mark.parametrize("intersection", ["watertight-conservative", "mt", "mt-conservative"])
def test_trace_takes_a_tlas_on_every_backend_with_counters(backend, intersection):
    if backend != "numpy":
        pytest.importorskip("warp", reason="warp-lang is not installed")
    from bvhlab.trace import trace

    inst = random_scene(25)
    t = tlas.build(inst)
    rays = scene_rays(inst)
    _, t_ref = oracle.intersect_brute(inst.flatten(), rays, intersection=intersection)
    hits = trace(t, rays, backend=backend, intersection=intersection, counters=True)
    assert oracle.agreement(hits, t_ref).all()
    assert hits.prim_bits == t.prim_bits
    # the counters: at least the TLAS root a ray enters, a triangle test for every hit
    assert hits.nodes_visited.shape == (len(rays),) and hits.tris_tested.shape == (len(rays),)
    assert np.all(hits.nodes_visited[hits.hit] >= 2) and np.all(hits.tris_tested[hits.hit] >= 1)


def test_an_empty_batch_of_rays_gives_empty_hits():
    """A renderer's last bounce may have no rays left: no error, no hits, both query kinds."""
    from bvhlab.core.shapes import quad

    top = tlas.build(Instances.of(binned.build(quad((0, 0, 0), (1, 0, 0), (0, 1, 0))), np.eye(4)))
    none = Rays(np.zeros((0, 3), np.float32), np.ones((0, 3), np.float32))
    for any_hit in (False, True):
        hits = tlas.intersect(top, none, any_hit=any_hit)
        assert len(hits) == 0 and hits.hit.shape == (0,)
