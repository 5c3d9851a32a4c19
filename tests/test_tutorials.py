"""The tutorial notebooks: each .py source and its .ipynb agree, every notebook runs top to bottom
within its time budget, and every check cell passes with the reference solution and fails with a
wrong answer."""

import sys
from pathlib import Path

import numpy as np
import pytest

TUTORIALS = Path(__file__).resolve().parents[1] / "tutorials"
sys.path.insert(0, str(TUTORIALS))

import checks  # noqa: E402
import run  # noqa: E402
import solutions  # noqa: E402

SOURCES = run.sources()


@pytest.mark.parametrize("path", SOURCES, ids=[p.stem for p in SOURCES])
def test_source_and_notebook_in_sync(path):
    assert path.with_suffix(".ipynb").exists(), f"{path.name} has no .ipynb: run make tutorials"
    assert run.in_sync(path), f"{path.name} and its .ipynb differ: run make tutorials"


@pytest.mark.parametrize("path", SOURCES, ids=[p.stem for p in SOURCES])
def test_notebook_runs(path, tmp_path, monkeypatch):
    pytest.importorskip("jupytext")
    nbclient = pytest.importorskip("nbclient")
    import jupytext

    notebook = jupytext.read(path)
    nbclient.NotebookClient(
        notebook,
        timeout=run.CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(TUTORIALS)}},
    ).execute()
    # a check cell run on a reference solution (``check(..., solutions.X)``) must say right
    for cell in notebook.cells:
        if cell.cell_type == "code" and "check(" in cell.source and "solutions." in cell.source:
            text = "".join(o.get("text", "") for o in cell.get("outputs", []))
            assert "✘" not in text, f"{path.name}: a check of a reference solution failed: {text}"


# ---- every check against plausible wrong answers ------------------------------------------
# Each wrong answer is a mistake a student could make; its check must fail, with a message that
# names the mistake's cause (the fragment beside it), and never pass. The reference passes.


def _slab_parts(o, inv, lo, hi):
    t1, t2 = (lo - o) * inv, (hi - o) * inv
    return np.minimum(t1, t2).max(axis=1), np.maximum(t1, t2).min(axis=1)


def _slab_no_t_best(o, inv, t_best, lo, hi):
    t_near, t_far = _slab_parts(o, inv, lo, hi)
    return np.where((t_far >= t_near) & (t_far > 0), t_near, np.inf)


def _slab_behind(o, inv, t_best, lo, hi):
    t_near, t_far = _slab_parts(o, inv, lo, hi)
    return np.where((t_far >= t_near) & (t_near < t_best), t_near, np.inf)


def _slab_exit(o, inv, t_best, lo, hi):
    t_near, t_far = _slab_parts(o, inv, lo, hi)
    return np.where((t_far >= t_near) & (t_near < t_best) & (t_far > 0), t_far, np.inf)


def _slab_min_max_swapped(o, inv, t_best, lo, hi):
    t1, t2 = (lo - o) * inv, (hi - o) * inv
    t_near, t_far = np.minimum(t1, t2).min(axis=1), np.maximum(t1, t2).max(axis=1)
    return np.where((t_far >= t_near) & (t_near < t_best) & (t_far > 0), t_near, np.inf)


