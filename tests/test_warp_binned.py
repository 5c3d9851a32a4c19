"""The warp binned SAH builder (:mod:`bvhlab.warp_binned`) against the numpy binned builder.

The kernels do the numpy builder's arithmetic in the same order and hand out node ids the same
way, so the claim tested here is the strongest one: the node array and ``tri_index`` are equal,
byte for byte (which makes the SAH costs equal, not merely within 1%). The small ``chunk`` runs
cut every node into several items, so the paths of big nodes (partial bins merged per node,
children's bounds merged per node) run on small meshes too.
"""

import numpy as np
import pytest
from builders_common import DEGENERATE, check_degenerate
from conftest import mesh_named, oracle_answers

pytest.importorskip("warp")

from bvhlab import binned, oracle, traverse, warp_binned  # noqa: E402
from bvhlab.backends import warp_binned as backend  # noqa: E402
from bvhlab.backends import warp_trace  # noqa: E402
from bvhlab.builders import build_bvh, options  # noqa: E402
from bvhlab.core.bvh import check, sah_cost  # noqa: E402
from bvhlab.core.mesh import Mesh  # noqa: E402

MESHES = ["bunny.obj", "spiky:2000", "icosphere:2000", "sphere:1500", "soup:3000"]


def assert_same_tree(tree, reference):
    assert tree.nodes.dtype == reference.nodes.dtype
    assert tree.nodes.tobytes() == reference.nodes.tobytes()
    assert np.array_equal(tree.tri_index, reference.tri_index)
    assert sah_cost(tree) == sah_cost(reference)


@pytest.mark.parametrize("name", MESHES)
def test_the_tree_is_the_numpy_binned_tree(name):
    mesh = mesh_named(name)
    tree = warp_binned.build(mesh)
    check(tree)
    assert tree.method == "binned-warp" and tree.params["backend"] == "warp-cpu"
    assert_same_tree(tree, binned.build(mesh))


@pytest.mark.parametrize(("bins", "rule"), [(2, "sah"), (4, "article3"), (32, "sah")])
def test_every_bin_count_and_rule_gives_the_numpy_tree(bins, rule):
    mesh = mesh_named("spiky:2000")
    tree = warp_binned.build(mesh, bins=bins, rule=rule)
    assert_same_tree(tree, binned.build(mesh, bins=bins, rule=rule))


@pytest.mark.parametrize(("chunk", "threads"), [(1, 1), (2, 1), (7, 1), (64, 2), (1000, 3)])
def test_items_and_threads_do_not_change_the_tree(chunk, threads):
    # chunks 1 and 2: nodes of two, three and four triangles are cut into items too (the merged
    # bins decide, not the few-triangle shortcuts)
    mesh = mesh_named("icosphere:2000")
    nodes, index, phases = backend.build_corners(
        mesh.corners, bins=8, c_trav=1.0, c_int=1.0, threads=threads, chunk=chunk, finish_slots=0
    )
    reference = binned.build(mesh)
    assert nodes.tobytes() == reference.nodes.tobytes()
    assert np.array_equal(index, reference.tri_index)
    if chunk < len(mesh):  # the root was cut into several items: the merge kernels ran
        assert phases["choose_multi"] >= 0 and phases["merge_child_bounds"] >= 0


@pytest.mark.parametrize("finish_slots", [0, 10**9])
def test_a_node_of_more_than_4096_slots_in_one_item_gives_the_numpy_tree(finish_slots):
    # bin_node hands its left count back as two floats (n // 4096, n % 4096): a root of 12,000
    # triangles in one item (level by level, and finished whole by one thread) splits into two
    # sides of more than 4,096
    mesh = mesh_named("sphere:12000")
    nodes, index, _ = backend.build_corners(mesh.corners, bins=8, c_trav=1.0, c_int=1.0,
                                            chunk=1 << 15, finish_slots=finish_slots)  # fmt: skip
    reference = binned.build(mesh)
    n_left = _first_slot(reference, reference.nodes[0]["left_first"] + 1)
    assert n_left > 4096 and len(mesh) - n_left > 4096
    assert nodes.tobytes() == reference.nodes.tobytes()
    assert np.array_equal(index, reference.tri_index)


