"""Check cells of the tutorials: ``check(name, value)`` says right or wrong, and why.

Every hands-on cell and every exercise ends with ``check("<name>", <the student's answer>)``.
The answer is a function (a slab test, a split cost, a refit loop, ...) or a value; the check
compares it with bvhlab's own code on inputs of its own making and returns a :class:`Result`
(true when right), shown as one line. ``tests/test_tutorials.py`` calls every check twice:
with the reference in ``solutions.py`` (must pass) and with a wrong answer (must fail).

A check never raises for a wrong answer: an exception inside the student's code is reported as
"wrong" with the exception's message, and ``None`` (a cell not written yet) as "not done".
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import bvhlab
from bvhlab import binned, build, refit, sah, traverse

#: name -> (what it checks, checker(value) -> (ok, why))
CHECKS: dict = {}
#: name -> answer() for the checks of a value
ANSWERS: dict = {}


@dataclass
class Result:
    """Outcome of one check: ``ok`` and the reason, shown as one line."""

    name: str
    ok: bool
    why: str

    def __bool__(self) -> bool:
        return self.ok

    def __repr__(self) -> str:
        mark = (
            "✔ right"
            if self.ok
            else ("… not done" if self.why.startswith("not done") else "✘ wrong")
        )
        return f"{mark} ({self.name}): {self.why}"


def check(name: str, value) -> Result:
    """Check ``value`` against check ``name``; returns the :class:`Result`, which shows as one
    line (✔ right, ✘ wrong or … not done, and why) as the last expression of a cell."""
    if name not in CHECKS:
        raise KeyError(f"no check named {name!r}; known: {', '.join(sorted(CHECKS))}")
    about, checker = CHECKS[name]
    not_done = f"not done yet: write {about}, or reveal the reference solution below"
    if value is None or value is Ellipsis:
        result = Result(name, False, not_done)
    else:
        try:
            ok, why = checker(_guard(value) if callable(value) else value)
        except NotDone:
            ok, why = False, not_done
        except Exception as err:  # the student's code failed: report it, do not crash the cell
            ok, why = False, f"your code raised {type(err).__name__}: {err}"
        result = Result(name, bool(ok), why)
    return result


class NotDone(Exception):
    """Raised when a student's function returns None (its cell is still the stub)."""


def _guard(function):
    """``function``, raising :class:`NotDone` where it returns None."""

    def guarded(*args, **kwargs):
        out = function(*args, **kwargs)
        if out is None:
            raise NotDone
        return out

    return guarded


def _register(name: str, about: str, answer=None):
    """Register a check; ``answer()`` computes the right value for checks of a value (an
    exercise's number), so that the tests can call the check with it."""

    def wrap(checker):
        CHECKS[name] = (about, checker)
        if answer is not None:
            ANSWERS[name] = answer
        return checker

    return wrap


def reference_answer(name: str):
    """The right answer of a value check (computed with ``solutions``)."""
    return ANSWERS[name]()


def _first_difference(a: np.ndarray, b: np.ndarray) -> str:
    bad = np.flatnonzero(~np.isclose(a, b, rtol=1e-6, atol=0, equal_nan=True) & ~(a == b))
    if len(bad) == 0:
        return "shapes differ" if a.shape != b.shape else "no difference"
    i = bad[0]
    return f"{len(bad)} of {a.size} differ; first at {i}: yours {a.flat[i]!r}, bvhlab {b.flat[i]!r}"


# ---------------------------------------------------------------------------------------------
# 01 basics


