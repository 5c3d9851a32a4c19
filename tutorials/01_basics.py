# %% [markdown]
# # 1. Basics: a first BVH, the slab test and Möller–Trumbore
#
# *After part 1 of Jacco Bikker's "How to build a BVH". You will write the slab test yourself and
# check it against bvhlab's; the exercise at the end has you write a brute-force ray caster that
# the BVH must agree with.*
#
# A ray tracer keeps asking which triangle a ray hits first. Testing every triangle answers it,
# at a million tests per ray for a million triangles. A **bounding volume hierarchy** (BVH)
# groups nearby triangles and wraps each group in an axis-aligned box: a ray that misses a box
# cannot hit anything inside, so one cheap box test rules out the whole group. Groups are split
# into smaller groups until each *leaf* holds a couple of triangles; the boxes form a binary tree
# whose root box holds the whole scene.
#
# ## The node: 32 bytes
#
# The series stores the tree as one flat array of nodes of exactly 32 bytes, and so does
# bvhlab (`bvhlab.NODE_DTYPE`):
#
# | field | type | meaning |
# | --- | --- | --- |
# | `aabb_min` | 3 × float32 | the box's minimum corner |
# | `left_first` | uint32 | interior node: index of the left child; leaf: first triangle slot |
# | `aabb_max` | 3 × float32 | the box's maximum corner |
# | `tri_count` | uint32 | 0 for an interior node, else the number of triangles in the leaf |
#
# `left_first` does two jobs (`tri_count > 0` tells which); the right child is always
# `left_first + 1`. Node 0 is the root and node 1 stays unused, so siblings start at even
# indices and share one 64-byte cache line: reading one child reads its sibling for free.

# %%
import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check
from helpers import show, show_source

import bvhlab
from bvhlab import naive, traverse
from bvhlab.core.bvh import box_area

print(bvhlab.NODE_DTYPE.itemsize, "bytes a node")

# %% [markdown]
# ## Building: split at the middle of the longest axis
#
# Article 1 builds the tree top-down with the simplest rule that works. For a node, take its
# box, pick the **longest axis**, and put a plane through the middle of the box along that axis.
# Every triangle whose *centroid* $c = (v_0 + v_1 + v_2)/3$ lies below the plane goes left, the
# others go right; then recurse into both halves. A node with at most two triangles becomes a
# leaf, and so does a node whose triangles all land on one side (all centroids on one side of
# the plane: splitting would make an empty child and recurse forever).
#
# The scene is the article's: 64 random triangles, each with a first corner uniform in the cube
# $[-5, 4]^3$ and the other two within one unit of it.

# %%
mesh = bvhlab.load("article1")
tree = naive.build(mesh)
stats = tree.stats()
print(
    f"{len(mesh)} triangles, {stats['nodes']} nodes, {stats['leaves']} leaves, depth {stats['depth']}"
)
print("leaf sizes (count of leaves with 0, 1, 2 triangles):", stats["leaf_size_histogram"])
tree.nodes[:6]

# %% [markdown]
# Node 1 is all zeros: the padding slot. Node 0's `left_first` is 2, so its children are nodes
# 2 and 3. The levels of the tree, drawn: each colour is one depth; the grey triangles are the
# mesh. Boxes of one level may overlap (a BVH partitions the *triangles*, not space), and deeper
# boxes are tighter around fewer triangles.

# %%
helpers.level_view(tree, depths=[1, 2, 3], title="naive BVH, depths 1-3 (colour: depth)")

# %% [markdown]
# ### Your turn: the partition
#
# The builder's core is the partition of one node. The tree keeps one array `index` of triangle
# ids; a node owns the slice `index[first:first + count]`. Write `partition(centroids, index,
# first, count, axis, plane)`: reorder that slice **in place** so that the ids whose centroid
# lies below the plane (`centroids[id, axis] < plane`) come first, and return how many they are
# ($n_L$; the left child then owns `first .. first + n_L`, the right child the rest). Nothing
# outside the slice may move. The check tries nodes with centroids exactly on the plane and
# planes beyond every centroid, then builds article 1's tree with your partition.


