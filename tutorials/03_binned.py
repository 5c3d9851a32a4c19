# %% [markdown]
# # 3. Quick builds: binned SAH
#
# *After part 3 of "How to build a BVH". You will write the article's O(n²) plane evaluation,
# then the binned split that replaces it, and check that your binned split builds the same tree
# as `bvhlab.binned.build`. The mesh is again `unity.tri`.*
#
# Stage 2's surface area heuristic makes trees that trace fast, but article 2 pays for them at
# build time. It takes every triangle's centroid, on every axis, as a candidate plane, and
# prices each plane the direct way: one pass over the node's $n$ triangles sorts them into left
# and right, grows two boxes and counts. That is $O(n)$ a plane and $3n$ planes, so
#
# $$T_{\text{node}} = O(n^2), \qquad T_{\text{build}} = O(n^2) \text{ for the root alone.}$$
#
# For the car's 12,582 triangles the root costs $3n^2$, about half a billion triangle visits. Article 3
# fixes that with **binning** (Wald 2007): look at only a few planes, equally spaced.
#
# ## The article's plane evaluation
#
# First, the slow way, because it is the definition the faster ways must agree with. A plane at
# position $p$ on axis $k$ sends the triangles with $c_k < p$ left ($c$: the centroid) and the
# rest right; its cost is $n_L A_L + n_R A_R$ with the boxes of the two sides, and a plane with
# an empty side is useless (the article prices it at $10^{30}$; we use infinity).
#
# ### Your turn: one plane's cost
#
# Write `plane_cost(centroids, lo, hi, axis, position)`: `centroids` $(n, 3)$, `lo`/`hi` $(n,
# 3)$ the triangles' boxes. Compute the areas with `solutions.area32` (float32, the builders'
# precision). The check tries 24 planes, including one below all centroids (empty left side).

# %%
import time

import checks
import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check
from helpers import show_source

from bvhlab import binned, build, sah
from bvhlab.core.bvh import sah_cost

mesh = helpers.series_mesh("unity", fallback="spiky:12000")
print(f"{mesh.name}: {len(mesh)} triangles")


# %%
def plane_cost(centroids, lo, hi, axis, position):
    """n_L A_L + n_R A_R of the plane at `position` on `axis`; inf if a side is empty."""
    # your code here
    return None


check("plane_cost", plane_cost)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.plane_cost)

# %%
check("plane_cost", solutions.plane_cost)

# %% [markdown]
# ## Three ways to price the candidates of one node
#
# * **The article's full evaluation**: every centroid on every axis is a plane, each priced by
#   `plane_cost`: $O(n^2)$ (`solutions.all_plane_costs`).
# * **bvhlab's presorted sweep** (stage 2, `sah.build`): the build engine sorts the triangles by
#   centroid once per axis before the first level and keeps every node's triangles sorted (each
#   split is a *stable* partition), so the same $n-1$ candidates per axis cost one prefix and one
#   suffix scan: $O(n)$ a node, $O(n \log n)$ for the sort, once.
# * **Binning** (article 3, `binned.build`): $B$ bins per axis, $B - 1$ planes, $O(n + B)$ a node
#   and no sort at all.
#
# When all centroids differ, the full evaluation and the sweep see the same candidates: the
# plane at the centroid of the $(i+1)$-th triangle in sorted order sends exactly the first $i$
# left. Their costs must agree, which we check on a node of 300 of the car's triangles, and then
# we time the three on nodes of growing size.

# %%
rng = np.random.default_rng(0)
corner_lo, corner_hi = mesh.corners.min(axis=1), mesh.corners.max(axis=1)
centroids = mesh.tri["centroid"]

pick = rng.choice(len(mesh), 300, replace=False)
full = solutions.all_plane_costs(centroids[pick], corner_lo[pick], corner_hi[pick])  # (3, n)
order = np.argsort(centroids[pick, 0], kind="stable")
swept = solutions.sweep_costs(corner_lo[pick][order], corner_hi[pick][order])  # split i: i + 1 left
full_sorted = full[0][order][1:]  # plane at the (i+1)-th centroid: i + 1 triangles left
same = np.isclose(full_sorted, swept, rtol=1e-6)
tied = np.flatnonzero(np.diff(centroids[pick, 0][order]) == 0)  # i where centroid i == i + 1
print(
    f"axis x: full evaluation = presorted sweep on {same.sum()} of {len(same)} candidates; "
    f"they differ at {np.flatnonzero(~same).tolist()}, where two centroids are equal: {tied.tolist()}"
)


