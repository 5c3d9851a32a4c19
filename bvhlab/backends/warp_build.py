"""Glue for the GPU builders of :mod:`bvhlab.gpu_build`: device arrays, the launch sequence of
:mod:`bvhlab.kernels.build`, and the copy back into bvhlab's flat arrays.

Both builders run the same three phases on primitive boxes:

1. Morton codes of the box centres (30 bits) and a radix sort (``wp.utils.radix_sort_pairs``);
2. the tree: Karras' radix tree (LBVH, one launch) or PLOC's rounds of nearest-neighbour merges
   (a few launches and two prefix sums per round until one cluster is left);
3. flattening into the 32-byte node array (:data:`bvhlab.core.bvh.NODE_DTYPE`): interior node
   ``k`` keeps its children at slots ``2 + 2k`` and ``3 + 2k``, so siblings stay adjacent, the
   root is slot 0 and slot 1 is the padding slot, as every bvhlab builder writes them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from bvhlab.backends.warp_trace import _warp, device_name
from bvhlab.core.bvh import NODE_DTYPE

#: PLOC's search radius (Meister and Bittner 2018 use 8 to 16; 16 trades time for quality).
PLOC_RADIUS = 16


def _kernels():
    from bvhlab.kernels import build as kernels

    return kernels


@dataclass
class DeviceTree:
    """A built tree still on the device, and the device seconds of each phase."""

    nodes: object  # wp.array(dtype=Node), 2n records
    order: object  # wp.array(dtype=int32), primitive ids in leaf order
    phases: dict


def build_on_device(
    box_lo, box_hi, method: str, radius: int = PLOC_RADIUS, *, one_pass: bool | None = None
) -> DeviceTree:
    """Build over boxes already on a device (``wp.array(dtype=wp.vec3)``, ``n >= 2``).

    ``one_pass`` (LBVH only; default: on the CPU) fits the boxes and writes the flat nodes in
    one launch up from the leaves (``boxes_and_nodes_up_from_leaves``) instead of one launch a
    tree level, a copy of the depths to the host and a flatten launch; the two give the same
    nodes. It needs a CPU device (see the kernel)."""
    wp, k = _warp(), _kernels()
    device = box_lo.device
    if one_pass is None:
        one_pass = device.is_cpu
    if one_pass and not device.is_cpu:
        raise ValueError("the one-pass LBVH box fit runs on the CPU only")
    n = box_lo.shape[0]
    phases = {}
    clock = time.perf_counter()

    def lap(name):
        nonlocal clock
        wp.synchronize_device(device)
        now = time.perf_counter()
        phases[name] = now - clock
        clock = now

    scene = wp.array(
        np.array([[np.inf] * 3, [-np.inf] * 3], np.float32), dtype=wp.vec3, device=device
    )
    wp.launch(k.scene_box, dim=n, inputs=[box_lo, box_hi, scene], device=device)
    codes = wp.empty(2 * n, dtype=wp.int32, device=device)
    ids = wp.empty(2 * n, dtype=wp.int32, device=device)
    wp.launch(k.morton_codes, dim=n, inputs=[box_lo, box_hi, scene, codes, ids], device=device)
    if device.is_cpu:
        # the same order as the radix sort (a stable sort of the codes, ids 0..n-1 in order),
        # in place through the arrays' host memory: numpy's sort of a few thousand codes is
        # several times faster than warp's CPU radix sort
        wp.synchronize_device(device)
        host_codes, host_ids = codes.numpy()[:n], ids.numpy()[:n]
        order = np.argsort(host_codes, kind="stable")
        host_codes[:] = host_codes[order]
        host_ids[:] = order
    else:
        wp.utils.radix_sort_pairs(codes, ids, n, 0, 3 * k.MORTON_BITS)
    lap("morton")
    total = 2 * n - 1
    lo = wp.empty(total, dtype=wp.vec3, device=device)
    hi = wp.empty(total, dtype=wp.vec3, device=device)
    child_a = wp.empty(n - 1, dtype=wp.int32, device=device)
    child_b = wp.empty(n - 1, dtype=wp.int32, device=device)
    if method == "lbvh" and one_pass:
        parent = wp.empty(total, dtype=wp.int32, device=device)
        wp.launch(
            k.radix_tree, dim=n - 1, inputs=[codes, n, child_a, child_b, parent], device=device
        )
        arrivals = wp.zeros(n - 1, dtype=wp.int32, device=device)
        nodes = wp.zeros(2 * n, dtype=k.Node, device=device)
        wp.launch(
            k.boxes_and_nodes_up_from_leaves,
            dim=n,
            inputs=[box_lo, box_hi, ids, n, child_a, child_b, parent, arrivals, lo, hi, nodes],
            device=device,
        )
        lap("tree")
        phases["flatten"] = 0.0  # written on the way up
        return DeviceTree(nodes, ids[:n], phases)
    wp.launch(k.leaf_boxes, dim=n, inputs=[box_lo, box_hi, ids, n, lo, hi], device=device)
    if method == "lbvh":
        parent = wp.empty(total, dtype=wp.int32, device=device)
        wp.launch(
            k.radix_tree, dim=n - 1, inputs=[codes, n, child_a, child_b, parent], device=device
        )
        depth = wp.empty(n - 1, dtype=wp.int32, device=device)
        wp.launch(k.node_depth, dim=n - 1, inputs=[parent, depth], device=device)
        levels = int(depth.numpy().max()) + 1  # one small copy: the number of box passes
        for level in range(levels - 1, -1, -1):  # a loop over tree depth, deepest first
            wp.launch(
                k.interior_boxes_at,
                dim=n - 1,
                inputs=[depth, level, child_a, child_b, lo, hi],
                device=device,
            )
    elif method == "ploc":
        _ploc_rounds(wp, k, n, radius, lo, hi, child_a, child_b, device)
    else:
        raise ValueError(f"method must be 'lbvh' or 'ploc', got {method!r}")
    lap("tree")
    nodes = wp.zeros(2 * n, dtype=k.Node, device=device)
    wp.launch(k.flatten, dim=n - 1, inputs=[child_a, child_b, n, lo, hi, nodes], device=device)
    lap("flatten")
    return DeviceTree(nodes, ids[:n], phases)


def _ploc_rounds(wp, k, n, radius, lo, hi, child_a, child_b, device) -> None:
    clusters = wp.array(np.arange(n - 1, 2 * n - 1, dtype=np.int32), device=device)
    nearest = wp.empty(n, dtype=wp.int32, device=device)
    merges = wp.empty(n, dtype=wp.int32, device=device)
    keep = wp.empty(n, dtype=wp.int32, device=device)
    merge_rank = wp.empty(n, dtype=wp.int32, device=device)
    keep_rank = wp.empty(n, dtype=wp.int32, device=device)
    spare = wp.empty(n, dtype=wp.int32, device=device)
    m = n
    next_interior = n - 2
    while m > 1:  # a loop over merge rounds (each merges a share of the clusters)
        wp.launch(
            k.nearest_neighbours,
            dim=m,
            inputs=[clusters, m, radius, lo, hi, nearest],
            device=device,
        )
        wp.launch(k.mutual_pairs, dim=m, inputs=[nearest, merges, keep], device=device)
        wp.utils.array_scan(merges[:m], merge_rank[:m], inclusive=True)
        wp.utils.array_scan(keep[:m], keep_rank[:m], inclusive=True)
        wp.launch(
            k.merge_pairs,
            dim=m,
            inputs=[clusters, nearest, merges, merge_rank, next_interior, child_a, child_b, lo, hi],
            device=device,
        )
        wp.launch(k.compact, dim=m, inputs=[clusters, keep, keep_rank, spare], device=device)
        counts = np.concatenate([merge_rank[m - 1 : m].numpy(), keep_rank[m - 1 : m].numpy()])
        next_interior -= int(counts[0])
        m = int(counts[1])
        clusters, spare = spare, clusters
    assert next_interior == -1, "PLOC must end with the root at interior id 0"


def build_boxes(
    box_lo: np.ndarray,
    box_hi: np.ndarray,
    method: str,
    *,
    backend: str = "warp-cpu",
    radius: int = PLOC_RADIUS,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Build over primitive boxes on ``backend``.

    Parameters
    ----------
    box_lo, box_hi : (n, 3) float32
        The primitives' boxes.
    method : {"lbvh", "ploc"}
    backend : {"warp-cpu", "warp-cuda"}
    radius : int
        PLOC's search radius.

    Returns
    -------
    nodes : (2n,) NODE_DTYPE
        The flat tree (one primitive a leaf; ``nodes[1]`` is padding).
    index : (n,) uint32
        Primitive ids in leaf order.
    phases : dict
        Device seconds per phase (``morton``, ``tree``, ``flatten``), upload excluded.
    """
    wp = _warp()
    device = device_name(backend)
    n = len(box_lo)
    if n == 1:
        nodes = np.zeros(2, NODE_DTYPE)
        nodes[0] = (box_lo[0], 0, box_hi[0], 1)
        return nodes, np.zeros(1, np.uint32), {}
    lo = wp.array(np.ascontiguousarray(box_lo, np.float32), dtype=wp.vec3, device=device)
    hi = wp.array(np.ascontiguousarray(box_hi, np.float32), dtype=wp.vec3, device=device)
    tree = build_on_device(lo, hi, method, radius)
    nodes = tree.nodes.numpy().view(NODE_DTYPE).reshape(-1)
    return nodes.copy(), tree.order.numpy().astype(np.uint32), tree.phases
