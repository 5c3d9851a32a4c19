import numpy as np
import pytest
from conftest import SCENES, mesh_named, oracle_answers

warp = pytest.importorskip("warp")

from bvhlab import binned, gpu_build, oracle, tlas, traverse  # noqa: E402
from bvhlab.backends import warp_build, warp_trace  # noqa: E402
from bvhlab.build import MAX_LEAF_SIZE  # noqa: E402
from bvhlab.core.bvh import MAX_TREE_DEPTH, check, sah_cost  # noqa: E402
from bvhlab.scenes import hardcases, worlds  # noqa: E402

MESHES = [*SCENES, "armadillo.tri"]


@pytest.mark.parametrize("method", gpu_build.METHODS)
@pytest.mark.parametrize("name", MESHES)
def test_gpu_builders_make_valid_trees_that_agree_with_the_oracle(method, name):
    mesh = mesh_named(name)
    raw = getattr(gpu_build, method)(mesh, collapse=False)
    check(raw)
    assert len(raw.nodes) == 2 * len(mesh)  # one triangle a leaf, sibling pairs, the padding slot
    assert np.array_equal(np.sort(raw.tri_index), np.arange(len(mesh)))
    bvh = getattr(gpu_build, method)(mesh)  # leaves collapsed where the SAH cost says so
    check(bvh)
    assert bvh.params["collapse"] and not raw.params["collapse"]
    assert len(bvh.nodes) <= len(raw.nodes)
    assert bvh.nodes["tri_count"].max() <= MAX_LEAF_SIZE
    assert sah_cost(bvh) <= sah_cost(raw) * (1 + 1e-12)  # a collapse never raises the cost
    for key, (rays, t_ref) in oracle_answers(name).items():
        for tree in (raw, bvh):
            assert oracle.agreement(traverse.intersect(tree, rays), t_ref).all(), key
            assert oracle.agreement(warp_trace.intersect(tree, rays), t_ref).all(), key


def test_collapse_is_sah_optimal_over_whole_subtrees():
    mesh = mesh_named("armadillo.tri")
    raw = gpu_build.ploc(mesh, collapse=False)
    bvh = gpu_build.collapse_leaves(raw)
    assert bvh.device_phases == raw.device_phases and bvh.collapse_seconds > 0
    assert sah_cost(bvh) < 0.99 * sah_cost(raw)  # PLOC's one-triangle leaves lose about 2.5%
    # every leaf's triangles are one contiguous run, leaves in node order
    leaves = bvh.nodes[bvh.leaf_mask]
    assert np.array_equal(
        leaves["left_first"], np.cumsum(leaves["tri_count"]) - leaves["tri_count"]
    )
    # optimal: collapsing again changes nothing, and no leaf is worth splitting back
    again = gpu_build.collapse_leaves(bvh)
    assert np.array_equal(again.nodes, bvh.nodes)
    assert np.array_equal(again.tri_index, bvh.tri_index)


def test_collapse_works_on_multi_triangle_leaves():
    mesh = mesh_named("armadillo.tri")
    tree = binned.build(mesh, rule="article3")  # leaves of one or a few triangles
    bvh = gpu_build.collapse_leaves(tree)
    check(bvh)
    assert sah_cost(bvh) <= sah_cost(tree) * (1 + 1e-12)
    assert bvh.leaf_mask.sum() < tree.leaf_mask.sum()  # article 3's rule leaves some to merge
    rays, t_ref = next(iter(oracle_answers("armadillo.tri").values()))
    assert oracle.agreement(traverse.intersect(bvh, rays), t_ref).all()


def test_morton_order_is_the_interleaved_bits():
    rng = np.random.default_rng(3)
    lo = rng.random((500, 3)).astype(np.float32)
    hi = lo + 0.01
    nodes, order, _ = warp_build.build_boxes(lo, hi, "lbvh")
    # the kernel's arithmetic, in float32: centres, the grid over the centres, 10 bits an axis
    centre = np.float32(0.5) * (lo + hi)
    inv_extent = np.float32(1) / (centre.max(0) - centre.min(0))
    q = ((centre - centre.min(0)) * inv_extent * np.float32(1023)).astype(np.int64).clip(0, 1023)
    code = np.zeros(len(q), np.int64)
    for b in range(10):  # a loop over code bits
        code |= (
            ((q[:, 0] >> b) & 1) << (3 * b + 2)
            | ((q[:, 1] >> b) & 1) << (3 * b + 1)
            | ((q[:, 2] >> b) & 1) << (3 * b)
        )
    assert np.all(np.diff(code[order]) >= 0)


