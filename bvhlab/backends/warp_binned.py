"""Glue for the warp binned SAH builder (:mod:`bvhlab.warp_binned`): device arrays and the launch
sequence of :mod:`bvhlab.kernels.binned_build`, one round of launches per tree level.

Everything stays on the device between levels. Per level the host reads back one small vector
(five int32: the next level's split nodes, nodes, slots, items and multi-item items), which sets
the next launches' sizes and the next free node id.

warp runs a CPU launch on one thread, and its CPU atomics are plain read-modify-writes; the
kernels use no atomics and each thread writes only what its own item or node owns, so on
``"warp-cpu"`` every launch is cut into ``threads`` pieces that run side by side on a thread pool
(warp releases the GIL during a launch); the tree does not depend on the number of threads.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from bvhlab.backends.warp_trace import _warp, device_name
from bvhlab.core.bvh import MAX_TREE_DEPTH, NODE_DTYPE, ROOT
from bvhlab.core.parallel import resolve_threads

#: The most bins per axis: each thread holds its bins in registers or on its stack
#: (:data:`bvhlab.kernels.binned_build.MAX_BINS`).
MAX_BINS = 32
#: Slots per item on the CPU: big enough that per-item overhead vanishes, small enough that the
#: root's items spread over the threads.
CPU_CHUNK = 1 << 15
#: Slots per item on CUDA: one thread per item, so many small items keep the GPU busy.
CUDA_CHUNK = 256
#: The most items one CPU thread of the bin pass takes in a row: its bin rows are set up once
#: for all of them (deep levels have hundreds of thousands of nodes of a few triangles).
CPU_ITEMS_PER_THREAD = 32
#: On the CPU, once no node of a level holds more slots than this, each node's whole subtree is
#: built by one thread, depth first (:func:`bvhlab.kernels.binned_build.finish_subtrees`): a
#: subtree's slots then stay in that core's caches, and the deep levels' many small nodes cost
#: no round of launches each. Off on CUDA, whose threads want many small pieces of work.
CPU_FINISH_SLOTS = 4096
#: The most subtrees one finishing launch takes: each keeps a split count per depth (64 levels),
#: so a level of more nodes is built level by level instead (a mesh whose nodes all fit only deep
#: in the tree would otherwise need hundreds of megabytes of counts).
CPU_FINISH_SUBTREES = 1 << 16
#: Pieces per pool thread for the subtree launch: subtrees differ in size, and more pieces than
#: threads let a thread that finishes early take the next piece.
FINISH_PIECES_PER_THREAD = 16


def _items_per_thread(items: int, threads: int) -> int:
    """Items per kernel thread of the CPU bin pass: at most :data:`CPU_ITEMS_PER_THREAD`, and
    few enough that the launch still splits into several pieces for each pool thread."""
    return max(1, min(CPU_ITEMS_PER_THREAD, items // (8 * threads)))


def _alias(wp, array: np.ndarray, dtype, size: int | None = None):
    """A warp CPU array of ``size`` (default ``len(array)``) elements of ``dtype`` over
    ``array``'s memory (no copy; the caller keeps ``array`` alive for as long as the alias is
    used)."""
    size = len(array) if size is None else size
    assert size * wp.types.type_size_in_bytes(dtype) <= array.nbytes and array.flags.c_contiguous
    return wp.array(ptr=array.ctypes.data, dtype=dtype, shape=(size,), device="cpu")


def _kernels():
    from bvhlab.kernels import binned_build as kernels

    assert kernels.MAX_BINS == MAX_BINS
    return kernels


class _Launcher:
    """``launch(kernel, dim, inputs)``: one launch, or ``threads`` pieces on a pool (CPU)."""

    def __init__(self, wp, device, threads: int):
        self.wp, self.device, self.threads = wp, device, threads
        self.pool = ThreadPoolExecutor(threads) if threads > 1 else None
        self.seconds: dict[str, float] = {}

    def __call__(self, kernel, dim: int, inputs: list, *, split: bool = True, per_thread: int = 1):
        start = time.perf_counter()
        wp = self.wp
        if dim > 0:
            # every launch with two or more threads of work is cut: the top levels have only a
            # few items, but each of them is up to CPU_CHUNK slots of binning
            pieces = 1
            if self.pool is not None and split:
                pieces = min(self.threads * per_thread, dim)
            if pieces == 1:
                wp.launch(kernel, dim=dim, inputs=[0, *inputs], device=self.device)
            else:
                bounds = np.linspace(0, dim, pieces + 1).astype(int)

                def run(piece):
                    lo, hi = int(bounds[piece]), int(bounds[piece + 1])
                    if hi > lo:
                        wp.launch(kernel, dim=hi - lo, inputs=[lo, *inputs], device=self.device)

                list(self.pool.map(run, range(pieces)))
        name = kernel.key
        self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start

    def close(self):
        if self.pool is not None:
            self.pool.shutdown()


def build_corners(
    corners: np.ndarray,
    *,
    bins: int,
    c_trav: float,
    c_int: float,
    backend: str = "warp-cpu",
    threads: int | None = None,
    chunk: int | None = None,
    finish_slots: int | None = None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Build a binned SAH tree over triangles given by their corners, on ``backend``.

    Parameters
    ----------
    corners : (n, 3, 3) float32, or (n, r, 3) with r > 3
        Each triangle's three corners, in the first three of its ``r`` rows (a C-contiguous
        view of triangle records that start with their corners is read in place).
    bins : int
        Bins per axis, ``2 .. kernels.MAX_BINS``.
    c_trav, c_int : float
        The cost rule's traversal and intersection costs.
    backend : {"warp-cpu", "warp-cuda"}
    threads : int or None
        CPU threads (``None``: one per core); ignored on CUDA.
    chunk : int or None
        Slots per item (``None``: :data:`CPU_CHUNK` or :data:`CUDA_CHUNK`).
    finish_slots : int or None
        From the first level at which no node holds more slots, each node's subtree is built
        whole by one thread (``None``: :data:`CPU_FINISH_SLOTS` on the CPU, 0 on CUDA; 0 builds
        level by level to the bottom). The tree does not depend on it.

    Returns
    -------
    nodes : (N,) NODE_DTYPE
        The tree, root at 0, padding slot 1.
    tri_index : (n,) uint32
        Triangle ids in leaf order. On the CPU both arrays own their memory (the kernels wrote
        into them), so a tree can take them over without a copy.
    phases : dict
        Seconds per kernel (host clock around the launches; on CPU the launch is the work),
        ``levels``, ``total`` and ``per_level``: per tree level, a dict of ``nodes``, ``items``
        and ``seconds`` (where the build's time goes: many small nodes deep in the tree cost
        more per triangle than a few big ones); the subtrees' finish is one more entry with
        ``"finish": True`` (its ``nodes`` the subtrees' roots).
    """
    wp, k = _warp(), _kernels()
    device = device_name(backend)
    on_cpu = backend == "warp-cpu"
    threads = resolve_threads(threads) if on_cpu else 1
    chunk = int(chunk or (CPU_CHUNK if on_cpu else CUDA_CHUNK))
    if finish_slots is None:
        finish_slots = CPU_FINISH_SLOTS if on_cpu else 0
    finish_slots = int(finish_slots)
    n = len(corners)
    if n == 1:
        nodes = np.zeros(1, NODE_DTYPE)
        zero = np.float32(0)  # -0.0 to +0.0, as every builder's primitive boxes
        nodes["aabb_min"][0] = corners[0, :3].min(axis=0) + zero
        nodes["aabb_max"][0] = corners[0, :3].max(axis=0) + zero
        nodes["tri_count"][0] = 1
        return nodes, np.zeros(1, np.uint32), {"levels": 1, "per_level": [], "total": 0.0}
    start = time.perf_counter()
    launch = _Launcher(wp, device, threads)
    try:
        return _run(
            wp, k, device, launch, corners, n, bins, c_trav, c_int, chunk, finish_slots, start
        )
    finally:
        launch.close()