def seconds(f, repeat=3):
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - start)
    return best


sizes = [100, 200, 400, 800]
timings = {"full evaluation, O(n²)": [], "presorted sweep, O(n)": [], "8 bins, O(n + B)": []}
for n in sizes:
    sel = rng.choice(len(mesh), n, replace=False)
    c, lo, hi = centroids[sel], corner_lo[sel], corner_hi[sel]
    orders = [np.argsort(c[:, k], kind="stable") for k in range(3)]
    timings["full evaluation, O(n²)"].append(
        seconds(lambda: solutions.all_plane_costs(c, lo, hi), 1)
    )
    timings["presorted sweep, O(n)"].append(
        seconds(lambda: [solutions.sweep_costs(lo[o], hi[o]) for o in orders])
    )
    timings["8 bins, O(n + B)"].append(
        seconds(lambda: [solutions.bin_costs(c[:, k], lo, hi, 8) for k in range(3)])
    )
fig, ax = plt.subplots(figsize=(6, 4))
for name, ts in timings.items():
    ax.loglog(sizes, 1e3 * np.array(ts), "o-", label=name)
ax.set(
    xlabel="triangles in the node (n)",
    ylabel="ms to price all candidates (3 axes)",
    title="one node, three ways (numpy, this machine)",
)
ax.legend()
plt.show()
ratio = timings["full evaluation, O(n²)"][-1] / timings["full evaluation, O(n²)"][-2]
print(f"doubling n from 400 to 800 multiplies the full evaluation's time by {ratio:.1f}")

# %% [markdown]
# The two candidate lists differ only where two triangles share a centroid coordinate (the car
# has duplicated parts). A plane cannot separate them: at that coordinate both go right, so the
# plane repeats the previous candidate. The sweep splits the sorted list between them (an
# *object* split), so it has every plane's candidate and a few more; its tree is never worse.
#
# In the timing plot, the full evaluation's line is twice as steep as the others: double the
# node, four times the time (the line under the plot gives this run's factor). (The sweep's timing leaves out its sort, which the engine pays once
# for the whole build, not per node.) At the root of the car, $n = 12{,}582$, the full
# evaluation would take about $(12582/800)^2 \approx 250$ times the last point. That is what
# article 3 set out to fix.
#
# ## Binning
#
# Per node and axis, take the range of the **centroids** (not of the triangle boxes: the
# centroids are what decides the side), $[c_{\min}, c_{\max}]$, and cut it into $B$ equal bins.
# Triangle $t$ falls in bin
#
# $$b(t) = \min\left(B - 1,\ \left\lfloor (c_t - c_{\min}) \frac{B}{c_{\max} - c_{\min}} \right\rfloor\right),$$
#
# where the $\min$ catches the triangle at $c_{\max}$ itself, which the formula puts in bin $B$.
# (An axis with $c_{\max} = c_{\min}$ has no useful plane and is skipped.) Each bin keeps a count
# $N_j$ and the box $\beta_j$ of its triangles: one pass over the node. The candidate planes are
# the $B - 1$ boundaries between bins. Plane $j$ (between bin $j$ and bin $j+1$) has on its left
# bins $0..j$ and on its right bins $j+1..B-1$, so **two sweeps over the bins** give all planes:
#
# $$n_L(j) = \sum_{i \le j} N_i,\quad A_L(j) = A\Big(\bigcup_{i \le j} \beta_i\Big), \qquad
#   n_R(j) = \sum_{i > j} N_i,\quad A_R(j) = A\Big(\bigcup_{i > j} \beta_i\Big),$$
#
# a forward sweep for the left and a backward one for the right, each $B - 1$ steps, and
# $\text{cost}(j) = n_L(j) A_L(j) + n_R(j) A_R(j)$. The plane sits at $c_{\min} + (j + 1)(c_{\max}
# - c_{\min}) / B$. The picture shows one node's bins as the builder sees them
# (`binned.node_bins`): the car's root along $x$, 8 bins. bvhlab's builders take the centre of
# each triangle's box as its "centroid" (as tinybvh and Embree do), and the costs are per unit
# of the node's area with bvhlab's traversal step: $1 + (n_L A_L + n_R A_R)/A$.