def _first_slot(tree, node):
    """The first ``tri_index`` slot under ``node`` (leaves hold their triangles in leaf order)."""
    while not tree.nodes[node]["tri_count"]:  # a loop over tree depth
        node = tree.nodes[node]["left_first"]
    return int(tree.nodes[node]["left_first"])


def _levels_and_finish(phases):
    finished = [level for level in phases["per_level"] if level.get("finish")]
    return phases["levels"], len(phases["per_level"]) - len(finished), len(finished)


@pytest.mark.parametrize("name", ["icosphere:2000", "soup:3000", *sorted(DEGENERATE)])
def test_subtrees_finished_from_any_level_give_the_same_tree(name):
    # one thread builds each subtree depth first once no node of a level holds more than
    # finish_slots slots: from the root (a big finish_slots), from a middle level, from the
    # deepest levels (2 and 3 slots), or never (0); the ids it hands out are the level builder's
    mesh = DEGENERATE[name] if name in DEGENERATE else mesh_named(name)
    reference = binned.build(mesh)
    levels = None
    for finish_slots, threads in [(0, 1), (10**9, 1), (40, 2), (5, 3), (3, 1), (2, 2)]:
        nodes, index, phases = backend.build_corners(
            mesh.corners, bins=8, c_trav=1.0, c_int=1.0, threads=threads,
            finish_slots=finish_slots,
        )  # fmt: skip
        assert nodes.tobytes() == reference.nodes.tobytes(), finish_slots
        assert np.array_equal(index, reference.tri_index), finish_slots
        if len(mesh) == 1:  # no level to build
            continue
        total, level_by_level, finished = _levels_and_finish(phases)
        levels = total if levels is None else levels
        assert total == levels  # the same depth, however it was reached
        if finish_slots == 0:
            assert finished == 0 and level_by_level == total
        elif finish_slots >= len(mesh):
            assert finished == 1 and level_by_level == 0  # all of it in one thread
        else:
            assert finished <= 1


def test_a_level_of_too_many_subtrees_is_built_level_by_level(monkeypatch):
    mesh = mesh_named("icosphere:2000")
    monkeypatch.setattr(backend, "CPU_FINISH_SUBTREES", 3)
    nodes, index, phases = backend.build_corners(
        mesh.corners, bins=8, c_trav=1.0, c_int=1.0, finish_slots=100
    )
    finished = [level for level in phases["per_level"] if level.get("finish")]
    assert finished == [] and len(phases["per_level"]) == phases["levels"]
    assert nodes.tobytes() == binned.build(mesh).nodes.tobytes()
    # room for exactly the subtrees of the level where the nodes fit: the finish starts there
    monkeypatch.setattr(backend, "CPU_FINISH_SUBTREES", 1 << 16)
    _, _, free = backend.build_corners(
        mesh.corners, bins=8, c_trav=1.0, c_int=1.0, finish_slots=100
    )
    at = free["per_level"][-1]
    assert at["finish"] and at["nodes"] > 3
    monkeypatch.setattr(backend, "CPU_FINISH_SUBTREES", at["nodes"])
    _, _, capped = backend.build_corners(
        mesh.corners, bins=8, c_trav=1.0, c_int=1.0, finish_slots=100
    )
    assert capped["per_level"][-1] == {**at, "seconds": capped["per_level"][-1]["seconds"]}


def test_subtrees_finish_where_the_level_s_nodes_fit():
    mesh = mesh_named("icosphere:2000")
    counts = []
    _, _, phases = backend.build_corners(
        mesh.corners, bins=8, c_trav=1.0, c_int=1.0, finish_slots=0
    )
    _, _, finished = backend.build_corners(
        mesh.corners, bins=8, c_trav=1.0, c_int=1.0, finish_slots=100
    )
    counts = [level["nodes"] for level in phases["per_level"]]
    at = len(finished["per_level"]) - 1
    assert finished["per_level"][at]["finish"] and finished["per_level"][at]["nodes"] == counts[at]
    assert not any(level.get("finish") for level in finished["per_level"][:at])
    assert 0 < at < len(counts) - 1


