"""The tutorial notebooks: each .py source and its .ipynb agree, every notebook runs top to bottom
within its time budget, and every check cell passes with the reference solution and fails with a
wrong answer."""

import sys
import time
from pathlib import Path

import numpy as np
import pytest

TUTORIALS = Path(__file__).resolve().parents[1] / "tutorials"
sys.path.insert(0, str(TUTORIALS))

import checks  # noqa: E402
import run  # noqa: E402
import solutions  # noqa: E402

SOURCES = run.sources()
#: The issue's budget is 60 s a notebook on 2 cores; margin for a machine shared with others.
BUDGET_S = 90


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
    start = time.perf_counter()
    nbclient.NotebookClient(
        notebook,
        timeout=run.CELL_TIMEOUT,
        kernel_name="python3",
        resources={"metadata": {"path": str(TUTORIALS)}},
    ).execute()
    assert time.perf_counter() - start < BUDGET_S
    # a check cell run on a reference solution (``check(..., solutions.X)``) must say right
    for cell in notebook.cells:
        if cell.cell_type == "code" and "check(" in cell.source and "solutions." in cell.source:
            text = "".join(o.get("text", "") for o in cell.get("outputs", []))
            assert "✘" not in text, f"{path.name}: a check of a reference solution failed: {text}"


def _wrong_slab(o, inv, t_best, lo, hi):
    t1, t2 = (lo - o) * inv, (hi - o) * inv
    t_near, t_far = np.minimum(t1, t2).max(axis=1), np.maximum(t1, t2).min(axis=1)
    return np.where(t_far >= t_near, t_near, np.inf)  # forgets boxes behind and beyond t_best


def _wrong_sweep(lo, hi):
    cost = solutions.sweep_costs(lo, hi)
    n = len(lo)
    return cost / np.arange(1, n)  # divided by n_L: no longer the SAH


def _wrong_plane_cost(c, lo, hi, axis, pos):
    left = c[:, axis] <= pos  # <= instead of <: the plane's own triangle goes left
    if left.all() or not left.any():
        return np.inf
    return left.sum() * float(solutions.area32(lo[left].min(0), hi[left].max(0))) + (
        ~left
    ).sum() * float(solutions.area32(lo[~left].min(0), hi[~left].max(0)))


def _wrong_bin_costs(c, lo, hi, bins):
    # the bin index without the clamp to B - 1 wraps the largest centroid into bin 0
    extent = c.max() - c.min()
    b = ((c - c.min()) * (bins / extent)).astype(np.int64) % bins
    count = np.bincount(b, minlength=bins)
    cost, _ = solutions.bin_costs(c, lo, hi, bins)
    return cost, np.cumsum(count)[:-1]


def _wrong_refit(nodes, tri_index, corners):
    nodes = nodes.copy()
    for i in range(2, len(nodes)):  # forward order: parents before their children
        n, f = int(nodes["tri_count"][i]), int(nodes["left_first"][i])
        if n:
            tris = corners[tri_index[f : f + n]].reshape(-1, 3)
            nodes["aabb_min"][i], nodes["aabb_max"][i] = tris.min(0), tris.max(0)
        else:
            nodes["aabb_min"][i] = np.minimum(nodes["aabb_min"][f], nodes["aabb_min"][f + 1])
            nodes["aabb_max"][i] = np.maximum(nodes["aabb_max"][f], nodes["aabb_max"][f + 1])
    return nodes


def _wrong_to_object(o, d, inv):
    o2, d2 = solutions.to_object(o, d, inv)
    return o2, d2 / np.linalg.norm(d2, axis=1, keepdims=True)  # renormalised: t changes meaning


def _wrong_world_box(lo, hi, m):
    a = lo @ m[:3, :3].T + m[:3, 3]
    b = hi @ m[:3, :3].T + m[:3, 3]
    return np.minimum(a, b), np.maximum(a, b)  # only two corners


#: name -> (reference, a wrong answer); every check in checks.CHECKS must appear here
CASES = {
    "slab_test": (solutions.slab_test, _wrong_slab),
    "closest_t_brute": (
        solutions.closest_t_brute,
        lambda mesh, rays: solutions.closest_t_brute(mesh, rays) * 1.01,
    ),
    "sweep_costs": (solutions.sweep_costs, _wrong_sweep),
    "child_probability": (None, lambda right: 2 * right),  # values: the right one is computed
    "plane_cost": (solutions.plane_cost, _wrong_plane_cost),
    "bin_costs": (solutions.bin_costs, _wrong_bin_costs),
    "fewest_bins": (None, lambda right: 2 * right),
    "refit_loop": (solutions.refit_loop, _wrong_refit),
    "explode_over_2x": (None, lambda right: right - 1),
    "to_object": (solutions.to_object, _wrong_to_object),
    "world_box": (solutions.world_box, _wrong_world_box),
}