# %%
def partition(centroids, index, first, count, axis, plane):
    """Reorder index[first:first + count] in place, ids below the plane first; return n_left."""
    # your code here
    return None


check("partition", partition)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.partition)

# %%
check("partition", solutions.partition)

# %% [markdown]
# With your partition (or the reference one, if yours is not written yet), here is article 1's
# builder on the article's scene, beside bvhlab's `naive.build`. Both split at the middle of
# the longest axis; bvhlab's engine builds level by level instead of depth first (so its node
# numbering differs) and caps a leaf at 16 triangles, which 64 scattered triangles never reach.

# %%
yours = check("partition", partition).ok
mine = solutions.article1_build(mesh, partition if yours else solutions.partition)


def leaf_sets(t):
    """The triangle ids of every leaf, as sorted tuples: equal for trees with the same leaves."""
    n, leaf = t.nodes, np.flatnonzero(t.nodes["tri_count"] > 0)
    first, count = n["left_first"][leaf], n["tri_count"][leaf]
    return sorted(tuple(sorted(t.tri_index[f : f + c].tolist())) for f, c in zip(first, count))


print(
    f"article 1's build with {'your' if yours else 'the reference'} partition: "
    f"{mine.node_count} nodes, depth {mine.stats()['depth']}; naive.build: {tree.node_count} "
    f"nodes, depth {stats['depth']}; the same leaves: {leaf_sets(mine) == leaf_sets(tree)}"
)

# %% [markdown]
# ## The slab test
#
# A ray is $p(t) = o + t\,d$ for $t > 0$. An axis-aligned box is the intersection of three
# *slabs*, one per axis: the region between two parallel planes, $b_{\min,k} \le p_k \le
# b_{\max,k}$. Along the ray, slab $k$ is crossed between the two distances
#
# $$t_{1,k} = \frac{b_{\min,k} - o_k}{d_k}, \qquad t_{2,k} = \frac{b_{\max,k} - o_k}{d_k},$$
#
# entering at the smaller and leaving at the larger (which one is which depends on the sign of
# $d_k$). The ray is inside the box exactly where it is inside all three slabs at once, so
#
# $$t_{\text{near}} = \max_k \min(t_{1,k}, t_{2,k}), \qquad
#   t_{\text{far}} = \min_k \max(t_{1,k}, t_{2,k}),$$
#
# and the ray hits the box when $t_{\text{far}} \ge t_{\text{near}}$ (the three intervals
# overlap), $t_{\text{far}} > 0$ (the box is not behind the origin) and $t_{\text{near}} <
# t_{\text{best}}$ (the box does not start beyond the closest triangle hit so far: nothing in
# it can be closer). The divisions become multiplications by $1/d_k$, computed once per ray.
# An axis-parallel ray has $d_k = 0$, so $1/d_k = \pm\infty$ (`traverse.inverse_directions`)
# and its slab distances are infinite: outside the slab it misses, inside the slab never ends.
# (The series clamps $1/d_k$ to $\pm 10^{30}$; bvhlab's `intersect_boxes` also accepts
# $t_{\text{far}} = 0$ and a ray lying exactly in a face plane, where $0 \cdot \infty$ is NaN.)
#
# The picture shows it in 2D: the ray crosses the x slab (blue) and the y slab (orange); the
# box is where both intervals overlap, from the later entry to the earlier exit.