def test_the_root_split_is_node_bins_choice():
    mesh = mesh_named("spiky:2000")
    root = binned.node_bins(mesh)
    tree = warp_binned.build(mesh)
    left = tree.nodes[tree.nodes[0]["left_first"]]
    assert root.split and tree.nodes[0]["tri_count"] == 0
    # the left child holds the triangles of bins 0 .. best_plane along best_axis
    assert int(root.n_left[root.best_axis, root.best_plane]) == _triangles_below(tree, left)


def _triangles_below(tree, node):
    """Triangles in the subtree of ``node`` (a record of ``tree.nodes``)."""
    stack, total = [node], 0
    while stack:  # a loop over the subtree's nodes: test code on a 2000-triangle mesh
        record = stack.pop()
        if record["tri_count"]:
            total += int(record["tri_count"])
        else:
            first = int(record["left_first"])
            stack += [tree.nodes[first], tree.nodes[first + 1]]
    return total


@pytest.mark.parametrize("name", ["spiky:2000", "icosphere:2000"])
def test_traversal_of_the_warp_tree_agrees_with_the_oracle(name):
    tree = warp_binned.build(mesh_named(name))
    for key, (rays, t_ref) in oracle_answers(name).items():
        assert oracle.agreement(traverse.intersect(tree, rays), t_ref).all(), key
        assert oracle.agreement(warp_trace.intersect(tree, rays), t_ref).all(), key


@pytest.mark.parametrize("threads", [1, 2])
def test_the_tree_owns_its_arrays_and_two_builds_share_nothing(threads):
    # the kernels write into numpy arrays that the tree takes over: each must own its memory,
    # sized to the tree (the node array is shrunk to the nodes in use), read-only, and a second
    # build must not write into the first tree's memory
    mesh = mesh_named("bunny.obj")
    first = warp_binned.build(mesh, threads=threads)
    saved = first.nodes.copy(), first.tri_index.copy()
    second = warp_binned.build(mesh, threads=threads)
    for tree in (first, second):
        for array in (tree.nodes, tree.tri_index):
            owner = array.base
            assert owner.flags.owndata and not owner.flags.writeable
            assert owner.nbytes == array.nbytes
            with pytest.raises(ValueError):
                array.flags.writeable = True
    assert not np.shares_memory(first.nodes, second.nodes)
    assert not np.shares_memory(first.tri_index, second.tri_index)
    assert first.nodes.tobytes() == saved[0].tobytes()
    assert np.array_equal(first.tri_index, saved[1])
    check(first)
    # handed over without a copy: the backend's arrays own their memory already
    corners = warp_binned._corner_rows(mesh)
    nodes, tri_index, _ = backend.build_corners(corners, bins=8, c_trav=1.0, c_int=1.0,
                                                threads=threads)  # fmt: skip
    for array in (nodes, tri_index):
        assert array.flags.owndata and array.flags.c_contiguous
    assert nodes.tobytes() == first.nodes.tobytes()


@pytest.mark.parametrize("name", sorted(DEGENERATE))
def test_degenerate_inputs_give_valid_numpy_trees(name):
    tree = check_degenerate(warp_binned.build, name)
    assert_same_tree(tree, binned.build(DEGENERATE[name]))


def test_flat_meshes_give_the_numpy_tree():
    rng = np.random.default_rng(5)
    corners = rng.uniform(-1, 1, (500, 3, 3))
    corners[..., 2] = 0.25  # every triangle in the plane z = 0.25
    mesh = Mesh.from_triangles(corners)
    tree = warp_binned.build(mesh)
    check(tree)
    assert_same_tree(tree, binned.build(mesh))


