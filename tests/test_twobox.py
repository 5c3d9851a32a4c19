"""The two-box layout (bvhlab.twobox) and its warp kernels (bvhlab.kernels.twobox): the same tree
as the binary one, the same hits bit for bit as the numpy reference, agreeing with the oracle."""

import contextlib

import numpy as np
import pytest
from conftest import SCENES, mesh_named, oracle_answers

from bvhlab import binned, oracle, traverse, twobox
from bvhlab.core.bvh import BVH, NODE_DTYPE
from bvhlab.core.intersection import INTERSECTIONS
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Rays

pytest.importorskip("warp", reason="warp-lang is not installed")
from bvhlab.backends import warp_trace, warp_twobox  # noqa: E402

# the scenes, and the shared meshes the wide layouts' and the any-hit tests read too
MESHES = [*SCENES, "armadillo.tri", "bunny.obj"]
_trees = {}


def tree(name):
    if name not in _trees:
        _trees[name] = binned.build(mesh_named(name))
    return _trees[name]


def test_each_node_holds_its_childrens_boxes_and_references():
    bvh = tree("spiky:2000")
    two = twobox.from_bvh(bvh)
    nodes, src = two.nodes, bvh.nodes
    interior = np.flatnonzero(src["tri_count"] == 0)
    interior = interior[interior != 1]  # node 1 is the unused padding node
    assert len(nodes) == len(interior)
    assert (two.root_ref, two.root_count) == (0, 0)
    np.testing.assert_array_equal(two.root_box[0], src["aabb_min"][0])
    # walk both layouts side by side from the root: same boxes, same leaves
    pairs = [(0, 0)]  # (two-box node, binary node)
    seen = 0
    while pairs:  # a loop over this small test tree's interior nodes
        k, b = pairs.pop()
        seen += 1
        for side, child in (("left", src["left_first"][b]), ("right", src["left_first"][b] + 1)):
            np.testing.assert_array_equal(nodes[f"{side}_min"][k], src["aabb_min"][child])
            np.testing.assert_array_equal(nodes[f"{side}_max"][k], src["aabb_max"][child])
            assert nodes[f"{side}_count"][k] == src["tri_count"][child]
            if src["tri_count"][child]:
                assert nodes[f"{side}_ref"][k] == src["left_first"][child]
            else:
                pairs.append((int(nodes[f"{side}_ref"][k]), int(child)))
    assert seen == len(nodes)
    # depth-first order: an interior left child is the next record
    inner_left = np.flatnonzero(nodes["left_count"] == 0)
    np.testing.assert_array_equal(nodes["left_ref"][inner_left], inner_left + 1)
    assert twobox.from_bvh(bvh) is two  # cached per tree
    twobox.check_structure(two)
    assert two.nodes.dtype.itemsize == 64 and not two.nodes.flags.writeable


def test_triangle_records_are_the_tests_inputs():
    bvh = tree("spiky:2000")
    two = twobox.from_bvh(bvh)
    tri = bvh.mesh.tri[bvh.tri_index]
    corners = two.arrays(watertight=True)["tris"]
    np.testing.assert_array_equal(corners[:, 1], tri["vertex1"])
    edges = two.arrays(watertight=False)["tris"]
    np.testing.assert_array_equal(edges[:, 0], tri["vertex0"])
    np.testing.assert_array_equal(edges[:, 2], tri["vertex2"] - tri["vertex0"])


def test_a_changed_node_is_refused_before_any_launch():
    two = twobox.from_bvh(tree("spiky:2000"))
    with pytest.raises(AttributeError, match="read-only"):
        two.nodes = two.nodes.copy()
    assert not two.nodes.flags.writeable
    nodes = two.nodes.copy()
    nodes["right_ref"][3] = len(nodes) + 5
    bad = twobox.TwoBoxBVH(two.bvh, nodes, two.root_ref, two.root_count)
    with pytest.raises(ValueError, match="node 3: right_ref"):
        twobox.check_structure(bad)
    with pytest.raises(ValueError, match="node 3"):
        warp_twobox.intersect(bad, Rays([[0, 0, 5]], [[0, 0, -1]]))
    with pytest.raises(ValueError, match="TwoBoxBVH"):
        warp_twobox.intersect(two.bvh, Rays([[0, 0, 5]], [[0, 0, -1]]))
    # the same nodes, handed over from outside: checked once, then launched
    good = twobox.TwoBoxBVH(two.bvh, two.nodes.copy(), two.root_ref, two.root_count)
    rays = Rays.random(two.mesh.bounds, 50, seed=3)
    ref = warp_twobox.intersect(two, rays)
    assert np.array_equal(warp_twobox.intersect(good, rays).record, ref.record)


