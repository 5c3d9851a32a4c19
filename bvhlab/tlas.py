"""Stage 6 (article 6): a TLAS over instances, and traversal of TLAS + BLAS.

The TLAS uses the same 32-byte node layout as a BLAS; a leaf's ``left_first`` indexes
``inst_index`` and ``tri_count`` counts its instances.

Two builders over the instances' world boxes:

* ``"agglomerative"``: Walter et al. (2008), as in article 6: repeatedly merge clusters that
  are each other's best match, the best match being the cluster whose union box has the least
  surface area. Article 6 searches all clusters for every match (O(N^2) a step); here the
  candidates of a cluster are its ``WINDOW`` neighbours on either side in Morton order of the
  box centres (PLOC's search, Meister and Bittner 2018), and all mutual pairs of one round
  merge at once, so a round is a few array operations. Ties are broken by a total order on
  pairs, and rounds where mutual pairs are rare (nested or co-located boxes) also merge along
  the chains of best matches: the build is O(N log N) on any instance set and its depth stays
  within :data:`bvhlab.core.bvh.MAX_TREE_DEPTH` (:func:`agglomerate`).
* ``"binned"``: the binned SAH builder of stage 3 over the instance boxes, for comparison.

The hit record's ``inst_prim`` packs the instance id above the primitive id; the split is chosen
from the scene (:func:`prim_bits`), and a scene that cannot fit 32 bits raises ``ValueError``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from bvhlab import build as _build
from bvhlab.binned import choose_split
from bvhlab.core.bvh import MAX_TREE_DEPTH, NODE_DTYPE, ROOT, box_area, sah_cost
from bvhlab.core.instances import Instances, to_object_space
from bvhlab.core.intersection import NO_HIT, TraceOptions, options_from
from bvhlab.core.parallel import run_chunked
from bvhlab.core.rays import MISS, Hits, Rays
from bvhlab.traverse import (
    CHUNK,
    improves,
    intersect_boxes,
    inverse_directions,
    traverse_rays,
)

#: Neighbours on either side in Morton order that a cluster considers as its best match.
WINDOW = 8
#: A windowed round of :func:`agglomerate` whose mutual best matches merge less than this share
#: of the clusters also merges along the chains of best matches (nested boxes: a round there
#: would merge a pair or two); ordinary scenes stay above it in almost every round
#: (``tlas.merge_rounds`` shows a build's rounds).
MIN_MERGE_SHARE = 0.2
#: Bits per axis of the Morton code of box centres.
MORTON_BITS = 10
METHODS = ("agglomerative", "binned")


def prim_bits(instances: Instances) -> int:
    """Low bits of ``inst_prim`` for the primitive id: just enough for the largest BLAS.

    Raises ``ValueError`` when the instance ids do not fit the remaining bits.
    """
    return split_bits(len(instances), max(len(b.mesh) for b in instances.blas))


def split_bits(n_instances: int, max_prims: int) -> int:
    """:func:`prim_bits` from the counts alone. Article 10's 11,042 dragons of 19,332 triangles
    need 15 primitive bits, leaving 17 for instances (the series' fixed 20/12 split holds only
    4,096 instances)."""
    bits = max(1, int(max_prims - 1).bit_length())
    inst_bits = 32 - bits
    largest = ((n_instances - 1) << bits) | (max_prims - 1)
    if inst_bits <= 0 or n_instances > (1 << inst_bits) or largest >= int(MISS):
        raise ValueError(
            f"{n_instances} instances of up to {max_prims} triangles do not fit the 32-bit "
            f"inst_prim: the triangles need {bits} bits, leaving {inst_bits} for at most "
            f"{(1 << max(inst_bits, 0)) - (1 if bits + inst_bits == 32 else 0)} instances"
        )
    return bits


@dataclass(eq=False)
class TLAS:
    """A top-level tree over instances.

    Attributes
    ----------
    instances : Instances
    nodes : (N,) NODE_DTYPE
        Leaves point into ``inst_index``.
    inst_index : (I,) uint32
        Instance ids in leaf order.
    prim_bits : int
        Split of ``inst_prim`` (see :func:`prim_bits`).
    method : str
    build_seconds : float
    """

    instances: Instances
    nodes: np.ndarray
    inst_index: np.ndarray
    prim_bits: int
    method: str
    build_seconds: float

    def sah_cost(self) -> float:
        """The tree's SAH cost over the instance boxes (as :func:`bvhlab.core.bvh.sah_cost`)."""
        return sah_cost(self)