# %%
o, d = np.array([0.2, 0.5]), np.array([1.0, 0.45])
lo, hi = np.array([1.5, 0.9]), np.array([3.5, 2.2])
t1, t2 = (lo - o) / d, (hi - o) / d
t_near, t_far = np.minimum(t1, t2).max(), np.maximum(t1, t2).min()
fig, ax = plt.subplots(figsize=(7, 4))
ax.axvspan(lo[0], hi[0], color="tab:blue", alpha=0.12, label="x slab")
ax.axhspan(lo[1], hi[1], color="tab:orange", alpha=0.15, label="y slab")
ax.add_patch(plt.Rectangle(lo, *(hi - lo), fill=False, lw=2, label="box"))
ts = np.linspace(0, 4.5, 2)
ax.plot(o[0] + ts * d[0], o[1] + ts * d[1], "k-", lw=1)
for t, name in [
    (t1[0], "$t_{1,x}$"),
    (t2[0], "$t_{2,x}$"),
    (t1[1], "$t_{1,y}$"),
    (t2[1], "$t_{2,y}$"),
]:
    p = o + t * d
    ax.plot(*p, "|", ms=14, mew=2, color="tab:blue" if "x" in name else "tab:orange")
    ax.annotate(name, p, textcoords="offset points", xytext=(-4, 10))
seg = o + np.array([t_near, t_far])[:, None] * d
ax.plot(seg[:, 0], seg[:, 1], "r-", lw=4, label=r"inside: $t_{near}..t_{far}$")
ax.plot(*o, "ko")
ax.annotate("o", o, xytext=(-12, -4), textcoords="offset points")
ax.set(
    xlim=(0, 4.6),
    ylim=(0, 2.8),
    aspect="equal",
    xlabel="x",
    ylabel="y",
    title=f"slab test: t_near = {t_near:.2f}, t_far = {t_far:.2f}",
)
ax.legend(loc="upper left", fontsize=8)
plt.show()

# %% [markdown]
# ### Your turn: write the slab test
#
# Write `slab_test` for many rays and boxes at once: row $i$ of each array is one ray and the box
# it is tested against. Return the entry distance $t_{\text{near}}$ where the ray hits the box and
# `inf` where it does not. About five lines of numpy: two arrays of slab distances, a `min`/`max`
# across the axes, the three conditions. The check compares yours with
# `bvhlab.traverse.intersect_boxes` on 4,000 cases, including boxes behind the ray, boxes beyond
# `t_best` and axis-parallel rays.


# %%
def slab_test(origins, inv_directions, t_best, box_min, box_max):
    """(N,) entry distances of rays into boxes, inf on a miss. All (N, 3) float32 but t_best (N,)."""
    # your code here
    return None


check("slab_test", slab_test)

# %% [markdown]
# The reference solution (expand to read it):

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.slab_test)

# %%
check("slab_test", solutions.slab_test)