@pytest.mark.parametrize("name", MESHES)
def test_warp_cpu_equals_the_binary_kernel_and_oracle(name):
    # the 32-byte layout's kernel is bit for bit numpy's (test_kernels); the numpy reference
    # itself is compared below on the small scenes
    bvh = tree(name)
    two = twobox.from_bvh(bvh)
    for key, (rays, t_ref) in oracle_answers(name).items():
        for intersection in ("watertight-conservative", "mt"):
            for order in traverse.ORDERS:
                opts = dict(intersection=intersection, order=order, counters=True)
                ref = warp_trace.intersect(bvh, rays, **opts)
                got = warp_twobox.intersect(two, rays, **opts)
                where = f"{name}/{key}/{intersection}/{order}"
                assert np.array_equal(got.record, ref.record), where
                assert np.array_equal(got.nodes_visited, ref.nodes_visited), where
                assert np.array_equal(got.tris_tested, ref.tris_tested), where
        got = warp_twobox.intersect(two, rays)
        assert oracle.agreement(got, t_ref).all(), f"{name}/{key}"


@pytest.mark.parametrize("name", SCENES)
def test_warp_cpu_equals_numpy(name):
    bvh = tree(name)
    two = twobox.from_bvh(bvh)
    for key, (rays, _) in oracle_answers(name).items():
        for order in traverse.ORDERS:
            ref = traverse.intersect(bvh, rays, order=order, counters=True)
            got = warp_twobox.intersect(two, rays, order=order, counters=True)
            assert np.array_equal(got.record, ref.record), f"{name}/{key}/{order}"
            assert np.array_equal(got.nodes_visited, ref.nodes_visited), f"{name}/{key}/{order}"


@pytest.mark.parametrize("name", list(INTERSECTIONS))
def test_every_variant_is_bit_identical_to_numpy(name):
    bvh = tree("spiky:2000")
    two = twobox.from_bvh(bvh)
    for key, (rays, _) in oracle_answers("spiky:2000").items():
        ref = traverse.intersect(bvh, rays, intersection=name, counters=True)
        got = warp_twobox.intersect(two, rays, intersection=name, counters=True)
        assert np.array_equal(got.record, ref.record), key
        assert np.array_equal(got.nodes_visited, ref.nodes_visited), key
        # the numpy path of the layout is the binary tree's traversal
        assert np.array_equal(twobox.intersect(two, rays, intersection=name).record, ref.record)


def test_any_hit_matches_reference():
    bvh = tree("bunny.obj")
    two = twobox.from_bvh(bvh)
    for key, (rays, t_ref) in oracle_answers("bunny.obj").items():
        ref = traverse.intersect(bvh, rays, any_hit=True)
        got = warp_twobox.intersect(two, rays, any_hit=True)
        assert np.array_equal(got.record, ref.record), key
        assert np.array_equal(got.hit, np.isfinite(t_ref)), key


def test_a_root_leaf_needs_no_node():
    mesh = Mesh.from_triangles(
        [[[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 0, 1], [1, 0, 1], [0, 1, 1]]]
    )
    nodes = np.zeros(1, NODE_DTYPE)
    lo, hi = mesh.bounds
    nodes["aabb_min"], nodes["aabb_max"] = lo, hi
    nodes["left_first"], nodes["tri_count"] = 0, 2
    bvh = BVH(mesh, nodes, np.arange(2, dtype=np.uint32), "one leaf")
    two = twobox.from_bvh(bvh)
    assert len(two.nodes) == 0 and (two.root_ref, two.root_count) == (0, 2)
    rays = Rays([[0.2, 0.2, 5], [0.2, 0.2, -5], [3, 3, 5]], [[0, 0, -1], [0, 0, 1], [0, 0, -1]])
    got = warp_twobox.intersect(two, rays, counters=True)
    ref = traverse.intersect(bvh, rays, counters=True)
    assert np.array_equal(got.record, ref.record)
    np.testing.assert_array_equal(got.t, [4, 5, np.inf])
    np.testing.assert_array_equal(got.prim, [1, 0, -1])