# %%
bins, axis = 8, 0
nb = binned.node_bins(mesh, 0, bins)  # the root's bins as bvhlab's builder sees them
pc = sah.plane_costs(mesh, axis=axis)  # every sorted-order split, for comparison
c = build.root_level(mesh, presorted=False).centroid[axis]  # box centres: the builder's centroids
edges = np.concatenate([nb.bounds[axis, :1], nb.plane[axis], nb.bounds[axis, 1:]])
bin_costs, bin_left = nb.cost[axis], nb.n_left[axis]
sweep = pc.cost[0]

fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 6.5), height_ratios=[1.2, 1])
top.hist(c, bins=200, color="lightgrey", label="centroids (200-bar histogram)")
for j in range(bins):
    lo_j, hi_j = nb.box_min[axis, j, axis], nb.box_max[axis, j, axis]
    y = 40 + 12 * j
    top.plot([lo_j, hi_j], [y, y], lw=4, color=plt.cm.viridis(j / bins))
    top.annotate(
        f"bin {j}: {nb.count[axis, j]}",
        (hi_j, y),
        fontsize=7,
        xytext=(3, -3),
        textcoords="offset points",
    )
for e in edges[1:-1]:
    top.axvline(e, color="k", lw=0.8, ls=":")
top.set(
    xlabel="x", ylabel="triangles", title="the root's 8 bins along x: each bar spans its bin's box"
)
bottom.plot(pc.n_left, sweep, lw=1, color="tab:grey", label="presorted sweep: all splits")
bottom.plot(bin_left, bin_costs, "o", color="tab:red", label="the 7 bin planes")
j = int(np.argmin(bin_costs))
bottom.plot(bin_left[j], bin_costs[j], "k*", ms=14, label=f"best bin plane ({bin_left[j]} left)")
bottom.plot(
    np.argmin(sweep) + 1,
    sweep.min(),
    "b*",
    ms=10,
    label=f"best sweep split ({np.argmin(sweep) + 1} left)",
)
bottom.set(
    xlabel="triangles on the left", ylabel="1 + (n_L A_L + n_R A_R) / A", title="cost along x"
)
bottom.legend(fontsize=8)
fig.tight_layout()
plt.show()
on_curve = np.allclose(bin_costs, sweep[bin_left - 1], rtol=1e-5)
print(
    f"every bin plane's cost equals the sweep's at the same split: {on_curve}; "
    f"best bin plane costs {bin_costs.min() / sweep.min():.4f} x the best sweep split on this axis"
)

# %% [markdown]
# Two things to see. At the top, the bin boxes (bars) reach past their bins' boundaries: a bin
# holds triangles by their centroids, but its box holds the whole triangles, so neighbouring bin
# boxes overlap. At the bottom, every bin plane lies **exactly on the sweep's curve**: a bin plane
# is one of the sweep's splits (the one with the same triangles on the left), so binning prices a
# sample of the same candidates, $B - 1$ of them instead of $n - 1$. It finds the best split only
# when a bin boundary happens to fall near it; the curve here is flat near its minimum, so the
# loss is small.
#
# ### Your turn: a binned split along one axis
#
# Write `bin_costs(centroid, lo, hi, bins)`: `centroid` $(n,)$ along one axis, `lo`/`hi` the
# triangles' boxes. Return `(cost, n_left)`, each of length `bins - 1`, for the planes between
# bins, `inf` for a plane with an empty side. Use the bin index formula (in float32, as
# `solutions.bin_index`, so your bins match bvhlab's exactly), `np.bincount` for the counts,
# `np.minimum.at`/`np.maximum.at` for the bin boxes, and `np.minimum.accumulate` for the two
# sweeps. The check compares your costs with the reference for 2, 8 and 13 bins, then builds a
# tree with your function and compares it with `binned.build(mesh, bins=8)` node for node.


# %%
def bin_costs(centroid, lo, hi, bins):
    """(cost, n_left), each (bins - 1,): the binned SAH planes of one node along one axis."""
    # your code here
    return None


check("bin_costs", bin_costs)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.bin_index)
show_source(solutions.bin_costs)

# %%
check("bin_costs", solutions.bin_costs)

# %% [markdown]
# ## Whole builds: what binning saves here
#
# Now whole trees over the car: the presorted sweep (`sah.build`) against binning with 2 to 64
# bins (`binned.build`), best of three builds each, and each tree's SAH cost relative to the
# sweep's.


# %%
def best_build(build, repeat=3):
    trees = [build() for _ in range(repeat)]
    return min(t.build_seconds for t in trees), trees[-1]


