# %% [markdown]
# # 2. Faster rays: the surface area heuristic and ordered traversal
#
# *After part 2 of "How to build a BVH". You will write the sweep that prices every split of a
# node and let bvhlab's build engine use it; the tree must come out node for node the same as
# `bvhlab.sah.build`. The article's mesh is the Unity vehicle, `unity.tri` (12,582 triangles).*
#
# Stage 1 split every node at the middle of its box, never asking how much work a ray will do in
# the two children. A good split makes small boxes that few rays enter; a bad one makes two big
# overlapping boxes that every ray enters anyway. The **surface area heuristic** (SAH; Goldsmith
# and Salmon 1987, MacDonald and Booth 1990) turns that into a number to minimise.
#
# ## The cost of a node
#
# Price a ray's work in two units: $C_{\text{trav}}$ for one traversal step (a box test and a
# stack operation) and $C_{\text{int}}$ for one triangle test. A leaf of $n$ triangles costs a ray
# that enters it $n\,C_{\text{int}}$. An interior node costs one step, plus the cost of each
# child weighted by the chance that the ray enters that child too:
#
# $$C(\text{node}) = C_{\text{trav}} + P(L \mid \text{node})\,C(L) + P(R \mid \text{node})\,C(R).$$
#
# We do not know the children's subtrees yet, so the greedy top-down build pretends each child
# is a leaf: $C(L) \approx n_L C_{\text{int}}$. What remains is the chance $P(L \mid
# \text{node})$, and here the heuristic gets its name.
#
# ## Why $A_{\text{child}} / A_{\text{parent}}$ is a probability
#
# Picture rays that come from everywhere and go in every direction, all equally likely (lines
# uniformly distributed in space). A theorem of integral geometry (Cauchy, Crofton) says that
# the share of these lines that cross a convex body is proportional to the body's **surface
# area**. A box seen from direction $d$ covers a shadow of area $A_\perp(d)$; averaged over all
# directions, that shadow is a quarter of the surface area. A child box lies inside its parent,
# so every line that crosses the child crosses the parent, and
#
# $$P(\text{line crosses child} \mid \text{it crosses parent}) = \frac{A_{\text{child}}}{A_{\text{parent}}}.$$
#
# The cost of splitting a node of $n$ triangles with box area $A$ into $(n_L, A_L)$ and $(n_R,
# A_R)$ is then
#
# $$C_{\text{split}} = C_{\text{trav}} + C_{\text{int}}\left(\frac{A_L}{A}\,n_L + \frac{A_R}{A}\,n_R\right),
# \qquad C_{\text{leaf}} = C_{\text{int}}\,n .$$
#
# Split only when $C_{\text{split}} < C_{\text{leaf}}$. Multiply through by $A / C_{\text{int}}$:
# for a fixed node the best split minimises $n_L A_L + n_R A_R$, and article 2 splits when that
# is below $n A$. The article sets $C_{\text{trav}} = 0$ (it splits as long as any split helps:
# `sah.build(mesh, rule="article3")`); bvhlab's default rule `"sah"` charges one triangle test
# per step ($C_{\text{trav}} = C_{\text{int}} = 1$, as tinybvh) and stops earlier. Summed over a whole tree, the same weights give the tree's expected cost per
# ray that enters the root, which `bvhlab.core.bvh.sah_cost` reports:
#
# $$C_{\text{tree}} = C_{\text{trav}} \sum_{\text{interior}} \frac{A}{A_{\text{root}}}
#   + C_{\text{int}} \sum_{\text{leaves}} n \frac{A}{A_{\text{root}}}.$$
#
# Let us test the probability claim before we build on it: shoot uniformly distributed lines at
# a node's box and count how many also cross each child.

# %%

import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check
from helpers import show, show_source

import bvhlab
from bvhlab import naive, sah, traverse
from bvhlab.core.bvh import box_area, sah_cost
from bvhlab.core.rays import random_directions