def test_ploc_is_close_to_binned_sah():
    mesh = mesh_named("armadillo.tri")
    # both under the package's cost model: binned-8 leaves of a few triangles, PLOC's collapsed
    # by the same leaf rule (measured 1.082; 1.111 without the collapse)
    ratio = sah_cost(gpu_build.ploc(mesh)) / sah_cost(binned.build(mesh, bins=8))
    assert ratio <= 1.1, ratio


def test_ploc_tlas_traces_like_the_others():
    inst = worlds.article6(0.3, mesh="icosphere:500", count=64)
    rays_from = tlas.build(inst, "binned")
    lo, hi = inst.world_bounds[:, 0].min(0), inst.world_bounds[:, 1].max(0)
    from bvhlab.core.rays import Rays

    rays = Rays.random(np.stack([lo, hi]), 2000, seed=4)
    expected = tlas.intersect(rays_from, rays)
    got = tlas.intersect(gpu_build.tlas(inst), rays)
    assert np.array_equal(got.hit, expected.hit)
    assert np.allclose(got.t[got.hit], expected.t[got.hit], rtol=1e-6)


def test_bad_arguments():
    with pytest.raises(ValueError, match="radius"):
        gpu_build.ploc("article1", radius=0)
    with pytest.raises(ValueError, match="run on"):
        gpu_build.lbvh("article1", backend="numpy")


def test_lbvh_one_pass_box_fit_writes_the_nodes_of_the_level_passes():
    # the CPU's one launch up from the leaves against the per-level passes and flatten (the
    # CUDA path): the same bytes, also where equal Morton codes leave only the tie-break
    rng = np.random.default_rng(4)
    for n, spread in ((2, 1.0), (3, 1.0), (37, 1.0), (700, 1.0), (300, 0.0)):
        centres = (rng.normal(size=(n, 3)) * spread).astype(np.float32)
        lo = warp.array(centres - 0.01, dtype=warp.vec3, device="cpu")
        size = 0.02 + spread * rng.random((n, 3), np.float32)  # spread 0: one box n times
        hi = warp.array(centres + size, dtype=warp.vec3, device="cpu")
        one = warp_build.build_on_device(lo, hi, "lbvh", one_pass=True)
        levels = warp_build.build_on_device(lo, hi, "lbvh", one_pass=False)
        assert one.nodes.numpy().tobytes() == levels.nodes.numpy().tobytes(), n
        assert np.array_equal(one.order.numpy(), levels.order.numpy())


@pytest.mark.skipif(not warp_trace.cuda_available(), reason="no CUDA device")
@pytest.mark.parametrize("method", gpu_build.METHODS)
def test_cuda_builds_the_same_tree_as_the_cpu(method):
    mesh = mesh_named("armadillo.tri")
    cpu = getattr(gpu_build, method)(mesh)
    gpu = getattr(gpu_build, method)(mesh, backend="warp-cuda")
    assert np.array_equal(cpu.tri_index, gpu.tri_index)
    assert np.array_equal(cpu.nodes, gpu.nodes)


@pytest.mark.parametrize("method", gpu_build.METHODS)
def test_collapse_on_the_hard_cases_keeps_the_hits(method):
    for case in hardcases.cases(quick=True):
        raw = getattr(gpu_build, method)(case.mesh, collapse=False)
        check(raw)  # within the traversal stack, also where float32 makes boxes coincide
        bvh = gpu_build.collapse_leaves(raw)
        assert bvh.depths().max() <= raw.depths().max(), case.name
        assert sah_cost(bvh) <= sah_cost(raw) * (1 + 1e-12), case.name
        check(bvh)
        _, t_ref = oracle.intersect_brute(case.mesh, case.rays)
        before = oracle.agreement(traverse.intersect(raw, case.rays), t_ref)
        after = oracle.agreement(traverse.intersect(bvh, case.rays), t_ref)
        assert np.array_equal(after, before), case.name


@pytest.mark.parametrize("method", gpu_build.METHODS)
def test_gpu_builders_on_the_builder_adversaries(method):
    # a mesh in one spot: every merged box ties, and PLOC's tie-break pairs neighbours up
    # (0, 1), (2, 3), ... (ties once went to the lowest index: a 19,999-deep chain)
    for name, mesh in hardcases.builder_cases(20_000).items():
        tree = getattr(gpu_build, method)(mesh)
        check(tree)
        assert tree.depths().max() < MAX_TREE_DEPTH, name
