# %% [markdown]
# # 4. Animation: refit or rebuild
#
# *After part 4 of "How to build a BVH". You will write the refit loop of the article and check
# it against `bvhlab.refit.refit` box for box; the exercise asks when refitting has stopped
# paying. The mesh is the article's: the Westminster clock tower, `bigben.tri`, 20,944 triangles.*
#
# So far the scene stood still. In a game it does not: characters walk, flags wave, a tower
# bends in the wind. When the vertices of a mesh move, the boxes of its BVH no longer hold their
# triangles, and a ray could pass through a box that misses a moved triangle. There are two
# ways to repair the tree for the new frame:
#
# * **rebuild** it from scratch with the builder of stage 3: the best tree for this frame, at the
#   full price of a build;
# * **refit** it: keep the tree's structure (which triangles share a leaf, which nodes share a
#   parent) and only recompute the boxes.
#
# ## The refit rule
#
# A leaf's box must hold its triangles, and an interior node's box must hold its two children:
#
# $$\beta(\text{leaf}) = \bigcup_{t \in \text{leaf}} \text{box}(t), \qquad
#   \beta(N) = \beta(L) \cup \beta(R),$$
#
# where the union of two boxes is the componentwise minimum of their minima and maximum of their
# maxima. The children's boxes must be ready before their parent's, and article 4 gets that order
# for free from the node array: a builder writes a node's children *after* the node itself, so
# every child has a larger index than its parent. One loop from the last node down to the root
# visits every child before its parent:
#
# ```
# for i = last node .. 0, skipping the unused node 1:
#     if node i is a leaf:  box = bounds of the corners of its triangles
#     else:                 box = union of the boxes of nodes left_first and left_first + 1
# ```
#
# That is $O(N)$ with tiny constants: no sorting, no cost evaluation, one pass over the nodes and
# one over the triangles. (bvhlab's `refit.refit` does the same work level by level with arrays,
# deepest level first, because numpy cannot run a loop over 40,000 nodes quickly; the boxes come
# out identical.)

# %%

import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check
from helpers import show_source

import bvhlab
from bvhlab import binned, refit, traverse
from bvhlab.core.bvh import box_area, sah_cost

tower = helpers.series_mesh("bigben", fallback="terrain:20000")
area = np.linalg.norm(
    np.cross(tower.corners[:, 1] - tower.corners[:, 0], tower.corners[:, 2] - tower.corners[:, 0]),
    axis=1,
)
print(
    f"{tower.name}: {len(tower)} triangles, {int((area == 0).sum())} of zero area; "
    f"box {tower.bounds[0].round(2)} .. {tower.bounds[1].round(2)}"
)
tree = binned.build(tower)
print(f"binned build: {tree.node_count} nodes, {1e3 * tree.build_seconds:.0f} ms")

# %% [markdown]
# ### Your turn: the reverse refit loop
#
# Write `refit_loop(nodes, tri_index, corners)`: `nodes` the tree's node array (do not change it:
# work on `nodes.copy()`), `tri_index` its leaf order, `corners` $(F, 3, 3)$ the moved triangles'
# corners. A leaf's triangles are `tri_index[left_first : left_first + tri_count]`. Return the
# refitted copy. A Python loop over the nodes is fine here (it takes a few tenths of a second on
# the tower). The check refits a tree over a twisted terrain and compares every box with
# `refit.refit`.


# %%
def refit_loop(nodes, tri_index, corners):
    """A copy of `nodes` with every box refitted to the moved triangles `corners` (F, 3, 3)."""
    # your code here
    return None


check("refit_loop", refit_loop)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.refit_loop)

# %%
check("refit_loop", solutions.refit_loop)

# %% [markdown]
# ## The article's animation
#
# Article 4 bends the tower: every vertex turns about the $z$ axis by an angle that grows with
# its height,
#
# $$s = a\,(y - 0.2) \cdot 0.2, \qquad a = 0.5 \sin r, \quad r \leftarrow r + 0.05 \text{ per frame},$$
#
# so the tower sways to and fro, its top turning by about half a radian at the largest bend
# (`solutions.series_twist`). The turn is about the $z$ axis through the origin, at the tower's
# foot, so the top moves sideways by a good part of the tower's height: a strong sway (the line
# under the figure gives the height, the top's turn and its sideways move). Here it is at rest, half way and at the article's largest
# bend, with the boxes of depth 6 of the tree (built at rest) refitted to each pose; the view
# looks along $z$.