def _packed_kernel(watertight):
    """A kernel running the packed leaf test and the scalar one on the same leaf for ray i
    (the leaf ``[first, first + count)``, the hit state ``t_best``, ``found``), writing both
    results as (t, u, v, slot)."""
    import warp as wp

    from bvhlab.kernels import twobox as k

    Tri = k.TriCorners if watertight else k.TriEdges

    def run(
        tris: wp.array(dtype=Tri),
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        counts: wp.array(dtype=int),
        t_bests: wp.array(dtype=float),
        found: wp.array(dtype=int),
        det_epsilon: float,
        two_sided: int,
        packed: wp.array(dtype=wp.vec4),
        scalar: wp.array(dtype=wp.vec4),
    ):
        i = wp.tid()
        o, d, n, t_best, f = origins[i], directions[i], counts[i], t_bests[i], found[i]
        if wp.static(watertight):
            t, u, v, slot = k.leaf_watertight_packed(tris, 1, n, o, d, 0.0, t_best, f)
            packed[i] = wp.vec4(t, u, v, float(slot))
            t, u, v, slot = k.leaf_watertight(tris, 1, n, o, d, 0.0, t_best, f)
            scalar[i] = wp.vec4(t, u, v, float(slot))
        else:
            t, u, v, slot = k.leaf_moller_packed(
                tris, 1, n, o, d, 0.0, det_epsilon, two_sided, t_best, f
            )
            packed[i] = wp.vec4(t, u, v, float(slot))
            t, u, v, slot = k.leaf_moller(tris, 1, n, o, d, 0.0, det_epsilon, two_sided, t_best, f)
            scalar[i] = wp.vec4(t, u, v, float(slot))

    return wp.kernel(run, module=f"test_twobox_packed_{watertight}")


@pytest.mark.parametrize("name", list(INTERSECTIONS))
def test_the_packed_leaf_tests_are_the_scalar_ones_bit_for_bit(name):
    # four triangles at a time, a short last group's spare lanes masked: stacked triangles,
    # some repeated (ties at one distance: the first in slot order wins), one edge-on, one
    # wound the other way, leaves of 1 to 11 triangles, hit from both sides, grazing the
    # edge y = 0 and missing, with and without a hit found before (t_best, found)
    import warp as wp

    from bvhlab.core.intersection import intersection_named
    from bvhlab.kernels.twobox import TriCorners, TriEdges

    var = intersection_named(name)
    rng = np.random.default_rng(4)
    heights = np.array([0.0, 0.5, 0.5, 1.0, 1.5, 2.0, 2.0, 2.5, 3.0, 3.5, 4.0])
    tris = np.repeat(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])[None], 12, 0)
    tris[1:, :, 2] = heights[:, None]  # slot 0 lies before the leaf (first = 1)
    tris[5] = [[0.0, 0.0, 1.5], [1.0, 0.0, 1.5], [0.0, 0.0, 2.5]]  # edge-on to the z rays
    tris[9] = tris[9][::-1]  # the other winding
    tris[1:] = tris[1:][rng.permutation(11)]
    tris = tris.astype(np.float32)
    n = 2000
    xy = rng.uniform(-0.2, 1.2, (n, 2))
    xy[:300, 1] = 0.0  # on the edge y = 0
    up = rng.random(n) < 0.5
    origins = np.column_stack([xy, np.where(up, -1.0, 5.0)]).astype(np.float32)
    directions = np.column_stack([rng.normal(0, 0.05, (n, 2)), np.where(up, 1.0, -1.0)])
    directions = directions.astype(np.float32)
    counts = rng.integers(1, 12, n)
    t_bests = np.where(rng.random(n) < 0.3, rng.uniform(0.5, 6.0, n), np.inf).astype(np.float32)
    found = (np.isfinite(t_bests) & (rng.random(n) < 0.5)).astype(np.int64)
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    if var.watertight:
        records, Tri = np.stack([a, b, c], axis=1).reshape(-1, 9), TriCorners
    else:
        records, Tri = np.stack([a, b - a, c - a], axis=1).reshape(-1, 9), TriEdges
    records = np.ascontiguousarray(records).view(Tri.numpy_dtype())[:, 0]
    out = [wp.zeros(n, dtype=wp.vec4, device="cpu") for _ in range(2)]
    wp.launch(
        _packed_kernel(bool(var.watertight)),
        dim=n,
        inputs=[
            wp.array(records, dtype=Tri, device="cpu"),
            wp.array(origins, dtype=wp.vec3, device="cpu"),
            wp.array(directions, dtype=wp.vec3, device="cpu"),
            wp.array(counts, dtype=int, device="cpu"),
            wp.array(t_bests, dtype=float, device="cpu"),
            wp.array(found, dtype=int, device="cpu"),
            float(var.det_epsilon),
            int(var.two_sided),
            *out,
        ],
        device="cpu",
    )
    packed, scalar = (o.numpy() for o in out)
    hit = scalar[:, 3] >= 0
    assert 0.2 < hit.mean() < 0.9  # hits and misses
    assert (hit & (counts > 8)).sum() > 50  # hits in the last group of long leaves
    assert np.array_equal(packed.view(np.uint32), scalar.view(np.uint32))