mesh = helpers.series_mesh("unity", fallback="spiky:12000")
print(f"{mesh.name}: {len(mesh)} triangles")
trees = {
    "article 1": solutions.article1_build(mesh),  # the article's midpoint builder, uncapped
    "naive": naive.build(mesh),  # bvhlab's midpoint builder: leaves of at most 16
    "sah": sah.build(mesh, rule="article3"),  # article 2's rule: C_trav = 0
}


# %%
def line_fractions(tree, nodes, n_lines=200_000, seed=0):
    """Share of uniformly distributed lines through the root box that also cross each node."""
    rng = np.random.default_rng(seed)
    lo, hi = (
        tree.nodes["aabb_min"][0].astype(np.float64),
        tree.nodes["aabb_max"][0].astype(np.float64),
    )
    centre, radius = (lo + hi) / 2, np.linalg.norm(hi - lo) / 2
    d = random_directions(rng, n_lines)
    # uniform lines through the bounding sphere: a uniform point on the disc across each direction
    a = np.cross(d, np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(d, a)
    r, phi = radius * np.sqrt(rng.random(n_lines)), 2 * np.pi * rng.random(n_lines)
    origins = (
        centre + (r * np.cos(phi))[:, None] * a + (r * np.sin(phi))[:, None] * b - 2 * radius * d
    )
    o, inv = origins.astype(np.float32), traverse.inverse_directions(d)
    t_best = np.full(n_lines, np.inf, np.float32)

    def crosses(i):
        box = tree.nodes[i]
        return traverse.intersect_boxes(o, inv, t_best, box["aabb_min"], box["aabb_max"]) < np.inf

    through_root = crosses(0)
    return np.array([crosses(i)[through_root].mean() for i in nodes])


sah_nodes = trees["sah"].nodes
depth = trees["sah"].depths()
sample = np.flatnonzero((depth >= 1) & (depth <= 6))[::7][:40]
area = box_area(sah_nodes["aabb_min"], sah_nodes["aabb_max"])
predicted = area[sample] / area[0]
measured = line_fractions(trees["sah"], sample)
fig, ax = plt.subplots(figsize=(5, 4.5))
ax.loglog(predicted, measured, "o", ms=4, label="nodes at depths 1-6")
ax.loglog([1e-4, 1], [1e-4, 1], "k--", lw=1, label="measured = predicted")
ax.set(
    xlabel="A_node / A_root (predicted)",
    ylabel="share of lines through the root that cross the node",
    title="surface area ratio = probability",
)
ax.legend()
plt.show()
print(
    f"largest relative gap: {np.max(np.abs(measured / predicted - 1)[predicted > 0.01]):.1%} "
    "(nodes with ratio > 0.01; 200,000 lines)"
)

# %% [markdown]
# The points sit on the diagonal: the share of random lines that cross a node is its surface
# area over the root's (the smallest nodes scatter more: few lines cross them). Camera rays are
# not uniform lines, so the SAH is a model, not a law, but a cheap one that predicts traversal
# costs well.
#
# ## Choosing the split: every candidate, priced
#
# Article 2 considers every triangle's centroid, on every axis, as a candidate plane, and prices
# each by a pass over the node's triangles: $O(n)$ a plane, $O(n^2)$ a node (stage 3 returns to
# that). bvhlab gets the same candidates for $O(n)$ a node: its build engine keeps each node's
# triangles **sorted by centroid** along each axis (sorted once, before the first level, and kept
# sorted by stable partitions). A split "the first $i$ triangles left" then has a left box that
# is the running union of the first $i$ triangle boxes: one prefix scan. The right boxes are one
# suffix scan. Then
#
# $$\text{cost}(i) = i \cdot A(\text{box}_{0..i-1}) + (n-i) \cdot A(\text{box}_{i..n-1}), \qquad i = 1, \ldots, n-1.$$
#
# `sah.plane_costs(mesh)` gives these costs for the root, divided by the node's area and with
# the traversal step added, $C_{\text{trav}} + C_{\text{int}}\,\text{cost}(i)/A$, so they
# compare directly with the leaf's $C_{\text{int}}\,n$. The picture shows them over all $n - 1$
# splits on each axis, with the split the builder picks marked. (The builder sorts by the
# centre of each triangle's box, as tinybvh does; article 2 sorts by the centroid.)

# %%
pc = sah.plane_costs(mesh, rule="article3")
fig, ax = plt.subplots(figsize=(8, 3.8))
for k, colour in zip(pc.axes, ["tab:red", "tab:green", "tab:blue"]):
    ax.plot(pc.n_left, pc.cost[k], color=colour, lw=1, label=f"axis {'xyz'[k]}")
ax.axhline(pc.leaf_cost, color="k", ls="--", lw=1, label=f"leaf: n = {pc.leaf_cost:.0f}")
ax.plot(
    pc.best_index + 1,
    pc.best_cost,
    "k*",
    ms=14,
    label=f"chosen: axis {'xyz'[pc.best_axis]}, {pc.best_index + 1} left",
)
ax.set(
    xlabel="triangles on the left (in centroid order)",
    ylabel="(n_L A_L + n_R A_R) / A",
    title=f"SAH cost of every split of the root ({len(mesh)} triangles)",
)
ax.legend(fontsize=8)
plt.show()
left = int(sah_nodes["left_first"][0])
print(
    f"the root's children in bvhlab's SAH tree: box areas {area[left] / area[0]:.3f} and "
    f"{area[left + 1] / area[0]:.3f} of the root's"
)

# %% [markdown]
# The curves are far from a simple bowl: a split that cuts the car between two of its parts
# (wheels, body) makes two tight boxes, while one a little off makes one box span both parts.
# Note that the two children's areas add up to more than 1: the child boxes overlap, or at least
# each has its own faces; their probabilities are not exclusive.
#
# ### Your turn: the sweep
#
# Write `sweep_costs(lo, hi)`: given the boxes of a node's $n$ triangles, sorted by centroid
# along one axis (`lo`, `hi`: $(n, 3)$ float32), return the $n-1$ costs above. `np.minimum.
# accumulate` and `np.maximum.accumulate` along axis 0 give the running boxes; reverse the
# arrays for the right side. Compute the areas in float32, as the builders do
# (`solutions.area32(lo, hi)`), and the check can compare trees bit for bit: it builds a tree
# with your costs on `spiky:1500` through the engine (with a slow per-node adapter,
# `solutions.per_node`) and compares it with `sah.build`.


# %%
def sweep_costs(lo, hi):
    """(n-1,) costs n_L A_L + n_R A_R of the splits of n boxes sorted along one axis."""
    # your code here
    return None


check("sweep_costs", sweep_costs)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.sweep_costs)
show_source(solutions.sah_split_node)