# %%
def draw_boxes(ax, nodes, ids, colour, label):
    for k, i in enumerate(ids):
        lo, hi = nodes["aabb_min"][i], nodes["aabb_max"][i]
        ax.add_patch(
            plt.Rectangle(
                lo[:2],
                *(hi - lo)[:2],
                fill=False,
                lw=0.6,
                ec=colour,
                label=label if k == 0 else None,
            )
        )


depth = tree.depths()
level6 = np.flatnonzero(depth == 6)
fig, axes = plt.subplots(1, 3, figsize=(11, 4.5), sharey=True)
for ax, a in zip(axes, (0.0, 0.25, 0.5)):
    moved = solutions.series_twist(tower, a)
    fitted = refit.refit(tree, moved)
    v = moved.vertices
    ax.plot(v[::7, 0], v[::7, 1], ",", color="grey")
    draw_boxes(ax, fitted.nodes, level6, "tab:red", "refitted boxes, depth 6")
    ax.set(aspect="equal", xlim=(-3.2, 1.2), ylim=(0, 5.6), xlabel="x", title=f"a = {a}")
axes[0].set_ylabel("y")
axes[0].legend(loc="lower left", fontsize=8)
plt.show()
foot, top_y = tower.vertices[:, 1].min(), tower.vertices[:, 1].max()
sideways = np.abs(solutions.series_twist(tower, 0.5).vertices[:, 0] - tower.vertices[:, 0]).max()
print(
    f"the tower spans y = {foot:.2f} to {top_y:.2f} ({top_y - foot:.2f} tall); at a = 0.5 its top"
    f" turns by {0.5 * (top_y - 0.2) * 0.2:.2f} rad and moves sideways by up to {sideways:.2f}"
)

# %% [markdown]
# The boxes follow the tower: at rest they are tight storeys; bent, each storey's box tilts
# with it and grows a little, since an axis-aligned box around a tilted slab is larger than the
# slab. Now run the article's cycle: 126 frames ($r$ from 0 to $2\pi$), every sixth one here. For each frame,
# refit the tree built at rest, rebuild a fresh one, and compare their SAH costs (stage 2) and
# times.

# %%
rows, ratios = [], []
for frame in range(0, 126, 6):
    moved = solutions.series_twist(tower, 0.5 * np.sin(0.05 * frame))
    fitted, fresh = refit.refit(tree, moved), binned.build(moved)
    ratios.append(sah_cost(fitted) / sah_cost(fresh))
    rows.append((frame, fitted.build_seconds, fresh.build_seconds))
frames = [r[0] for r in rows]
print(
    f"refit {1e3 * np.median([r[1] for r in rows]):.1f} ms, rebuild {1e3 * np.median([r[2] for r in rows]):.0f} ms "
    f"(medians over {len(rows)} frames)"
)
print(
    f"SAH cost, refitted / rebuilt: {min(ratios):.3f} to {max(ratios):.3f}; the refitted tree is"
    f" the cheaper one at {sum(r < 1 for r in ratios)} of the {len(ratios)} frames"
)
fig, ax = plt.subplots(figsize=(7, 3.5))
ax.plot(frames, ratios, "o-", label="SAH cost: refitted / rebuilt")
ax.axhline(1.0, color="k", ls="--", lw=1)
ax2 = ax.twinx()
ax2.plot(frames, 0.5 * np.sin(0.05 * np.array(frames)), color="tab:grey", lw=1)
ax2.set_ylabel("bend a (grey)")
ax.set(
    xlabel="frame",
    ylabel="cost ratio",
    title="the article's sway: refit against rebuild, bigben.tri",
)
ax.legend(loc="lower left")
plt.show()