def build(instances: Instances, method: str = "agglomerative") -> TLAS:
    """Build a TLAS over ``instances`` with ``method`` (see the module text)."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    bits = prim_bits(instances)
    start = time.perf_counter()
    lo = instances.world_bounds[:, 0].astype(np.float32)
    hi = instances.world_bounds[:, 1].astype(np.float32)
    if method == "binned":
        nodes, index = _build.build_boxes(lo, hi, (lo + hi) / 2, lambda level: choose_split(level))
    else:
        left, right, box_lo, box_hi = agglomerate(lo, hi)
        nodes, index = flatten(left, right, box_lo, box_hi)
    return TLAS(instances, nodes, index, bits, method, time.perf_counter() - start)


def _morton(centres: np.ndarray) -> np.ndarray:
    """(K,) uint64 Morton codes of (K, 3) points, MORTON_BITS per axis over their bounds."""
    lo, hi = centres.min(axis=0), centres.max(axis=0)
    scale = np.where(hi > lo, ((1 << MORTON_BITS) - 1) / np.where(hi > lo, hi - lo, 1), 0)
    q = ((centres - lo) * scale).astype(np.uint64)
    code = np.zeros(len(centres), np.uint64)
    for bit in range(MORTON_BITS):  # a loop over code bits
        for axis in range(3):
            code |= ((q[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    return code


def agglomerate(
    lo: np.ndarray, hi: np.ndarray, window: int = WINDOW, *, rounds: list | None = None
):
    """Agglomerative clustering of boxes (P, 3) into a binary tree.

    The clusters stand in Morton order of their boxes' centres (sorted again each round,
    stably, a merged cluster first taking its left member's place). Each round, every cluster
    finds its best match among the ``window`` clusters on either side: the least union area,
    ties broken by a total order on *pairs* (nearer in the order first, then the pair that
    starts at an even place, then the pair further left). Every pair of mutual best matches
    merges. Because the order is total, the cheapest pair of a round is always mutual, and
    clusters with equal boxes (instances in one spot) pair up two by two: their number halves
    each round.

    Two guards keep the build O(N log N) and the tree within the depth cap on any boxes:

    * a windowed round whose mutual pairs merge less than :data:`MIN_MERGE_SHARE` of the
      clusters (nested boxes, such as instances turned about one centre, form long chains of
      best matches that resolve one pair a round) also merges along those chains: each
      cluster whose best match is free proposes to it, each takes its cheapest proposer, and
      every other proposal along the resulting paths merges. The clusters then shrink by a
      share each round.
    * where the tallest cluster is about to leave too few levels for halving rounds
      (``height + 1 + ceil(log2 clusters) > MAX_TREE_DEPTH - 1``), the clusters left over by
      the pairs also pair with their neighbours in order, so that round and every one after it
      halve the clusters.

    A full search (``window >= clusters - 1``) merges mutual pairs only: article 6's
    algorithm, the same clusters as its one-pair-at-a-time loop.

    Parameters
    ----------
    lo, hi : (P, 3) float32
        The boxes.
    window : int
        Candidates on either side (``>= P - 1``: every cluster, article 6's full search).
    rounds : list, optional
        Where given, the ids of the nodes each round made are appended to it (one int64 array
        a round; see :func:`merge_rounds`).

    Returns
    -------
    left, right : (2P - 1,) int64
        Children of each node, -1 for a leaf: nodes 0..P-1 are the leaves (primitive i is
        node i), the others interior; the last node is the root.
    box_lo, box_hi : (2P - 1, 3) float32
        The node boxes.
    """
    if isinstance(window, bool) or not isinstance(window, (int, np.integer)) or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")
    n = len(lo)
    total = 2 * n - 1
    left = np.full(total, -1, np.int64)
    right = np.full(total, -1, np.int64)
    box_lo = np.empty((total, 3), np.float32)
    box_hi = np.empty((total, 3), np.float32)
    box_lo[:n], box_hi[:n] = lo, hi
    active = np.argsort(_morton((box_lo[:n] + box_hi[:n]) / 2), kind="stable")
    height = np.zeros(n, np.int64)  # of each active cluster's subtree, in place order
    tallest = 0
    next_id = n
    while len(active) > 1:  # rounds: the clusters shrink by a share each (see the docstring)
        k = len(active)
        best, key = _best_matches(box_lo[active], box_hi[active], int(window))
        i = np.flatnonzero((best[best] == np.arange(k)) & (np.arange(k) < best))
        j = best[i]
        if 2 * len(i) < MIN_MERGE_SHARE * k and window < k - 1:  # (a full search is article 6's)
            i, j = _follow_chains(best, key, i, j)
        # a normal round may add one level; the halving rounds after it need ceil(log2 k)
        if tallest + 1 + _ceil_log2(k) > MAX_TREE_DEPTH - 1:
            i, j = _pair_the_rest(k, i, j)
        new = next_id + np.arange(len(i))
        next_id += len(i)
        if rounds is not None:
            rounds.append(new)
        left[new], right[new] = active[i], active[j]
        box_lo[new] = np.minimum(box_lo[active[i]], box_lo[active[j]])
        box_hi[new] = np.maximum(box_hi[active[i]], box_hi[active[j]])
        height[i] = np.maximum(height[i], height[j]) + 1
        tallest = max(tallest, int(height[i].max()))
        keep = np.ones(k, bool)
        keep[j] = False
        active[i] = new  # the merged cluster takes its left member's place
        active, height = active[keep], height[keep]
        # merged clusters move: sort by centre again (stable: equal codes keep their places)
        order = np.argsort(_morton((box_lo[active] + box_hi[active]) / 2), kind="stable")
        active, height = active[order], height[order]
    return left, right, box_lo, box_hi


def _ceil_log2(k: int) -> int:
    return max(0, int(k - 1).bit_length())


def _pair_the_rest(k: int, i: np.ndarray, j: np.ndarray):
    """The mutual pairs ``i``, ``j`` and, among the other clusters of the ``k`` places, each
    with the next in place order (0-1, 2-3, ... of those left): ``ceil(k / 2)`` stay."""
    paired = np.zeros(k, bool)
    paired[i] = paired[j] = True
    rest = np.flatnonzero(~paired)
    m = len(rest) // 2
    i, j = np.concatenate([i, rest[0 : 2 * m : 2]]), np.concatenate([j, rest[1 : 2 * m : 2]])
    order = np.argsort(i, kind="stable")
    return i[order], j[order]


def _follow_chains(best: np.ndarray, key: np.ndarray, i: np.ndarray, j: np.ndarray):
    """The mutual pairs ``i``, ``j`` and more along the chains of best matches.

    A cluster whose best match is free proposes to it; each cluster takes its cheapest
    proposer (by ``key``, the rank of the pair). The taken proposals form paths (a cluster
    proposes once and takes at most one proposer; no cycles: the best matches of a total order
    have none longer than a mutual pair), and every other proposal along a path merges, counted
    from the path's end (list ranking by pointer jumping: a loop over ``log2`` of the longest
    path).
    """
    k = len(best)
    free = np.ones(k, bool)
    free[i] = free[j] = False
    proposer = np.flatnonzero(free & free[best])
    target = best[proposer]
    order = np.lexsort((key[proposer], target))
    proposer, target = proposer[order], target[order]
    taken = np.ones(len(target), bool)  # the cheapest proposer of each target
    taken[1:] = target[1:] != target[:-1]
    proposer, target = proposer[taken], target[taken]
    after = np.arange(k)
    after[proposer] = target
    steps = np.zeros(k, np.int64)  # proposals to the end of the path
    steps[proposer] = 1
    while True:  # pointer jumping: a loop over log2 of the longest path
        jump = after[after]
        if np.array_equal(jump, after):
            break
        steps += steps[after]
        after = jump
    odd = (steps[proposer] & 1) == 1
    p, t = proposer[odd], target[odd]
    i = np.concatenate([i, np.minimum(p, t)])
    j = np.concatenate([j, np.maximum(p, t)])
    order = np.argsort(i, kind="stable")
    return i[order], j[order]


def _best_matches(lo: np.ndarray, hi: np.ndarray, window: int):
    """Best match of each cluster (boxes ``lo``, ``hi`` (K, 3) in place order) within
    ``window`` places, and the rank of that pair among all pairs: ``(best, key)``, (K,) int64
    each (see :func:`agglomerate`)."""
    k = len(lo)
    w = min(window, k - 1)
    offsets = np.concatenate([np.arange(-w, 0), np.arange(1, w + 1)])
    place = np.arange(k)
    cand = np.clip(place[:, None] + offsets[None], 0, k - 1)
    # column c of row p: the union with the cluster at place p + offsets[c] (inf off the ends);
    # each pair's area is computed once and seen from both members
    area = np.full((k, 2 * w), np.inf)
    for d in range(1, w + 1):  # a loop over the window
        pair = box_area(np.minimum(lo[:-d], lo[d:]), np.maximum(hi[:-d], hi[d:]))
        area[:-d, w + d - 1] = pair
        area[d:, w - d] = pair
    # ties by a key of the pair alone (the same seen from either member): place distance,
    # then an even first place (neighbours pair up 0-1, 2-3, ...), then the first place
    first = np.minimum(place[:, None], cand)
    tie = (np.abs(offsets)[None] * 2 + (first & 1)) * k + first
    tie = np.where(area == area.min(axis=1, keepdims=True), tie, np.iinfo(np.int64).max)
    pick = np.argmin(tie, axis=1)
    best = cand[place, pick]
    # the rank of each chosen pair among them all: by area, then by the tie key
    rank = np.empty(k, np.int64)
    rank[np.lexsort((tie[place, pick], area[place, pick]))] = place
    return best, rank


# --------------------------------------------------------------------------------------------
# teaching view (tutorial 06): the merges of each round


def merge_rounds(lo: np.ndarray, hi: np.ndarray, window: int = WINDOW) -> tuple[tuple, list]:
    """:func:`agglomerate` of boxes ``lo``, ``hi`` (P, 3) and the merges of each of its rounds.

    Returns ``(tree, rounds)``: ``tree`` is agglomerate's ``(left, right, box_lo, box_hi)``,
    ``rounds`` a list of (M_r,) int64 arrays, the ids of the clusters that round ``r`` made
    (their boxes are ``box_lo[ids]``, ``box_hi[ids]``).
    """
    rounds: list = []
    tree = agglomerate(
        np.asarray(lo, np.float32), np.asarray(hi, np.float32), window, rounds=rounds
    )
    return tree, rounds


def flatten(left, right, box_lo, box_hi):
    """A pointer tree (as from :func:`agglomerate`) in the flat 32-byte layout, level by level:
    root at 0, node 1 unused, children in pairs. Leaves hold one primitive each.

    Returns ``(nodes, index)``. A tree deeper than MAX_TREE_DEPTH raises ``ValueError``.
    """
    total = len(left)
    n_leaves = (total + 1) // 2
    nodes = np.zeros(max(total + 1, 1), NODE_DTYPE)
    index = np.zeros(n_leaves, np.uint32)
    level = np.array([total - 1])  # the root
    slot = np.array([ROOT])
    next_node, next_leaf = ROOT + 2, 0
    for depth in range(MAX_TREE_DEPTH + 1):  # a loop over levels
        if not len(level):
            break
        if depth == MAX_TREE_DEPTH:
            raise ValueError(f"the TLAS is deeper than {MAX_TREE_DEPTH} levels")
        nodes["aabb_min"][slot], nodes["aabb_max"][slot] = box_lo[level], box_hi[level]
        leaf = left[level] < 0
        leaf_slots = next_leaf + np.arange(leaf.sum())
        next_leaf += int(leaf.sum())
        nodes["left_first"][slot[leaf]] = leaf_slots
        nodes["tri_count"][slot[leaf]] = 1
        index[leaf_slots] = level[leaf]
        inner = level[~leaf]
        pairs = next_node + 2 * np.arange(len(inner))
        next_node += 2 * len(inner)
        nodes["left_first"][slot[~leaf]] = pairs
        level = np.stack([left[inner], right[inner]], axis=1).reshape(-1)
        slot = np.stack([pairs, pairs + 1], axis=1).reshape(-1)
    return nodes[: max(next_node, 1) if total > 1 else 1], index


# --------------------------------------------------------------------------------------------
# traversal (numpy reference)


def _candidates(tlas: TLAS, rays: Rays, t_min: np.ndarray, far_scale=1.0):
    """All (ray, instance, entry distance) whose instance box the ray's interval
    ``[t_min, t_max]`` reaches, found level by level through the TLAS; also the TLAS nodes each
    ray visited."""
    nodes = tlas.nodes
    inv = inverse_directions(rays.directions)
    box = np.concatenate([nodes["aabb_min"], nodes["aabb_max"]], axis=1)
    ray = np.arange(len(rays))
    node = np.zeros(len(rays), np.int64)
    visited = np.zeros(len(rays), np.int32)
    # each list starts with an empty part, so that a batch of no rays gives empty results
    out_ray, out_inst = [np.zeros(0, np.int64)], [np.zeros(0, np.int64)]
    out_t = [np.zeros(0, np.float32)]
    for _ in range(MAX_TREE_DEPTH + 1):  # a loop over TLAS levels
        if not len(ray):
            break
        b = box[node]
        t = intersect_boxes(
            rays.origins[ray], inv[ray], rays.t_max[ray], b[:, :3], b[:, 3:], far_scale, t_min[ray]
        )
        hit = t < NO_HIT
        ray, node, t = ray[hit], node[hit], t[hit]
        np.add.at(visited, ray, 1)
        count = nodes["tri_count"][node].astype(np.int64)
        first = nodes["left_first"][node].astype(np.int64)
        leaf = count > 0
        lc = count[leaf]
        slots = np.repeat(first[leaf] - (np.cumsum(lc) - lc), lc) + np.arange(lc.sum())
        out_ray.append(np.repeat(ray[leaf], lc))
        out_inst.append(tlas.inst_index[slots].astype(np.int64))
        out_t.append(np.repeat(t[leaf], lc))
        inner = ~leaf
        ray = np.repeat(ray[inner], 2)
        node = (first[inner][:, None] + np.arange(2)).reshape(-1)
    return np.concatenate(out_ray), np.concatenate(out_inst), np.concatenate(out_t), visited


def intersect(
    tlas: TLAS,
    rays: Rays,
    *,
    options: TraceOptions | None = None,
    **kwargs,
) -> Hits:
    """Closest (or any) hits of world-space ``rays`` against the instanced scene: the numpy
    backend of :func:`bvhlab.trace.trace` for a TLAS.

    The TLAS gives every ray its candidate instances, nearest box first; candidates are then
    taken rank by rank (the nearest of every ray, then the second, ...), each ray transformed
    into its instance's object space and traced through the BLAS over ``[t_min, closest hit so
    far]``, skipping instances whose box starts beyond it. The ray's own ``t_min`` and
    ``t_max`` hold in every BLAS unchanged: directions are not renormalised, so ``t`` keeps its
    world meaning. A BLAS hit replaces the best as in :func:`bvhlab.traverse.improves` (the
    first may lie at ``t_max``, later ones only strictly nearer). Options as in :func:`bvhlab.traverse.intersect`
    (``order`` applies to the BLAS walks; the counters add the TLAS nodes whose box a ray
    entered, found breadth first, and the BLAS counters, so they are not the kernels' counts).

    Returns
    -------
    Hits
        ``inst_prim`` packs (instance, triangle) with ``tlas.prim_bits`` low bits; ``t`` is in
        world units.
    """
    options = options_from(options, kwargs)
    if not isinstance(tlas, TLAS):
        raise ValueError(f"expected a TLAS, got {type(tlas).__name__}")
    if not isinstance(rays, Rays):
        raise ValueError(f"rays must be a bvhlab Rays, got {type(rays).__name__}")
    variant = options.variant
    inst = tlas.instances
    n = len(rays)
    record = Hits.empty(n, tlas.prim_bits).record
    best = rays.t_max.copy()
    found = np.zeros(n, bool)
    t_min = variant.start(rays.t_min)
    ray, cand, entry, visited = _candidates(tlas, rays, t_min, variant.far_scale)
    tested = np.zeros(n, np.int32)
    order = np.lexsort((entry, ray))
    ray, cand, entry = ray[order], cand[order], entry[order]
    starts = np.flatnonzero(np.diff(ray, prepend=-1))
    rank = np.arange(len(ray)) - np.repeat(starts, np.diff(np.append(starts, len(ray))))
    for r in range(int(rank.max()) + 1 if len(rank) else 0):  # ranks: overlap depth, not count
        pick = rank == r
        rr, ii, tt = ray[pick], cand[pick], entry[pick]
        live = tt <= best[rr]
        if options.any_hit:
            live &= ~found[rr]
        rr, ii = rr[live], ii[live]
        for b, tree in enumerate(inst.blas):  # a loop over distinct BLAS
            sel = inst.blas_id[ii] == b
            if not sel.any():
                continue
            r_sel, i_sel = rr[sel], ii[sel]
            local = to_object_space(
                Rays(rays.origins[r_sel], rays.directions[r_sel], best[r_sel], rays.t_min[r_sel]),
                inst.inverses[i_sel],
            )
            hits = _blas_hits(tree, local, options)
            np.add.at(visited, r_sel, hits.nodes_visited)
            np.add.at(tested, r_sel, hits.tris_tested)
            got = hits.hit & improves(hits.t, best[r_sel], found[r_sel])
            g = r_sel[got]
            best[g] = hits.t[got]
            found[g] = True
            record["t"][g], record["u"][g], record["v"][g] = hits.t[got], hits.u[got], hits.v[got]
            record["inst_prim"][g] = (
                (i_sel[got].astype(np.uint64) << tlas.prim_bits) | hits.record["inst_prim"][got]
            ).astype(np.uint32)
    if options.counters:
        return Hits(record, tlas.prim_bits, nodes_visited=visited, tris_tested=tested)
    return Hits(record, tlas.prim_bits)


def _blas_hits(tree, local: Rays, options: TraceOptions) -> Hits:
    """One BLAS walk of object-space rays (their interval the world one), on chunks of rays in
    parallel (as :func:`bvhlab.traverse.intersect`), always with counters."""
    n = len(local)
    record = Hits.empty(n).record
    visited = np.zeros(n, np.int32)
    tested = np.zeros(n, np.int32)

    def run(lo: int, hi: int) -> None:
        traverse_rays(
            tree,
            local[lo:hi],
            options.variant,
            options.near_first,
            options.any_hit,
            record[lo:hi],
            visited[lo:hi],
            tested[lo:hi],
        )

    run_chunked(run, n, CHUNK, options.threads)
    return Hits(record, nodes_visited=visited, tris_tested=tested)