def test_threads_are_bit_identical_to_one_launch(monkeypatch):
    two = twobox.from_bvh(tree("armadillo.tri"))
    rays = Rays.looking_at(two.mesh.bounds, 96, 96)
    monkeypatch.setattr(warp_trace, "CPU_CHUNK", 1000)
    one = warp_twobox.intersect(two, rays, threads=1)
    many = warp_twobox.intersect(two, rays, threads=4)
    assert np.array_equal(one.record, many.record)


@pytest.mark.skipif(not warp_trace.cuda_available(), reason="no CUDA device")
@pytest.mark.parametrize("name", ["spiky:2000", "armadillo.tri"])
def test_cuda_agrees_with_the_oracle_and_counts_the_cpu_kernels_visits(name):
    # the GPU compiler may fuse multiply-adds, so hits need not be the CPU's bit for bit; the
    # contract on CUDA is agreement with the float64 oracle, and the same tree walked
    bvh = tree(name)
    two = twobox.from_bvh(bvh)
    for key, (rays, t_ref) in oracle_answers(name).items():
        got = warp_twobox.intersect(two, rays, backend="warp-cuda", counters=True)
        assert oracle.agreement(got, t_ref).all(), f"{name}/{key}"
        ref = warp_twobox.intersect(two, rays, backend="warp-cpu", counters=True)
        # a rounding difference may send a grazing ray one node further; nearly all agree
        assert (got.nodes_visited == ref.nodes_visited).mean() >= 0.99, f"{name}/{key}"


def test_the_fused_slab_test_of_the_benchmark_traverses_the_tree():
    # benchmarks/twobox_fused.py prices the exact slab test against tinybvh's: its fused kernel
    # must be a working traversal (bunny's rays, near the world's origin: the closest hits of
    # the exact kernel), and it is an experiment that only octant walks compile
    from bvhlab.kernels import twobox as kernels

    with pytest.raises(ValueError, match="per octant"):
        kernels.make_closest_hit(False, SPECIALISE=False, SLAB="fused")
    two = twobox.from_bvh(tree("bunny.obj"))
    fused_kernel = kernels.closest_hit_kernel(False, "fused")
    hits = 0
    for key, (rays, _) in oracle_answers("bunny.obj").items():
        exact = warp_twobox.TwoBoxLaunch(two, rays, backend="warp-cpu", intersection="mt")
        fused = warp_twobox.TwoBoxLaunch(two, rays, backend="warp-cpu", intersection="mt")
        fused.kernel = fused_kernel
        exact(1)
        fused(1)
        a, b = exact.result(), fused.result()
        hits += int(np.isfinite(a.t).sum())
        assert np.array_equal(a.prim, b.prim) and np.allclose(a.t, b.t, rtol=1e-5), key
    assert hits > 1000  # the sets hit the bunny