def _run(wp, k, device, launch, corners, n, bins, c_trav, c_int, chunk, finish_slots, start):
    vec3, i32 = wp.vec3, wp.int32

    owners = []  # the numpy memory behind the CPU arrays, alive for the whole build

    def empty(size, dtype=i32):
        size = max(int(size), 1)
        if device != "cpu":
            return wp.empty(size, dtype=dtype, device=device)
        # numpy asks the kernel for huge pages for big arrays: a build's fresh buffers (hundreds
        # of megabytes at a million triangles) then fault in 2 MiB at a time, where 4 KiB
        # faults cost more than the kernels' writes to them
        owner = np.empty(size * wp.types.type_size_in_bytes(dtype), np.uint8)
        owners.append(owner)
        return _alias(wp, owner, dtype, size)

    rows = corners.shape[1]
    flat_corners = np.ascontiguousarray(corners, np.float32).reshape(-1, 3)
    corner_arr = wp.array(flat_corners, dtype=vec3, device=device, copy=device != "cpu")
    # the two slot buffers, one level's slots in each in turn: halves of one array each, so a
    # finishing subtree can switch between them by offset
    both = {"lo": empty(2 * n, vec3), "hi": empty(2 * n, vec3), "prim": empty(2 * n)}
    slots = [{name: a[b * n : (b + 1) * n] for name, a in both.items()} for b in range(2)]
    s_max = n // 2 + 1  # every node of a level holds at least two slots
    i_max = s_max + n // chunk + 2
    p_max = 2 * (n // chunk) + 2

    def node_arrays():
        names = ("first", "count", "id", "out", "item0", "items")
        arrays = {name: empty(s_max) for name in names}
        vectors = ("lo", "hi", "cen_lo", "cen_hi", "up", "bin_scale")
        arrays.update({name: empty(s_max, vec3) for name in vectors})
        return arrays

    def item_arrays():
        return {name: empty(i_max) for name in ("node", "begin", "end", "multi")}

    level_nodes = [node_arrays(), node_arrays()]
    level_items = [item_arrays(), item_arrays()]
    decision = empty(s_max, k.Decision)
    wins, final_split, final_left = empty(s_max), empty(s_max), empty(s_max)
    plan, plan_end = empty(s_max, k.PLAN), empty(s_max, k.PLAN)
    child_next = empty(s_max, wp.vec2i)
    item_left = empty(i_max)
    part_cnt = empty(p_max * 3 * k.MAX_BINS)
    part_lo = empty(p_max * 3 * k.MAX_BINS, vec3)
    part_hi = empty(p_max * 3 * k.MAX_BINS, vec3)
    part_bounds = empty(8 * p_max, vec3)
    # the outputs: on the CPU the kernels write straight into numpy arrays that the tree then
    # owns, so the finished tree is not copied out of warp's memory
    host_nodes = host_index = None
    if device == "cpu":
        host_nodes, host_index = np.empty(2 * n, NODE_DTYPE), np.empty(n, np.uint32)
        nodes = _alias(wp, host_nodes, k.Node)
        tri_index = _alias(wp, host_index, i32)
    else:
        nodes, tri_index = wp.empty(2 * n, dtype=k.Node, device=device), empty(n)
    nodes[ROOT + 1 : ROOT + 2].zero_()  # the padding slot: every other slot is written

    # the root: one node of every triangle, cut into items
    cur = slots[0]
    launch(k.prim_boxes, n, [rows, corner_arr, cur["lo"], cur["hi"], cur["prim"]])
    items = -(-n // chunk)
    begin = np.arange(items, dtype=np.int32) * chunk
    root_items = {
        "node": np.zeros(items, np.int32),
        "begin": begin,
        "end": np.minimum(begin + chunk, n).astype(np.int32),
        "multi": np.arange(items, dtype=np.int32) if items > 1 else np.full(1, -1, np.int32),
    }
    it = level_items[0]
    for name, values in root_items.items():
        it[name][:items].assign(values)
    nd = level_nodes[0]
    for name, value in (("first", 0), ("count", n), ("id", ROOT), ("out", 0), ("item0", 0),
                        ("items", items)):  # fmt: skip
        nd[name][:1].fill_(value)
    launch(k.item_bounds, items, [it["begin"], it["end"], cur["lo"], cur["hi"], part_bounds])
    wp.launch(
        k.merge_root_bounds,
        dim=1,
        inputs=[items, part_bounds, nd["lo"], nd["hi"], nd["cen_lo"], nd["cen_hi"]],
        device=device,
    )

    S, I, multi_items = 1, items, (items if items > 1 else 0)
    next_free = ROOT + 2
    levels = 0
    per_level = []
    level_start = time.perf_counter()
    for depth in range(MAX_TREE_DEPTH):  # a loop over tree depth
        levels += 1
        nd, nx = level_nodes[depth % 2], level_nodes[(depth + 1) % 2]
        it, ix = level_items[depth % 2], level_items[(depth + 1) % 2]
        cur, nxt = slots[depth % 2], slots[(depth + 1) % 2]
        splits_left = MAX_TREE_DEPTH - 1 - depth
        if (
            finish_slots > 0
            and S <= CPU_FINISH_SUBTREES
            and int(nd["count"][:S].numpy().max()) <= finish_slots
        ):
            next_free, deepest = _finish(wp, k, launch, depth, n, S, nd, both, bins, c_trav,
                                         c_int, next_free, nodes, tri_index, empty)  # fmt: skip
            levels = depth + deepest
            now = time.perf_counter()
            per_level.append({"nodes": S, "items": I, "seconds": now - level_start, "finish": True})
            break
        if splits_left > 0:
            per_thread = _items_per_thread(I, launch.threads) if device == "cpu" else 1
            launch(k.bin_items, -(-I // per_thread), [I, per_thread, bins, c_trav, c_int, it["node"], it["begin"], it["end"],
                                    it["multi"], nd["count"], nd["lo"], nd["hi"], nd["cen_lo"],
                                    nd["cen_hi"], cur["lo"], cur["hi"], part_cnt, part_lo,
                                    part_hi, decision, wins, nd["first"], nd["up"],
                                    nd["bin_scale"]])  # fmt: skip
            if multi_items:
                launch(k.choose_multi, S, [bins, c_trav, c_int, nd["count"], nd["item0"],
                                           nd["items"], it["multi"], nd["lo"], nd["hi"],
                                           nd["cen_lo"], nd["cen_hi"], part_cnt, part_lo,
                                           part_hi, decision, wins, item_left])  # fmt: skip
        launch(k.plan_nodes, S, [splits_left, chunk, nd["count"], nd["id"], nd["out"], nd["lo"],
                                 nd["hi"], decision, wins, final_split, final_left, plan,
                                 nodes])  # fmt: skip
        scan_start = time.perf_counter()
        wp.utils.array_scan(plan[:S], plan_end[:S], inclusive=True)
        totals = plan_end[S - 1 : S].numpy()[0].astype(np.int64)  # the one readback per level
        launch.seconds["scan"] = launch.seconds.get("scan", 0.0) + time.perf_counter() - scan_start
        launch(k.emit_children, S, [chunk, next_free, nd["count"], nd["id"], nd["out"],
                                    final_split, final_left, plan, plan_end, child_next, nodes,
                                    nx["first"], nx["count"], nx["id"], nx["out"], nx["item0"],
                                    nx["items"], ix["node"], ix["begin"], ix["end"],
                                    ix["multi"]])  # fmt: skip
        launch(k.partition_items, I, [bins, next_free, it["node"], it["begin"], it["end"],
                                      it["multi"], item_left, nd["first"], nd["count"],
                                      nd["out"], nd["cen_lo"], nd["up"], nd["bin_scale"],
                                      decision,
                                      final_split, final_left, plan, plan_end, child_next,
                                      nx["first"], cur["lo"], cur["hi"], cur["prim"], nxt["lo"],
                                      nxt["hi"], nxt["prim"], tri_index, nodes, nx["lo"],
                                      nx["hi"], nx["cen_lo"], nx["cen_hi"],
                                      part_bounds])  # fmt: skip
        if multi_items:
            launch(k.merge_child_bounds, S, [nd["item0"], nd["items"], it["multi"], final_split,
                                             child_next, part_bounds, nx["lo"], nx["hi"],
                                             nx["cen_lo"], nx["cen_hi"]])  # fmt: skip
        # on the CPU every launch has finished here, so the host clock times the level; on
        # CUDA the level's partition may still run and counts in the next level's time
        now = time.perf_counter()
        per_level.append({"nodes": S, "items": I, "seconds": now - level_start})
        level_start = now
        n_split, S, _, I, multi_items = (int(v) for v in totals)
        next_free += 2 * n_split
        if S == 0:
            break
    wp.synchronize_device(device)
    if host_nodes is None:
        out_nodes = nodes[:next_free].numpy().view(NODE_DTYPE).reshape(-1)
        out_index = tri_index.numpy().view(np.uint32)
    else:
        # the kernels are done with the buffers: drop the aliases, then shrink the node array in
        # place to the nodes in use (the room past them was never written)
        del nodes, tri_index
        host_nodes.resize(next_free, refcheck=False)
        out_nodes, out_index = host_nodes, host_index
    phases = dict(launch.seconds)
    phases["levels"] = levels
    phases["per_level"] = per_level
    phases["total"] = time.perf_counter() - start
    return out_nodes, out_index, phases


def _finish(wp, k, launch, depth, n, S, nd, both, bins, c_trav, c_int, next_free, nodes,
            tri_index, empty):  # fmt: skip
    """Build the subtrees of the level's ``S`` nodes, one thread each; returns the next free
    node id and the subtrees' depth in levels."""
    levels_left = MAX_TREE_DEPTH - depth
    split_count = empty(levels_left * S)
    split_count.zero_()
    splits_before = empty(levels_left * S)
    rec_nodes = empty(2 * n, k.Node)
    rec_key = empty(2 * n, wp.vec2i)
    rec_total, rec_levels = empty(S), empty(S)
    launch(k.finish_subtrees, S, [bins, c_trav, c_int, depth, MAX_TREE_DEPTH, n, S, nd["first"],
                                  nd["count"], nd["out"], nd["lo"], nd["hi"], nd["cen_lo"],
                                  nd["cen_hi"], both["lo"], both["hi"], both["prim"], tri_index,
                                  rec_nodes, rec_key, rec_total, rec_levels, split_count],
           per_thread=FINISH_PIECES_PER_THREAD)  # fmt: skip
    wp.utils.array_scan(split_count, splits_before, inclusive=False)
    last = levels_left * S - 1
    total = int(splits_before[last : last + 1].numpy()[0] + split_count[last : last + 1].numpy()[0])
    launch(k.place_subtrees, S, [S, next_free, nd["first"], nd["id"], rec_nodes, rec_key,
                                 rec_total, splits_before, nodes],
           per_thread=FINISH_PIECES_PER_THREAD)  # fmt: skip
    return next_free + 2 * total, int(rec_levels[:S].numpy().max())
