"""bvhlab.metrics: SAH, EPO, LCV and the ray-distribution cost on hand-made trees with known
values; rank correlations on grids of known order; EPO against tinybvh's EPOCost; the
notebook's EPO check with its reference and its wrong answers."""

import sys
from pathlib import Path

import numpy as np
import pytest

from bvhlab import metrics, wide
from bvhlab.builders import build_bvh
from bvhlab.core.bvh import BVH, NODE_DTYPE, check, sah_cost
from bvhlab.core.mesh import Mesh
from bvhlab.core.rays import Rays
from bvhlab.core.shapes import make as make_shape

ROOT = Path(__file__).resolve().parents[1]


def hand_tree(corners, leaves):
    """A root over leaves 2 and 3 (node 1 padding); ``leaves`` lists each leaf's triangles."""
    mesh = Mesh.from_triangles(np.asarray(corners, np.float32))
    nodes = np.zeros(4, NODE_DTYPE)
    order = np.concatenate([np.asarray(leaf) for leaf in leaves]).astype(np.uint32)
    c = mesh.corners
    nodes[0]["aabb_min"], nodes[0]["aabb_max"] = c.min(axis=(0, 1)), c.max(axis=(0, 1))
    nodes[0]["left_first"] = 2
    first = 0
    for k, leaf in enumerate(leaves):
        nodes[2 + k]["aabb_min"] = c[leaf].min(axis=(0, 1))
        nodes[2 + k]["aabb_max"] = c[leaf].max(axis=(0, 1))
        nodes[2 + k]["left_first"], nodes[2 + k]["tri_count"] = first, len(leaf)
        first += len(leaf)
    tree = BVH(mesh, nodes, order, "hand")
    check(tree)
    return tree


# two flat triangles side by side (no overlap), and a small one inside a big one's box
APART = [[(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(2, 0, 0), (3, 0, 0), (2, 1, 0)]]
NESTED = [[(0, 0, 0), (4, 0, 0), (0, 4, 0)], [(1, 1, 0), (2, 1, 0), (1, 2, 0)]]


def test_sah_of_a_hand_tree():
    tree = hand_tree(APART, [[0], [1]])
    # flat boxes: A = 2xy; root 2*3*1 = 6, leaves 2 each: (1*6 + 1*2 + 1*2) / 6
    assert metrics.sah(tree) == pytest.approx(10 / 6)
    assert metrics.table_sah(metrics.node_table(tree)) == pytest.approx(10 / 6)


def test_epo_of_a_tree_without_overlap_is_zero():
    tree = hand_tree(APART, [[0], [1]])
    assert np.all(metrics.epo_areas(tree) == 0)
    assert metrics.epo(tree) == 0.0


def test_epo_of_nested_triangles():
    tree = hand_tree(NESTED, [[0], [1]])
    area = metrics.epo_areas(tree)
    # leaf 2 (the big triangle's box) holds all of the small one (area 0.5); leaf 3's box
    # [1,2]^2 holds a unit square of the big one (x + y <= 4 there); the root nothing
    assert area[[0, 2, 3]] == pytest.approx([0.0, 0.5, 1.0])
    assert metrics.epo(tree) == pytest.approx((0.5 + 1.0) / (8 + 0.5))
    assert metrics.epo(tree, c_int=2.0) == pytest.approx(2 * (0.5 + 1.0) / 8.5)
    assert metrics.sah_epo(tree, 0.71) == pytest.approx(0.29 * metrics.sah(tree) + 0.71 * 1.5 / 8.5)


def test_clipped_areas_known_cases():
    tri = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0]], np.float64)
    v = [np.repeat(tri[k][None], 4, axis=0) for k in range(3)]
    lo = np.array([[0, 0, 0], [0.5, -1, -1], [3, 3, 3], [-1, -1, -1]], np.float64)
    hi = np.array([[1, 1, 1], [3, 3, 3], [4, 4, 4], [1.5, 0.5, 1]], np.float64)
    # the unit square; x >= 0.5 (0.5 * 1.5^2); nothing; x <= 1.5 and y <= 0.5
    want = [1.0, 1.125, 0.0, 2.0 - 0.5 * 0.5**2 - 0.5 * 1.5**2]
    assert metrics.clipped_areas(*v, lo, hi) == pytest.approx(want)