# --- the bounded slab test (slab="bounded") ---------------------------------------------------

_box_tests = {}


def box_test_kernel(slab):
    """A kernel that runs one slab test of the two-box kernels (``"bounded"`` or ``"fused"``,
    each compiled per octant, the ray's constants as the closest-hit kernel computes them) on
    ray i and box i: the entry distance or inf."""
    import warp as wp

    from bvhlab.kernels import twobox as k

    if slab in _box_tests:
        return _box_tests[slab]
    module = f"test_twobox_box_test_{slab}"
    enters = [k.make_fma_enter_box(octant, module) for octant in range(8)]

    def run(
        origins: wp.array(dtype=wp.vec3),
        directions: wp.array(dtype=wp.vec3),
        box_min: wp.array(dtype=wp.vec3),
        box_max: wp.array(dtype=wp.vec3),
        root_min: wp.vec3,
        root_max: wp.vec3,
        t_min: float,
        t_best: float,
        out: wp.array(dtype=float),
    ):
        i = wp.tid()
        origin = origins[i]
        d = directions[i]
        inv = wp.vec3(1.0 / d[0], 1.0 / d[1], 1.0 / d[2])
        negative = wp.vec3i(int(inv[0] < 0.0), int(inv[1] < 0.0), int(inv[2] < 0.0))
        choice = negative[0] + 2 * negative[1] + 4 * negative[2]
        near = wp.cw_mul(origin, inv)
        far = near
        if wp.static(slab == "bounded"):
            usable = int(0)  # noqa: UP018 (warp declares the variable)
            near, far, usable = k.bounded_offsets(origin, inv, root_min, root_max)
        result = float(k.NO_HIT)
        for octant in range(8):
            if choice == octant:
                result = wp.static(enters[octant])(
                    near, far, inv, negative, box_min[i], box_max[i], 1.0, t_min, t_best
                )
        out[i] = result

    _box_tests[slab] = wp.kernel(run, module=module)
    return _box_tests[slab]


def grazing_rays_and_boxes(n, where, seed=0):
    """n rays from far away (up to ``where`` * 30 from the world's origin) aimed at points
    near an edge of box i (boxes around ``where``, 1e-5 to 1e-2 of ``where`` wide): float32
    origins, directions and corners, all of size >= 1, so float64 differences are exact."""
    rng = np.random.default_rng(seed)
    centre = where * (1 + rng.random((n, 3)))
    size = where * 10.0 ** rng.uniform(-5, -2, (n, 3))
    lo = (centre - size / 2).astype(np.float32)
    hi = (centre + size / 2).astype(np.float32)
    lo64, hi64 = lo.astype(np.float64), hi.astype(np.float64)
    target = lo64 + rng.random((n, 3)) * (hi64 - lo64)
    # on an edge: two coordinates at a face each, nudged in or out by 1e-9 to 1e-1 of the box
    rows = np.arange(n)
    a = rng.integers(0, 3, n)
    b = (a + 1 + rng.integers(0, 2, n)) % 3
    for axis in (a, b):  # two axes
        side = rng.integers(0, 2, n).astype(bool)
        face = np.where(side, hi64[rows, axis], lo64[rows, axis])
        nudge = rng.choice([-1, 1], n) * 10.0 ** rng.uniform(-9, -1, n)
        nudge *= hi64[rows, axis] - lo64[rows, axis]
        target[rows, axis] = face + nudge
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    distance = where * 10.0 ** rng.uniform(-1, 1.5, n)
    origins = (target - direction * distance[:, None]).astype(np.float32)
    directions = (direction * 10.0 ** rng.uniform(-1, 1, n)[:, None]).astype(np.float32)
    return origins, directions, lo, hi