# %% [markdown]
# Here is a surprise: over the whole sway the refitted tree stays close to a fresh build, and at
# some frames it is even *cheaper* (the second line above gives the range). Is the SAH cost lying? Trace both trees
# at the largest bend to check.

# %%
moved = solutions.series_twist(tower, 0.5)
fitted, fresh = refit.refit(tree, moved), binned.build(moved)
rays = bvhlab.Rays.looking_at(moved.bounds, 96, 96)
table = []
for name, t in (("refitted", fitted), ("rebuilt", fresh)):
    hits = traverse.intersect(t, rays, counters=True)
    visited, tested = hits.nodes_visited, hits.tris_tested
    table.append(
        {
            "tree at a = 0.5": name,
            "SAH cost": sah_cost(t),
            "nodes / ray": float(visited.mean()),
            "triangles / ray": float(tested.mean()),
            "ms": 1e3 * t.build_seconds,
        }
    )
helpers.table(table)
refitted_row, rebuilt_row = table
print(
    f"refitted over rebuilt, per ray: {refitted_row['nodes / ray'] / rebuilt_row['nodes / ray']:.2f}"
    f" x the nodes, {refitted_row['triangles / ray'] / rebuilt_row['triangles / ray']:.2f} x the"
    " triangles"
)

# %% [markdown]
# The rays agree: the two trees do about the same work per ray (the line under the table gives
# the ratios). Two facts explain it. First, the
# bend is small and smooth: neighbouring triangles stay neighbours and the storeys stay stacked,
# so the grouping chosen for the straight tower still fits; its boxes only grow where a storey
# leans. Second, a top-down SAH build is **greedy**: each split is chosen as if its children
# were leaves, a heuristic, not the cheapest tree, so a rebuild is not a lower bound. Each
# rebuilt tree is a new set of greedy choices, which is why the ratio jumps from frame to frame
# and can drop below 1. So for the article's animation, refitting keeps paying for the whole
# cycle: a small fraction of a rebuild's time (the printed medians) for a tree of about the
# same quality.
#
# ## When refitting stops paying
#
# Refitting keeps the topology, so it breaks down when the motion tears neighbours apart. The
# worst case is an explosion: every triangle flies off in its own direction (`refit.explode`),
# and a leaf's two triangles end up far apart, its box spanning the empty space between them.

# %%
soup = refit.explode(tower, 0.0)  # the tower as a soup of separate triangles, unmoved
soup_tree = binned.build(soup)
explode_rows = []
for frame in range(0, 9):
    moved = refit.explode(tower, 0.004 * frame)
    fitted, fresh = refit.refit(soup_tree, moved), binned.build(moved)
    explode_rows.append(
        {
            "frame": frame,
            "refit ms": 1e3 * fitted.build_seconds,
            "rebuild ms": 1e3 * fresh.build_seconds,
            "SAH cost ratio": sah_cost(fitted) / sah_cost(fresh),
        }
    )
helpers.table(explode_rows)

# %%
moved = refit.explode(tower, 0.004 * 8)
fitted, fresh = refit.refit(soup_tree, moved), binned.build(moved)
fig, axes = plt.subplots(1, 3, figsize=(13, 6), gridspec_kw={"width_ratios": [1, 1, 1.3]})
for ax, t, name, colour in (
    (axes[0], fitted, "refitted", "tab:red"),
    (axes[1], fresh, "rebuilt", "tab:blue"),
):
    ids = np.flatnonzero(t.depths() == 8)
    ax.plot(moved.vertices[::5, 0], moved.vertices[::5, 1], ",", color="grey")
    draw_boxes(ax, t.nodes, ids, colour, f"{name}: boxes at depth 8")
    ax.set(aspect="equal", xlabel="x", ylabel="y", title=f"{name}, SAH cost {sah_cost(t):.1f}")
    ax.legend(loc="lower left", fontsize=8)