# %% [markdown]
# ## Traversal, and the ray triangle test
#
# Traversal starts at the root. At an interior node, test both children's boxes; descend into a
# child that is hit and remember (push on a stack) the other if it is hit too. At a leaf, test
# its triangles and keep the closest hit, shrinking $t_{\text{best}}$; then take the next node
# from the stack. When the stack is empty the ray is done. Article 1 visits the left child first
# whatever the distances (`order="unordered"`); article 2 improves that.
#
# The triangle test is **Möller–Trumbore**. Write the hit point in barycentric form
# $p = (1-u-v)\,v_0 + u\,v_1 + v\,v_2$ and set it equal to $o + t\,d$: three equations in $t, u,
# v$. With the edges $e_1 = v_1 - v_0$, $e_2 = v_2 - v_0$ and $s = o - v_0$, Cramer's rule
# solves them with two cross products:
#
# $$h = d \times e_2,\quad a = e_1 \cdot h,\quad q = s \times e_1,\qquad
#   u = \frac{s\cdot h}{a},\quad v = \frac{d \cdot q}{a},\quad t = \frac{e_2 \cdot q}{a}.$$
#
# The ray hits when $u \ge 0$, $v \ge 0$, $u + v \le 1$ (inside the triangle) and $t$ lies in
# the ray's interval, $t_{\min} \le t \le t_{\max}$ (below).
# $a$ is the determinant, zero for a ray parallel to the triangle's plane. The series rejects
# $|a| < 10^{-4}$, an absolute threshold that depends on the mesh's scale, so bvhlab rejects only
# $a = 0$ (the series' value is `traverse.SERIES_DET_EPSILON`).
#
# bvhlab's traversal defaults to the *watertight* test of Woop, Benthin and Wald instead (with
# a conservative slab test; the variants are named, `intersection="mt"` is this one): Möller–Trumbore rounds the $u, v$ of two triangles sharing an edge
# differently, so a ray through the edge can slip between both. The tutorials follow the
# article; the cell below counts where the two tests disagree (64 scattered triangles share no
# edges, so expect no difference).
#
# ### The ray's interval
#
# Every bvhlab ray carries its own interval: `Rays(origins, directions, t_max=None,
# t_min=None)` holds a float32 $t_{\min}$ (default 0) and $t_{\max}$ (default $\infty$) per
# ray, and a hit counts for $t_{\min} \le t \le t_{\max}$, both ends included. Of several hits
# the closest wins; a later candidate replaces the best so far only if it is strictly nearer,
# so of two hits at the same distance the first found stays. This is how Embree (`tnear`,
# `tfar`) and OptiX (`tmin`, `tmax`) define a ray, and for reasons that matter to a BVH:
#
# * **The interval belongs to the query, not to the scene.** Nothing in the answer depends on
#   where the scene sits: a unit box at the origin and the same box moved to $x = 10^5$ give the
#   same hits for the same relative rays. A hidden threshold (a fixed $t > 10^{-4}$, or one
#   scaled with the scene's coordinates) loses real hits near the origin of a ray, and more of
#   them the further the scene lies from the world's origin.
# * **Segments are exact.** A shadow ray from $x$ towards a light at distance $D$ asks about
#   $[t_{\min}, D]$ and nothing beyond; a ray that starts on a surface ($t = 0$) hits it, as a
#   picking ray or an inside/outside test expects.
# * **Culling is safe.** With the closest hit so far at $t_{\text{best}}$, a box entered at
#   $t_{\text{near}} > t_{\text{best}}$ cannot hold a nearer hit, so traversal skips it; the
#   interval shrinks as hits are found, and that is all the slab test needs to know.
#
# Article 1 instead accepts only $t > 10^{-4}$ inside the triangle test (bvhlab keeps it as the
# named variant `intersection="mt-series"`): a guard against a *secondary* ray hitting the very
# surface it starts on. bvhlab leaves that job to whoever makes the secondary ray: its renderer
# starts each one a small distance off the surface, scaled to the size of the hit point's
# coordinates (notebook 8 shows why the scale matters). The primary rays here start at the
# camera, far from any triangle, so $t_{\min} = 0$ is what they need.

# %%
eye, target = np.array([0.0, 0.0, -18.0]), np.zeros(3)  # the article's camera position
size = 160
rays = bvhlab.Rays.camera(eye, target, size, size, fov=2 * np.degrees(np.arctan(1 / 3)))
hits = traverse.intersect(tree, rays, order="unordered", intersection="mt", counters=True)
visited, tested = hits.nodes_visited, hits.tris_tested
watertight = traverse.intersect(tree, rays, order="unordered", intersection="watertight")
print(
    f"{hits.hit.mean():.1%} of the rays hit; Möller–Trumbore and watertight disagree on "
    f"{int((hits.prim != watertight.prim).sum())} rays"
)
shade = np.where(hits.hit, 0.25 + 0.75 * (hits.prim % 8) / 7, 0.0).reshape(size, size)
show(np.repeat(shade[..., None], 3, axis=2), "the article's view: hits, grey by triangle id mod 8")
visited_near = traverse.intersect(tree, rays, intersection="mt", counters=True).nodes_visited
print(
    f"nodes visited per ray: {visited.mean():.2f} left child first, {visited_near.mean():.2f} near first; "
    f"on rays that hit: {visited[hits.hit].mean():.2f} against {visited_near[hits.hit].mean():.2f}"
)
show(
    [visited.reshape(size, size), visited_near.reshape(size, size)],
    ["nodes visited, left child first", "nodes visited, near child first"],
    cmap="magma",
    colorbar="nodes / ray",
    vmax=int(visited.max()),
)

