# %% [markdown]
# # 12. Which metric predicts traversal cost?
#
# *Every builder in this series minimises the SAH cost, and notebook 11 ranked trees by it. But
# the SAH cost is a model of traversal, not a measurement. This notebook measures how well it
# predicts what rays really do, beside three other tree-quality metrics, writes the end-point
# overlap of one node yourself, and ends with a decision: which number to trust when you
# compare two trees.*
#
# ## Four metrics of one tree
#
# Write $I$, $L$ for a tree's interior nodes and leaves, $A(n)$ for the surface area of node
# $n$'s box, $T(n)$ for a leaf's triangles, and give every node a cost
# $c(n) = C_\text{trav}$ (interior) or $c(n) = C_\text{int}\,T(n)$ (leaf), with
# $C_\text{trav} = C_\text{int} = 1$ as in notebook 2.
#
# * **SAH cost**, $\;\sum_n c(n)\,A(n)/A(\text{root})$: the expected cost of a random infinite
#   line through the root box. It assumes rays never stop.
# * **End-point overlap** (EPO; Aila, Karras and Laine, "On Quality Metrics of Bounding Volume
#   Hierarchies", HPG 2013),
#   $$\text{EPO} = \frac{1}{A(S)} \sum_n c(n)\, A\big((S \setminus Q(n)) \cap \text{box}(n)\big),$$
#   with $S$ all of the scene's surface and $Q(n)$ the surface held in $n$'s subtree. Real rays
#   *end* on the surface. A ray that ends at a point $p$ must enter every node whose box holds
#   $p$; the nodes on the path to $p$'s own leaf are unavoidable, but a node whose box holds $p$
#   although its subtree does not is pure waste. EPO is that waste, for an end point spread
#   uniformly over the surface. A tree whose boxes hold only their own surface has EPO 0.
# * **Ray-distribution cost**, $\;\sum_n c(n)\,P(n)$ with $P(n)$ the fraction of a given ray
#   set whose segment enters $n$'s box (Fabianowski et al. 2009, Bittner and Havran 2009): the
#   SAH with the rays' own probabilities instead of surface areas. bvhlab counts $P(n)$ with a
#   traversal that enters every box the segment passes, to the closest hit (`"hit"`: the nodes
#   any closest-hit traversal must visit, a lower bound) or to the ray's end (`"full"`: an upper
#   bound, no culling).
# * **Leaf count variability** (LCV, the same paper): the standard deviation over the rays of
#   the number of leaves a ray's segment enters. Not a cost: a measure of how unevenly rays
#   work, which matters when 32 of them run in lockstep on a GPU.
#
# The **measured cost** is what the traversal counted: nodes visited plus triangles tested per
# ray (the counters of `trace(..., counters=True)`), for primary rays from the camera and for
# incoherent rays through the mesh.

# %%
import matplotlib.pyplot as plt
import metric_solutions
import numpy as np
from checks_metrics import check
from helpers import data_dir, show_source
from IPython.display import Image, display

from bvhlab import metrics
from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.lab import metric_study, plots

mesh = load("spiky:2000")
tree = build_bvh(mesh, "binned", bins=8)
area = metrics.epo_areas(tree)  # A((S \ Q(n)) & box(n)) for every node at once
depth = tree.depths()
print(f"{mesh.name}: {len(mesh)} triangles, {tree.node_count} nodes")
print(f"SAH cost {metrics.sah(tree):.2f}, EPO cost {metrics.epo(tree, areas=area):.2f}")
print(f"surface area of the mesh A(S) = {metrics.surface_area(mesh):.3f}")

# %% [markdown]
# Where does the overlap sit? Sum the unweighted areas $A((S\setminus Q(n))\cap\text{box}(n))$
# per tree level, as a share of the mesh's surface. The root holds everything (0); below it
# every level's boxes poke into their neighbours' surface, and the leaves, whose cost per
# entry is highest, still catch a good share.

# %%
levels = np.arange(1, depth.max() + 1)
share = [area[depth == d].sum() / metrics.surface_area(mesh) for d in levels]
fig, ax = plt.subplots(figsize=(7, 3))
ax.bar(levels, share, color="#1f77b4")
ax.set(xlabel="tree depth", ylabel="overlap area / A(S)", title=f"{mesh.name}: EPO area by level")
plt.show()

# %% [markdown]
# ### Your turn: the end-point overlap of one node
#
# Write `epo_node_area(tree, node)`: the area of the parts of all triangles that lie inside
# node `node`'s box but are *not* in its subtree. Three steps:
#
# 1. the subtree's triangles: `tree.tri_index[metrics.subtree_slots(tree, node)]`;
# 2. every *other* triangle (`tree.mesh.corners`, (F, 3, 3)), clipped to the node's box
#    (`tree.nodes["aabb_min"][node]`, `tree.nodes["aabb_max"][node]`):
#    `metrics.clipped_areas(v0, v1, v2, lo, hi)` gives the area inside for each triangle;
# 3. the sum, unweighted (no $c(n)$, no division by $A(S)$).
#
# Brute force over all triangles is fine here; `bvhlab.metrics.epo_areas` does every node at
# once, using the tree itself to find the triangles near each box. The check tries interior
# nodes and leaves of two meshes and names the mistake if it recognises it.