def _groups_mesh(size: int):
    # 96 groups of ``size`` triangles, each group far from the others, so that deep nodes hold
    # exactly the group: copies offset along one axis (the others flat), exact duplicates
    # (every axis flat), random triangles (every axis split), and boxes that meet at signed
    # zeros (-0.0 against +0.0)
    rng = np.random.default_rng(11 + size)
    base = rng.uniform(0.0, 1.0, (96, 3, 3)).astype(np.float32)
    kind = np.arange(96) % 5
    members = []
    for m in range(size):
        tri = base.copy()
        for axis in range(3):
            tri[kind == axis, :, axis] += 0.5 * m
        # kind 3: exact duplicates; kind 4: fresh random triangles
        tri[kind == 4] = rng.uniform(0.0, 1.0, (int((kind == 4).sum()), 3, 3))
        zeros = (np.arange(96) % 8) == 7
        tri[zeros, 0, 0] = -0.0 if m % 2 == 0 else 0.0
        members.append(tri)
    centres = 100.0 * np.stack(np.meshgrid(*[np.arange(5)] * 3), -1).reshape(-1, 3)[:96]
    corners = np.concatenate([tri + centres[:, None, :] for tri in members])
    zeros = np.tile((np.arange(96) % 8) == 7, size)
    corners[zeros, 0, 0] = np.concatenate(members)[zeros, 0, 0]  # keep the signed zeros
    return Mesh.from_triangles(corners.astype(np.float32))


@pytest.mark.parametrize("size", [2, 3, 4])
def test_nodes_of_a_few_triangles_split_as_the_bins_do(size):
    # nodes of two to four triangles take shortcuts past the bin rows: the same split, costs
    # and boxes as binning them
    mesh = _groups_mesh(size)
    for bins in (2, 3, 4, 8):  # 3: a node of three or four triangles has three bins
        tree = warp_binned.build(mesh, bins=bins)
        check(tree)
        assert_same_tree(tree, binned.build(mesh, bins=bins))


def test_the_registry_names_it():
    assert options("binned-warp") == ("bins", "rule", "backend", "threads")
    mesh = mesh_named("icosphere:2000")
    tree = build_bvh(mesh, "binned-warp", 4, threads=1)
    assert tree.params == {"bins": 4, "rule": "sah", "backend": "warp-cpu"}
    assert_same_tree(tree, binned.build(mesh, bins=4))


@pytest.mark.parametrize(
    "bad",
    [
        {"bins": 1},
        {"bins": 33},
        {"bins": 8.0},
        {"rule": "fast"},
        {"backend": "numpy"},
        {"threads": 0},
    ],  # fmt: skip
)
def test_bad_options_are_value_errors(bad):
    with pytest.raises(ValueError):
        warp_binned.build(mesh_named("article1"), **bad)


def test_the_kernels_power_of_two_scale_is_numpys():
    import warp as wp

    from bvhlab.build import power_of_two_scale
    from bvhlab.kernels import binned_build as kernels

    @wp.kernel
    def scales(x: wp.array(dtype=float), y: wp.array(dtype=float)):
        i = wp.tid()
        y[i] = kernels.pow2_scale(x[i])

    rng = np.random.default_rng(1)
    bits = rng.integers(0, 0x7F800000, 20000, dtype=np.int64).astype(np.uint32)
    edges = [0, -1, 1e-45, 3.4e38, 0.5, 1, 2, 0.49999997, 0.99999994, 2**-126, 2**-127, 2**127]
    x = np.concatenate([bits.view(np.float32), np.float32([*edges, np.inf])])
    x_dev = wp.array(x, dtype=float, device="cpu")
    y_dev = wp.zeros(len(x), dtype=float, device="cpu")
    wp.launch(scales, dim=len(x), inputs=[x_dev, y_dev], device="cpu")
    assert np.array_equal(y_dev.numpy(), power_of_two_scale(x))


@pytest.mark.skipif(not warp_trace.cuda_available(), reason="no CUDA device")
@pytest.mark.parametrize("name", ["spiky:2000", "icosphere:2000", "soup:3000"])
def test_cuda_builds_a_valid_tree_within_one_percent_of_the_numpy_cost(name):
    # The GPU compiler may fuse multiply-adds, so the tree need not be numpy's byte for byte; the
    # contract on CUDA is a valid tree whose SAH cost is within 1% of the numpy binned tree's.
    mesh = mesh_named(name)
    tree = warp_binned.build(mesh, backend="warp-cuda")
    check(tree)
    assert tree.params["backend"] == "warp-cuda"
    assert abs(sah_cost(tree) / sah_cost(binned.build(mesh)) - 1.0) < 0.01
    for key, (rays, t_ref) in oracle_answers(name).items():
        assert oracle.agreement(traverse.intersect(tree, rays), t_ref).all(), key