axes[1].sharey(axes[0])
# the swelling in numbers: the boxes' total surface area, level by level
level_area = {}
for t, name, colour in ((fitted, "refitted", "tab:red"), (fresh, "rebuilt", "tab:blue")):
    used = np.arange(len(t.nodes)) != 1  # node 1 is the unused slot
    area = box_area(t.nodes["aabb_min"][used], t.nodes["aabb_max"][used])
    level_area[name] = per_depth = np.bincount(t.depths()[used], weights=area)
    axes[2].semilogy(np.arange(len(per_depth)), per_depth, "o-", color=colour, ms=3, label=name)
axes[2].set(
    xlabel="depth",
    ylabel="total surface area of the boxes at that depth",
    title="where the refitted tree swells",
)
axes[2].legend()
plt.show()
depths = min(len(a) for a in level_area.values())
swell = level_area["refitted"][:depths] / np.maximum(level_area["rebuilt"][:depths], 1e-30)
widest = int(np.argmax(level_area["rebuilt"]))  # the rebuilt tree's level of most area
print(
    f"total box area per level, refitted over rebuilt: {swell[1]:.2f} at depth 1, "
    f"{swell[widest]:.1f} at depth {widest} (the rebuilt tree's largest level), "
    f"{swell.max():.0f} at depth {int(np.argmax(swell))} near the bottom"
)

# %% [markdown]
# What to see: after eight frames of explosion the refitted boxes (left) have swollen, each
# still holding the triangles it held at rest, now scattered, so they overlap in a thick mass;
# the rebuilt tree (middle) groups the triangles where they are now. Drawn one level at a time
# the two can look alike, since both cover the same cloud; the right panel measures it: the
# total surface area of each level's boxes (log scale), which the SAH cost adds up. Near the
# root the two trees are close; in the middle levels the refitted boxes carry several times
# the area, and near the bottom, where the rebuilt tree has few small boxes left, far more (the
# line under the figure gives the ratios); every ray that reaches them pays for it.
#
# The decision is a budget. A frame costs the tree's update plus the rays traced through it,
# and the rays' work grows with the SAH cost $C$. With $R$ rays a frame and $c$ the time per unit
# of SAH cost per ray, refit as long as
#
# $$t_{\text{refit}} + R\,c\,C_{\text{refit}} \;<\; t_{\text{rebuild}} + R\,c\,C_{\text{rebuilt}}
#   \quad\Longleftrightarrow\quad \frac{C_{\text{refit}}}{C_{\text{rebuilt}}} - 1 \;<\;
#   \frac{t_{\text{rebuild}} - t_{\text{refit}}}{R\,c\,C_{\text{rebuilt}}} .$$
#
# The more rays a frame, the sooner a rebuild pays. A common policy (`refit.RefitPolicy`)
# refits every frame and rebuilds when the refitted cost has grown past a threshold over the
# cost after the last rebuild:

# %%
policy = refit.RefitPolicy(binned.build, threshold=1.5)
for frame in range(0, 12):
    policy.update(refit.explode(tower, 0.004 * frame))
print(" ".join(f"{e['action']}({e['cost_ratio']:.2f})" for e in policy.log))

# %% [markdown]
# Each entry is the action and the refitted cost over the cost right after the last rebuild.
# That reference is not the table's fresh build of the same frame (the policy cannot know that
# cost without building), and the exploding tower's fresh trees get costlier too, so these
# ratios run higher than the table's. Every rebuild resets the reference, so while the
# explosion goes on the tree is rebuilt every few frames: the faster the motion, the shorter
# the runs of refits.
#
# ## Exercise: the frame where refitting has lost
#
# The table above steps the explosion by 0.004 of the mesh size a frame. Run it finer, at
# `checks.EXPLODE_STEP` (0.0025) a frame: refit the unmoved soup's tree (`soup_tree`) to
# `refit.explode(tower, EXPLODE_STEP * frame)` for frame 1, 2, ... and find the first frame
# whose refitted tree costs more than **twice** a fresh `binned.build` of the same frame
# (`sah_cost` of each). Pass its number. A loop of a few lines; each frame is one build.

# %%
from checks import EXPLODE_STEP

answer = None  # your frame number here

check("explode_over_2x", answer)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.first_frame_over_ratio)

# %%
check("explode_over_2x", solutions.first_frame_over_ratio(tower, soup_tree, EXPLODE_STEP, 2.0))
