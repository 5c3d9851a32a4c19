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

import functools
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
    return run_check(CHECKS, name, value)


def run_check(checks: dict, name: str, value) -> Result:
    """Check ``value`` against ``checks[name]`` (``(about, checker)``; the registries of this
    module and of ``checks_metrics`` / ``checks_whitted``): a stub's ``None`` or ``...`` is "not
    done", an exception in the student's code is reported, never raised."""
    if name not in checks:
        raise KeyError(f"no check named {name!r}; known: {', '.join(sorted(checks))}")
    about, checker = checks[name]
    not_done = f"not done yet: write {about}, or reveal the reference solution below"
    if value is None or value is Ellipsis:
        return Result(name, False, not_done)
    try:
        ok, why = checker(_guard(value) if _plain_callable(value) else value)
    except NotDone:
        ok, why = False, not_done
    except Exception as err:  # the student's code failed: report it, do not crash the cell
        ok, why = False, f"your code raised {type(err).__name__}: {err}"
    return Result(name, bool(ok), why)


def _plain_callable(value) -> bool:
    """A function the check calls directly (guarded against a stub's None); a warp kernel is
    launched by its check instead."""
    return callable(value) and type(value).__module__.split(".")[0] != "warp"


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
    with np.errstate(invalid="ignore"):
        t1, t2 = (lo - o) * inv, (hi - o) * inv
        t_near = np.fmax.reduce(np.fmin(t1, t2), axis=1)
        t_far = np.fmin.reduce(np.fmax(t1, t2), axis=1)
    hit_w, hit_g = want < np.inf, got < np.inf
    extra, lost = hit_g & ~hit_w, hit_w & ~hit_g
    differ = f"{int((hit_w != hit_g).sum())} of {len(o)} rays differ"
    if extra.any():  # yours reports boxes that bvhlab culls: which condition was left out?
        if (t_far[extra] <= 0).all():
            why = "boxes behind the ray count as hits: require t_far > 0"
        elif (t_near[extra] >= t_best[extra]).all():
            why = (
                "boxes that start beyond the closest hit so far count as hits: require "
                "t_near < t_best"
            )
        elif (t_far[extra] < t_near[extra]).all():
            why = "rays that pass beside the box count as hits: require t_far >= t_near"
        else:
            why = (
                "per axis the slab is entered at the smaller of t1, t2; the box at the latest "
                "entry over the axes and left at the earliest exit"
            )
        return False, f"{differ}; yours hits where bvhlab's misses: {why}"
    if lost.any():
        return (
            False,
            f"{differ}; yours misses boxes that the ray crosses: per axis the slab is entered at "
            "the smaller of t1, t2; the box at the latest entry over the axes and left at the "
            "earliest exit",
        )
    if not np.array_equal(got[hit_w], want[hit_w]):
        if np.allclose(got[hit_w], t_far[hit_w]):
            return False, "same hits, but you return where the ray leaves the box: the entry"
        return False, "same hits, but entry distances differ: " + _first_difference(got, want)
    return True, f"same hits and entry distances as traverse.intersect_boxes on {len(o)} cases"


def _partition_cases():
    """Nodes of a random soup: (first, count, axis, plane), planes between centroids, on a
    centroid (a tie) and beyond all of them."""
    rng = np.random.default_rng(12)
    centroids = rng.integers(0, 20, (300, 3)).astype(np.float32)  # integers: ties on the plane
    cases = []
    for k in range(24):
        first = int(rng.integers(0, 200))
        count = int(rng.integers(3, 300 - first))
        axis = k % 3
        plane = [np.float32(9.5), np.float32(10.0), np.float32(-1.0), np.float32(25.0)][k % 4]
        cases.append((first, count, axis, plane))
    return centroids, cases


@_register(
    "partition", "partition(centroids, index, first, count, axis, plane) -> n_left (in place)"
)
def _check_partition(f):
    import solutions

    centroids, cases = _partition_cases()
    rng = np.random.default_rng(13)
    for first, count, axis, plane in cases:
        index = rng.permutation(len(centroids)).astype(np.uint32)
        before = index.copy()
        n_left = f(centroids, index, first, count, axis, plane)
        want_index = before.copy()
        want = solutions.partition(centroids, want_index, first, count, axis, plane)
        where = f"node of {count} triangles from {first}, axis {axis}, plane {plane:g}"
        outside = np.ones(len(index), bool)
        outside[first : first + count] = False
        if not np.array_equal(index[outside], before[outside]):
            return False, (
                f"{where}: ids outside index[first:first + count] moved: partition only the "
                "node's own range"
            )
        if sorted(index[~outside].tolist()) != sorted(before[~outside].tolist()):
            return False, f"{where}: the node's ids changed: reorder them, never drop or copy one"
        if n_left is None or int(n_left) != want:
            ties = int((centroids[before[~outside], axis] == plane).sum())
            if n_left is not None and int(n_left) == count - want:
                return False, f"{where}: that is the count of the right side; return n_left"
            if n_left is not None and ties and int(n_left) == want + ties:
                return False, (
                    f"{where}: a centroid exactly on the plane goes right: left is centroid < plane"
                )
            if n_left is not None and int(n_left) == int(
                (centroids[before[~outside], 0] < plane).sum()
            ):
                return (
                    False,
                    f"{where}: you split along x whatever the axis: use centroids[:, axis]",
                )
            return False, f"{where}: n_left is wrong (the triangles with centroid[axis] < plane)"
        left = set(index[first : first + want].tolist())
        if left != set(want_index[first : first + want].tolist()):
            return False, f"{where}: the first n_left ids are not the ones below the plane"
    mesh = bvhlab.load("article1")
    mine, ref = solutions.article1_build(mesh, f), solutions.article1_build(mesh)
    if not np.array_equal(mine.nodes, ref.nodes):
        return False, "right on the cases, yet the article's build with it gives another tree"
    return True, (
        f"right on {len(cases)} nodes (ties on the plane, planes beyond every centroid); the "
        f"article's build with it gives the same {ref.node_count} nodes"
    )


def _brute_case():
    """Article 1's random triangles (many overlap: most rays cross two or more), seen from
    outside, plus rays starting in the middle of the soup (triangles behind them too)."""
    mesh = bvhlab.load("article1:400")
    outside = bvhlab.Rays.looking_at(mesh.bounds, 20, 20)
    inside = bvhlab.Rays.random(mesh.bounds, 200, seed=4)
    rays = bvhlab.Rays(
        np.concatenate([outside.origins, inside.origins]),
        np.concatenate([outside.directions, inside.directions]),
    )
    return mesh, rays