def _slab_cases(n: int = 4000, seed: int = 1):
    """Rays and boxes that cover the slab test's cases: hits, misses, boxes behind the ray,
    boxes beyond the closest hit so far, rays starting inside, axis-parallel rays."""
    rng = np.random.default_rng(seed)
    o = rng.normal(size=(n, 3)).astype(np.float32)
    d = rng.normal(size=(n, 3)).astype(np.float32)
    d[: n // 8, rng.integers(0, 3)] = 0  # axis-parallel components
    lo = (rng.normal(size=(n, 3)) - 0.5).astype(np.float32)
    hi = lo + rng.random((n, 3)).astype(np.float32) * 2
    t_best = np.where(rng.random(n) < 0.3, rng.random(n) * 2, np.inf).astype(np.float32)
    return o, traverse.inverse_directions(d), t_best, lo, hi


@_register("slab_test", "slab_test(origins, inv_directions, t_best, box_min, box_max)")
def _check_slab(f):
    o, inv, t_best, lo, hi = _slab_cases()
    want = traverse.intersect_boxes(o, inv, t_best, lo, hi)
    got = np.asarray(f(o, inv, t_best, lo, hi), np.float32)
    if got.shape != want.shape:
        return False, f"returns shape {got.shape}, expected {want.shape} (one distance per ray)"
    hit_w, hit_g = want < np.inf, got < np.inf
    if not np.array_equal(hit_w, hit_g):
        i = np.flatnonzero(hit_w != hit_g)[0]
        what = "hits" if hit_g[i] else "misses"
        reason = (
            "the box lies behind the ray (t_far <= 0)"
            if hit_g[i]
            and want[i] == np.inf
            and np.maximum((lo[i] - o[i]) * inv[i], (hi[i] - o[i]) * inv[i]).min() <= 0
            else "check t_far >= t_near, t_near < t_best and t_far > 0"
        )
        return (
            False,
            f"ray {i}: yours {what}, bvhlab's does not ({reason}); {int((hit_w != hit_g).sum())} rays differ",
        )
    if not np.array_equal(got[hit_w], want[hit_w]):
        return False, "same hits, but entry distances differ: " + _first_difference(got, want)
    return True, f"same hits and entry distances as traverse.intersect_boxes on {len(o)} cases"


@_register("closest_t_brute", "closest_t_brute(mesh, rays) -> (N,) closest t (inf: miss)")
def _check_brute(f):
    mesh = bvhlab.load("article1")
    rays = bvhlab.Rays.looking_at(mesh.bounds, 24, 24)
    want = traverse.intersect(build_naive(mesh), rays, intersection="mt").t
    got = np.asarray(f(mesh, rays), np.float64)
    if got.shape != want.shape:
        return False, f"returns shape {got.shape}, expected {want.shape}"
    if not np.array_equal(got < np.inf, want < np.inf):
        return (
            False,
            f"{int(((got < np.inf) != (want < np.inf)).sum())} rays hit in one and miss in the other",
        )
    if not np.allclose(got[want < np.inf], want[want < np.inf], rtol=1e-6):
        return False, "hit distances differ (the closest hit is the minimum over all triangles)"
    return (
        True,
        f"brute force and the BVH agree on all {len(rays)} rays ({int((want < np.inf).sum())} hits)",
    )


def build_naive(mesh):
    from bvhlab import naive

    return naive.build(mesh)


# ---------------------------------------------------------------------------------------------
# 02 SAH


def _same_tree(a, b, what: str):
    if np.array_equal(a.nodes, b.nodes) and np.array_equal(a.tri_index, b.tri_index):
        return True, f"the same tree as {what}: {a.node_count} nodes, node for node"
    from bvhlab.core.bvh import sah_cost

    ca, cb = sah_cost(a), sah_cost(b)
    if len(a.nodes) == len(b.nodes):
        i = int(np.flatnonzero(a.nodes != b.nodes)[0])
        where = f"first different node: {i}"
    else:
        where = f"{a.node_count} nodes against {b.node_count}"
    return False, f"a different tree from {what} ({where}; SAH cost {ca:.4f} against {cb:.4f})"


@_register("sweep_costs", "sweep_costs(lo, hi) -> (n-1,) costs n_L A_L + n_R A_R")
def _check_sweep(f):
    import solutions

    mesh = bvhlab.load("spiky:1500")
    lo_hi = mesh.corners.min(axis=1), mesh.corners.max(axis=1)
    order = np.argsort(mesh.tri["centroid"][:, 0], kind="stable")
    got = np.asarray(f(lo_hi[0][order], lo_hi[1][order]), np.float64)
    want = solutions.sweep_costs(lo_hi[0][order], lo_hi[1][order])
    if got.shape != want.shape:
        return (
            False,
            f"returns shape {got.shape}; a node of n triangles has n - 1 splits ({want.shape})",
        )
    if not np.allclose(got, want, rtol=1e-5):
        return False, "costs differ from n_L A_L + n_R A_R: " + _first_difference(got, want)
    mine = build.build_tree(
        mesh, solutions.per_node(lambda node: solutions.sah_split_node(node, costs=f))
    )
    return _same_tree(mine, sah.build(mesh), "sah.build")


def _child_probability_answer():
    import solutions

    tree = sah.build(bvhlab.load("spiky:1500"))
    n = tree.nodes
    left = int(n["left_first"][0])
    return solutions.child_probability(
        n["aabb_min"][0], n["aabb_max"][0], n["aabb_min"][left], n["aabb_max"][left]
    )


@_register(
    "child_probability",
    "P(hit child | hit parent) for the root's left child of sah.build(bvhlab.load('spiky:1500'))",
    answer=_child_probability_answer,
)
def _check_probability(p):
    want = _child_probability_answer()
    p = float(p)
    if abs(p - want) <= 1e-4 * want:
        return True, f"A_child / A_parent = {want:.4f}"
    if abs(p - want / 2) < 1e-3 or abs(p - 2 * want) < 1e-3:
        return (
            False,
            f"{p:.4f}: off by a factor 2; both areas use the same formula, the factor cancels",
        )
    return (
        False,
        f"{p:.4f}; the surface area ratio of the two boxes is the answer (not volumes, not counts)",
    )


# ---------------------------------------------------------------------------------------------
# 03 binned


def _node_data(n: int = 400, seed: int = 3):
    mesh = bvhlab.load(f"spiky:{n}")
    c = mesh.tri["centroid"]
    return c, mesh.corners.min(axis=1), mesh.corners.max(axis=1)


@_register("plane_cost", "plane_cost(centroids, lo, hi, axis, position) -> float")
def _check_plane_cost(f):
    import solutions

    c, lo, hi = _node_data()
    rng = np.random.default_rng(5)
    for k in range(3):
        for pos in [*rng.choice(c[:, k], 6), c[:, k].min(), c[:, k].max() + 1]:
            want = solutions.plane_cost(c, lo, hi, k, pos)
            got = float(f(c, lo, hi, k, pos))
            if not (
                got == want or np.isclose(got, want, rtol=1e-5) or (got >= 1e30 and want == np.inf)
            ):
                side = (
                    " (a side with no triangle: the plane is useless, cost inf)"
                    if want == np.inf
                    else ""
                )
                return (
                    False,
                    f"axis {k}, plane at {pos:.4f}: yours {got:.6g}, expected {want:.6g}{side}",
                )
    return True, "right on 24 planes (inside, at the ends, beyond the last centroid)"


@_register("bin_costs", "bin_costs(centroid, lo, hi, bins) -> (cost, n_left), each (bins-1,)")
def _check_bin_costs(f):
    import solutions

    mesh = bvhlab.load("spiky:1500")
    c, lo, hi = mesh.tri["centroid"], mesh.corners.min(axis=1), mesh.corners.max(axis=1)
    for bins in (2, 8, 13):
        got_c, got_n = (np.asarray(x) for x in f(c[:, 0], lo, hi, bins))
        want_c, want_n = solutions.bin_costs(c[:, 0], lo, hi, bins)
        if got_c.shape != (bins - 1,):
            return False, f"{bins} bins give {bins - 1} planes; yours returns {got_c.shape}"
        if not np.array_equal(got_n, want_n):
            return (
                False,
                f"{bins} bins: left counts differ (bin index min(B-1, (c-min) B/extent)?): "
                + _first_difference(got_n, want_n),
            )
        if not np.allclose(got_c, want_c, rtol=1e-5):
            return False, f"{bins} bins: costs differ: " + _first_difference(got_c, want_c)
    mine = build.build_tree(
        mesh,
        solutions.per_node(lambda node: solutions.binned_split_node(node, 8, costs=f)),
        presorted=False,
    )
    return _same_tree(mine, binned.build(mesh, bins=8), "binned.build(bins=8)")


def _fewest_bins_answer():
    import solutions

    from bvhlab.core.bvh import sah_cost

    mesh = _series("unity", "spiky:12000")
    sweep = sah_cost(sah.build(mesh))
    costs = {b: sah_cost(binned.build(mesh, bins=b)) for b in BIN_COUNTS}
    return solutions.fewest_bins_within(costs, sweep), costs, sweep


#: The bin counts of notebook 03's exercise.
BIN_COUNTS = (2, 4, 8, 16, 32, 64)


@_register(
    "fewest_bins",
    "the fewest bins (of 2, 4, 8, 16, 32, 64) whose tree costs within 2% "
    "of the sweep's on unity.tri",
    answer=lambda: _fewest_bins_answer()[0],
)
def _check_fewest_bins(answer):
    want, costs, sweep = _fewest_bins_answer()
    if int(answer) == want:
        return True, f"{want} bins: cost {costs[want] / sweep:.4f} x the sweep's"
    ratio = costs.get(int(answer))
    more = f" ({int(answer)} bins cost {ratio / sweep:.4f} x the sweep's)" if ratio else ""
    return False, f"{answer} is not the fewest bins within 2%{more}"


def _series(name, fallback):
    import helpers

    return helpers.series_mesh(name, fallback)


# ---------------------------------------------------------------------------------------------
# 04 animation


@_register("refit_loop", "refit_loop(nodes, tri_index, corners) -> refitted copy of nodes")
def _check_refit(f):
    mesh = bvhlab.load("terrain:3000")
    tree = binned.build(mesh)
    moved = refit.twist(mesh, 0.8)
    before = tree.nodes.copy()
    got = f(tree.nodes, tree.tri_index, moved.corners)
    if not np.array_equal(tree.nodes, before):
        return False, "your loop changed the tree's own node array: refit a copy"
    want = refit.refit(tree, moved).nodes
    if got.dtype != want.dtype or got.shape != want.shape:
        return False, "returns a different array: return the node array, same dtype and length"
    for field in ("left_first", "tri_count"):
        if not np.array_equal(got[field], want[field]):
            return False, f"{field} changed: a refit keeps the topology, only boxes move"
    wrong = np.flatnonzero(
        (got["aabb_min"] != want["aabb_min"]).any(1) | (got["aabb_max"] != want["aabb_max"]).any(1)
    )
    if len(wrong):
        leaf = bool(want["tri_count"][wrong[0]] > 0)
        hint = "its triangles' box" if leaf else "the union of its two children (refitted first?)"
        return (
            False,
            f"{len(wrong)} boxes differ; first: node {wrong[0]} ({'leaf' if leaf else 'interior'}), should be {hint}",
        )
    return True, f"all {tree.node_count} boxes equal refit.refit's"


#: Notebook 04's exercise: explode by this share of the mesh size per frame.
EXPLODE_STEP = 0.004


def _explode_answer():
    from bvhlab.core.bvh import sah_cost

    mesh = _series("bigben", "terrain:20000")
    tree = binned.build(refit.explode(mesh, 0.0))
    for frame in range(1, 50):
        moved = refit.explode(mesh, EXPLODE_STEP * frame)
        ratio = sah_cost(refit.refit(tree, moved)) / sah_cost(binned.build(moved))
        if ratio > 2.0:
            return frame, ratio
    return None, ratio


@_register(
    "explode_over_2x",
    "the first frame of refit.explode(mesh, EXPLODE_STEP * frame) whose "
    "refitted tree costs over twice a rebuilt one",
    answer=lambda: _explode_answer()[0],
)
def _check_explode(answer):
    want, ratio = _explode_answer()
    if answer == want:
        return True, f"frame {want}: the refitted tree costs {ratio:.2f} x a fresh build"
    hint = (
        "too early: the ratio is still below 2 there"
        if answer is not None and answer < want
        else "the first frame over 2 comes before"
    )
    return False, f"{answer}: {hint}"


# ---------------------------------------------------------------------------------------------
# 05 instances


def _instance_case():
    from bvhlab.core.instances import rotation, scaling, translation

    m = translation([0.3, -0.2, 1.5]) @ rotation([1, 2, 0.5], 0.9) @ scaling([1.5, 0.5, -0.8])
    return m, np.linalg.inv(m)


@_register("to_object", "to_object(origins, directions, inverse) -> (origins', directions')")
def _check_to_object(f):
    from bvhlab.core.instances import to_object_space

    transform, inverse = _instance_case()
    rays = bvhlab.Rays.random([[-1, -1, -1], [1, 1, 1]], 500, seed=2)
    o, d = (
        np.asarray(x, np.float64)
        for x in f(rays.origins.astype(np.float64), rays.directions.astype(np.float64), inverse)
    )
    want = to_object_space(rays, inverse)
    if not np.allclose(o, want.origins, atol=1e-5):
        return (
            False,
            "origins differ: a point takes the whole inverse, M^-1 [o, 1] (rotation and translation)",
        )
    if np.allclose(
        d / np.linalg.norm(d, axis=1, keepdims=True),
        want.directions / np.linalg.norm(want.directions, axis=1, keepdims=True),
        atol=1e-5,
    ) and not np.allclose(d, want.directions, atol=1e-5):
        return (
            False,
            "directions point the right way but have another length: do not renormalise (t must keep its world meaning)",
        )
    if not np.allclose(d, want.directions, atol=1e-5):
        return (
            False,
            "directions differ: a direction takes only the 3x3 part, M^-1 [d, 0] (no translation)",
        )
    return True, "same object-space rays as instances.to_object_space, t unchanged"


@_register("world_box", "world_box(box_min, box_max, transform) -> (lo, hi)")
def _check_world_box(f):
    from bvhlab.core.instances import Instances

    tree = binned.build(bvhlab.load("spiky:500"))
    transform, _ = _instance_case()
    want = Instances.of(tree, transform).world_bounds[0]
    lo, hi = (
        np.asarray(x, np.float64)
        for x in f(
            tree.nodes["aabb_min"][0].astype(np.float64),
            tree.nodes["aabb_max"][0].astype(np.float64),
            transform,
        )
    )
    if np.allclose(lo, want[0], atol=1e-6) and np.allclose(hi, want[1], atol=1e-6):
        return True, "the bounds of the 8 transformed corners, as Instances.world_bounds"
    if np.all(lo >= want[0] - 1e-6) and np.all(hi <= want[1] + 1e-6):
        return False, "too small: transforming only min and max misses corners; take all 8"
    return (
        False,
        f"yours {lo.round(3)}..{hi.round(3)}, expected {want[0].round(3)}..{want[1].round(3)}",
    )


# ---- notebooks 06-11 (tutor2) ----
# ---------------------------------------------------------------------------------------------
# 06 tlas


@_register("best_match_loop", "best_match_loop(lo, hi) -> (left, right, box_lo, box_hi)")
def _check_best_match(f):
    import solutions

    from bvhlab import tlas

    rng = np.random.default_rng(6)
    centre = rng.uniform(-5, 5, (48, 3)).astype(np.float32)
    half = rng.uniform(0.1, 1.0, (48, 3)).astype(np.float32)
    lo, hi = centre - half, centre + half
    left, right, box_lo, box_hi = (np.asarray(x) for x in f(lo.copy(), hi.copy()))
    if len(left) != 2 * len(lo) - 1:
        return False, f"{len(left)} nodes: a binary tree over 48 boxes has 95 (47 merges)"
    want_left, want_right, want_lo, want_hi = tlas.agglomerate(lo, hi, window=len(lo))
    if not np.allclose(box_lo[-1], want_lo[-1]) or not np.allclose(box_hi[-1], want_hi[-1]):
        return False, "the last node (the root) does not bound all 48 boxes"
    got, want = solutions.tree_clusters(left, right), solutions.tree_clusters(want_left, want_right)
    if got != want:
        return (
            False,
            f"{len(got - want)} of your 47 clusters are not in the best-match tree: merge A and "
            "B only when B's best match is A again",
        )
    return True, "the same 47 clusters as tlas.agglomerate with a window over all boxes"


#: Notebook 06's exercise: the windows tried, on the article-6 grid at this time.
WINDOWS_06 = (1, 2, 4, 8, 16, 64, 255)
TIME_06 = 0.5


def _window_costs():
    from bvhlab import tlas
    from bvhlab.scenes import worlds

    world = worlds.article6(TIME_06, blas=binned.build(bvhlab.load("icosphere:500")))
    lo = world.world_bounds[:, 0].astype(np.float32)
    hi = world.world_bounds[:, 1].astype(np.float32)
    costs = {}
    for window in WINDOWS_06:
        nodes, index = tlas.flatten(*tlas.agglomerate(lo, hi, window=window))
        costs[window] = tlas.TLAS(world, nodes, index, 32, "agglomerative", 0.0).sah_cost()
    return costs


def _cheapest_window():
    costs = _window_costs()
    return min(costs, key=costs.get)


@_register(
    "cheapest_window",
    "the window of WINDOWS_06 whose TLAS over worlds.article6(TIME_06) costs least",
    answer=_cheapest_window,
)
def _check_cheapest_window(answer):
    costs = _window_costs()
    want = min(costs, key=costs.get)
    if answer == want:
        return (
            True,
            f"window {want}: SAH cost {costs[want]:.3f}, cheaper than the widest window's {costs[255]:.3f}",
        )
    if answer not in costs:
        return False, f"{answer} is not one of the windows tried {WINDOWS_06}"
    return False, f"window {answer} costs {costs[answer]:.3f}; one window gives less"


# ---------------------------------------------------------------------------------------------
# 07 shading


def _smooth_sphere():
    """An icosphere with slightly perturbed vertex normals (so that interpolation shows), its
    BVH and rays at it."""
    from bvhlab.core.mesh import Mesh

    base = bvhlab.load("icosphere:500")
    rng = np.random.default_rng(7)
    normals = base.vertices / np.linalg.norm(base.vertices, axis=1, keepdims=True)
    normals = normals + 0.2 * rng.normal(size=normals.shape)
    mesh = Mesh(base.vertices, base.faces, name="bumpy sphere", normals=normals)
    rays = bvhlab.Rays.looking_at(mesh.bounds, 48, 48)
    return mesh, rays, traverse.intersect(binned.build(mesh), rays)


@_register("shading_normal", "shading_normal(tri_ex, hits) -> (K, 3) unit normals")
def _check_shading_normal(f):
    from bvhlab import shading

    mesh, rays, hits = _smooth_sphere()
    got = np.asarray(f(mesh.tri_ex, hits), np.float64)
    want = shading.surface(mesh, hits, rays).normal.astype(np.float64)
    if got.shape != want.shape:
        return False, f"shape {got.shape}: one normal per hit ray, {want.shape}"
    if not np.allclose(np.linalg.norm(got, axis=1), 1, atol=1e-4):
        return False, "your normals are not unit length: normalise after interpolating"
    d = rays.directions[np.flatnonzero(hits.hit)]
    got = got * np.where((got * d).sum(1) > 0, -1, 1)[:, None]  # shading.surface faces the ray
    bad = ~np.isclose(got, want, atol=1e-4).all(axis=1)
    if bad.any():
        return (
            False,
            f"{bad.sum()} of {len(want)} normals differ: the weights are w = 1 - u - v for N0, "
            "u for N1, v for N2",
        )
    return True, f"all {len(want)} normals equal shading.surface's (up to facing the ray)"


def _skewed_matrix():
    from bvhlab.core.instances import rotation, scaling, translation

    shear = np.eye(4)
    shear[0, 1] = 0.7
    return translation([1, 2, 3]) @ rotation([1, 1, 0], 0.6) @ shear @ scaling([3, 0.3, 1])


@_register("normal_to_world", "normal_to_world(normals, matrix) -> (K, 3) unit world normals")
def _check_normal_to_world(f):
    from bvhlab import shading

    rng = np.random.default_rng(8)
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    m = _skewed_matrix()
    got = np.asarray(f(normals.copy(), m.copy()), np.float64)
    want = shading.transform_normals(normals, m, rule="inverse_transpose")
    if got.shape != want.shape:
        return False, f"shape {got.shape}, expected {want.shape}"
    if np.allclose(got, want, atol=1e-6):
        return True, "the same normals as shading.transform_normals(rule='inverse_transpose')"
    if np.allclose(got, shading.transform_normals(normals, m, rule="matrix"), atol=1e-6):
        return False, "that is M n: under non-uniform scale and shear it tilts the normals"
    if np.allclose(got, -want, atol=1e-6):
        return False, "your normals point the opposite way"
    if np.allclose(got / np.linalg.norm(got, axis=1, keepdims=True), want, atol=1e-6):
        return False, "right directions, not unit length: normalise"
    return False, "different normals: use the inverse transpose of the 3x3 part, M^-T n"


# ---------------------------------------------------------------------------------------------
# 08 whitted


def _unit_rows(rng, k):
    x = rng.normal(size=(k, 3))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


@_register("reflect", "reflect(d, n) -> (K, 3) mirror directions")
def _check_reflect(f):
    from bvhlab import whitted

    rng = np.random.default_rng(81)
    d, n = _unit_rows(rng, 500), _unit_rows(rng, 500)
    got = np.asarray(f(d.copy(), n.copy()), np.float64)
    want = whitted.reflect(d, n)
    if got.shape != want.shape:
        return False, f"shape {got.shape}, expected {want.shape}: one direction per row"
    if np.allclose(got, want, atol=1e-9):
        return True, "the same directions as whitted.reflect: r = d - 2 (d . n) n"
    if np.allclose(got, -want, atol=1e-9):
        return False, "your directions point backwards: r = d - 2 (d . n) n"
    if np.allclose((got * n).sum(1), -(d * n).sum(1), atol=1e-9):
        return False, "the normal part flips, but the part along the surface is wrong"
    return False, "different directions: subtract twice the part of d along n, r = d - 2 (d . n) n"


def _refract_cases():
    rng = np.random.default_rng(82)
    n = _unit_rows(rng, 600)
    d = _unit_rows(rng, 600)
    d = np.where(((d * n).sum(1) > 0)[:, None], -d, d)  # coming from the side n points to
    eta = np.where(np.arange(600) % 2 == 0, 1 / 1.5, 1.5)  # entering glass, leaving it
    return d, n, eta


@_register("refract", "refract(d, n, eta) -> (directions (K, 3), total (K,) bool)")
def _check_refract(f):
    from bvhlab import whitted

    d, n, eta = _refract_cases()
    out = f(d.copy(), n.copy(), eta.copy())
    if not isinstance(out, tuple) or len(out) != 2:
        return False, "return a pair: (directions, total)"
    got, total = np.asarray(out[0], np.float64), np.asarray(out[1], bool)
    want, want_total = whitted.refract(d, n, eta)
    if total.shape != want_total.shape or not np.array_equal(total, want_total):
        return (
            False,
            f"total internal reflection on {int(total.sum())} rays, expected on "
            f"{int(want_total.sum())}: it happens where 1 - eta^2 (1 - cos_i^2) < 0",
        )
    ok = ~want_total
    if got.shape != want.shape or not np.allclose(got[ok], want[ok], atol=1e-9):
        sin_ok = np.allclose(
            np.linalg.norm(np.cross(got[ok], n[ok]), axis=1),
            eta[ok] * np.linalg.norm(np.cross(d[ok], n[ok]), axis=1),
            atol=1e-6,
        )
        hint = (
            "the angle obeys Snell's law but the direction is off: t = eta d + (eta cos_i - cos_t) n"
            if sin_ok
            else "directions differ: cos_i = -d . n, cos_t = sqrt(1 - eta^2 (1 - cos_i^2))"
        )
        return False, hint
    return (
        True,
        f"the same {int(ok.sum())} refracted directions and {int(want_total.sum())} total reflections as whitted.refract",
    )


def _critical_answer():
    import solutions

    from bvhlab import whitted

    return solutions.critical_angle(whitted.refract)


@_register(
    "critical_angle",
    "the critical angle, in degrees, of light leaving glass (n = 1.5) into air",
    answer=_critical_answer,
)
def _check_critical(answer):
    want = float(np.degrees(np.arcsin(1 / 1.5)))
    if abs(float(answer) - want) < 0.05:
        return True, f"{want:.2f} degrees: sin(theta_c) = n2 / n1 = 1 / 1.5"
    if abs(float(answer) - np.radians(want)) < 0.01:
        return False, "that is the angle in radians: give degrees"
    return (
        False,
        f"{float(answer):.2f} degrees: beyond the critical angle nothing leaves the glass; try angles between 0 and 90",
    )


# ---------------------------------------------------------------------------------------------
# 09 gpu


@_register("trace_one", "trace_one(bvh, origin, direction) -> closest t (inf on a miss)")
def _check_trace_one(f):
    from bvhlab import oracle

    mesh = bvhlab.load("spiky:2000")
    tree = binned.build(mesh)
    rays = bvhlab.Rays.looking_at(mesh.bounds, 16, 16)
    got = np.array(
        [float(f(tree, o.copy(), d.copy())) for o, d in zip(rays.origins, rays.directions)]
    )
    _, t_ref = oracle.intersect_brute(mesh, rays)
    ok = oracle.agreement(got, t_ref)
    if ok.all():
        return True, f"all {len(ok)} distances agree with the float64 oracle"
    if ok.mean() > 0.995:  # the float32 test may disagree on a ray along an edge
        return True, f"{ok.sum()} of {len(ok)} distances agree with the oracle (edge rays aside)"
    bad = np.flatnonzero(~ok)[0]
    hint = (
        "a ray hits nothing in your traversal but hits the mesh"
        if not np.isfinite(got[bad])
        else "not the closest hit: keep the smallest t over all leaves"
    )
    return False, f"{(~ok).sum()} of {len(ok)} rays disagree; first, ray {bad}: {hint}"


def _warp_visits():
    mesh = _series("armadillo", "spiky:20000")
    rays = bvhlab.Rays.looking_at(mesh.bounds, 128, 128)
    return traverse.intersect(binned.build(mesh), rays, counters=True).nodes_visited


def _warp_answer():
    import solutions

    return solutions.warp_efficiency(_warp_visits())


@_register(
    "warp_efficiency",
    "the mean over warps of 32 consecutive pixels of mean / max nodes visited",
    answer=_warp_answer,
)
def _check_warp(answer):
    want = _warp_answer()
    if abs(float(answer) - want) < 0.005:
        return True, f"{want:.3f}: a warp keeps {want:.0%} of its lanes busy on average"
    if float(answer) > 1:
        return False, "an efficiency is at most 1: mean over max, not max over mean"
    return (
        False,
        f"{float(answer):.3f}, expected about {want:.3f}: mean / max per warp, then the mean over warps that hit",
    )


# ---------------------------------------------------------------------------------------------
# 10 massive

#: Notebook 10's scene: one dragon a vertex of the dragon (dragon.obj: 11,042 vertices, 19,332
#: triangles).
DRAGON_TRIANGLES = 19_332


@_register(
    "split_bits", "split_bits(n_instances, max_prims) -> primitive bits (ValueError if none)"
)
def _check_split_bits(f):
    from bvhlab import tlas

    cases = [(1, 1), (2, 2), (16, 1024), (4096, 1 << 20), (4097, 1 << 20), (11_042, 19_332)]
    cases += [(1 << 17, 19_332), ((1 << 17) + 1, 19_332), (3, 1 << 31), (1 << 31, 2)]
    cases += [(n, p) for n in (1, 7, 300, 70_000) for p in (1, 5, 1000, 65_536, 65_537)]
    for n, p in cases:
        try:
            want = tlas.split_bits(n, p)
        except ValueError:
            want = None
        try:
            got = f(n, p)
        except ValueError:
            got = None
        if got != want:
            if want is None:
                return False, f"{n} instances of {p} triangles cannot fit 32 bits: raise ValueError"
            if got is None:
                return (
                    False,
                    f"{n} instances of {p} triangles fit ({want} + {32 - want} bits), yours raised",
                )
            return (
                False,
                f"{n} instances of {p} triangles: {want} primitive bits (ids 0..{p - 1}), yours {got}",
            )
    return True, f"the same split as tlas.split_bits on {len(cases)} cases, and the same refusals"


def _most_dragons():
    import solutions

    from bvhlab import tlas

    return solutions.most_instances(tlas.split_bits, DRAGON_TRIANGLES)


@_register(
    "most_dragons",
    "the largest number of dragon instances (19,332 triangles) that fits the 32-bit inst_prim",
    answer=_most_dragons,
)
def _check_most_dragons(answer):
    want = _most_dragons()
    if int(answer) == want:
        return True, f"{want:,} dragons: 15 bits for the triangles leave 17 for the instance, 2^17"
    if int(answer) == 4096:
        return False, "4,096 is the series' fixed 12-bit field; bvhlab sizes the split to the scene"
    return (
        False,
        f"{int(answer):,}: {'too many, they overflow' if int(answer) > want else 'more fit'}",
    )


# ---------------------------------------------------------------------------------------------
# 11 workflow


@_register("pareto_front", "pareto_front(x, y) -> indices of the front, in order of x")
def _check_pareto(f):
    from bvhlab.lab import plots

    rng = np.random.default_rng(11)
    for _ in range(20):
        x = rng.integers(0, 12, 30).astype(float)  # integers: ties in x and y
        y = rng.integers(0, 12, 30).astype(float)
        got = np.asarray(f(x.copy(), y.copy()), np.int64)
        want = plots.pareto_front(x, y)
        if not np.array_equal(got, want):
            extra = sorted(set(got.tolist()) - set(want.tolist()))
            missing = sorted(set(want.tolist()) - set(got.tolist()))
            if extra:
                i = extra[0]
                return (
                    False,
                    f"point {i} ({x[i]:g}, {y[i]:g}) is beaten by another in both, or ties a kept one",
                )
            if missing:
                i = missing[0]
                return (
                    False,
                    f"point {i} ({x[i]:g}, {y[i]:g}) is on the front: nothing beats it in both",
                )
            return False, "the right points in the wrong order: sort them by x"
    return True, "the same fronts as bvhlab.lab.plots.pareto_front on 20 sets with ties"


def meshes_11() -> list[str]:
    """Notebook 11's meshes: the teapot where it is present, and two built-in shapes."""
    import helpers

    teapot = helpers.data_dir() / "teapot.obj"
    return [str(teapot) if teapot.exists() else "icosphere:1000", "spiky:1000", "terrain:1000"]


_SAH_11: dict = {}


def _sah_rows_11():
    """(mesh, setting, SAH cost) of every setting of the compare grid on notebook 11's meshes:
    the untimed part of ``bvhlab compare`` (cached: the tests ask more than once)."""
    if not _SAH_11.get("rows"):
        from bvhlab.core.bvh import sah_cost
        from bvhlab.lab import compare

        rows = []
        for name in meshes_11():
            mesh = bvhlab.load(name)
            for setting in compare.settings():
                tree = compare.make_tree(mesh, setting)
                rows.append({"mesh": name, "setting": setting.label, "sah_cost": sah_cost(tree)})
        _SAH_11["rows"] = rows
    return _SAH_11["rows"]


def _lowest_relative_answer():
    import solutions

    return solutions.lowest_relative_cost(_sah_rows_11())


@_register(
    "lowest_relative_cost",
    "the setting with the lowest SAH cost relative to 'binned 8', averaged over the meshes",
    answer=_lowest_relative_answer,
)
def _check_lowest_relative(answer):
    want = _lowest_relative_answer()
    labels = {r["setting"] for r in _sah_rows_11()}
    if answer == want:
        return (
            True,
            f"{want!r}: the cheapest trees relative to binned 8, on every kind of mesh here",
        )
    if answer not in labels:
        return (
            False,
            f"{answer!r} is not a setting of the report; they are: {', '.join(sorted(labels))}",
        )
    return (
        False,
        f"{answer!r} is not the lowest on average: divide each mesh's cost by its binned 8 cost first",
    )