def exact_entry(origins, directions, lo, hi, t_min, t_best):
    """(entered, gap): whether the real ray enters box i within [t_min, t_best] (float64:
    the differences are exact, one rounding a quotient) and the signed gap, the interval's
    end minus its start (negative: a miss), for the margin checks."""
    o, d = origins.astype(np.float64), directions.astype(np.float64)
    t0 = (lo.astype(np.float64) - o) / d
    t1 = (hi.astype(np.float64) - o) / d
    start = np.maximum(np.minimum(t0, t1).max(axis=1), t_min)
    end = np.minimum(np.maximum(t0, t1).min(axis=1), t_best)
    return start <= end, end - start, start


@pytest.mark.parametrize("where", [1e3, 1e5])
def test_the_bounded_slab_test_never_culls_a_box_the_ray_enters(where):
    # rays from far from the world's origin that graze an edge of a box: the real ray (float64,
    # exact enough here) enters about half of the boxes by less than float32's rounding of
    # origin * inv; the bounded test keeps every one it enters and culls those it misses by
    # more than its pad; tinybvh's fused test, without the pad, culls some it enters
    import warp as wp

    n = 20_000
    origins, directions, lo, hi = grazing_rays_and_boxes(n, where)
    root_min = np.minimum(lo.min(axis=0), 0).astype(np.float32)
    root_max = hi.max(axis=0).astype(np.float32)
    out = {}
    for slab in ("bounded", "fused"):
        result = wp.zeros(n, dtype=float, device="cpu")
        wp.launch(
            box_test_kernel(slab),
            dim=n,
            inputs=[
                wp.array(origins, dtype=wp.vec3, device="cpu"),
                wp.array(directions, dtype=wp.vec3, device="cpu"),
                wp.array(lo, dtype=wp.vec3, device="cpu"),
                wp.array(hi, dtype=wp.vec3, device="cpu"),
                wp.vec3(*root_min.tolist()),
                wp.vec3(*root_max.tolist()),
                0.0,
                float("inf"),
                result,
            ],
            device="cpu",
        )
        out[slab] = result.numpy() < np.inf
    entered, gap, start = exact_entry(origins, directions, lo, hi, 0.0, np.inf)
    scale = np.abs(start) + 1.0
    sure_in = entered & (gap > 1e-12 * scale)
    assert 0.2 < sure_in.mean() < 0.8  # the rays graze: many enter, many miss
    assert out["bounded"][sure_in].all()
    assert not out["fused"][sure_in].all()  # the set is hard: without the pad, boxes are lost
    # the pad is small: a miss by more than 16 units in the last place of the larger of the
    # origin and the scene's extent, in t, is culled
    o64, inv64 = origins.astype(np.float64), 1 / directions.astype(np.float64)
    extent = np.maximum(np.abs(root_min), np.abs(root_max)).astype(np.float64)
    pad = 2.0**-20 * (np.abs(o64 * inv64) + extent * np.abs(inv64)).max(axis=1)
    sure_out = ~entered & (-gap > pad)
    assert sure_out.mean() > 0.05
    assert not out["bounded"][sure_out].any()


@pytest.mark.parametrize("name", MESHES)
def test_the_bounded_slab_test_agrees_with_the_oracle_and_the_exact_test(name):
    # near the world's origin the widening is a few units in the last place: the conservative
    # variant's hits are the exact test's, bit for bit; the bounded walk drops a popped child
    # entered beyond the hit found since its push, so it visits fewer nodes in all (the pad
    # may let a few more in); with Möller–Trumbore (whose exact walk is not conservative) the
    # bounded walk agrees with the oracle on these sets wherever the exact walk does (not a
    # guarantee: float32 Möller–Trumbore can report a false hit in a box the exact walk culls)
    two = twobox.from_bvh(tree(name))
    visits = {"exact": 0, "bounded": 0}
    for key, (rays, t_ref) in oracle_answers(name).items():
        for order in traverse.ORDERS:
            opts = dict(order=order, counters=True)
            exact = warp_twobox.intersect(two, rays, **opts)
            got = warp_twobox.intersect(two, rays, slab="bounded", **opts)
            where = f"{name}/{key}/{order}"
            assert np.array_equal(got.record, exact.record), where
            assert oracle.agreement(got, t_ref).all(), where
            assert got.nodes_visited.sum() <= 1.02 * exact.nodes_visited.sum(), where
            visits["exact"] += int(exact.nodes_visited.sum())
            visits["bounded"] += int(got.nodes_visited.sum())
        exact = warp_twobox.intersect(two, rays, intersection="mt")
        got = warp_twobox.intersect(two, rays, slab="bounded", intersection="mt")
        agree = oracle.agreement(got, t_ref)
        assert agree[oracle.agreement(exact, t_ref)].all(), f"{name}/{key}/mt"
    assert visits["bounded"] < visits["exact"], visits