# %%
check("sweep_costs", solutions.sweep_costs)

# %% [markdown]
# ## Ordered traversal
#
# Article 2 also changes traversal: when a ray hits both children, visit the **nearer** one
# first (smaller $t_{\text{near}}$) and push the farther. If the near child yields a hit at $t$,
# the far child, when popped, is skipped when its entry lies beyond $t$. (The article also trades
# recursion for a 64-entry stack and divisions for multiplications by $1/d$; bvhlab does both.)
#
# ### Your turn: near-first traversal of one ray
#
# Write `near_first(bvh, origin, direction)` returning `(t, visits)`: the closest hit distance
# (`inf` on a miss) and how many nodes had their children or triangles tested. Keep a stack of
# `(node, entry)` pairs, starting with the root and its entry; pop one, skip it when its entry is
# `traverse.NO_HIT` or at or beyond the closest hit so far; at a leaf test its triangles
# `bvh.tri_index[first:first + count]` with `traverse.intersect_triangles` and keep the smallest
# `t`; at an interior node compute both children's entries with `traverse.intersect_boxes`
# (pass the closest hit so far as `t_best`) and push the farther, then the nearer, so that the
# nearer is popped next. `traverse.inverse_directions(direction)` gives the $1/d$ the slab test
# takes. The check compares your `t` with `traverse.intersect(order="near")` on 128 rays through
# overlapping triangles (half of them start inside the soup) and your visits with the
# near-first order's.