def test_the_sweeps_one_axis_at_a_time_give_the_lanes_answers():
    # plane_sweeps runs the three axes in vector lanes on the host and one after another on
    # CUDA: the CUDA branch, compiled here for the host, must give the same costs, axes and
    # planes bit for bit (ties between planes and axes, empty bins, flat axes, 2 to 32 bins)
    import warp as wp

    from bvhlab.kernels import binned_build as kernels

    lanes_branch = "#if defined(__clang__) && !defined(__CUDA_ARCH__)"
    assert kernels._SWEEPS.count(lanes_branch) == 1

    @wp.func_native(kernels._SWEEPS.replace(lanes_branch, "#if 0"))
    def sweeps_one_axis_at_a_time(
        cnt: kernels.BIN_COUNTS,
        blo: kernels.BIN_BOXES,
        bhi: kernels.BIN_BOXES,
        nb: int,
        flat: wp.vec3i,
        node_scale: float,
    ) -> wp.vec3: ...

    @wp.kernel
    def both_branches(
        cnt: wp.array(dtype=kernels.BIN_COUNTS),
        blo: wp.array(dtype=kernels.BIN_BOXES),
        bhi: wp.array(dtype=kernels.BIN_BOXES),
        nb: wp.array(dtype=int),
        flat: wp.array(dtype=wp.vec3i),
        lanes: wp.array(dtype=wp.vec3),
        one_axis: wp.array(dtype=wp.vec3),
    ):
        i = wp.tid()
        lanes[i] = kernels.plane_sweeps(cnt[i], blo[i], bhi[i], nb[i], flat[i], 0.5)
        one_axis[i] = sweeps_one_axis_at_a_time(cnt[i], blo[i], bhi[i], nb[i], flat[i], 0.5)

    rng = np.random.default_rng(3)
    size, rows = 3000, 3 * kernels.MAX_BINS
    counts = rng.integers(0, 3, (size, rows)).astype(np.int32)
    counts[rng.random((size, rows)) < 0.3] = 0
    # coarse coordinates, so equal areas and equal costs (ties) are common
    lo = rng.integers(0, 4, (size, rows, 4)).astype(np.float32)
    hi = lo + rng.integers(0, 3, (size, rows, 4)).astype(np.float32)
    lo[counts == 0], hi[counts == 0] = np.inf, -np.inf
    nb = rng.choice([2, 3, 4, 8, 16, 32], size).astype(np.int32)
    flat = (rng.random((size, 3)) < 0.2).astype(np.int32)
    arrays = [
        wp.array(counts, dtype=kernels.BIN_COUNTS, device="cpu"),
        wp.array(lo, dtype=kernels.BIN_BOXES, device="cpu"),
        wp.array(hi, dtype=kernels.BIN_BOXES, device="cpu"),
        wp.array(nb, dtype=int, device="cpu"),
        wp.array(flat, dtype=wp.vec3i, device="cpu"),
    ]
    lanes = wp.zeros(size, dtype=wp.vec3, device="cpu")
    one_axis = wp.zeros(size, dtype=wp.vec3, device="cpu")
    wp.launch(both_branches, dim=size, inputs=[*arrays, lanes, one_axis], device="cpu")
    lanes, one_axis = lanes.numpy(), one_axis.numpy()
    assert np.array_equal(lanes.view(np.uint32), one_axis.view(np.uint32))
    assert np.isfinite(lanes[:, 0]).mean() > 0.5  # most sets have a plane to choose
    assert len(np.unique(lanes[:, 1])) == 3 and (lanes[:, 2] > 0).any()