sweep_s, sweep_tree = best_build(lambda: sah.build(mesh))
sweep_cost = sah_cost(sweep_tree)
rows = [
    {
        "builder": "presorted sweep",
        "build ms": 1e3 * sweep_s,
        "time / sweep": 1.0,
        "SAH cost": sweep_cost,
        "cost / sweep": 1.0,
    }
]
bin_costs_by_count = {}
for bins in (2, 4, 8, 16, 32, 64):
    s, tree = best_build(lambda: binned.build(mesh, bins=bins))
    bin_costs_by_count[bins] = sah_cost(tree)
    rows.append(
        {
            "builder": f"{bins} bins",
            "build ms": 1e3 * s,
            "time / sweep": s / sweep_s,
            "SAH cost": sah_cost(tree),
            "cost / sweep": sah_cost(tree) / sweep_cost,
        }
    )
helpers.table(rows, floatfmt=".3f")

# %%
fig, ax = plt.subplots(figsize=(6, 4))
ax.plot([r["time / sweep"] for r in rows[1:]], [r["cost / sweep"] for r in rows[1:]], "o-")
for r in rows[1:]:
    ax.annotate(
        r["builder"],
        (r["time / sweep"], r["cost / sweep"]),
        xytext=(5, 3),
        textcoords="offset points",
    )
ax.plot(1, 1, "k*", ms=14, label="presorted sweep")
ax.set(
    xlabel="build time / sweep's",
    ylabel="SAH cost / sweep's",
    title="binning against bvhlab's sweep (unity.tri)",
)
ax.legend()
plt.show()
by_builder = {r["builder"]: r for r in rows}
print(
    "; ".join(
        f"{b}: {by_builder[b]['cost / sweep'] - 1:.1%} costlier tree in "
        f"{by_builder[b]['time / sweep']:.2f} x the sweep's build time"
        for b in ("8 bins", "16 bins", "64 bins")
    )
    + " (this run)"
)

# %% [markdown]
# This output needs explaining, because it seems to contradict the article. More bins make
# better trees, as expected: the cost falls towards the sweep's as $B$ grows. But binning is
# **not** the "much less work" the article promises: with 8 bins it saves only part of the
# build time, its time grows with $B$, and at 64 bins it is about as slow as the sweep or slower
# (the line under the figure gives this run's ratios; timings are noisy on a shared machine:
# rerun the cell to see the spread, the trend stays).
#
# The article compares binning with its $O(n^2)$ evaluation, and against that, binning wins by
# orders of magnitude (the timing figure above). bvhlab's sweep is not that evaluation: the
# engine sorts the triangles once, so each node costs $O(n)$ a level, like binning. What is left
# of binning's advantage is a constant factor:
#
# * the sweep pays for one sort up front and then moves three sorted orders (with their boxes)
#   through every level's partition; binning keeps one unsorted order and moves a third of the
#   data (`build.build_tree(..., presorted=False)`), which is most of what it saves;
# * the sweep's cost evaluation is a fixed handful of whole-array passes per axis and level (two
#   scans, one area, one segmented minimum), whatever the node sizes;
# * binning's is a counting pass per axis and level (the bin of every triangle, scattered
#   min/max into the bin boxes) plus a loop over the $B$ bins, each step an array over all the
#   level's nodes, so its work grows with $B$: 64 bins cost more than they save.
#
# In compiled code, on one node at a time, binning's single pass over the triangles with no sort
# is what makes it the standard fast builder (and it parallelises well); the lesson here is to
# compare against the right baseline, and to measure.
#
# ## Exercise: how many bins are enough?
#
# The table above is for the car. Ask the same of article 4's tower, `bigben.tri`
# (`helpers.series_mesh("bigben", fallback="terrain:20000")`): build it with the full sweep
# (`sah.build`) and with `binned.build(mesh, bins=b)` for b in 2, 4, 8, 16, 32, 64, and find the
# smallest bin count whose tree's `sah_cost` is at most **1%** above the sweep's. (More bins are
# not always better: a finer grid can lead a greedy build into a worse tree lower down.)

# %%
answer = None  # your bin count here

check("fewest_bins", answer)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.fewest_bins_within)

# %%
tower = helpers.series_mesh("bigben", fallback="terrain:20000")
tower_sweep = sah_cost(sah.build(tower))
tower_costs = {b: sah_cost(binned.build(tower, bins=b)) for b in checks.BIN_COUNTS}
check("fewest_bins", solutions.fewest_bins_within(tower_costs, tower_sweep, 0.01))