# %%
def near_first(bvh, origin, direction):
    """(closest t or inf, nodes visited) of one ray, nearer child first."""
    # your code here
    return None


check("near_first", near_first)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.near_first)

# %%
check("near_first", solutions.near_first)

# %% [markdown]
# ## The article's number: the car, naive against SAH
#
# Now the builders meet on the article's mesh, traced from a camera that sees the whole car
# (160×160 rays, `Rays.looking_at`), with the article's Möller–Trumbore. There are two midpoint
# trees: article 1's builder exactly as the article writes it (`solutions.article1_build`, a
# Python loop), and bvhlab's `naive.build`, the same rule on the level-by-level engine, which
# never lets a leaf hold more than 16 triangles (`build.MAX_LEAF_SIZE`). The table counts the
# work per ray.

# %%
size = 160
rays = bvhlab.Rays.looking_at(mesh.bounds, size, size)
rows, counts = [], {}
for name, tree in trees.items():
    for order in ("unordered", "near"):
        hits = traverse.intersect(tree, rays, order=order, intersection="mt", counters=True)
        visited, tested = hits.nodes_visited, hits.tris_tested
        counts[name, order] = visited, tested
        rows.append(
            {
                "builder": name,
                "traversal": order,
                "nodes / ray": float(visited.mean()),
                "triangles / ray": float(tested.mean()),
                "SAH cost": sah_cost(tree),
                "build ms": 1e3 * tree.build_seconds,
            }
        )
print(f"{hits.hit.mean():.0%} of the rays hit the car")
tests = {name: counts[name, "near"][1].mean() for name in trees}
print(
    f"near first, triangles tested per ray: article 1's tree {tests['article 1']:.1f}, "
    f"naive {tests['naive']:.1f}, sah {tests['sah']:.2f}; the SAH tree tests "
    f"{tests['article 1'] / tests['sah']:.0f} times fewer than article 1's and "
    f"{tests['naive'] / tests['sah']:.0f} times fewer than the capped naive tree's"
)
print(
    "near first over unordered, nodes visited per ray: "
    + ", ".join(
        f"{name} {counts[name, 'near'][0].mean() / counts[name, 'unordered'][0].mean():.2f}"
        for name in trees
    )
)
helpers.table(rows)

# %% [markdown]
# Your traversal (or the reference, if yours is not written yet) on the car, one ray at a time
# in Python, on every 211th ray of the view, beside bvhlab's:

# %%
yours = check("near_first", near_first).ok
walk = near_first if yours else solutions.near_first
sample = np.arange(0, len(rays), 211)
mine = [walk(trees["sah"], rays.origins[i], rays.directions[i]) for i in sample]
library = traverse.intersect(trees["sah"], rays, order="near", intersection="mt")
same = np.allclose(np.array([m[0] for m in mine]), library.t[sample], rtol=1e-6)
print(
    f"{'your' if yours else 'the reference'} near_first on the SAH tree, {len(sample)} rays: "
    f"the same t as traverse.intersect: {same}; {np.mean([m[1] for m in mine]):.1f} nodes a ray"
)