def test_every_check_has_cases():
    assert set(CASES) == set(checks.CHECKS)


@pytest.mark.parametrize("name", sorted(CASES))
def test_check_passes_right_and_fails_wrong(name):
    right, wrong = CASES[name]
    if right is None:  # a check of a value: the right value is computed, the wrong one from it
        right = checks.reference_answer(name)
        wrong = wrong(right)
    assert checks.check(name, right).ok, f"{name}: the reference solution fails its check"
    assert not checks.check(name, wrong).ok, f"{name}: a wrong answer passes its check"
    assert not checks.check(name, None).ok


def test_site_builds(tmp_path):
    """The docs site (executed notebooks + API reference) builds with warnings as errors."""
    pytest.importorskip("myst_nb")
    pytest.importorskip("numpydoc")
    sphinx_cmd = pytest.importorskip("sphinx.cmd.build")
    docs = TUTORIALS.parent / "docs"
    out = tmp_path / "html"
    assert sphinx_cmd.build_main(["-W", "-q", "-b", "html", str(docs), str(out)]) == 0
    page = (out / "tutorials" / "01_basics.html").read_text()
    assert "<img" in page, "the executed notebook's figures are on its page"


# ---- notebooks 06-11 (tutor2) ----
def _wrong_best_match(lo, hi):
    # greedy: merges the first cluster with its best match without asking whether it agrees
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


#: the cases of notebooks 06-11 (parametrized here: CASES above was read at import)
CASES_0611 = {
    "best_match_loop": (solutions.best_match_loop, _wrong_best_match),
    "cheapest_window": (None, lambda right: 2 * right),
}
CASES.update(CASES_0611)


def _wrong_shading_normal(tri_ex, hits):
    ray = np.flatnonzero(hits.hit)
    prim, u, v = hits.prim[ray], hits.u[ray, None], hits.v[ray, None]
    n = u * tri_ex["N0"][prim] + v * tri_ex["N1"][prim] + (1 - u - v) * tri_ex["N2"][prim]
    return n / np.linalg.norm(n, axis=1, keepdims=True)  # weights on the wrong corners


def _wrong_normal_to_world(normals, matrix):
    n = normals @ matrix[:3, :3].T  # M n, not the inverse transpose
    return n / np.linalg.norm(n, axis=1, keepdims=True)


CASES_0611.update(
    {
        "shading_normal": (solutions.shading_normal, _wrong_shading_normal),
        "normal_to_world": (solutions.normal_to_world, _wrong_normal_to_world),
    }
)
CASES.update(CASES_0611)


def _wrong_refract(d, n, eta):
    out, total = solutions.refract(d, n, eta)
    return out, np.zeros_like(total)  # never reports total internal reflection


CASES_0611.update(
    {
        "reflect": (solutions.reflect, lambda d, n: d - (d * n).sum(1, keepdims=True) * n),
        "refract": (solutions.refract, _wrong_refract),
        "critical_angle": (None, lambda right: right + 5),
    }
)
CASES.update(CASES_0611)


def _wrong_trace_one(bvh, origin, direction):
    t_first = solutions.trace_one(bvh, origin, direction)
    return np.float32(np.inf) if np.isfinite(t_first) and origin[0] > 0 else t_first


CASES_0611.update(
    {
        "trace_one": (solutions.trace_one, _wrong_trace_one),
        "warp_efficiency": (None, lambda right: right * 0.5),
    }
)
CASES.update(CASES_0611)


CASES_0611.update(
    {
        "split_bits": (solutions.split_bits, lambda n, p: 20),  # the series' fixed split
        "most_dragons": (None, lambda right: 4096),
    }
)
CASES.update(CASES_0611)


def _wrong_pareto(x, y):
    front = solutions.pareto_front(x, y)
    return np.sort(np.concatenate([front, [int(np.argmax(y))]]))  # adds the worst point


CASES_0611.update(
    {
        "pareto_front": (solutions.pareto_front, _wrong_pareto),
        "lowest_relative_cost": (
            None,
            lambda right: "naive" if right != "naive" else "sah (full sweep)",
        ),
    }
)
CASES.update(CASES_0611)


@pytest.mark.parametrize("name", sorted(CASES_0611))
def test_check_0611_passes_right_and_fails_wrong(name):
    test_check_passes_right_and_fails_wrong(name)