def test_the_native_binning_one_axis_at_a_time_gives_the_lanes_answers():
    # bin_node and bin_part bin a node's slots in vector lanes on the host and axis by axis on
    # CUDA: the CUDA branches, compiled here for the host, must give the same decision (cost,
    # axis, plane, left count, side boxes) and the same partial bins, bit for bit: coarse
    # coordinates (ties in bins and costs), flat axes, 2 to 32 bins, degenerate boxes
    import warp as wp

    from bvhlab.kernels import binned_build as kernels

    lanes_branch = "#if defined(__clang__) && !defined(__CUDA_ARCH__)"
    assert kernels._BIN_NODE.count(lanes_branch) == 2
    assert kernels._BIN_PART.count(lanes_branch) == 1

    @wp.func_native(kernels._BIN_NODE.replace(lanes_branch, "#if 0"))
    def bin_node_one_axis_at_a_time(
        slot_lo: wp.array(dtype=wp.vec3),
        slot_hi: wp.array(dtype=wp.vec3),
        first_slot: int,
        slots: int,
        c_lo: wp.vec3,
        up: wp.vec3,
        scale: wp.vec3,
        nb: int,
        flat: wp.vec3i,
        node_scale: float,
    ) -> kernels.BIN_NODE_OUT: ...

    # the packed minimum's fallback where the host compiler has no AVX (a compare and select)
    assert kernels._BIN_NODE.count("#if defined(__AVX__)") == 1

    @wp.func_native(kernels._BIN_NODE.replace("#if defined(__AVX__)", "#if 0"))
    def bin_node_without_avx(
        slot_lo: wp.array(dtype=wp.vec3),
        slot_hi: wp.array(dtype=wp.vec3),
        first_slot: int,
        slots: int,
        c_lo: wp.vec3,
        up: wp.vec3,
        scale: wp.vec3,
        nb: int,
        flat: wp.vec3i,
        node_scale: float,
    ) -> kernels.BIN_NODE_OUT: ...

    @wp.func_native(kernels._BIN_PART.replace(lanes_branch, "#if 0"))
    def bin_part_one_axis_at_a_time(
        slot_lo: wp.array(dtype=wp.vec3),
        slot_hi: wp.array(dtype=wp.vec3),
        first_slot: int,
        slots: int,
        c_lo: wp.vec3,
        up: wp.vec3,
        scale: wp.vec3,
        nb: int,
        part: int,
        part_cnt: wp.array(dtype=int),
        part_lo: wp.array(dtype=wp.vec3),
        part_hi: wp.array(dtype=wp.vec3),
    ) -> int: ...

    @wp.kernel
    def both_branches(
        slot_lo: wp.array(dtype=wp.vec3),
        slot_hi: wp.array(dtype=wp.vec3),
        first: wp.array(dtype=int),
        count: wp.array(dtype=int),
        nb: wp.array(dtype=int),
        cen_lo: wp.array(dtype=wp.vec3),
        cen_hi: wp.array(dtype=wp.vec3),
        lanes: wp.array(dtype=kernels.BIN_NODE_OUT),
        one_axis: wp.array(dtype=kernels.BIN_NODE_OUT),
        no_avx: wp.array(dtype=kernels.BIN_NODE_OUT),
        part_cnt: wp.array(dtype=int),
        part_lo: wp.array(dtype=wp.vec3),
        part_hi: wp.array(dtype=wp.vec3),
    ):
        i = wp.tid()
        c_lo = cen_lo[i]
        c_hi = cen_hi[i]
        u0 = kernels.bin_scale(c_lo[0], c_hi[0], nb[i])
        u1 = kernels.bin_scale(c_lo[1], c_hi[1], nb[i])
        u2 = kernels.bin_scale(c_lo[2], c_hi[2], nb[i])
        up = wp.vec3(u0[0], u1[0], u2[0])
        scale = wp.vec3(u0[1], u1[1], u2[1])
        flat = kernels.flat_axes(c_lo, c_hi)
        args_f, args_n = first[i], count[i]
        lanes[i] = kernels.bin_node_native(slot_lo, slot_hi, args_f, args_n, c_lo, up, scale,
                                           nb[i], flat, 0.25)  # fmt: skip
        one_axis[i] = bin_node_one_axis_at_a_time(slot_lo, slot_hi, args_f, args_n, c_lo, up,
                                                  scale, nb[i], flat, 0.25)  # fmt: skip
        no_avx[i] = bin_node_without_avx(slot_lo, slot_hi, args_f, args_n, c_lo, up, scale, nb[i],
                                         flat, 0.25)  # fmt: skip
        rows = 3 * kernels.MAXB
        kernels.bin_part_native(slot_lo, slot_hi, args_f, args_n, c_lo, up, scale, nb[i],
                                2 * i * rows, part_cnt, part_lo, part_hi)  # fmt: skip
        bin_part_one_axis_at_a_time(slot_lo, slot_hi, args_f, args_n, c_lo, up, scale, nb[i],
                                    (2 * i + 1) * rows, part_cnt, part_lo, part_hi)  # fmt: skip

    rng = np.random.default_rng(11)
    nodes = 1500
    count = rng.integers(5, 300, nodes).astype(np.int32)
    first = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int32)
    total = int(count.sum())
    lo = rng.integers(0, 6, (total, 3)).astype(np.float32)
    hi = lo + rng.integers(0, 3, (total, 3)).astype(np.float32)
    flat_node = rng.random((nodes, 3)) < 0.15  # every centre of the node on one plane
    node_of = np.repeat(np.arange(nodes), count)
    for axis in range(3):
        on_plane = flat_node[node_of, axis]
        lo[on_plane, axis], hi[on_plane, axis] = 2.0, 3.0
    centres = lo * np.float32(0.5) + hi * np.float32(0.5)
    cen_lo = np.minimum.reduceat(centres, first)
    cen_hi = np.maximum.reduceat(centres, first)
    nb = rng.choice([2, 3, 4, 5, 8, 16, 32], nodes).astype(np.int32)
    rows = 3 * kernels.MAX_BINS
    lanes = wp.zeros(nodes, dtype=kernels.BIN_NODE_OUT, device="cpu")
    one_axis = wp.zeros(nodes, dtype=kernels.BIN_NODE_OUT, device="cpu")
    no_avx = wp.zeros(nodes, dtype=kernels.BIN_NODE_OUT, device="cpu")
    part_cnt = wp.zeros(2 * nodes * rows, dtype=int, device="cpu")
    part_lo = wp.zeros(2 * nodes * rows, dtype=wp.vec3, device="cpu")
    part_hi = wp.zeros(2 * nodes * rows, dtype=wp.vec3, device="cpu")
    arrays = [wp.array(a, dtype=t, device="cpu") for a, t in (
        (lo, wp.vec3), (hi, wp.vec3), (first, int), (count, int), (nb, int), (cen_lo, wp.vec3),
        (cen_hi, wp.vec3))]  # fmt: skip
    wp.launch(both_branches, dim=nodes, inputs=[*arrays, lanes, one_axis, no_avx, part_cnt,
                                                part_lo, part_hi], device="cpu")  # fmt: skip
    lanes, one_axis, no_avx = lanes.numpy(), one_axis.numpy(), no_avx.numpy()
    assert np.array_equal(lanes.view(np.uint32), one_axis.view(np.uint32))
    assert np.array_equal(lanes.view(np.uint32), no_avx.view(np.uint32))
    n_left = lanes[:, 3].astype(np.int64) * 4096 + lanes[:, 16].astype(np.int64)
    assert ((n_left > 0) & (n_left < count)).mean() > 0.5  # most nodes have a plane
    assert len(np.unique(lanes[:, 1])) == 3
    for part in (part_cnt, part_lo, part_hi):
        both = part.numpy().reshape(nodes, 2, rows, -1)
        assert np.array_equal(both[:, 0].view(np.uint32), both[:, 1].view(np.uint32))
    # the partial bins hold every slot once per axis
    counts = part_cnt.numpy().reshape(nodes, 2, 3, kernels.MAX_BINS)[:, 0]
    used = np.arange(kernels.MAX_BINS)[None, None, :] < nb[:, None, None]
    assert np.array_equal((counts * used).sum(axis=2), np.repeat(count[:, None], 3, axis=1))