def test_clipped_areas_add_up_over_a_partition_of_space():
    rng = np.random.default_rng(3)
    c = rng.random((200, 3, 3))
    total = metrics.triangle_areas(c[:, 0], c[:, 1], c[:, 2])
    # eight octant boxes of the unit cube cover every triangle exactly once (shared faces: area 0)
    parts = 0
    for octant in range(8):
        bits = np.array([(octant >> k) & 1 for k in range(3)], np.float64)
        lo = np.broadcast_to(0.5 * bits, (200, 3))
        parts = parts + metrics.clipped_areas(c[:, 0], c[:, 1], c[:, 2], lo, lo + 0.5)
    assert parts == pytest.approx(total, rel=1e-9)


def test_epo_areas_match_brute_force_on_a_built_tree():
    tree = build_bvh(make_shape("spiky:500"), "binned", bins=8)
    area = metrics.epo_areas(tree)
    assert area[0] == 0 and area.max() > 0
    used = np.flatnonzero(tree.depths() > 0)
    for node in used[:: max(1, len(used) // 12)]:  # a dozen nodes, brute force over triangles
        own = tree.tri_index[metrics.subtree_slots(tree, node)]
        others = np.setdiff1d(np.arange(len(tree.mesh)), own)
        c = tree.mesh.corners[others]
        lo = np.broadcast_to(tree.nodes["aabb_min"][node], (len(c), 3))
        hi = np.broadcast_to(tree.nodes["aabb_max"][node], (len(c), 3))
        want = metrics.clipped_areas(c[:, 0], c[:, 1], c[:, 2], lo, hi).sum()
        assert area[node] == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_wide_tree_metrics_agree_with_the_binary_tree_where_they_must():
    tree = build_bvh(make_shape("icosphere:320"), "binned", bins=8)
    w = wide.collapse(tree, "bvh4")
    table = metrics.node_table(w)
    assert metrics.table_sah(table) == pytest.approx(metrics.sah(w))
    assert metrics.table_sah(metrics.node_table(tree)) == pytest.approx(sah_cost(tree))
    # every triangle in exactly one leaf row of the table
    assert np.array_equal(np.sort(table.tri[metrics.subtree_slots(table, 0)]), np.arange(320))
    # a one-leaf-per-binary-leaf collapse keeps the leaves: their EPO areas are the binary ones
    w1 = wide.collapse(hand_tree(NESTED, [[0], [1]]), "bvh4", max_leaf=1)
    assert (w1.child_kind[0] == 2).sum() == 2
    assert metrics.epo(w1) == pytest.approx((0.5 + 1.0) / 8.5)


def test_leaf_ranges_find_each_leafs_ancestors():
    tree = build_bvh(make_shape("spiky:300"), "binned", bins=8)
    for t in (tree, wide.collapse(tree, "bvh4")):
        table = metrics.node_table(t)
        offset, n_leaves = metrics.leaf_ranges(table)
        used = np.flatnonzero(table.used)
        leaves = np.flatnonzero(table.leaf & table.used)
        assert sorted(offset[leaves]) == list(range(len(leaves)))  # each leaf its own number
        leaf_of = metrics.slot_leaves(table)
        for node in used[:: max(1, len(used) // 10)]:
            # the leaves under node, found by its subtree's slots
            under = np.unique(leaf_of[metrics.subtree_slots(table, node)])
            path = metrics.on_leaf_path(offset, n_leaves, np.full(len(leaves), node), leaves)
            assert np.array_equal(leaves[path], under)


def test_epo_of_a_wide_tree_matches_brute_force():
    tree = build_bvh(make_shape("spiky:200"), "binned", bins=8)
    w = wide.collapse(tree, "bvh4")
    table = metrics.node_table(w)
    area = metrics.epo_areas(w)
    assert area[0] == 0 and area.max() > 0
    for node in np.flatnonzero(table.used)[1::9]:
        own = table.tri[metrics.subtree_slots(table, node)]
        c = w.mesh.corners[np.setdiff1d(np.arange(len(w.mesh)), own)]
        lo = np.broadcast_to(table.lo[node], (len(c), 3))
        hi = np.broadcast_to(table.hi[node], (len(c), 3))
        want = metrics.clipped_areas(c[:, 0], c[:, 1], c[:, 2], lo, hi).sum()
        assert area[node] == pytest.approx(want, rel=1e-9, abs=1e-12)
    # a wide node is one traversal step: c(n) = C_TRAV per wide node, C_INT per triangle
    cost = table.cost()
    assert metrics.epo(w) == pytest.approx((cost * area).sum() / metrics.surface_area(w.mesh))


def test_epo_areas_of_chosen_nodes_only():
    tree = build_bvh(make_shape("spiky:120"), "binned", bins=8)
    full = metrics.epo_areas(tree)
    pick = np.flatnonzero(full > 0)[::3]
    part = metrics.epo_areas(tree, nodes=pick)
    assert np.array_equal(part[pick], full[pick])
    assert np.count_nonzero(part) == len(pick)
    with pytest.raises(ValueError, match="rows"):
        metrics.epo_areas(tree, nodes=[len(tree.nodes)])


# ---- the warp kernel of EPO against the numpy reference ----------------------------------


@pytest.fixture(scope="module")
def warp_metrics():
    pytest.importorskip("warp")
    from bvhlab.backends import warp_metrics

    return warp_metrics


@pytest.mark.parametrize(
    "shape, method, layout",
    [
        ("spiky:200", "binned", "bvh2"),
        ("spiky:150", "sbvh", "bvh2"),  # references clipped to their leaves' boxes
        ("spiky:150", "lbvh", "bvh4"),
        ("icosphere:80", "binned", "bvh8"),
        ("spiky:150", "ploc", "cwbvh"),
    ],
)
def test_warp_epo_equals_numpy(warp_metrics, shape, method, layout):
    tree = build_bvh(make_shape(shape), method)
    if layout != "bvh2":
        tree = wide.collapse(tree, layout)
    want = metrics.epo_areas(tree)
    got = warp_metrics.epo_areas(tree)
    assert want.max() > 0
    # float64 both; only the order of the additions differs
    assert got == pytest.approx(want, rel=1e-12, abs=1e-15)
    assert warp_metrics.epo(tree) == pytest.approx(metrics.epo(tree), rel=1e-12)


def test_warp_epo_on_hand_trees_and_chosen_nodes(warp_metrics):
    assert np.all(warp_metrics.epo_areas(hand_tree(APART, [[0], [1]])) == 0)
    nested = hand_tree(NESTED, [[0], [1]])
    assert warp_metrics.epo_areas(nested)[[0, 2, 3]] == pytest.approx([0.0, 0.5, 1.0])
    assert warp_metrics.epo_areas(nested, nodes=[3])[[0, 2, 3]] == pytest.approx([0, 0, 1.0])
    with pytest.raises(ValueError, match="backend"):
        warp_metrics.epo_areas(nested, backend="numpy")


def down_rays(points):
    """Rays straight down -z onto the z = 0 plane from z = 1."""
    p = np.asarray(points, np.float64)
    origins = np.concatenate([p, np.ones((len(p), 1))], axis=1)
    return Rays(origins, np.tile([0.0, 0.0, -1.0], (len(p), 1)))


def test_ray_distribution_of_rays_that_enter_one_leaf_is_that_leafs_cost():
    tree = hand_tree(APART, [[0], [1]])
    rays = down_rays([(0.2, 0.2), (0.1, 0.5), (0.3, 0.3)])  # all through leaf 2 only
    for segment in metrics.SEGMENTS:
        rc = metrics.count_entries(tree, rays, segment)
        assert rc.entered[[0, 2, 3]].tolist() == [3, 3, 0]
        # the root (c_trav) and the leaf (c_int * 1 triangle)
        assert metrics.ray_distribution(tree, rays, segment) == pytest.approx(1.0 + 1.0)
        assert metrics.ray_distribution(tree, rays, segment, c_trav=0.5, c_int=3) == 3.5
    two = hand_tree(APART, [[0], [1]])
    root = two.nodes[:1].copy()  # the root a leaf of both triangles
    root["left_first"], root["tri_count"] = 0, 2
    one_leaf = BVH(two.mesh, root, two.tri_index, "hand")
    check(one_leaf)
    assert metrics.ray_distribution(one_leaf, rays, "full", c_int=1.0) == pytest.approx(2.0)


def test_ray_distribution_counts_what_misses_as_nothing():
    tree = hand_tree(APART, [[0], [1]])
    rays = down_rays([(0.2, 0.2), (5.0, 5.0)])  # one ray misses the root box
    assert metrics.ray_distribution(tree, rays) == pytest.approx(0.5 * 2.0)


def test_lcv_is_the_spread_of_leaves_entered():
    tree = hand_tree(APART, [[0], [1]])
    # two rays in the plane z = 0 along +x through both leaf boxes, two down through one
    flat = Rays(np.array([[-1, 0.1, 0], [-1, 0.05, 0]], np.float64), np.tile([1.0, 0, 0], (2, 1)))
    down = down_rays([(0.2, 0.2), (0.3, 0.1)])
    rays = Rays(
        np.concatenate([flat.origins, down.origins]),
        np.concatenate([flat.directions, down.directions]),
    )
    rc = metrics.count_entries(tree, rays, "full")
    assert rc.leaves.tolist() == [2, 2, 1, 1]
    assert metrics.lcv(tree, rays, "full") == pytest.approx(0.5)


def test_hit_segments_count_no_more_than_the_traversal_and_full_segments_no_less():
    mesh = make_shape("icosphere:1280")
    tree = build_bvh(mesh, "binned", bins=8)
    rays = Rays.looking_at(mesh.bounds, 24, 24)
    hit = metrics.count_entries(tree, rays, "hit")
    full = metrics.count_entries(tree, rays, "full")
    measured = metrics.measured_counts(tree, rays)
    entered_hit = (hit.interior + hit.leaves).mean()
    entered_full = (full.interior + full.leaves).mean()
    assert entered_hit <= measured["nodes_per_ray"] + 0.05 <= entered_full + 0.05
    assert hit.triangles.mean() <= measured["tris_per_ray"] + 0.05
    assert np.all(hit.leaves <= full.leaves)


def test_rank_correlations_on_grids_of_known_order():
    x = np.arange(12.0)
    assert metrics.spearman(x, x**3) == pytest.approx(1.0)
    assert metrics.spearman(x, -np.exp(x)) == pytest.approx(-1.0)
    assert metrics.pearson(x, x**3) < 0.95  # monotone but not linear
    # a grid of 4 meshes x 5 trees: measured cost grows with the metric within and across
    metric = (np.arange(4)[:, None] * 10 + np.arange(5)[None]).ravel()
    measured = np.sqrt(metric + 1.0)
    assert metrics.spearman(metric, measured) == pytest.approx(1.0)
    reversed_ = metrics.spearman(metric, measured[::-1])
    assert reversed_ == pytest.approx(-1.0)
    # ties: the mean rank, as scipy
    a, b = [1, 2, 2, 3, 5, 5, 5], [3, 1, 4, 1, 5, 9, 2]
    assert metrics.ranks(a).tolist() == [1, 2.5, 2.5, 4, 6, 6, 6]
    scipy_stats = pytest.importorskip("scipy.stats")
    assert metrics.spearman(a, b) == pytest.approx(scipy_stats.spearmanr(a, b).statistic)
    slope, intercept, r = metrics.linear_fit(x, 3 * x + 2)
    assert (slope, intercept, r) == pytest.approx((3.0, 2.0, 1.0))


def test_bad_input_is_a_value_error():
    with pytest.raises(ValueError, match="BVH or a WideBVH"):
        metrics.node_table("tree")
    tree = hand_tree(APART, [[0], [1]])
    with pytest.raises(ValueError, match="segment"):
        metrics.count_entries(tree, down_rays([(0, 0)]), "half")
    with pytest.raises(ValueError, match="not a node"):
        metrics.subtree_slots(tree, 1)  # the padding slot
    with pytest.raises(ValueError, match="values"):
        metrics.spearman([1, 2], [1, 2, 3])


# ---- tinybvh's EPOCost on the same trees ---------------------------------------------------


@pytest.fixture(scope="module")
def tinybvh_library():
    from bvhlab.lab import tinybvh

    try:
        tinybvh.library()
    except tinybvh.Unavailable as err:
        pytest.skip(f"tinybvh's EPOCost not compiled: {err}")
    return tinybvh


@pytest.mark.parametrize("method", ["naive", "sah", "binned"])
def test_epo_equals_tinybvh_epocost(tinybvh_library, method):
    tree = build_bvh(make_shape("spiky:2000"), method)
    theirs = tinybvh_library.TinyBVH.from_bvh(tree)  # the same nodes, node for node
    assert theirs.sah_cost == pytest.approx(metrics.sah(tree), rel=1e-5)
    # tinybvh's EPOCost is the blend (1 - W_EPO) SAH + W_EPO EPO, summed in float32 (bvhlab
    # sums in float64): equal to float32 rounding of the sums
    assert theirs.epo_cost == pytest.approx(metrics.sah_epo(tree), rel=2e-5)


def test_warp_epo_equals_tinybvh_epocost(tinybvh_library, warp_metrics):
    tree = build_bvh(make_shape("spiky:2000"), "binned")
    theirs = tinybvh_library.TinyBVH.from_bvh(tree)
    mine = metrics.sah_epo(tree, epo_value=warp_metrics.epo(tree))
    assert theirs.epo_cost == pytest.approx(mine, rel=2e-5)


# ---- the notebook's check: the reference passes, each known mistake fails -----------------

sys.path.insert(0, str(ROOT / "tutorials"))
import checks_metrics  # noqa: E402
import metric_solutions  # noqa: E402


def test_epo_check_passes_the_reference():
    assert checks_metrics.check("epo_node", metric_solutions.epo_node_area).ok
    assert not checks_metrics.check("epo_node", None).ok


@pytest.mark.parametrize("mistake", sorted(checks_metrics.MISTAKES))
def test_epo_check_fails_each_mistake_and_names_its_cause(mistake):
    wrong, why = checks_metrics.MISTAKES[mistake]
    result = checks_metrics.check("epo_node", wrong)
    assert not result.ok
    assert why in result.why


def test_epo_check_reports_an_unknown_mistake_and_a_crash():
    assert not checks_metrics.check("epo_node", lambda tree, node: 1.0).ok
    result = checks_metrics.check("epo_node", lambda tree, node: 1 / 0)
    assert not result.ok and "ZeroDivisionError" in result.why


# ---- the study behind ``bvhlab compare --metrics`` ----------------------------------------


def test_study_correlations_on_a_grid_of_known_order():
    from bvhlab.lab import metric_study

    rows = []
    for mesh, scale in (("a", 1.0), ("b", 10.0)):
        for k in range(5):
            row = {"mesh": mesh, "layout": "bvh2", "setting": f"tree {k}"}
            row["sah"] = scale * (1 + k)  # orders the trees as the measured cost does
            row["epo"] = scale * (5 - k)  # the reverse order
            row["sah_epo"] = scale * (1 + k) ** 2
            for rays in metric_study.RAY_SETS:
                row[f"cost_{rays}"] = scale * (2 + 3 * k)
                row[f"rd_{rays}"] = row[f"rd_full_{rays}"] = scale * (1 + k)
                row[f"lcv_{rays}"] = 1.0 + (k % 2)
            rows.append(row)
    table = metric_study.correlations(rows)
    get = {(t["rays"], t["metric"]): t for t in table}
    assert get[("primary", "sah")]["spearman_within"] == pytest.approx(1.0)
    assert get[("primary", "epo")]["spearman_within"] == pytest.approx(-1.0)
    assert get[("primary", "sah")]["groups"] == 2
    # divided by each scene's mean, both scenes fall on one line
    assert get[("primary", "sah")]["pearson_pooled"] == pytest.approx(1.0)
    best = metric_study.best_metrics(table)
    assert best["primary/cost"] in ("sah", "sah_epo", "rd", "rd_full")
    assert "epo" not in best.values()


def test_compare_metrics_writes_the_table_and_a_plot_per_metric(tmp_path, monkeypatch, capsys):
    import json

    from bvhlab.cli import main
    from bvhlab.lab import metric_study

    monkeypatch.setattr(metric_study, "SETTINGS", metric_study.SETTINGS[:3])
    j, h = tmp_path / "m.json", tmp_path / "m.html"
    args = ["compare", "spiky:300", "icosphere:320", "--metrics", "--size", "4"]
    args += ["--backends", "numpy", "--layouts", "bvh4", "--json", str(j), "--html", str(h)]
    assert main(args) == 0
    result = json.loads(j.read_text())
    assert len(result["rows"]) == 2 * 3 * 2  # meshes x settings x layouts
    assert {r["layout"] for r in result["rows"]} == {"bvh2", "bvh4"}
    row = result["rows"][0]
    for key in ("sah", "epo", "sah_epo", "rd_primary", "lcv_incoherent", "cost_primary"):
        assert np.isfinite(row[key])
    assert row["ns_numpy_primary"] > 0
    page = h.read_text()
    for metric in metric_study.METRICS:
        assert f'data-plot="metric-{metric}"' in page
    assert "best predictor of primary/cost" in capsys.readouterr().out


def test_study_combines_runs_made_apart(tmp_path):
    import json

    from bvhlab.lab import metric_study

    rows = []
    for mesh, scale in (("a", 1.0), ("b", 3.0), ("c", 7.0)):
        for k in range(4):
            row = {"mesh": mesh, "layout": "bvh2", "setting": f"tree {k}"}
            row["sah"], row["epo"], row["sah_epo"] = scale * (1 + k), scale * (4 - k), 1.0 + k
            for rays in metric_study.RAY_SETS:
                row[f"cost_{rays}"] = scale * (1 + k * k)
                row[f"ns_numpy_{rays}"] = 10.0 + k
                row[f"rd_{rays}"] = row[f"rd_full_{rays}"] = scale * (1 + k)
                row[f"lcv_{rays}"] = 1.0 + k % 2
            rows.append(row)
    first, second = tmp_path / "one.json", tmp_path / "two.json"
    metric_study.summarise(rows[:8], ["numpy"], json_path=first)
    metric_study.summarise(rows[8:], ["numpy"], json_path=second)
    out = tmp_path / "all.json"
    combined = metric_study.combine([first, second], json_path=out)
    assert combined["correlations"] == metric_study.correlations(rows, ["cost", "ns_numpy"])
    assert len(json.loads(out.read_text())["rows"]) == 12
    get = {(t["rays"], t["target"], t["metric"]): t for t in combined["correlations"]}
    assert get[("primary", "cost", "sah")]["groups"] == 3
    assert get[("primary", "cost", "epo")]["spearman_within"] == pytest.approx(-1.0)


def test_study_builder_subsets_and_large_mesh_skips():
    from bvhlab.lab import metric_study

    chosen = metric_study.settings_named(["ploc", "naive"])
    assert [s.label for s in chosen] == ["naive", "ploc"]  # the study's order
    assert metric_study.settings_named(None) == metric_study.SETTINGS
    with pytest.raises(ValueError, match="unknown builder 'bvh9'"):
        metric_study.settings_named(["bvh9"])
    small = metric_study.Setting("binned 8", "binned", 8, max_triangles=100)
    assert metric_study.untimed_cell("spiky:300", small, "bvh2", 2, "numpy") is None
    with pytest.raises(ValueError, match="epo_backend"):
        metric_study.run(["spiky:100"], epo_backend="cuda", progress=False)


def test_study_counts_which_metric_the_cost_sides_with():
    from bvhlab.lab import metric_study

    def row(setting, sah, epo, cost):
        r = {"mesh": "m", "layout": "bvh2", "setting": setting, "sah": sah, "epo": epo}
        return r | {f"cost_{s}": cost for s in metric_study.RAY_SETS}

    # a and b: SAH prefers a, EPO prefers b, the cost b; b and c: both prefer c, as the cost
    rows = [row("a", 1.0, 3.0, 5.0), row("b", 2.0, 2.0, 4.0), row("c", 1.5, 1.0, 3.0)]
    tally = metric_study.disagreements(rows)["primary"]
    # opposite pairs: (a, b) and (a, c) (SAH a, EPO c; the cost c): EPO both times
    assert tally == {"pairs": 2, "sah": 0, "epo": 2}
    rows[1]["cost_primary"] = 6.0  # now (a, b) sides with SAH
    assert metric_study.disagreements(rows)["primary"] == {"pairs": 2, "sah": 1, "epo": 1}
    change = metric_study.changes(rows, setting="c", against="a")
    assert change[0]["sah"] == pytest.approx(0.5) and change[0]["epo"] == pytest.approx(-2 / 3)


def test_compare_metrics_takes_a_builder_subset_and_the_epo_backend(tmp_path):
    import json

    from bvhlab.cli import main

    j = tmp_path / "m.json"
    args = ["compare", "spiky:120", "--metrics", "--size", "2", "--backends", "--html", ""]
    args += ["--builders", "lbvh", "naive", "--epo-backend", "numpy", "--json", str(j)]
    assert main(args) == 0
    rows = json.loads(j.read_text())["rows"]
    assert [r["setting"] for r in rows] == ["naive", "lbvh"]
    assert {r["epo_backend"] for r in rows} == {"numpy"}
    assert not any(k.startswith("ns_") for k in rows[0])  # nothing timed
    assert main(["compare", "spiky:120", "--metrics", "--builders", "bvh9", "--html", ""]) != 0