def _brute_all_t(mesh, rays, t_min=0.0, inside=True):
    from bvhlab.traverse import intersect_triangles

    tri = mesh.tri
    o, d = rays.origins[:, None], rays.directions[:, None]
    v0, v1, v2 = tri["vertex0"][None], tri["vertex1"][None], tri["vertex2"][None]
    if inside:
        t, _, _ = intersect_triangles(o, d, v0, v1, v2, t_min=t_min)
        return t
    # the plane's distance for every ray and triangle, whether inside the triangle or not
    n = np.cross(v1 - v0, v2 - v0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((v0 - o) * n).sum(-1) / (d * n).sum(-1)
    return np.where(np.isfinite(t) & (t >= 0), t, np.inf).astype(np.float32)


def _brute_farthest(mesh, rays):
    t = _brute_all_t(mesh, rays)
    far = np.where(np.isfinite(t), t, -np.inf).max(axis=1)
    return np.where(np.isfinite(far), far, np.inf)


def _brute_behind(mesh, rays):
    t = _brute_all_t(mesh, rays, t_min=-np.inf)  # hits behind the origin count too
    return t.min(axis=1)


def _brute_plane(mesh, rays):
    return _brute_all_t(mesh, rays, inside=False).min(axis=1)  # no inside-the-triangle test


def _brute_miss_zero(mesh, rays):
    t = solutions.closest_t_brute(mesh, rays)
    return np.where(np.isfinite(t), t, 0.0)


def _sweep_parts(lo, hi):
    n = len(lo)
    n_left = np.arange(1, n)
    a_left = solutions.area32(np.minimum.accumulate(lo), np.maximum.accumulate(hi))[:-1]
    a_right = solutions.area32(
        np.minimum.accumulate(lo[::-1])[::-1][1:], np.maximum.accumulate(hi[::-1])[::-1][1:]
    )
    return n, n_left, a_left, a_right


def _sweep_divided(lo, hi):
    return solutions.sweep_costs(lo, hi) / np.arange(1, len(lo))


def _sweep_swapped(lo, hi):
    n, n_left, a_left, a_right = _sweep_parts(lo, hi)
    return (n - n_left) * a_left + n_left * a_right


def _sweep_off_by_one(lo, hi):
    n, n_left, a_left, a_right = _sweep_parts(lo, hi)
    return (n_left - 1) * a_left + (n - n_left + 1) * a_right


def _sweep_all_n(lo, hi):
    return np.append(solutions.sweep_costs(lo, hi), np.inf)  # n planes, one past the last


def _plane_le(c, lo, hi, axis, pos):
    left = c[:, axis] <= pos  # <= instead of <: the plane's own triangle goes left
    if left.all() or not left.any():
        return np.inf
    return left.sum() * float(solutions.area32(lo[left].min(0), hi[left].max(0))) + (
        ~left
    ).sum() * float(solutions.area32(lo[~left].min(0), hi[~left].max(0)))


def _plane_volume(c, lo, hi, axis, pos):
    left = c[:, axis] < pos
    if left.all() or not left.any():
        return np.inf
    vol = [float(np.prod(hi[s].max(0) - lo[s].min(0))) for s in (left, ~left)]
    return left.sum() * vol[0] + (~left).sum() * vol[1]


def _plane_centroid_boxes(c, lo, hi, axis, pos):
    return solutions.plane_cost(c, c, c, axis, pos)  # boxes of the centroids, not the triangles


def _plane_empty_zero(c, lo, hi, axis, pos):
    cost = solutions.plane_cost(c, lo, hi, axis, pos)
    return 0.0 if cost == np.inf else cost


def _bins_unclamped(c, lo, hi, bins):
    extent = c.max() - c.min()
    b = ((c - c.min()) * (bins / extent)).astype(np.int64) % bins  # bin B wraps into bin 0
    cost, _ = solutions.bin_costs(c, lo, hi, bins)
    return cost, np.cumsum(np.bincount(b, minlength=bins))[:-1]


def _bins_box_extent(c, lo, hi, bins):
    box_lo, box_hi = lo.min(0)[0], hi.max(0)[0]  # the triangles' box, not the centroids'
    b = np.clip(((c - box_lo) * (bins / (box_hi - box_lo))).astype(np.int64), 0, bins - 1)
    cost, _ = solutions.bin_costs(c, lo, hi, bins)
    return cost, np.cumsum(np.bincount(b, minlength=bins))[:-1]


def _bins_prefix_shift(c, lo, hi, bins):
    b = solutions.bin_index(c, c.min(), c.max(), bins)
    cost, _ = solutions.bin_costs(c, lo, hi, bins)
    return cost, np.cumsum(np.bincount(b, minlength=bins))[1:]  # counts bins 0..j+1


def _bins_wrong_cost(c, lo, hi, bins):
    cost, n_left = solutions.bin_costs(c, lo, hi, bins)
    return cost / 2 + 1, n_left  # right counts, costs not the SAH's


def _refit_forward(nodes, tri_index, corners):
    nodes = nodes.copy()
    for i in range(2, len(nodes)):  # forward order: parents before their children
        n, f = int(nodes["tri_count"][i]), int(nodes["left_first"][i])
        if n:
            tris = corners[tri_index[f : f + n]].reshape(-1, 3)
            nodes["aabb_min"][i], nodes["aabb_max"][i] = tris.min(0), tris.max(0)
        else:
            nodes["aabb_min"][i] = np.minimum(nodes["aabb_min"][f], nodes["aabb_min"][f + 1])
            nodes["aabb_max"][i] = np.maximum(nodes["aabb_max"][f], nodes["aabb_max"][f + 1])
    nodes[0] = _union_of_children(nodes, 0)
    return nodes


def _union_of_children(nodes, i):
    node = nodes[i].copy()
    f = int(node["left_first"])
    node["aabb_min"] = np.minimum(nodes["aabb_min"][f], nodes["aabb_min"][f + 1])
    node["aabb_max"] = np.maximum(nodes["aabb_max"][f], nodes["aabb_max"][f + 1])
    return node


def _refit_no_tri_index(nodes, tri_index, corners):
    return solutions.refit_loop(nodes, np.arange(len(tri_index)), corners)  # skips the lookup


def _refit_left_only(nodes, tri_index, corners):
    nodes = solutions.refit_loop(nodes, tri_index, corners)
    for i in range(len(nodes) - 1, -1, -1):
        if i != 1 and nodes["tri_count"][i] == 0:
            f = int(nodes["left_first"][i])
            nodes["aabb_min"][i], nodes["aabb_max"][i] = nodes["aabb_min"][f], nodes["aabb_max"][f]
    return nodes


def _refit_in_place(nodes, tri_index, corners):
    out = solutions.refit_loop(nodes, tri_index, corners)
    nodes[:] = out  # refits the tree's own array
    return out


def _object_renormalised(o, d, inv):
    o2, d2 = solutions.to_object(o, d, inv)
    return o2, d2 / np.linalg.norm(d2, axis=1, keepdims=True)  # renormalised: t changes meaning


def _object_forward(o, d, inv):
    return solutions.to_object(o, d, np.linalg.inv(inv))  # the transform, not its inverse


def _object_translated_direction(o, d, inv):
    o2, d2 = solutions.to_object(o, d, inv)
    return o2, d2 + inv[:3, 3]  # [d, 1]: the direction moved like a point


def _object_no_translation(o, d, inv):
    _, d2 = solutions.to_object(o, d, inv)
    return o @ inv[:3, :3].T, d2


def _box_two_corners(lo, hi, m):
    a = lo @ m[:3, :3].T + m[:3, 3]
    b = hi @ m[:3, :3].T + m[:3, 3]
    return np.minimum(a, b), np.maximum(a, b)  # only two corners


def _box_untransformed(lo, hi, m):
    return lo, hi


def _box_inverse(lo, hi, m):
    return solutions.world_box(lo, hi, np.linalg.inv(m))


def _best_match_greedy(lo, hi):
    # merges the first cluster with its best match without asking whether it agrees
    from bvhlab.core.bvh import box_area

    n = len(lo)
    left, right = np.full(2 * n - 1, -1), np.full(2 * n - 1, -1)
    box_lo, box_hi = np.concatenate([lo, lo[:-1]]), np.concatenate([hi, hi[:-1]])
    active = list(range(n))
    for new in range(n, 2 * n - 1):
        a, others = active[0], active[1:]
        area = box_area(
            np.minimum(box_lo[a], box_lo[others]), np.maximum(box_hi[a], box_hi[others])
        )
        b = others[int(np.argmin(area))]
        left[new], right[new] = a, b
        box_lo[new], box_hi[new] = (
            np.minimum(box_lo[a], box_lo[b]),
            np.maximum(box_hi[a], box_hi[b]),
        )
        active = [c for c in active if c not in (a, b)] + [new]
    return left, right, box_lo, box_hi


def _best_match_by(score):
    """The article's loop with another measure of a pair than its union's area."""

    def loop(lo, hi):
        import bvhlab.core.bvh as core_bvh

        real = core_bvh.box_area
        core_bvh.box_area = score
        try:
            return solutions.best_match_loop(lo, hi)
        finally:
            core_bvh.box_area = real

    return loop


def _volume(lo, hi):
    return np.prod(np.maximum(hi - lo, 0), axis=-1)


def _centre_gap(lo, hi):  # the union's diagonal: close centres, not a small box
    return np.linalg.norm(hi - lo, axis=-1) ** 3


def _best_match_no_root(lo, hi):
    left, right, box_lo, box_hi = solutions.best_match_loop(lo, hi)
    return left[:-1], right[:-1], box_lo[:-1], box_hi[:-1]  # stops one merge early


def _normal_wrong_corners(tri_ex, hits):
    ray = np.flatnonzero(hits.hit)
    prim, u, v = hits.prim[ray], hits.u[ray, None], hits.v[ray, None]
    n = u * tri_ex["N0"][prim] + v * tri_ex["N1"][prim] + (1 - u - v) * tri_ex["N2"][prim]
    return n / np.linalg.norm(n, axis=1, keepdims=True)  # weights on the wrong corners


def _normal_unnormalised(tri_ex, hits):
    ray = np.flatnonzero(hits.hit)
    prim, u, v = hits.prim[ray], hits.u[ray, None], hits.v[ray, None]
    return (1 - u - v) * tri_ex["N0"][prim] + u * tri_ex["N1"][prim] + v * tri_ex["N2"][prim]


def _normal_first_corner(tri_ex, hits):
    n = tri_ex["N0"][hits.prim[np.flatnonzero(hits.hit)]]  # one corner's normal, not a blend
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _unit(n):
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def _partition_le(centroids, index, first, count, axis, plane):
    part = index[first : first + count]
    left = centroids[part, axis] <= plane  # a centroid on the plane goes left
    index[first : first + count] = np.concatenate([part[left], part[~left]])
    return int(left.sum())


def _partition_x_only(centroids, index, first, count, axis, plane):
    return solutions.partition(centroids, index, first, count, 0, plane)  # ignores the axis


def _partition_whole_index(centroids, index, first, count, axis, plane):
    left = centroids[index, axis] < plane  # the whole array, not the node's slice
    n_left = int(left[first : first + count].sum())
    index[:] = np.concatenate([index[left], index[~left]])
    return n_left


def _partition_right_count(centroids, index, first, count, axis, plane):
    return count - solutions.partition(centroids, index, first, count, axis, plane)


def _texture_no_flip(pixels, uv):
    return solutions.sample_texture(pixels, uv * [1, -1] + [0, 1])  # v taken as the row


def _texture_nearest(pixels, uv):
    h, w, _ = pixels.shape
    col = np.round(uv[:, 0] * w - 0.5).astype(int) % w
    row = np.round((1 - uv[:, 1]) * h - 0.5).astype(int) % h
    return pixels[row, col]


def _texture_clamped(pixels, uv):
    return solutions.sample_texture(pixels, np.clip(uv, 0, 1))  # no wrapping


def _texture_half_texel(pixels, uv):
    h, w, _ = pixels.shape
    return solutions.sample_texture(pixels, uv + [0.5 / w, -0.5 / h])  # no -0.5 to the centre


def _near_generic(bvh, origin, direction, *, order="near", cull=True, lookup=True):
    from bvhlab import traverse

    nodes, tri = bvh.nodes, bvh.mesh.tri
    inv = traverse.inverse_directions(direction)
    t_best = np.float32(np.inf)

    def entry(i):
        best = t_best if cull else np.float32(np.inf)
        return traverse.intersect_boxes(
            origin, inv, best, nodes["aabb_min"][i], nodes["aabb_max"][i]
        )

    visits, stack = 0, [(0, entry(0))]
    while stack:
        node, t_entry = stack.pop()
        if t_entry >= (min(t_best, traverse.NO_HIT) if cull else traverse.NO_HIT):
            continue
        visits += 1
        first, count = int(nodes["left_first"][node]), int(nodes["tri_count"][node])
        if count:
            ids = (
                bvh.tri_index[first : first + count] if lookup else np.arange(first, first + count)
            )
            t, _, _ = traverse.intersect_triangles(
                origin, direction, tri["vertex0"][ids], tri["vertex1"][ids], tri["vertex2"][ids]
            )
            t_best = min(t_best, t.min())
            continue
        near, far = (first, entry(first)), (first + 1, entry(first + 1))
        if order == "near" and far[1] < near[1] or order == "far" and far[1] > near[1]:
            near, far = far, near
        stack += [far, near]
    return t_best, visits


def _tlas_variant(top, origin, direction, *, move="inverse", renormalise=False, first=False):
    import bvhlab
    from bvhlab import traverse

    inst, nodes = top.instances, top.nodes
    inv = traverse.inverse_directions(direction.astype(np.float32))
    t_best, best, stack = np.float32(np.inf), -1, [0]
    while stack:
        node = nodes[stack.pop()]
        entry = traverse.intersect_boxes(
            origin.astype(np.float32), inv, t_best, node["aabb_min"], node["aabb_max"]
        )
        if entry >= traverse.NO_HIT:
            continue
        f, c = int(node["left_first"]), int(node["tri_count"])
        if not c:
            stack += [f, f + 1]
            continue
        for k in top.inst_index[f : f + c]:
            matrix = {"inverse": inst.inverses[k], "forward": inst.transforms[k]}.get(move)
            if matrix is None:  # the world ray as it is
                o, d = origin[None], direction[None]
            else:
                o, d = solutions.to_object(origin[None], direction[None], matrix)
            if renormalise:
                d = d / np.linalg.norm(d)
            t = traverse.intersect(inst.blas[inst.blas_id[k]], bvhlab.Rays(o, d, t_max=t_best)).t[0]
            if t < t_best:
                t_best, best = t, int(k)
                if first:
                    return t_best, best
    return t_best, best


CASES = {
    "trace_tlas": (
        solutions.trace_tlas,
        [
            (lambda top, o, d: _tlas_variant(top, o, d, move=None), "object space"),
            (lambda top, o, d: _tlas_variant(top, o, d, move="forward"), "object space"),
            (lambda top, o, d: _tlas_variant(top, o, d, renormalise=True), "do not renormalise"),
            (lambda top, o, d: _tlas_variant(top, o, d, first=True), "does not end the ray"),
        ],
    ),
    "near_first": (
        solutions.near_first,
        [
            (lambda b, o, d: _near_generic(b, o, d, order="left"), "smaller entry first"),
            (lambda b, o, d: _near_generic(b, o, d, order="far"), "smaller entry first"),
            (lambda b, o, d: _near_generic(b, o, d, cull=False), "beyond the closest hit"),
            (lambda b, o, d: _near_generic(b, o, d, lookup=False), "tri_index"),
        ],
    ),
    "sample_texture": (
        solutions.sample_texture,
        [
            (_texture_no_flip, "bottom to top"),
            (_texture_nearest, "nearest texel"),
            (_texture_clamped, "wrap"),
            (_texture_half_texel, "half a texel"),
        ],
    ),
    "partition": (
        solutions.partition,
        [
            (_partition_le, "goes right"),
            (_partition_x_only, "whatever the axis"),
            (_partition_whole_index, "outside"),
            (_partition_right_count, "right side"),
        ],
    ),
    "slab_test": (
        solutions.slab_test,
        [
            (_slab_no_t_best, "t_near < t_best"),
            (_slab_behind, "t_far > 0"),
            (_slab_exit, "leaves the box"),
            (_slab_min_max_swapped, "latest entry"),
        ],
    ),
    "closest_t_brute": (
        solutions.closest_t_brute,
        [
            (_brute_farthest, "smallest t"),
            (_brute_behind, "behind"),
            (_brute_plane, "inside the triangle"),
            (_brute_miss_zero, "must get inf"),
        ],
    ),
    "sweep_costs": (
        solutions.sweep_costs,
        [
            (_sweep_divided, "nothing divided"),
            (_sweep_swapped, "counts are swapped"),
            (_sweep_off_by_one, "off by one"),
            (_sweep_all_n, "n - 1 places"),
        ],
    ),
    "child_probability": (
        None,
        [
            (lambda right: right / 2, "factor 2"),
            (lambda right: 1 / right, "over 1"),
            (lambda right: _child_volume_ratio(), "volumes"),
        ],
    ),
    "plane_cost": (
        solutions.plane_cost,
        [
            (_plane_le, "only centroid < position"),
            (_plane_volume, "volume"),
            (_plane_centroid_boxes, "whole triangles"),
            (_plane_empty_zero, "must cost inf"),
        ],
    ),
    "bin_costs": (
        solutions.bin_costs,
        [
            (_bins_unclamped, "clamp the bin index"),
            (_bins_box_extent, "extent of the centroids"),
            (_bins_prefix_shift, "prefix sum"),
            (_bins_wrong_cost, "the costs differ"),
        ],
    ),
    "fewest_bins": (
        None,
        [
            (lambda right: 2 * right, "fewest"),
            (lambda right: right // 2, "more than 1%"),
            (lambda right: 3, "not one of the bin counts"),
        ],
    ),
    "refit_loop": (
        solutions.refit_loop,
        [
            (_refit_forward, "children before their parent"),
            (_refit_no_tri_index, "tri_index"),
            (_refit_left_only, "left child"),
            (_refit_in_place, "refit a copy"),
        ],
    ),
    "explode_over_2x": (
        None,
        [
            (lambda right: right - 1, "too early"),
            (lambda right: right + 1, "earlier frame"),
            (lambda right: 0, "frame number"),
        ],
    ),
    "to_object": (
        solutions.to_object,
        [
            (_object_renormalised, "do not renormalise"),
            (_object_forward, "M^-1"),
            (_object_translated_direction, "no translation"),
            (_object_no_translation, "not translated"),
        ],
    ),
    "world_box": (
        solutions.world_box,
        [
            (_box_two_corners, "all 8"),
            (_box_untransformed, "object-space box"),
            (_box_inverse, "uses the inverse"),
        ],
    ),
    "best_match_loop": (
        solutions.best_match_loop,
        [
            (_best_match_greedy, "only when B's best match is A"),
            (_best_match_by(_volume), "surface area of their union"),
            (_best_match_by(_centre_gap), "surface area of their union"),
            (_best_match_no_root, "47 merges"),
        ],
    ),
    "cheapest_window": (
        None,
        [
            (lambda right: 255 if right != 255 else 1, "widest window"),
            (lambda right: 3, "not one of the windows"),
            (lambda right: [w for w in checks.WINDOWS_06 if w not in (right, 255)][0], "costs"),
        ],
    ),
    "shading_normal": (
        solutions.shading_normal,
        [
            (_normal_wrong_corners, "w = 1 - u - v for N0"),
            (_normal_unnormalised, "normalise after interpolating"),
            (_normal_first_corner, "differ"),
        ],
    ),
    "normal_to_world": (
        solutions.normal_to_world,
        [
            (lambda n, m: _unit(n @ m[:3, :3].T), "M n"),
            (lambda n, m: _unit(n @ np.linalg.inv(m[:3, :3]).T), "without the transpose"),
            (lambda n, m: n @ np.linalg.inv(m[:3, :3]), "normalise"),
            (lambda n, m: _unit(n @ m[:3, :3].T + m[:3, 3]), "translation"),
        ],
    ),
    "reflect": (
        solutions.reflect,
        [
            (lambda d, n: d - (d * n).sum(1, keepdims=True) * n, "subtract it twice"),
            (lambda d, n: d + 2 * (d * n).sum(1, keepdims=True) * n, "doubled, not flipped"),
            (lambda d, n: -solutions.reflect(d, n), "backwards"),
        ],
    ),
    "refract": (
        solutions.refract,
        [
            (
                lambda d, n, eta: (solutions.refract(d, n, eta)[0], np.zeros(len(d), bool)),
                "total internal reflection on",
            ),
            (lambda d, n, eta: solutions.refract(d, n, 1 / eta), "eta is n1 / n2"),
            (
                lambda d, n, eta: (
                    solutions.refract(d, n, eta)[0]
                    - 2 * (solutions.refract(d, n, eta)[0] * n).sum(1, keepdims=True) * n,
                    solutions.refract(d, n, eta)[1],
                ),
                "turns back out",
            ),
        ],
    ),
    "critical_angle": (
        None,
        [
            (lambda right: round(right), "rounded"),
            (lambda right: float(np.degrees(np.arccos(1 / 1.5))), "arccos"),
            (lambda right: float(np.radians(right)), "radians"),
            (lambda right: 1 / 1.5, "ratio of indices"),
        ],
    ),
    "trace_one": (
        solutions.trace_one,
        [
            (lambda bvh, o, d: _trace_first_leaf(bvh, o, d), "do not stop at the first leaf"),
            (lambda bvh, o, d: _trace_left_only(bvh, o, d), "push both children"),
            (lambda bvh, o, d: _trace_no_tri_index(bvh, o, d), "tri_index"),
        ],
    ),
    "warp_efficiency": (
        None,
        [
            (lambda right: 1 / right, "at most 1"),
            (lambda right: _warp_variant("columns"), "consecutive rays"),
            (lambda right: _warp_variant("global"), "slowest lane"),
        ],
    ),
    "split_bits": (
        solutions.split_bits,
        [
            (lambda n, p: 20, "fixed 20-bit"),
            (lambda n, p: solutions.split_bits(n, p) + 1, "one bit more"),
            (lambda n, p: solutions.split_bits(n, p) - 1, "one bit too few"),
            (lambda n, p: max(1, int(p - 1).bit_length()), "raise ValueError"),
        ],
    ),
    "most_dragons": (
        None,
        [
            (lambda right: 4096, "12-bit"),
            (lambda right: right + 1, "overflow"),
            (lambda right: right - 1, "more fit"),
        ],
    ),
    "pareto_front": (
        solutions.pareto_front,
        [
            (
                lambda x, y: np.sort(
                    np.concatenate([solutions.pareto_front(x, y), [int(np.argmax(y))]])
                ),
                "beaten by another",
            ),
            (lambda x, y: solutions.pareto_front(x, y)[::-1], "order"),
            (lambda x, y: _pareto_with_ties(x, y), "ties a kept one"),
        ],
    ),
}


def _child_volume_ratio():
    p_lo, p_hi, c_lo, c_hi = (np.asarray(x, np.float64) for x in checks._child_boxes())
    return float(np.prod(c_hi - c_lo) / np.prod(p_hi - p_lo))


def _trace_generic(bvh, origin, direction, *, first_leaf=False, left_only=False, lookup=True):
    from bvhlab import traverse

    nodes, tri = bvh.nodes, bvh.mesh.tri
    inv = traverse.inverse_directions(direction)
    t_best, stack = np.float32(np.inf), [0]
    while stack:
        node = nodes[stack.pop()]
        entry = traverse.intersect_boxes(origin, inv, t_best, node["aabb_min"], node["aabb_max"])
        if entry >= traverse.NO_HIT:
            continue
        first, count = int(node["left_first"]), int(node["tri_count"])
        if count:
            ids = (
                bvh.tri_index[first : first + count] if lookup else np.arange(first, first + count)
            )
            t, _, _ = traverse.intersect_triangles(
                origin, direction, tri["vertex0"][ids], tri["vertex1"][ids], tri["vertex2"][ids]
            )
            t_best = min(t_best, t.min())
            if first_leaf and np.isfinite(t_best):
                return t_best
        else:
            stack += [first] if left_only else [first + 1, first]  # near child last: popped first
    return t_best


def _trace_first_leaf(bvh, o, d):
    return _trace_generic(bvh, o, d, first_leaf=True)


def _trace_left_only(bvh, o, d):
    return _trace_generic(bvh, o, d, left_only=True)


def _trace_no_tri_index(bvh, o, d):
    return _trace_generic(bvh, o, d, lookup=False)


def _warp_variant(kind):
    visits = np.asarray(checks._warp_visits(), float)
    if kind == "global":
        return float(visits.mean() / visits.max())
    columns = visits.reshape(32, -1).T  # warps down the columns, not 32 consecutive rays
    return float((columns.mean(axis=1) / columns.max(axis=1)).mean())


def _pareto_with_ties(x, y):
    x, y = np.asarray(x, float), np.asarray(y, float)
    order = np.lexsort((y, x))
    best = np.minimum.accumulate(y[order])
    before = np.concatenate([[np.inf], best[:-1]])
    return order[y[order] <= before]  # keeps points that only tie the best so far


def test_every_check_has_cases():
    from test_tutorial_checks_gpu import CASES as GPU_CASES  # notebooks 06, 09, 11

    cases = {**CASES, **GPU_CASES}
    assert set(cases) == set(checks.CHECKS)
    for name, (_, wrongs) in cases.items():
        assert len(wrongs) >= 3, f"{name}: fewer than three wrong answers"


def _answer_text(right) -> list[str]:
    """How a value check's answer could appear in a message (to prove it is not given away)."""
    if isinstance(right, str):
        return [repr(right)]
    value = float(right)
    if value == int(value):
        return [f"{int(value)}", f"{int(value):,}"]
    return [f"{value:.2f}", f"{value:.3f}", f"{value:.4f}"]


@pytest.mark.parametrize("name", sorted(CASES))
def test_check_passes_reference(name):
    right, _ = CASES[name]
    if right is None:  # a check of a value: the right value is computed
        right = checks.reference_answer(name)
    result = checks.check(name, right)
    assert result.ok, f"{name}: the reference solution fails its check: {result.why}"
    assert not checks.check(name, None).ok


CASE_IDS = [(name, k) for name in sorted(CASES) for k in range(len(CASES[name][1]))]


@pytest.mark.parametrize("name, k", CASE_IDS, ids=[f"{n}-{k}" for n, k in CASE_IDS])
def test_check_fails_wrong_answer_naming_its_cause(name, k):
    right, wrongs = CASES[name]
    wrong, cause = wrongs[k]
    if right is None:
        right = checks.reference_answer(name)
        wrong = wrong(right)
        assert wrong != right, f"{name}: wrong answer {k} equals the right one"
    result = checks.check(name, wrong)
    assert not result.ok, f"{name}: wrong answer {k} passes its check: {result.why}"
    assert cause.lower() in result.why.lower(), (
        f"{name}: wrong answer {k} should be told {cause!r}; the check said {result.why!r}"
    )
    if CASES[name][0] is None:  # a value check must not print the right value
        import re

        # the wrong answer itself and a list of the choices may appear; the answer alone not
        message = re.sub(r"\([^)]*,[^)]*\)", "", result.why).replace(f"{wrong}", "")
        for text in _answer_text(checks.reference_answer(name)):
            assert not re.search(rf"(?<![\d.]){re.escape(text)}(?![\d])", message), (
                f"{name}: the message gives the answer away: {result.why!r}"
            )


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The docs site (executed notebooks + API reference), built once with warnings as errors."""
    import importlib.util

    pytest.importorskip("myst_nb")
    pytest.importorskip("numpydoc")
    sphinx_cmd = pytest.importorskip("sphinx.cmd.build")
    if importlib.util.find_spec("sphinx-mathjax-offline") is None:
        pytest.skip("the site serves MathJax itself: pip install sphinx-mathjax-offline")
    docs = TUTORIALS.parent / "docs"
    out = tmp_path_factory.mktemp("site") / "html"
    assert sphinx_cmd.build_main(["-W", "-q", "-b", "html", str(docs), str(out)]) == 0
    return out


def test_site_builds(site):
    """Every tutorial has its page, with its figures, and no page loads anything from the web."""
    import re

    for source in SOURCES:
        page = (site / "tutorials" / f"{source.stem}.html").read_text()
        assert "<img" in page, f"{source.stem}: the executed notebook's figures are on its page"
        for url in re.findall(r"<(?:script|link|img)[^>]*(?:src|href)=\"(https?://[^\"]+)", page):
            pytest.fail(f"{source.stem}.html loads {url}: the site must work offline")
    assert (site / "_static" / "mathjax" / "tex-chtml.js").exists()


#: Marks each image as loaded or not once the page's scripts ran (injected into a copy).
_PROBE = (
    '<script>window.addEventListener("load", () => { for (const i of document.images) '
    'i.setAttribute("data-loaded", String(i.complete && i.naturalWidth > 0)); });</script>'
)


def _browser() -> str | None:
    import shutil

    return next(
        (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p),
        None,
    )


def _rendered(browser: str, page: Path) -> str:
    """The DOM of ``page`` after its scripts ran, in headless Chromium."""
    import subprocess

    probe = page.with_name(f"_probe_{page.name}")
    probe.write_text(page.read_text().replace("</body>", _PROBE + "</body>"))
    out = subprocess.run(
        [
            browser,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=8000",
            "--dump-dom",
            probe.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    return out.stdout


def test_site_renders_offline_in_a_browser(site):
    """Each tutorial page in headless Chromium, offline: its formulas typeset by the site's own
    MathJax, its tables real <table> elements, every image loaded."""
    import json
    from concurrent.futures import ThreadPoolExecutor

    browser = _browser()
    if browser is None:
        pytest.skip("no Chromium here (Debian: apt-get install chromium): the browser check skips")
    pages = [site / "tutorials" / f"{s.stem}.html" for s in SOURCES]
    with ThreadPoolExecutor(4) as pool:
        doms = list(pool.map(lambda p: _rendered(browser, p), pages))
    for source, dom in zip(SOURCES, doms):
        name = source.stem
        assert "</html>" in dom, f"{name}: Chromium returned no page"
        notebook = json.loads(source.with_suffix(".ipynb").read_text())
        text = "".join(
            "".join(c["source"]) for c in notebook["cells"] if c["cell_type"] == "markdown"
        )
        if "$" in text:
            assert "<mjx-container" in dom, f"{name}: the formulas are not typeset (MathJax)"
            assert "$$" not in dom, f"{name}: a display formula is left as LaTeX source"
        tables = sum(
            "text/html" in o.get("data", {}) and "<table" in "".join(o["data"]["text/html"])
            for c in notebook["cells"]
            if c["cell_type"] == "code"
            for o in c.get("outputs", [])
        )
        markdown_tables = text.count("\n|---") + text.count("\n| ---")
        assert dom.count("<table") >= tables + markdown_tables, f"{name}: a table is not a <table>"
        assert "| --- |" not in dom and "|---|" not in dom, f"{name}: a table is left as text"
        images = dom.count("<img")
        assert images and dom.count('data-loaded="true"') == images, (
            f"{name}: an image did not load"
        )