# %% [markdown]
# With near-first traversal the SAH tree tests an order of magnitude fewer triangles per ray
# than article 1's (the line above the table gives the factor). The number of *nodes* visited
# barely changes, which may surprise; it is the leaves that change. Article 1's tree has leaves far bigger than its
# two-triangle rule: where all centroids of a node lie on one side of the midpoint (a dense
# cluster of small triangles beside a few large ones), the split is abandoned and the node
# becomes a leaf, however many triangles it holds (the next cell counts them), and a ray that
# reaches it tests them all. bvhlab's naive builder halves such nodes instead, which alone cuts
# its triangle tests by a large factor; the SAH's small leaves in tight boxes do several times
# better still. Ordered traversal about halves the nodes visited for every tree (the third line
# above the table gives the ratios). (The "build ms" of article
# 1's builder times a Python loop over the nodes and is not comparable with the others.)
#
# The heat maps show where the work goes: triangles tested per ray, on one colour scale.

# %%
vmax = int(np.percentile(counts["article 1", "near"][1], 99))
show(
    [counts[name, "near"][1].reshape(size, size) for name in trees],
    [f"{name}: triangles tested per ray (near first)" for name in trees],
    cmap="magma",
    colorbar="triangles / ray (log scale)",
    vmax=vmax,
    log=True,
)

# %% [markdown]
# What to see: article 1's tree glows in one block of the car, where the rays reach the
# abandoned leaves and test hundreds of triangles each. bvhlab's capped naive tree still shows
# the block, dimmer; the SAH tree is dark purple nearly everywhere, one or two triangles per ray,
# with brighter specks only along silhouettes and dense detail. (One logarithmic colour scale for
# the three panels, up to the 99th percentile of article 1's tree; white: no triangle tested.)

# %%
for name, tree in trees.items():
    c = tree.nodes["tri_count"]
    print(
        f"{name:9s}: largest leaf {c.max()} triangles; {int((c > 2).sum())} leaves over two "
        f"hold {int(c[c > 2].sum())} of the {len(mesh)} triangles"
    )
helpers.level_views(
    [(trees[name], f"{name}: leaf boxes") for name in ("article 1", "sah")], leaves_only=True
)

# %% [markdown]
# The leaf boxes, drawn (colour: the leaf's depth; each panel has its own scale): article 1's
# tree has big dark boxes in the middle of the car, leaves as shallow as depth 5 over crowded
# regions (the abandoned splits), while every SAH leaf is small and deep and hugs the part it
# holds.
#
# One more knob: the traversal cost. With $C_{\text{trav}} = 1$ (bvhlab's default rule) a split
# must save at least one triangle test's worth, so the tree stops earlier and has bigger leaves.

# %%
rows = []
for rule, tc in (("article3", 0.0), ("sah", 1.0)):
    tree = sah.build(mesh, rule=rule)
    s = tree.stats()
    hits = traverse.intersect(tree, rays, intersection="mt", counters=True)
    visited, tested = hits.nodes_visited, hits.tris_tested
    rows.append(
        {
            "C_trav": tc,
            "nodes": s["nodes"],
            "mean leaf size": s["mean_leaf_size"],
            "SAH cost": s["sah_cost"],
            "nodes / ray": float(visited.mean()),
            "triangles / ray": float(tested.mean()),
        }
    )
helpers.table(rows)

# %% [markdown]
# Charging for steps trades nodes visited against triangles tested. The reported SAH cost
# always uses $C_{\text{trav}} = C_{\text{int}} = 1$, the default rule's own weights.
#
# ## Exercise: the probability of a child
#
# Take `sah.build(bvhlab.load("spiky:1500"))`. A ray hits its root box; what is the chance, by
# the SAH's model, that it also hits the root's **left** child? Compute it from the node array
# (`left_first` of the root, `aabb_min`, `aabb_max`, and `box_area`) and pass the number.

# %%
answer = None  # your number here

check("child_probability", answer)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.child_probability)

# %%
spiky = sah.build(bvhlab.load("spiky:1500")).nodes
child = int(spiky["left_first"][0])
check(
    "child_probability",
    solutions.child_probability(
        spiky["aabb_min"][0],
        spiky["aabb_max"][0],
        spiky["aabb_min"][child],
        spiky["aabb_max"][child],
    ),
)