# %%
def epo_node_area(tree, node):
    """A((S minus Q(node)) & box(node)): the foreign surface inside the node's box."""
    # your code here
    return None


check("epo_node", epo_node_area)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(metric_solutions.epo_node_area)

# %%
check("epo_node", metric_solutions.epo_node_area)

# %% [markdown]
# ## Every builder, every metric, the measured cost
#
# `bvhlab compare MESH... --metrics` runs the study of `bvhlab.lab.metric_study`: for every
# builder (the article builders, binned 4 to 32 bins, SBVH, the reinsertion optimiser, LBVH and
# PLOC) and layout it computes the metrics beside the measured costs, then, per metric, how
# well it ranks the trees of one mesh (Spearman's $\rho$ within a mesh, averaged over the
# meshes) and a least-squares line over all meshes after dividing each mesh's values by their
# mean (so that a small and a large mesh share one scale). Here on three small meshes, the
# numpy builders only, 16 x 16 rays and no timings, so that the notebook runs in seconds; the
# README has the full study on the series' meshes.

# %%
teapot = data_dir() / "teapot.obj"
meshes = [str(teapot) if teapot.exists() else "icosphere:1280", "spiky:1000", "terrain:1000"]
settings = [s for s in metric_study.SETTINGS if s.method not in ("lbvh", "ploc")]
study = metric_study.run(meshes, size=16, timings=False, settings=settings, progress=False)
rows, table = study["rows"], study["correlations"]
print(metric_study.format_rows(rows))

# %% [markdown]
# One row a tree. Within a mesh, the columns that move with the measured `cost` columns are
# the candidates. The correlation table says it in one number per metric and ray set:

# %%
print(metric_study.format_table(table))

# %% [markdown]
# And the figures of the report: one per metric, the metric (divided by its mesh's mean)
# against the measured cost (likewise), a marker per builder, the fitted line with its
# Pearson $r$ and the mean within-mesh Spearman $\rho$.

# %%
style = plots.styles([r["setting"] for r in rows])
for metric in ("sah", "epo", "sah_epo", "rd"):
    fig = metric_study.plot_metric(rows, table, metric, style)
    display(Image(plots.figure_bytes(fig, "png")))

# %% [markdown]
# The paper's sharpest case, spatial splits (SBVH), needs meshes with long overlapping
# triangles: on these three SBVH finds hardly a split worth making and its rows equal binned
# 8's. The README's section "Which metric predicts traversal cost?" runs the study on the
# series' meshes (bigben is the one where SBVH lowers the SAH cost) and says what of the
# paper's finding holds there.
#
# ## A decision
#
# Which number should you compare two trees by? Read the table: the ray-distribution cost to
# the hit uses the very rays that are then measured, so it predicts them best by construction
# (it is a lower bound of the same count); it is the right tool when the ray set is known in
# advance, and it costs a trace. Of the metrics that need no rays, compare SAH and the
# SAH-EPO blend on the within-mesh $\rho$: a metric is worth using for a decision only if it
# orders the trees of one scene the way the measured cost does.

# %%
ray_free = ("sah", "epo", "sah_epo")
for rays in metric_study.RAY_SETS:
    scores = {
        t["metric"]: t["spearman_within"]
        for t in table
        if t["rays"] == rays and t["target"] == "cost" and t["metric"] in ray_free
    }
    best = max(scores, key=scores.get)
    ordered = ", ".join(f"{k} {v:.2f}" for k, v in scores.items())
    print(f"{rays} rays: best ray-free predictor {best} (rho within a mesh: {ordered})")
for name in dict.fromkeys(r["mesh"] for r in rows):
    sah_of = {r["setting"]: r["sah"] for r in rows if r["mesh"] == name and r["layout"] == "bvh2"}
    sah_trees = [cost for setting, cost in sah_of.items() if setting != "naive"]
    print(
        f"{name.split('/')[-1]}: the SAH builders' trees lie within "
        f"{max(sah_trees) / min(sah_trees) - 1:.1%} of each other's SAH cost; the naive tree "
        f"{sah_of['naive'] / min(sah_trees) - 1:.0%} above the cheapest"
    )

# %% [markdown]
# On meshes this small and this regular the trees of the SAH builders lie close together (the
# lines above give the spread on each mesh), so the ranks among them are fragile; the naive
# tree's large gap is the easy part of the ordering. For your own study: measure on the meshes and rays you
# care about with `bvhlab compare MESH... --metrics`, trust a metric only where its
# within-mesh $\rho$ is high, and when two trees differ by less than the spread around the fit
# line, time them instead.