# %% [markdown]
# The first picture is the article's view from $(0, 0, -18)$: small scattered triangles, hit by
# few of the rays (the share is printed above). The heat maps (one colour scale) show what it hides: rays that hit nothing
# still enter every box they cross; the bright rectangles are where boxes overlap.
#
# The two heat maps look the same, which may surprise. Visiting the nearer child first helps
# only *after a hit*: the hit shrinks $t_{\text{best}}$, and boxes further along the ray then
# fail $t_{\text{near}} < t_{\text{best}}$. A ray that hits nothing visits the same boxes in
# any order, and even the hitting rays here (printed above) meet one small triangle with hardly
# a box behind it. On a closed mesh, with a surface's worth of boxes behind every hit,
# near-first about halves the nodes visited (stage 2 measures it on the article's car).
#
# ## One ray's path through the tree
#
# `traverse.visited_nodes` records, per ray, the nodes in the order traversal visits them. Here
# is the path of the hitting ray nearest the image centre, its boxes coloured by depth and the
# ray in red up to its hit.

# %%
hitting = np.flatnonzero(hits.hit)
centre = hitting[np.argmin(np.abs(hitting - size * size // 2))]  # the hit nearest the centre
path = traverse.visited_nodes(
    tree, rays[centre : centre + 1], order="unordered", intersection="mt"
)[0]
leaves = path[tree.nodes["tri_count"][path] > 0]
t_hit = hits.t[centre] if hits.hit[centre] else 25.0
end = rays.origins[centre] + t_hit * rays.directions[centre]
print(
    f"visited {len(path)} nodes: {path.tolist()}; {len(leaves)} of them leaves; "
    f"hit triangle {hits.prim[centre]} at t = {t_hit:.3f}"
)
helpers.level_view(
    tree,
    nodes=path,
    ray=(rays.origins[centre], end),
    title=f"the {len(path)} boxes one ray visits (colour: depth)",
)

# %% [markdown]
# The indices in the printed path do not simply grow: after the leaf, the ray backs up the tree
# (pops the stack) to a sibling it had pushed. Such detours are the price of boxes larger than
# they need be, from a build rule that ignores where the triangles are; stage 2's surface area
# heuristic is the cure.
#
# Why bother? Count the work: the brute-force answer tests all 64 triangles for every ray.

# %%
print(
    f"triangles tested per ray: {tested.mean():.2f} with the BVH, {len(mesh)} without; "
    f"nodes visited per ray: {visited.mean():.2f}"
)
area = box_area(tree.nodes["aabb_min"], tree.nodes["aabb_max"])
print(f"the root box's surface area: {area[0]:.1f}; its two children: {area[2]:.1f}, {area[3]:.1f}")

# %% [markdown]
# ## Exercise: the brute-force ray caster
#
# Every claim about a BVH is checked against the simplest possible answer: test every ray
# against every triangle and keep the closest. Write `closest_t_brute(mesh, rays)` that returns,
# per ray, the smallest hit distance over all triangles (`inf` for a miss). Use
# `traverse.intersect_triangles(origins, directions, v0, v1, v2)`, the Möller–Trumbore test
# above, which broadcasts: give it the rays as `(N, 1, 3)` and the corners `mesh.tri["vertex0"]`
# etc. as `(1, F, 3)`. The check runs yours against the BVH on a 24×24 view of this scene.


# %%
def closest_t_brute(mesh, rays):
    """(N,) closest hit distance of each ray over all triangles of mesh, inf where none."""
    # your code here
    return None


check("closest_t_brute", closest_t_brute)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.closest_t_brute)

# %%
check("closest_t_brute", solutions.closest_t_brute)

# %% [markdown]
# **What to take away.** A BVH is a tree of boxes in a flat array of 32-byte nodes; the slab test
# decides in a few multiplications whether a whole subtree can be skipped; Möller–Trumbore tests
# the triangles of the leaves. The midpoint split already saves most of the work on this tiny
# scene, but it ignores how big the boxes come out. Stage 2 chooses splits by the expected cost
# of a ray, and on a real mesh that matters far more.