@_register("closest_t_brute", "closest_t_brute(mesh, rays) -> (N,) closest t (inf: miss)")
def _check_brute(f):
    mesh, rays = _brute_case()
    want = traverse.intersect(build_naive(mesh), rays, intersection="mt").t
    got = np.asarray(f(mesh, rays), np.float64)
    if got.shape != want.shape:
        return False, f"returns shape {got.shape}, expected {want.shape}: one t per ray"
    hit_w = want < np.inf
    if (got < 0).any():
        return False, (
            f"{int((got < 0).sum())} rays get a hit behind their origin (t < 0): only t >= 0 counts"
        )
    if np.isnan(got).any() or (~hit_w & (got != np.inf) & (got <= 0)).any():
        return False, "a ray that hits nothing must get inf, not 0, -1 or NaN"
    hit_g = got < np.inf
    if (hit_g & ~hit_w).any():
        bad = hit_g & ~hit_w
        if (got[bad] < 0).any():
            return False, (
                f"{int(bad.sum())} rays get a hit behind their origin (t < 0): only t >= 0 counts"
            )
        return False, (
            f"{int(bad.sum())} rays hit where bvhlab finds nothing: a hit needs u >= 0, v >= 0 "
            "and u + v <= 1 (inside the triangle)"
        )
    if (hit_w & ~hit_g).any():
        return False, f"{int((hit_w & ~hit_g).sum())} rays miss where bvhlab finds a hit"
    ok = np.isclose(got[hit_w], want[hit_w], rtol=1e-6)
    if not ok.all():
        farther = got[hit_w] > want[hit_w]
        if (farther | ok).all():
            return False, (
                f"{int((~ok).sum())} rays report a farther hit than the closest: the closest "
                "hit is the smallest t over all triangles"
            )
        if ((got[hit_w] < want[hit_w]) | ok).all() and (got[hit_w] < 0).any():
            return False, "some hits lie behind the origin (t < 0): only t >= 0 counts"
        return False, "hit distances differ: " + _first_difference(got[hit_w], want[hit_w])
    return (
        True,
        f"brute force and the BVH agree on all {len(rays)} rays ({int(hit_w.sum())} hits, "
        f"{len(rays) - int(hit_w.sum())} misses)",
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


def _sweep_variants(lo, hi):
    """Plausible mistakes in the sweep, each with its cause: the check names the one a
    student's costs match."""
    import solutions

    n = len(lo)
    n_left = np.arange(1, n)
    left_lo, left_hi = np.minimum.accumulate(lo)[:-1], np.maximum.accumulate(hi)[:-1]
    right_lo = np.minimum.accumulate(lo[::-1])[::-1][1:]
    right_hi = np.maximum.accumulate(hi[::-1])[::-1][1:]
    a_left, a_right = solutions.area32(left_lo, left_hi), solutions.area32(right_lo, right_hi)
    v_left, v_right = np.prod(left_hi - left_lo, axis=1), np.prod(right_hi - right_lo, axis=1)
    return {
        "the counts are swapped: n_L goes with A_L, the left box's area": (n - n_left) * a_left
        + n_left * a_right,
        "that uses box volumes: the SAH weighs each side by its surface area": n_left * v_left
        + (n - n_left) * v_right,
        "each side's cost is its area alone: multiply each area by its triangle count": a_left
        + a_right,
        "off by one: split i puts triangles 0..i on the left, so n_L = i + 1 and n_R = n - n_L": (
            n_left - 1
        )
        * a_left
        + (n - n_left + 1) * a_right,
        "that divides by a count: the SAH cost is n_L A_L + n_R A_R, nothing divided": (
            n_left * a_left + (n - n_left) * a_right
        )
        / n_left,
    }


@_register("sweep_costs", "sweep_costs(lo, hi) -> (n-1,) costs n_L A_L + n_R A_R")
def _check_sweep(f):
    import solutions

    mesh = bvhlab.load("spiky:1500")
    lo_hi = mesh.corners.min(axis=1), mesh.corners.max(axis=1)
    order = np.argsort(mesh.tri["centroid"][:, 0], kind="stable")
    lo, hi = lo_hi[0][order], lo_hi[1][order]
    got = np.asarray(f(lo, hi), np.float64)
    want = solutions.sweep_costs(lo, hi)
    if got.shape != want.shape:
        return (
            False,
            f"returns shape {got.shape}; n sorted triangles have n - 1 places to split "
            f"(between neighbours), so {want.shape}",
        )
    if not np.allclose(got, want, rtol=1e-5):
        for cause, cost in _sweep_variants(lo, hi).items():
            if np.allclose(got, cost, rtol=1e-5):
                return False, cause
        if np.allclose(got[1:], want[:-1], rtol=1e-5) or np.allclose(got[:-1], want[1:], rtol=1e-5):
            return False, (
                "off by one: split i puts triangles 0..i on the left, so n_L = i + 1 and the "
                "left box is the prefix box up to and including triangle i"
            )
        return False, "costs differ from n_L A_L + n_R A_R: " + _first_difference(got, want)
    mine = build.build_tree(
        mesh, solutions.per_node(lambda node: solutions.sah_split_node(node, costs=f))
    )
    return _same_tree(mine, sah.build(mesh), "sah.build")


@functools.lru_cache(maxsize=1)
def _child_probability_answer():
    import solutions

    tree = sah.build(bvhlab.load("spiky:1500"))
    n = tree.nodes
    left = int(n["left_first"][0])
    return solutions.child_probability(
        n["aabb_min"][0], n["aabb_max"][0], n["aabb_min"][left], n["aabb_max"][left]
    )


def _in_tree_order(tree):
    """The same tree over the triangles stored in tree order (its tri_index is 0, 1, 2, ...):
    a traversal that forgets the tri_index lookup is right here and wrong on ``tree``."""
    from bvhlab.core.bvh import BVH
    from bvhlab.core.mesh import Mesh

    mesh = Mesh(tree.mesh.vertices, tree.mesh.faces[tree.tri_index], name="tree order")
    return BVH(mesh, tree.nodes.copy(), np.arange(len(mesh), dtype=tree.tri_index.dtype), "copy")


@functools.lru_cache(maxsize=1)
def _near_case():
    import solutions

    mesh = bvhlab.load("article1:600")  # large overlapping triangles: the first hit is not
    tree = sah.build(mesh)  # always the closest
    outside = bvhlab.Rays.looking_at(mesh.bounds, 8, 8)
    inside = bvhlab.Rays.random(mesh.bounds, 64, seed=3, margin=0.0)  # boxes all around them
    rays = bvhlab.Rays(
        np.concatenate([outside.origins, inside.origins]),
        np.concatenate([outside.directions, inside.directions]),
    )
    ref = [solutions.near_first(tree, o, d) for o, d in zip(rays.origins, rays.directions)]
    return mesh, tree, rays, np.array([r[0] for r in ref]), np.array([r[1] for r in ref])


@_register("near_first", "near_first(bvh, origin, direction) -> (t, nodes visited)")
def _check_near_first(f):
    mesh, tree, rays, want_t, want_visits = _near_case()
    library = traverse.intersect(tree, rays, order="near", intersection="mt").t
    got = [f(tree, o.copy(), d.copy()) for o, d in zip(rays.origins, rays.directions)]
    if not all(isinstance(g, tuple) and len(g) == 2 for g in got):
        return False, "return a pair: (closest t, nodes visited)"
    t = np.array([float(g[0]) for g in got])
    visits = np.array([int(g[1]) for g in got])
    hit = np.isfinite(library)
    if not np.array_equal(np.isfinite(t), hit) or not np.allclose(t[hit], library[hit], rtol=1e-6):
        plain = _in_tree_order(tree)
        t_plain = np.array(
            [float(f(plain, o.copy(), d.copy())[0]) for o, d in zip(rays.origins, rays.directions)]
        )
        if np.array_equal(np.isfinite(t_plain), hit) and np.allclose(
            t_plain[hit], library[hit], rtol=1e-6
        ):
            return False, (
                "wrong distances, yet right on a tree whose triangles are stored in tree order: "
                "a leaf's triangles are bvh.tri_index[first:first+count]"
            )
    if not np.array_equal(np.isfinite(t), hit):
        return False, (
            f"{int((np.isfinite(t) != hit).sum())} rays hit in one and miss in the other: go on "
            "into every child the ray enters (the nearer now, the farther later from the stack)"
        )
    if not np.allclose(t[hit], library[hit], rtol=1e-6):
        if (t[hit] >= library[hit] - 1e-6).all():
            return False, (
                "farther hits than the closest on some rays: a hit in one leaf does not end the "
                "ray; keep going while the stack holds nodes entered before t"
            )
        return False, "hit distances differ from traverse.intersect's"
    if np.array_equal(visits, want_visits):
        return True, (
            f"the same t as traverse.intersect(order='near') on {len(t)} rays, and "
            f"{visits.mean():.1f} nodes a ray, as the near-first order visits"
        )
    if visits.sum() > want_visits.sum():
        return False, (
            f"right distances, but {visits.mean():.1f} nodes a ray where near-first visits "
            "fewer: take the child with the smaller entry first, and skip a popped node whose "
            "entry lies beyond the closest hit so far"
        )
    return False, (
        f"right distances, but {visits.mean():.1f} nodes a ray: count each node whose children "
        "or triangles you test, once"
    )


def _child_boxes():
    tree = sah.build(bvhlab.load("spiky:1500"))
    n = tree.nodes
    left = int(n["left_first"][0])
    return n["aabb_min"][0], n["aabb_max"][0], n["aabb_min"][left], n["aabb_max"][left]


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
    p_lo, p_hi, c_lo, c_hi = (np.asarray(x, np.float64) for x in _child_boxes())
    volume = np.prod(c_hi - c_lo) / np.prod(p_hi - p_lo)
    if p > 1:
        return False, f"{p:.4f} is over 1, no probability: the child's box lies inside the parent's"
    if abs(p - volume) < 1e-4:
        return (
            False,
            f"{p:.4f} is a ratio of volumes: a random line meets a box in proportion to its surface area",
        )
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


def _plane_variants(c, lo, hi, k, pos):
    """The cost of one plane computed with one plausible mistake each, by cause."""
    import solutions

    def cost(left, a):
        if left.all() or not left.any():
            return np.inf
        return left.sum() * a(left) + (~left).sum() * a(~left)

    def area(side):
        return float(solutions.area32(lo[side].min(0), hi[side].max(0)))

    def volume(side):
        return float(np.prod(hi[side].max(0) - lo[side].min(0)))

    def centroid_area(side):
        return float(solutions.area32(c[side].min(0), c[side].max(0)))

    below = c[:, k] < pos
    return {
        "a triangle whose centroid lies on the plane goes left: only centroid < position "
        "goes left": cost(c[:, k] <= pos, area),
        "that weighs each side by its volume: the SAH uses surface area": cost(below, volume),
        "that bounds each side's centroids: a side's box must hold its whole triangles "
        "(their lo and hi)": cost(below, centroid_area),
        "the sides are swapped: left is centroid < position": cost(~below, area),
    }


@_register("plane_cost", "plane_cost(centroids, lo, hi, axis, position) -> float")
def _check_plane_cost(f):
    import solutions

    c, lo, hi = _node_data()
    rng = np.random.default_rng(5)
    for k in range(3):
        for pos in [*rng.choice(c[:, k], 6), c[:, k].min(), c[:, k].max() + 1]:
            want = solutions.plane_cost(c, lo, hi, k, pos)
            got = float(f(c, lo, hi, k, pos))
            if got == want or np.isclose(got, want, rtol=1e-5) or (got >= 1e30 and want == np.inf):
                continue
            if want == np.inf:
                return False, (
                    f"axis {k}, a plane with every triangle on one side: such a plane splits "
                    "nothing and must cost inf (the article's 1e30)"
                )
            for cause, cost in _plane_variants(c, lo, hi, k, pos).items():
                if np.isclose(got, cost, rtol=1e-5):
                    return False, f"axis {k}, plane at {pos:.4f}: {cause}"
            return False, f"axis {k}, plane at {pos:.4f}: yours {got:.6g}, bvhlab's {want:.6g}"
    return True, "right on 24 planes (inside, at the ends, beyond the last centroid)"


def _bin_variants(c, lo, hi, bins):
    """Left counts of plausible binning mistakes, by cause."""
    import solutions

    extent = c.max() - c.min()
    unclamped = ((c - c.min()) * (bins / extent)).astype(np.int64)
    box_lo, box_hi = lo.min(0)[0], hi.max(0)[0]
    by_box = np.clip(((c - box_lo) * (bins / (box_hi - box_lo))).astype(np.int64), 0, bins - 1)
    right = solutions.bin_index(c, c.min(), c.max(), bins)
    return {
        "the largest centroid lands in bin B, past the last: clamp the bin index to B - 1": (
            np.bincount(unclamped % bins, minlength=bins)
        ),
        "the bins span the triangles' box: bin over the extent of the centroids, "
        "min to max of c": np.bincount(by_box, minlength=bins),
        "bin j's count lands in bin j + 1: count each centroid in floor((c - min) B / "
        "extent)": np.bincount(np.minimum(right + 1, bins - 1), minlength=bins),
    }


@_register("bin_costs", "bin_costs(centroid, lo, hi, bins) -> (cost, n_left), each (bins-1,)")
def _check_bin_costs(f):
    import solutions

    mesh = bvhlab.load("spiky:1500")
    c, lo, hi = mesh.tri["centroid"], mesh.corners.min(axis=1), mesh.corners.max(axis=1)
    for bins in (2, 8, 13):
        got_c, got_n = (np.asarray(x) for x in f(c[:, 0], lo, hi, bins))
        want_c, want_n = solutions.bin_costs(c[:, 0], lo, hi, bins)
        if got_c.shape != (bins - 1,) or got_n.shape != (bins - 1,):
            return False, (
                f"{bins} bins have {bins - 1} planes between them; yours returns "
                f"{got_c.shape} costs and {got_n.shape} counts"
            )
        if not np.array_equal(got_n, want_n):
            for cause, count in _bin_variants(c[:, 0], lo, hi, bins).items():
                if np.array_equal(got_n, np.cumsum(count)[:-1]):
                    return False, f"{bins} bins: {cause}"
            if np.array_equal(
                got_n,
                np.cumsum(
                    np.bincount(
                        solutions.bin_index(c[:, 0], c[:, 0].min(), c[:, 0].max(), bins),
                        minlength=bins,
                    )
                )[1:],
            ):
                return False, (
                    f"{bins} bins: plane j lies after bin j, so n_left counts bins 0..j "
                    "(the prefix sum without its last entry)"
                )
            return False, f"{bins} bins: left counts differ: " + _first_difference(got_n, want_n)
        if not np.allclose(got_c, want_c, rtol=1e-5):
            return (
                False,
                f"{bins} bins: the counts are right, the costs differ (n_L A_L + n_R A_R over the bins' boxes): "
                + _first_difference(got_c, want_c),
            )
    mine = build.build_tree(
        mesh,
        solutions.per_node(lambda node: solutions.binned_split_node(node, 8, costs=f)),
        presorted=False,
    )
    return _same_tree(mine, binned.build(mesh, bins=8), "binned.build(bins=8)")


@functools.lru_cache(maxsize=1)
def _fewest_bins_answer():
    import solutions

    from bvhlab.core.bvh import sah_cost

    mesh = _series("bigben", "terrain:20000")
    sweep = sah_cost(sah.build(mesh))
    costs = {b: sah_cost(binned.build(mesh, bins=b)) for b in BIN_COUNTS}
    return solutions.fewest_bins_within(costs, sweep, FEWEST_BINS_TOLERANCE), costs, sweep


#: The bin counts of notebook 03's exercise.
BIN_COUNTS = (2, 4, 8, 16, 32, 64)
#: Notebook 03's exercise: the most a binned tree may cost over the sweep's (1%).
FEWEST_BINS_TOLERANCE = 0.01


@_register(
    "fewest_bins",
    "the fewest bins (of 2, 4, 8, 16, 32, 64) whose tree costs within 1% "
    "of the sweep's on bigben.tri",
    answer=lambda: _fewest_bins_answer()[0],
)
def _check_fewest_bins(answer):
    want, costs, sweep = _fewest_bins_answer()
    if int(answer) == want:
        return True, f"{want} bins: cost {costs[want] / sweep:.4f} x the sweep's"
    if int(answer) not in costs:
        return False, f"{answer} is not one of the bin counts tried, {BIN_COUNTS}"
    ratio = costs[int(answer)] / sweep
    if ratio > 1 + FEWEST_BINS_TOLERANCE:
        return False, f"{answer} bins cost {ratio:.4f} x the sweep's: more than 1% over it"
    return False, (
        f"{answer} bins stay within 1% ({ratio:.4f} x), but so does a smaller bin count: "
        "the question is the fewest"
    )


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
    try:
        got = f(tree.nodes, tree.tri_index, moved.corners)
    except ValueError as err:
        if "read-only" not in str(err):
            raise
        # a built tree's arrays are read-only, so a loop that writes into them stops here
        return False, "your loop writes into the tree's own node array (read-only): refit a copy"
    if not np.array_equal(tree.nodes, before):
        return False, "your loop changed the tree's own node array: refit a copy"
    want = refit.refit(tree, moved).nodes
    if got.dtype != want.dtype or got.shape != want.shape:
        return False, "returns a different array: return the node array, same dtype and length"
    for field in ("left_first", "tri_count"):
        if not np.array_equal(got[field], want[field]):
            return False, f"{field} changed: a refit keeps the topology, only boxes move"
    wrong = (got["aabb_min"] != want["aabb_min"]).any(1) | (
        got["aabb_max"] != want["aabb_max"]
    ).any(1)
    wrong[1] = False  # node 1 is unused: whatever a loop leaves there is never read
    leaf = want["tri_count"] > 0
    if (wrong & leaf).any():
        i = int(np.flatnonzero(wrong & leaf)[0])
        first, count = int(want["left_first"][i]), int(want["tri_count"][i])
        direct = moved.corners[first : first + count].reshape(-1, 3)
        if np.array_equal(got["aabb_min"][i], direct.min(0)) and np.array_equal(
            got["aabb_max"][i], direct.max(0)
        ):
            return False, (
                f"leaf {i} bounds triangles first..first+count of the mesh: a leaf's range "
                "indexes tri_index, which holds the triangle ids in the tree's order"
            )
        if np.array_equal(got["aabb_min"][i], before["aabb_min"][i]):
            return False, f"leaf {i} keeps its old box: a leaf takes the box of its moved triangles"
        return False, f"{int((wrong & leaf).sum())} leaf boxes differ; first: leaf {i}"
    if wrong.any():
        i = int(np.flatnonzero(wrong)[0])
        left = int(want["left_first"][i])
        if np.array_equal(got["aabb_min"][i], got["aabb_min"][left]) and np.array_equal(
            got["aabb_max"][i], got["aabb_max"][left]
        ):
            return False, f"interior node {i} takes only its left child's box: the union of both"
        return False, (
            f"{int(wrong.sum())} interior boxes differ; first: node {i}, whose box should be the "
            "union of its two refitted children: visit the children before their parent"
        )
    return True, f"all {tree.node_count} boxes equal refit.refit's"


#: Notebook 04's exercise: explode by this share of the mesh size per frame.
EXPLODE_STEP = 0.0025


@functools.lru_cache(maxsize=1)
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
    if answer is None or int(answer) != answer or not 1 <= int(answer) < 50:
        return False, f"{answer!r}: the answer is a frame number from 1 to 49"
    if int(answer) < want:
        return False, f"frame {answer} is too early: the refitted tree costs at most 2 x there"
    return False, f"frame {answer} is over 2 x, but an earlier frame already is: the first one"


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
    forward = to_object_space(rays, transform)
    if np.allclose(o, forward.origins, atol=1e-5):
        return False, "that moves the ray by the instance's transform: into object space is M^-1"
    if np.allclose(o, rays.origins @ inverse[:3, :3].T, atol=1e-5):
        return False, "origins are rotated and scaled but not translated: a point is M^-1 [o, 1]"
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
    if np.allclose(d, want.directions + inverse[:3, 3], atol=1e-5):
        return False, "the directions were translated: a direction is M^-1 [d, 0], no translation"
    if not np.allclose(d, want.directions, atol=1e-5):
        return False, "directions differ: a direction takes only the 3x3 part, M^-1 [d, 0]"
    return True, "same object-space rays as instances.to_object_space, t unchanged"


@functools.lru_cache(maxsize=1)
def _tlas_case():
    from bvhlab import tlas
    from bvhlab.core.instances import Instances, rotation, scaling, translation

    blas = binned.build(bvhlab.load("spiky:600"))
    k = np.arange(6)
    m = np.stack(
        [
            translation([1.6 * (i % 3) - 1.6, 0.9 * (i // 3), 0.4 * i])
            @ rotation([0, 1, 0], 0.7 * i)
            @ scaling(0.6 + 0.15 * i)
            for i in k
        ]
    )
    top = tlas.build(Instances.of(blas, m))
    lo, hi = top.instances.world_bounds[:, 0].min(0), top.instances.world_bounds[:, 1].max(0)
    rays = bvhlab.Rays.looking_at(np.stack([lo, hi]), 10, 10, direction=(0.2, 0.3, 1.0))
    want = tlas.intersect(top, rays, threads=None)
    return top, rays, want


@_register("trace_tlas", "trace_tlas(top, origin, direction) -> (t, instance)")
def _check_trace_tlas(f):
    top, rays, want = _tlas_case()
    got = [
        f(top, o.astype(np.float64), d.astype(np.float64))
        for o, d in zip(rays.origins, rays.directions)
    ]
    if not all(isinstance(g, tuple) and len(g) == 2 for g in got):
        return False, "return a pair: (closest t, instance id)"
    t = np.array([float(g[0]) for g in got])
    inst = np.array([int(g[1]) for g in got])
    hit = want.hit
    if np.array_equal(np.isfinite(t), hit) and np.allclose(t[hit], want.t[hit], rtol=1e-5):
        if not np.array_equal(inst[hit], want.inst[hit]):
            return False, "right distances, but the wrong instance ids: return the instance hit"
        return True, f"the same t and instance as tlas.intersect on all {len(t)} rays"
    both = hit & np.isfinite(t)
    if both.any():
        ratio = t[both] / want.t[both]
        same_inst = inst[both] == want.inst[both]
        scale = np.linalg.norm(
            top.instances.inverses[want.inst[both], :3, :3] @ rays.directions[both][..., None],
            axis=(1, 2),
        )
        if same_inst.mean() > 0.9 and np.allclose(ratio[same_inst], scale[same_inst], rtol=1e-3):
            return False, (
                "your t is in object-space units: do not renormalise the moved direction, so "
                "that t keeps its world meaning"
            )
        if (
            np.array_equal(np.isfinite(t), hit)
            and (t[both] > want.t[both] * (1 + 1e-5)).any()
            and (t[both] >= want.t[both] * (1 - 1e-5)).all()
        ):
            return False, (
                "farther hits than the closest on some rays: a hit in one instance does not end "
                "the ray; try every instance whose box the ray enters before t"
            )
    return False, (
        f"{int((~np.isclose(np.nan_to_num(t, posinf=1e30), np.nan_to_num(want.t, posinf=1e30), rtol=1e-5)).sum())} "
        f"of {len(t)} rays differ: move the ray into each instance's object space with its "
        "inverse (origin as a point, direction as a direction) before tracing the BLAS"
    )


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
    root = tree.nodes["aabb_min"][0], tree.nodes["aabb_max"][0]
    if np.allclose(lo, root[0]) and np.allclose(hi, root[1]):
        return False, "that is the object-space box: transform its corners to world space"
    inverse = np.linalg.inv(transform)
    corners = np.array(np.meshgrid(*zip(*root), indexing="ij")).reshape(3, -1).T
    moved = corners @ inverse[:3, :3].T + inverse[:3, 3]
    if np.allclose(lo, moved.min(0), atol=1e-5) and np.allclose(hi, moved.max(0), atol=1e-5):
        return False, "that uses the inverse: object to world is the transform itself"
    return False, "a box that does not bound the transformed corners exactly: take all 8"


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
        n = len(lo)
        sets = [frozenset([i]) for i in range(n)] + [frozenset()] * (n - 1)
        for k in range(n, len(left)):
            sets[k] = sets[left[k]] | sets[right[k]]
        first = next(k for k in range(n, len(left)) if sets[k] not in want)
        a, b = int(left[first]), int(right[first])
        from bvhlab.core.bvh import box_area

        merged_before = set(left[n:first].tolist()) | set(right[n:first].tolist())
        live = [c for c in range(first) if c not in merged_before]

        def best_match(x):
            others = [c for c in live if c != x]
            area = box_area(
                np.minimum(box_lo[x], box_lo[others]), np.maximum(box_hi[x], box_hi[others])
            )
            return others[int(np.argmin(area))]

        def mutual_by(measure):
            others = [c for c in live if c not in (a, b)]
            lo_a, hi_a = np.minimum(box_lo[a], box_lo[b]), np.maximum(box_hi[a], box_hi[b])
            pair = measure(hi_a - lo_a)
            for x in (a, b):
                ext = np.maximum(box_hi[x], box_hi[others]) - np.minimum(box_lo[x], box_lo[others])
                if len(others) and measure(ext).min() < pair:
                    return False
            return True

        by_other_measure = any(
            mutual_by(m)
            for m in (
                lambda e: np.prod(e, axis=-1),  # volume
                lambda e: np.linalg.norm(e, axis=-1),  # diagonal: how far apart
            )
        )
        if not by_other_measure and (best_match(a) == b or best_match(b) == a):
            why = (
                f"merge {first - n + 1} joins {a} and {b}, but they do not choose each other: "
                "merge A and B only when B's best match is A again"
            )
        else:
            why = (
                f"merge {first - n + 1} joins {a} and {b}, neither of which is the other's best "
                "match by the surface area of their union (half-area, not volume or distance)"
            )
        return False, f"{len(got - want)} of your 47 clusters are not in the best-match tree; {why}"
    return True, "the same 47 clusters as tlas.agglomerate with a window over all boxes"


#: Notebook 06's exercise: the windows tried, on the article-6 grid at this time.
WINDOWS_06 = (1, 2, 4, 8, 16, 64, 255)
TIME_06 = 0.5


@functools.lru_cache(maxsize=1)
def _armadillo_blas():
    return binned.build(_series("armadillo", "spiky:30000"))


@functools.lru_cache(maxsize=1)
def _window_costs():
    import helpers

    from bvhlab import tlas

    world = helpers.article6_world(_armadillo_blas(), TIME_06)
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
    "the window of WINDOWS_06 whose TLAS over notebook 6's 256 armadillos costs least",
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
    if answer == max(WINDOWS_06):
        return False, (
            f"the widest window, {answer}, is the exhaustive search, yet it is not the cheapest "
            f"tree here (SAH cost {costs[answer]:.3f}): compute the cost of every window"
        )
    return False, f"window {answer} costs {costs[answer]:.3f}: another window costs less"


def _child_pairs(n: int = 5000, seed: int = 6):
    """Child indices over the whole 16-bit range (most above 255, so that a byte is not
    enough), and the extremes 1 and 65,535."""
    rng = np.random.default_rng(seed)
    left = rng.integers(1, 1 << 16, n).astype(np.uint32)
    right = rng.integers(1, 1 << 16, n).astype(np.uint32)
    left[:2], right[:2] = [1, 0xFFFF], [0xFFFF, 1]
    return left, right


@_register("pack_children", "pack_children(left, right) -> (N,) uint32 words")
def _check_pack(f):
    left, right = _child_pairs()
    got = np.asarray(f(left.copy(), right.copy()))
    want = left | (right << np.uint32(16))
    if got.shape != want.shape:
        return False, f"returns shape {got.shape}, expected {want.shape}: one word per node"
    if not np.issubdtype(got.dtype, np.integer):
        return False, f"returns {got.dtype}: a word of bits is an unsigned integer (uint32)"
    got = got.astype(np.int64)
    lo, hi = left.astype(np.int64), right.astype(np.int64)
    if np.array_equal(got, want):
        return True, f"the article's leftRight for all {len(left)} pairs (1 to 65,535)"
    if np.array_equal(got, hi | (lo << 16)):
        return False, (
            "left and right swapped: the left child is the low 16 bits (what leftRight & 0xffff "
            "reads back), the right child the high 16"
        )
    if np.array_equal(got, lo | (hi << 8)) or np.array_equal(got, lo + (hi << 8)):
        return False, (
            "the right child is shifted by 8 bits: it then overlaps the left child's upper byte; "
            "each child has 16 bits, so the right one starts at bit 16"
        )
    if np.array_equal(got, lo | hi) or np.array_equal(got, lo + hi):
        return False, "the right child is not shifted: it must sit above the left, in bits 16-31"
    if np.array_equal(got, lo):
        return False, (
            "the right child is lost: the shift ran in a 16-bit type, where bits 16-31 do not "
            "exist; make the indices uint32 before shifting"
        )
    return False, "the words differ: " + _first_difference(got, want.astype(np.int64))


@_register("unpack_children", "unpack_children(left_right) -> (left, right)")
def _check_unpack(f):
    left, right = _child_pairs(seed=7)
    words = left | (right << np.uint32(16))
    out = f(words.copy())
    if not isinstance(out, tuple) or len(out) != 2:
        return False, "return two arrays, (left, right)"
    got_l, got_r = (np.asarray(x).astype(np.int64) for x in out)
    lo, hi, w = left.astype(np.int64), right.astype(np.int64), words.astype(np.int64)
    if np.array_equal(got_l, lo) and np.array_equal(got_r, hi):
        return True, f"both children of all {len(words)} words"
    if np.array_equal(got_l, hi) and np.array_equal(got_r, lo):
        return False, "left and right swapped: the left child is in the low 16 bits"
    if np.array_equal(got_l, w & 0xFF):
        return False, "the mask 0xFF keeps 8 bits; a child index has 16 (0xFFFF)"
    if np.array_equal(got_r, w >> 8) or np.array_equal(got_r, (w >> 8) & 0xFFFF):
        return (
            False,
            "a shift by 8 reads the left child's upper byte too: the right child starts at bit 16",
        )
    if np.array_equal(got_l, w):
        return (
            False,
            "the left child is not masked: the word still holds the right child in its upper 16 bits",
        )
    which = "left" if not np.array_equal(got_l, lo) else "right"
    want = lo if which == "left" else hi
    got = got_l if which == "left" else got_r
    return False, f"the {which} children differ: " + _first_difference(got, want)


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
        return False, (
            "your normals are not unit length: a blend of unit vectors is shorter than one, "
            "normalise after interpolating"
        )
    ray = np.flatnonzero(hits.hit)
    corners = mesh.corners[hits.prim[ray]]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    face /= np.linalg.norm(face, axis=1, keepdims=True)
    if np.allclose(np.abs((got * face).sum(1)), 1, atol=1e-4):
        return False, (
            "those are the flat face normals: interpolate the corner normals N0, N1, N2 with "
            "the barycentric weights"
        )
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


def _texture_variants(pixels, uv):
    """Plausible texture-lookup mistakes, each by its cause."""
    from bvhlab.shading import Texture

    tex = Texture(pixels)
    h, w, _ = pixels.shape
    flipped = uv * [1, -1] + [0, 1]
    x, y = uv[:, 0] * w - 0.5, (1 - uv[:, 1]) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    clamp_x0, clamp_x1 = np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1)
    clamp_y0, clamp_y1 = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    clamped = (1 - fy) * ((1 - fx) * pixels[clamp_y0, clamp_x0] + fx * pixels[clamp_y0, clamp_x1])
    clamped += fy * ((1 - fx) * pixels[clamp_y1, clamp_x0] + fx * pixels[clamp_y1, clamp_x1])
    shifted = np.stack([uv[:, 0] + 0.5 / w, uv[:, 1] - 0.5 / h], axis=1)
    return {
        "v runs bottom to top, image rows top to bottom: the row is (1 - v) H": tex.sample(flipped),
        "that is the nearest texel: blend the four around the point by their distances": tex.sample(
            uv, nearest=True
        ),
        "uv outside [0, 1] or at the edge must wrap round (the texture repeats): take the "
        "texel indices modulo W and H": clamped,
        "off by half a texel: texel centres lie at x = col + 0.5, so x = u W - 0.5": tex.sample(
            shifted
        ),
    }


@_register("sample_texture", "sample_texture(pixels, uv) -> (K, 3) bilinear colours")
def _check_texture(f):
    from bvhlab.shading import Texture

    rng = np.random.default_rng(70)
    pixels = rng.random((13, 17, 3)).astype(np.float64)  # not square: rows and columns differ
    uv = np.concatenate([rng.uniform(-1.5, 2.5, (400, 2)), rng.uniform(0, 1, (400, 2))])
    got = np.asarray(f(pixels.copy(), uv.copy()), np.float64)
    want = Texture(pixels).sample(uv).astype(np.float64)
    if got.shape != want.shape:
        return False, f"shape {got.shape}: one RGB colour per uv, {want.shape}"
    if np.allclose(got, want, atol=1e-5):
        return True, f"the same {len(uv)} colours as shading.Texture.sample (bilinear, wrapping)"
    for cause, colours in _texture_variants(pixels, uv).items():
        if np.allclose(got, colours, atol=1e-5):
            return False, cause
    inside = (uv > 0.05).all(1) & (uv < 0.95).all(1)
    if np.allclose(got[inside], want[inside], atol=1e-5):
        return False, "right inside the texture, wrong near its edges or outside [0, 1]: wrap"
    return (
        False,
        f"{int((~np.isclose(got, want, atol=1e-5).all(1)).sum())} of {len(uv)} colours differ",
    )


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
    inverse = np.linalg.inv(m[:3, :3])
    plain = normals @ inverse.T
    if np.allclose(got, plain / np.linalg.norm(plain, axis=1, keepdims=True), atol=1e-6):
        return False, (
            "that is M^-1 n: the inverse without the transpose (with numpy rows, M^-T n is "
            "n @ inv(M3))"
        )
    moved = normals @ m[:3, :3].T + m[:3, 3]
    if np.allclose(got, moved / np.linalg.norm(moved, axis=1, keepdims=True), atol=1e-6):
        return False, "the translation moved your normals: a normal is a direction, use only M3"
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
    if np.allclose(got, d - (d * n).sum(1, keepdims=True) * n, atol=1e-9):
        return False, (
            "that removes the part of d along n instead of flipping it: subtract it twice"
        )
    if np.allclose(got, d + 2 * (d * n).sum(1, keepdims=True) * n, atol=1e-9):
        return False, "the part along n is doubled, not flipped: subtract 2 (d . n) n"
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
    swapped, swapped_total = whitted.refract(d, n, 1 / eta)
    if (
        total.shape == want_total.shape
        and np.array_equal(total, swapped_total)
        and not (np.array_equal(total, want_total))
    ):
        return False, (
            "total internal reflection on the rays entering the glass: eta is n1 / n2, the "
            "index the ray leaves over the one it enters"
        )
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
        if got.shape == want.shape and np.all((got[ok] * n[ok]).sum(1) > 0):
            hint = (
                "the refracted ray turns back out of the surface: it goes on along -n, so t . n < 0"
            )
        elif sin_ok:
            hint = "the angle obeys Snell's law but the direction is off: t = eta d + (eta cos_i - cos_t) n"
        else:
            hint = "directions differ: cos_i = -d . n, cos_t = sqrt(1 - eta^2 (1 - cos_i^2))"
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
    answer = float(answer)
    if abs(answer - want) < 0.05:
        return True, f"{want:.2f} degrees: sin(theta_c) = n2 / n1 = 1 / 1.5"
    if abs(answer - np.radians(want)) < 0.01:
        return False, "that is the angle in radians: give degrees"
    if abs(answer - np.degrees(np.arccos(1 / 1.5))) < 0.05:
        return False, (
            "that is arccos(n2 / n1), measured from the surface: the angle of incidence is "
            "taken from the normal, and Snell's law has sines"
        )
    if abs(answer - 1 / 1.5) < 0.01 or abs(answer - 1.5) < 0.01:
        return False, f"{answer:.3f} is a ratio of indices, not an angle: it is sin(theta_c)"
    if abs(answer - want) < 1:
        return False, (
            f"{answer:.2f} degrees is close, but rounded or sampled too coarsely: give it to "
            "within 0.05 degrees"
        )
    if not 0 < answer < 90:
        return False, f"{answer:.2f}: an angle of incidence lies between 0 and 90 degrees"
    return False, (
        f"{answer:.2f} degrees: {'below' if answer < want else 'beyond'} the critical angle "
        f"{'light still leaves' if answer < want else 'no light leaves'} the glass"
    )


# ---------------------------------------------------------------------------------------------
# 09 gpu


@_register("trace_one", "trace_one(bvh, origin, direction) -> closest t (inf on a miss)")
def _check_trace_one(f):
    from bvhlab import oracle

    mesh = bvhlab.load("spiky:2000")
    tree = binned.build(mesh)
    rays = bvhlab.Rays.looking_at(mesh.bounds, 12, 12)
    got = np.array(
        [float(f(tree, o.copy(), d.copy())) for o, d in zip(rays.origins, rays.directions)]
    )
    _, t_ref = oracle.intersect_brute(mesh, rays)
    ok = oracle.agreement(got, t_ref)
    if ok.all():
        return True, f"all {len(ok)} distances agree with the float64 oracle"
    if ok.mean() > 0.995:  # the float32 test may disagree on a ray along an edge
        return True, f"{ok.sum()} of {len(ok)} distances agree with the oracle (edge rays aside)"
    # the same tree over the triangles stored in tree order: there tri_index is 0, 1, 2, ...
    from bvhlab.core.bvh import BVH
    from bvhlab.core.mesh import Mesh

    in_order = Mesh(mesh.vertices, mesh.faces[tree.tri_index], name="tree order")
    plain = BVH(
        in_order, tree.nodes.copy(), np.arange(len(mesh), dtype=tree.tri_index.dtype), "copy"
    )
    got_plain = np.array(
        [float(f(plain, o.copy(), d.copy())) for o, d in zip(rays.origins, rays.directions)]
    )
    if oracle.agreement(got_plain, t_ref).mean() > 0.995:
        return False, (
            f"{(~ok).sum()} of {len(ok)} rays disagree, yet all agree on a tree whose "
            "triangles are stored in tree order: a leaf's triangles are "
            "bvh.tri_index[first:first+count]"
        )
    bad = np.flatnonzero(~ok)[0]
    if (~ok & np.isfinite(got)).all() or not (~ok & ~np.isfinite(got)).any():
        bad = np.flatnonzero(~ok)[0]
    else:
        bad = np.flatnonzero(~ok & ~np.isfinite(got))[0]
    if not np.isfinite(got[bad]):
        hint = (
            "a ray hits nothing in your traversal but hits the mesh: push both children of "
            "an interior node the ray enters"
        )
    elif got[bad] > t_ref[bad]:
        hint = (
            "a farther hit than the closest: do not stop at the first leaf hit; keep the "
            "smallest t over all leaves the ray reaches"
        )
    else:
        hint = "a nearer hit than the mesh has: test the leaf's triangles bvh.tri_index[first:first+count]"
    return False, f"{(~ok).sum()} of {len(ok)} rays disagree; first, ray {bad}: {hint}"


def _kernel_writes(kernel) -> bool:
    """Whether a warp kernel's body stores into an array at all (the stub does not)."""
    import ast
    import inspect
    import textwrap

    source = textwrap.dedent(inspect.getsource(kernel.func))
    targets = [
        t
        for node in ast.walk(ast.parse(source))
        for t in (
            node.targets
            if isinstance(node, ast.Assign)
            else [node.target]
            if isinstance(node, ast.AugAssign)
            else []
        )
    ]
    return any(isinstance(t, ast.Subscript) for t in targets)


def kernel_device() -> str:
    """The warp device the notebooks' GPU cells use: ``"cuda:0"`` where warp sees a CUDA
    device, else ``"cpu"`` (warp compiles the same kernel for the CPU)."""
    from bvhlab.backends.warp_trace import cuda_available  # starts warp quietly

    return "cuda:0" if cuda_available() else "cpu"


def launch_nearest_box(kernel, origins, directions, box_min, box_max, device=None):
    """Run a ``nearest_box`` kernel (one thread per ray) on ``device``; returns the ``t_entry``
    (N,) float32 and ``box_id`` (N,) int32 it wrote, NaN and -7 where it wrote nothing."""
    import warp as wp

    device = device or kernel_device()
    n = len(origins)

    def up(a):
        return wp.array(np.ascontiguousarray(a, np.float32), dtype=wp.vec3, device=device)

    t_entry = wp.array(np.full(n, np.nan, np.float32), dtype=wp.float32, device=device)
    box_id = wp.array(np.full(n, -7, np.int32), dtype=wp.int32, device=device)
    wp.launch(
        kernel,
        dim=n,
        inputs=[up(origins), up(directions), up(box_min), up(box_max)],
        outputs=[t_entry, box_id],
        device=device,
    )
    return t_entry.numpy(), box_id.numpy()


def nearest_box_numpy(origins, directions, box_min, box_max, *, mistake=None):
    """The nearest box each ray enters, with bvhlab's slab test (``traverse.intersect_boxes``)
    against every box: ``(t_entry, box_id)``, inf and -1 on a miss (ties: the first box).

    ``mistake`` computes what a kernel with that mistake returns, so that the check can name
    it: ``"swapped"`` (min and max swapped over the axes), ``"no_inverse"`` (times d instead
    of 1 / d), ``"last"`` (``t_best`` never lowered: the last box entered), ``"exit"`` (where
    the ray leaves the box), ``"behind"`` (no ``t_far > 0``)."""
    o = np.asarray(origins, np.float32)[:, None]
    d = np.asarray(directions, np.float32)[:, None]
    lo, hi = np.asarray(box_min, np.float32)[None], np.asarray(box_max, np.float32)[None]
    inv = d if mistake == "no_inverse" else traverse.inverse_directions(d)
    if mistake is None:
        t = traverse.intersect_boxes(
            o, inv, np.full(o.shape[:1] + (1,), np.inf, np.float32), lo, hi
        )
    else:
        with np.errstate(invalid="ignore", over="ignore"):
            t1, t2 = (lo - o) * inv, (hi - o) * inv
        near, far = np.minimum(t1, t2), np.maximum(t1, t2)
        if mistake == "swapped":
            t_near, t_far = near.min(axis=2), far.max(axis=2)
        else:
            t_near, t_far = near.max(axis=2), far.min(axis=2)
        hit = (t_far >= t_near) & ((t_far > 0) | (mistake == "behind"))
        t = np.where(hit, t_far if mistake == "exit" else t_near, np.inf).astype(np.float32)
    entered = t < np.inf  # (the swapped test may enter a box at -inf)
    if mistake == "last":  # the last box in order that the ray enters
        last = t.shape[1] - 1 - np.argmax(entered[:, ::-1], axis=1)
        box = np.where(entered.any(axis=1), last, -1)
    else:
        box = np.where(entered.any(axis=1), np.argmin(t, axis=1), -1)
    t_best = np.where(box >= 0, t[np.arange(len(t)), np.maximum(box, 0)], np.inf)
    return t_best.astype(np.float32), box.astype(np.int32)


def _nearest_box_cases(n: int = 1024, boxes: int = 24, seed: int = 9):
    """Rays among overlapping boxes: most rays enter several (so the nearest matters), some
    start inside one, some have boxes behind them, an eighth are parallel to an axis."""
    rng = np.random.default_rng(seed)
    o = rng.uniform(-4, 4, (n, 3)).astype(np.float32)
    d = rng.normal(size=(n, 3)).astype(np.float32)
    d[: n // 8, 1] = 0.0  # parallel to the xz plane: 1 / d is inf there
    lo = rng.uniform(-4, 3, (boxes, 3)).astype(np.float32)
    hi = (lo + rng.uniform(0.5, 2.5, (boxes, 3))).astype(np.float32)
    return o, d, lo, hi


@_register(
    "nearest_box",
    "the @wp.kernel nearest_box(origins, directions, box_min, box_max, t_entry, box_id)",
)
def _check_nearest_box(kernel):
    if type(kernel).__module__.split(".")[0] != "warp":
        return False, "pass the kernel itself: a function decorated with @wp.kernel"
    if not _kernel_writes(kernel):
        raise NotDone
    o, d, lo, hi = _nearest_box_cases()
    t, box = launch_nearest_box(kernel, o, d, lo, hi)
    want_t, want_box = nearest_box_numpy(o, d, lo, hi)
    n, written = len(o), ~np.isnan(t) | (box != -7)
    if not written.any():
        return False, "your kernel writes nothing into t_entry or box_id"
    if not written.all():
        return False, (
            f"only {written.sum()} of {n} rays got an answer: each thread writes its own ray's "
            "results, at the index wp.tid() gives it"
        )
    same = (box == want_box) & np.isclose(t, want_t, rtol=1e-5, atol=1e-6)
    if same.all():
        return True, (
            f"the same nearest box and entry distance as bvhlab's slab test for all {n} rays "
            f"among {len(lo)} boxes, on warp's {kernel_device()} device"
        )
    if (box == box[0]).all() and (t == t[0]).all() and not (want_box == want_box[0]).all():
        return False, (
            f"every thread gives the same answer (box {box[0]}): each thread traces its own "
            "ray, origins[tid] and directions[tid]"
        )
    causes = {
        "swapped": "min and max swapped: per axis the ray enters at the smaller of t1, t2 and "
        "leaves at the larger; it is inside the box from the latest entry (max over the axes) "
        "to the earliest exit (min over the axes)",
        "no_inverse": "the slab distances are (plane - o) / d: multiply by the reciprocal "
        "1 / d (wp.cw_div), not by d itself",
        "last": "you keep the last box the ray enters, not the nearest: lower t_best to each "
        "hit's entry, so that a later box counts only if it starts nearer",
        "exit": "you return where the ray leaves the box: the entry, t_near",
        "behind": "boxes behind the ray count: require t_far > 0",
    }
    for mistake, why in causes.items():
        m_t, m_box = nearest_box_numpy(o, d, lo, hi, mistake=mistake)
        like = (box == m_box) & np.isclose(t, m_t, rtol=1e-5, atol=1e-6, equal_nan=True)
        if like.mean() > 0.98:
            return False, f"{(~same).sum()} of {n} rays differ: {why}"
    k = int(np.flatnonzero(~same)[0])
    return False, (
        f"{(~same).sum()} of {n} rays differ; first, ray {k}: yours box {box[k]} at "
        f"t = {t[k]:.4g}, bvhlab's box {want_box[k]} at t = {want_t[k]:.4g}"
    )


@functools.lru_cache(maxsize=1)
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
    answer = float(answer)
    if answer > 1:
        return False, "an efficiency is at most 1: mean over max, not max over mean"
    visits = np.asarray(_warp_visits(), float)
    per_warp = visits.reshape(-1, 32)
    top = per_warp.max(axis=1)
    with np.errstate(invalid="ignore"):
        ratio = per_warp.mean(axis=1) / top
    if abs(answer - float(np.nan_to_num(ratio).mean())) < 0.005:
        return False, (
            "your mean counts the warps whose rays all miss (0 of 0 busy): leave them out"
        )
    if abs(answer - visits.mean() / visits.max()) < 0.005:
        return False, (
            "that divides by the largest count in the whole image: each warp waits for its own "
            "slowest lane, so take max per warp"
        )
    columns = visits.reshape(32, -1).T
    if abs(answer - float((columns.mean(axis=1) / columns.max(axis=1)).mean())) < 0.005:
        return False, (
            "those warps are not 32 consecutive rays: rays k..k+31 of the image, reshape(-1, 32)"
        )
    if abs(answer - float(np.mean(per_warp.max(axis=1) > 0))) < 0.005:
        return False, "that is the share of warps that hit anything, not how busy their lanes are"
    return False, (
        f"{answer:.3f} is not it: per warp of 32 consecutive rays, mean visits over the most "
        "visits, then the mean of that over the warps that hit"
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
            if got == 20 and want != 20:
                why = "a fixed 20-bit field is the series' choice; size the field to max_prims"
            elif got == want + 1:
                why = f"one bit more than the ids 0..{p - 1} need"
            elif got == want - 1:
                why = f"one bit too few: the largest id, {p - 1}, does not fit (ids start at 0)"
            else:
                why = f"yours {got} bits; the ids 0..{p - 1} need the fewest bits that hold them"
            return False, f"{n} instances of {p} triangles: {why}"
    return True, f"the same split as tlas.split_bits on {len(cases)} cases, and the same refusals"


@functools.lru_cache(maxsize=1)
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
    if int(answer) > want:
        return False, (
            f"{int(answer):,} overflow: instance ids 0..N-1 must fit the bits the triangle ids "
            "leave (and the all-ones word is the miss)"
        )
    return False, f"{int(answer):,}: more fit (ids run from 0 to N - 1, so N can reach 2^bits)"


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


def _frame_pairs():
    """Pairs of rows (a, b, k): b builds slower and traces cheaper; b faster and costlier;
    build times in milliseconds, k in seconds per ray and unit of SAH cost."""
    rng = np.random.default_rng(11)
    pairs = []
    for _ in range(12):
        a = {"build_ms": float(rng.uniform(5, 300)), "sah_cost": float(rng.uniform(10, 40))}
        b = {"build_ms": float(rng.uniform(5, 300)), "sah_cost": float(rng.uniform(10, 40))}
        pairs.append((a, b, float(rng.choice([2e-9, 5e-8, 1.3e-5]))))
    return pairs


@_register(
    "break_even_rays", "break_even_rays(a, b, k) -> rays at which the two frames take equally long"
)
def _check_break_even(f):
    import solutions

    for a, b, k in _frame_pairs():
        want = solutions.break_even_rays(a, b, k)
        got = float(f(dict(a), dict(b), k))
        if np.isclose(got, want, rtol=1e-6):
            continue
        where = (
            f"a builds in {a['build_ms']:.1f} ms at cost {a['sah_cost']:.2f}, b in "
            f"{b['build_ms']:.1f} ms at cost {b['sah_cost']:.2f}, k = {k:g} s"
        )
        if np.isclose(got, -want, rtol=1e-6):
            return False, (
                f"{where}: the sign is flipped: R is b's extra build time over the time b saves "
                "per ray, k (C_a - C_b)"
            )
        if np.isclose(got, 1e3 * want, rtol=1e-6) or np.isclose(got, want / 1e3, rtol=1e-6):
            return False, (
                f"{where}: off by a factor of 1000: build_ms is in milliseconds, k in seconds; "
                "convert the build times to seconds"
            )
        if np.isclose(got, want * k * k, rtol=1e-6) or np.isclose(got, want * k, rtol=1e-6):
            return False, f"{where}: k is the time per ray and unit of cost: divide by k"
        return False, f"{where}: the two frames are not equally long at your R"
    same = {"build_ms": 10.0, "sah_cost": 20.0}, {"build_ms": 30.0, "sah_cost": 20.0}
    try:
        never = float(f(*same, 1e-8))
    except ZeroDivisionError:
        never = np.nan
    if never != np.inf:
        return False, (
            "two settings of equal costs: their frame times never become equal (parallel "
            f"lines), return inf, not {never}"
        )
    return True, "right on 12 pairs of settings, and inf where the costs are equal"