def test_the_bounded_slab_test_loses_no_hit_far_from_the_origin():
    # closed spheres from 1e3 to 1e7 away from the world's origin, rays aimed at their edges:
    # every ray must hit; tinybvh's fused test (without the pad) loses some of them
    from bvhlab.kernels import twobox as kernels
    from bvhlab.scenes import hardcases

    lost = {"bounded": 0, "fused": 0}
    for offset in (1e3, 1e5, 1e7):
        with pytest.warns(Warning) if offset > 1e3 else contextlib.nullcontext():
            case = hardcases.closed_mesh_case("edges", offset=offset, n=4000)
        two = twobox.from_bvh(binned.build(case.mesh))
        t_ref = oracle.intersect_brute(case.mesh, case.rays)[1]
        must = np.isfinite(t_ref) if case.must_hit is None else case.must_hit
        got = warp_twobox.intersect(two, case.rays, slab="bounded")
        assert oracle.agreement(got, t_ref).all(), offset
        lost["bounded"] += int((must & ~got.hit).sum())
        fused = warp_twobox.TwoBoxLaunch(two, case.rays)
        fused.kernel = kernels.closest_hit_kernel(True, "fused")
        lost["fused"] += int((must & ~fused(1).result().hit).sum())
    assert lost["bounded"] == 0
    assert lost["fused"] > 0, lost  # the case is hard


def test_rays_the_bounded_test_cannot_take_walk_the_exact_test():
    # a direction component 0 makes origin * inv infinite or NaN: such rays take the exact
    # walk, with its hits and its visits (the fused test would let every box in)
    from bvhlab.scenes import hardcases

    case = hardcases.axis_parallel_case(n=2000)
    assert (case.rays.directions == 0).any(axis=1).mean() > 0.9
    two = twobox.from_bvh(binned.build(case.mesh))
    exact = warp_twobox.intersect(two, case.rays, counters=True)
    got = warp_twobox.intersect(two, case.rays, slab="bounded", counters=True)
    assert np.array_equal(got.record, exact.record)
    assert np.array_equal(got.nodes_visited, exact.nodes_visited)


def test_an_unknown_slab_test_is_refused():
    two = twobox.from_bvh(tree("spiky:2000"))
    rays = Rays([[0, 0, 5]], [[0, 0, -1]])
    with pytest.raises(ValueError, match="unknown slab test 'fast'; choose from exact, bounded"):
        warp_twobox.intersect(two, rays, slab="fast")
    with pytest.raises(ValueError, match="fused"):
        warp_twobox.intersect(two, rays, slab="fused")  # the benchmark's experiment only


@pytest.mark.skipif(not warp_trace.cuda_available(), reason="no CUDA device")
@pytest.mark.parametrize("name", ["spiky:2000", "armadillo.tri"])
def test_cuda_with_the_bounded_slab_test_agrees_with_the_oracle(name):
    # the bounded test's fused multiply-adds are __fmaf_rn on a GPU, the host's fmaf on the CPU:
    # the same roundings, so the same boxes pass; the triangle tests may be fused differently
    two = twobox.from_bvh(tree(name))
    for key, (rays, t_ref) in oracle_answers(name).items():
        got = warp_twobox.intersect(two, rays, backend="warp-cuda", slab="bounded", counters=True)
        assert oracle.agreement(got, t_ref).all(), f"{name}/{key}"
        ref = warp_twobox.intersect(two, rays, backend="warp-cpu", slab="bounded", counters=True)
        assert (got.nodes_visited == ref.nodes_visited).mean() >= 0.99, f"{name}/{key}"
