# %% [markdown]
# # 11. The research workflow: compare, read, decide
#
# *The last notebook builds nothing new. It runs `bvhlab compare` over several meshes with every
# builder bvhlab has (the article builders, SBVH, the reinsertion optimiser, LBVH and PLOC),
# reads the report's table and figures, and asks which builder to use. You will write the Pareto
# front that the report draws, and, in the exercise, the number of rays from which a slower
# build pays for itself.*
#
# Ten notebooks built one idea at a time, each with a claim: SAH trees are cheaper to trace
# than midpoint trees, binning is nearly as good as the full sweep, refitting pays until the
# motion tears the mesh apart, agglomerative TLASes are fast but not the cheapest. A claim
# about a BVH holds for the meshes it was measured on, and a builder that wins on one mesh
# can lose on the next. The workflow of this notebook is how to test such claims:
#
# 1. **Fix the question and the measures.** A tree is good when rays are fast through it and
#    cheap to build. bvhlab's report measures both: build time, the SAH cost (stage 2, with
#    $C_\text{trav} = C_\text{int} = 1$), nodes and triangles visited per ray, trace speed per
#    backend, memory per triangle, and the share of rays whose hit agrees with the float64
#    oracle (a fast tree that gets hits wrong is not a result).
# 2. **Measure on several meshes**, unlike in kind: a closed scanned surface, a spiky shape
#    with long thin triangles, a terrain (a height field, nearly flat).
# 3. **Separate what is exact from what is noisy.** SAH cost and visit counts are deterministic:
#    run twice, same numbers. Times are not: the report takes the best of several runs, and
#    only ratios measured in the same run mean anything.
# 4. **Read the trade-off, not the winner.** One setting is better than another only if it is
#    at least as good in every measure; otherwise both may be worth having.
#
# ## Pareto fronts
#
# With two measures to minimise, build time $b$ and SAH cost $c$, a setting $s$ **dominates**
# $t$ when
#
# $$b_s \le b_t \quad\text{and}\quad c_s \le c_t, \qquad\text{with at least one strict},$$
#
# and the **Pareto front** is the set of settings that no other dominates. Every setting off the
# front is a bad deal: some other setting builds at least as fast and traces at least as well.
# Which point of the front to choose depends on how many rays the tree will serve, the trade
# of notebook 4: the total time of a frame is roughly
#
# $$T = t_\text{build} + R \cdot k \cdot C_\text{SAH},$$
#
# so a tree rebuilt every frame for few rays wants the left end of the front (fast builds), a
# static scene traced by billions of rays the right end (the lowest cost).

# %%
import json
import sys
import tempfile
from pathlib import Path

import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check, meshes_11
from helpers import show_source
from IPython.display import Image, display
from tqdm.std import tqdm

from bvhlab import builders
from bvhlab.cli import main as bvhlab_cli
from bvhlab.lab import compare, plots


def text_progress(iterable=None, **options):
    """tqdm's plain-text bar, kept when done: an executed notebook stores it as text."""
    return tqdm(iterable, **{**options, "leave": True, "ascii": True, "file": sys.stdout})


meshes = meshes_11()
print("meshes:", ", ".join(Path(m).name for m in meshes))
print("builders:", ", ".join(builders.BUILDERS))
print("settings of the report:", ", ".join(s.label for s in compare.settings()))

# %% [markdown]
# `bvhlab compare` runs every setting on every mesh: builds the tree, traces `size` $\times$
# `size` primary rays from the default camera on each backend, checks them against the
# oracle, and writes the rows as JSON and a self-contained HTML page. Here at a small size and
# on the numpy backend only, so that it runs in seconds; add `--backends numpy warp-cpu
# warp-cuda` and a larger `--size` for a real study.

# %%
out = Path(tempfile.mkdtemp())
arguments = [
    "compare",
    *meshes,
    "--size",
    "32",
    "--backends",
    "numpy",
    "--json",
    str(out / "rows.json"),
    "--html",
    str(out / "report.html"),
]
print("$ bvhlab " + " ".join(Path(a).name if "/" in a else a for a in arguments))
compare.tqdm = text_progress  # progress as text lines, which the executed notebook keeps
status = bvhlab_cli(arguments)  # the same entry point as the shell command
rows = json.loads((out / "rows.json").read_text())
rows = rows["rows"] if isinstance(rows, dict) else rows
rows = [r for r in rows if "sah_cost" in r]  # one row per mesh and setting (the trees)
print(f"{len(rows)} rows; the page is {(out / 'report.html').stat().st_size // 1024} KiB")
print(
    f"agree: from {min(r['agreement'] for r in rows):.3f} to {max(r['agreement'] for r in rows):.3f}"
)

# %% [markdown]
# That is the report's table, one row per mesh and setting. How to read it, column by column:
# `build ms` is the best of three builds; `SAH cost` the tree's expected cost per ray;
# `nodes/ray` and `tris/ray` what the traversal actually did on these rays (they follow the SAH
# cost, as they should); `numpy Mr/s` millions of rays a second (on the numpy backend that is a
# measure of numpy overheads as much as of the tree); `B/tri` the tree's memory per triangle;
# `agree` the share of rays whose closest hit equals the oracle's. Three things stand out:
#
# * **agree is 1.000 everywhere** (the last line above gives its range): every builder gives
#   correct trees; the rest is speed.
# * **LBVH and PLOC** build one triangle a leaf ($2n$ nodes for $n$ triangles), then collapse
#   every subtree that the SAH says is cheaper as one leaf (`gpu_build.collapse_leaves`), so
#   their bytes per triangle end up near the SAH builders'; LBVH's Morton-order splits still
#   cost more per ray than PLOC's best-match merges.
# * **The refitted tree** builds fastest by far (it only recomputes boxes) and costs more than
#   a fresh build of the twisted mesh, as in notebook 4.
#
# ## The report's figures
#
# The page draws, per mesh, the build time against the SAH cost with the Pareto front ringed
# (the same function is used here), trace speed against cost, and speed against distance error.

# %%
style = plots.styles([r["setting"] for r in rows])
for mesh in dict.fromkeys(r["mesh"] for r in rows):
    fig = compare.plot_build_against_sah([r for r in rows if r["mesh"] == mesh], style)
    # the title on the axes (the legend stands outside them, top right, where a suptitle goes)
    fig.axes[0].set_title(
        f"{Path(mesh).name}: build time against SAH cost\n(ringed: the Pareto front)"
    )
    display(Image(plots.figure_bytes(fig, "png")))  # the report's own figure, as a PNG
for mesh in dict.fromkeys(r["mesh"] for r in rows):
    part = [r for r in rows if r["mesh"] == mesh]
    build_ms = np.array([r["build_ms"] for r in part])
    cost = np.array([r["sah_cost"] for r in part])
    front = plots.pareto_front(build_ms, cost)
    beaten = []
    for k in sorted(set(range(len(part))) - set(front.tolist())):
        better = (build_ms <= build_ms[k]) & (cost <= cost[k]) & (np.arange(len(part)) != k)
        beaten.append(f"'{part[k]['setting']}' by '{part[int(np.argmax(better))]['setting']}'")
    print(
        f"{Path(mesh).name}: the front, fastest build first: "
        + " < ".join(f"'{part[k]['setting']}'" for k in front)
        + "\n    off it, each beaten in both measures: "
        + "; ".join(beaten)
    )

# %% [markdown]
# The lines under the figures name each mesh's front, from the fastest build to the cheapest
# tree, and for every setting off it one that beats it in both measures. The refitted tree
# opens every front (it only recomputes boxes); the cheap end belongs to the slower SAH
# builders. The SAH costs are exact, but the build times move from run to run on a shared
# machine, so where two builds take about as long (the naive builder and LBVH, say) the middle
# of a front can change between runs: read such a point as a tie. SBVH, which may split
# triangles between children, builds slowest and lands on binned 8's cost (the ratios below):
# on these small meshes without long overlapping triangles it finds hardly a spatial split
# worth its duplicates, so its tree is binned 8's, built at many times the price. (The table
# also lists warp's own `wp.Mesh` BVH as a speed reference; it has no SAH cost to plot.)
#
# ### Your turn: the Pareto front
#
# Write `pareto_front(x, y)`: the indices of the points that no other point beats in both
# coordinates (smaller is better in both), in order of `x`. Sort by `x` (ties by `y`), then keep
# each point whose `y` is strictly below every `y` before it; of exact duplicates keep the
# first. The check compares with `bvhlab.lab.plots.pareto_front` on sets with many ties.


# %%
def pareto_front(x, y):
    """Indices of the non-dominated points (both coordinates minimised), in order of x."""
    # your code here
    return None


check("pareto_front", pareto_front)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.pareto_front)

# %%
check("pareto_front", solutions.pareto_front)

# %% [markdown]
# ## Across meshes: costs relative to binned 8
#
# Absolute SAH costs differ from mesh to mesh (a terrain seen from above is cheap, a spiky
# ball costly), so compare each setting with a reference on the same mesh: the article's
# binned builder with 8 bins.

# %%
labels = list(dict.fromkeys(r["setting"] for r in rows))
names = list(dict.fromkeys(r["mesh"] for r in rows))
base = {r["mesh"]: r["sah_cost"] for r in rows if r["setting"] == "binned 8"}
ratio = np.array(
    [
        [
            next(r["sah_cost"] for r in rows if r["mesh"] == m and r["setting"] == s) / base[m]
            for m in names
        ]
        for s in labels
    ]
)
fig, ax = plt.subplots(figsize=(9, 4.5))
width = 0.8 / len(names)
for k, m in enumerate(names):
    ax.barh(np.arange(len(labels)) + k * width, ratio[:, k], height=width, label=Path(m).name)
ax.axvline(1.0, color="k", lw=1)
ax.set_yticks(np.arange(len(labels)) + width, labels)
ax.invert_yaxis()
ax.set(
    xlabel="SAH cost / binned 8's on the same mesh",
    title="tree quality across meshes",
    xlim=(0.8, 1.6),
)
ax.legend(loc="lower right")
plt.show()
print("\n".join(f"{s:38s}" + " ".join(f"{v:6.3f}" for v in row) for s, row in zip(labels, ratio)))
sah_builders = [k for k, s in enumerate(labels) if s.startswith(("sah", "binned", "sbvh"))]
sah_builders = [k for k in sah_builders if "refit" not in labels[k]]
within = ratio[sah_builders]
print(
    f"the SAH builders ({', '.join(labels[k] for k in sah_builders)}) lie between "
    f"{100 * (within.min() - 1):+.1f}% and {100 * (within.max() - 1):+.1f}% of binned 8"
)
costly = [
    f"{s} {100 * (row.min() - 1):.0f} to {100 * (row.max() - 1):.0f}%"
    for s, row in zip(labels, ratio)
    if row.max() > 1.05
]
print("costlier than binned 8 by more than 5% somewhere:", "; ".join(costly))
mean = ratio.mean(axis=1)
best = np.argsort(mean)[:3]
spread = 100 * (mean[best[-1]] / mean[best[0]] - 1)
print(
    "lowest mean ratios: "
    + ", ".join(f"{labels[k]} {mean[k]:.3f}" for k in best)
    + f" (within {spread:.1f}% of each other)"
)

# %% [markdown]
# The printed ratios (columns: the three meshes, in the order of the legend) tell a more careful
# story than a single ranking. Among the SAH builders (the full sweep, every binning, SBVH and
# the reinsertion optimiser) the differences are a few percent at most (the first line under
# the table), and smallest on the terrain, whose triangles are all alike. The big gaps
# are elsewhere, in the second line: LBVH and PLOC (Morton-order builds made for GPU speed,
# not quality), the refitted tree and the naive one. So a decision is robust where the gaps are
# large and fragile where they are small: the last line gives the three lowest mean ratios over
# the three meshes and how close they lie, a margin that another mesh could reverse.
#
# **The decision.** For a static mesh traced many times, any of the settings with the lowest
# ratios (they are a fraction of a percent apart here); for a mesh rebuilt every frame, the
# fastest build whose tree is good enough for the frame's rays, a trade the exercise below puts
# in numbers; on a GPU, PLOC, whose build is parallel; for small deformations, refit and
# rebuild now and then (notebook 4). The wide layouts of `bvhlab.wide` (4- and 8-wide nodes, and 8-wide ones with
# quantized boxes, notebook 9) add a memory axis to this study: the same tree in fewer bytes
# and fewer dependent reads per ray.
#
# ## Exercise: when does a slower build pay?
#
# The frame time of the introduction, $T = t_\text{build} + R\,k\,C_\text{SAH}$, turns the
# choice between two points of a front into a computation. Setting $b$ builds slower than $a$
# but traces cheaper; each ray saves $k\,(C_a - C_b)$ seconds, so after enough rays the saving
# repays the longer build. Write `break_even_rays(a, b, k)`: `a` and `b` are rows of the report
# (dicts with `"build_ms"`, in milliseconds, and `"sah_cost"`), `k` is in seconds per ray and
# unit of SAH cost; return the number of rays $R$ at which both frames take equally long, and
# `inf` where the two costs are equal (the two lines never meet). The check tries 12 pairs of
# made-up rows; then the cell after it applies your function to the report's rows.


# %%
def break_even_rays(a, b, k):
    """Rays at which settings a and b take equally long a frame, T = t_build + R k C."""
    # your code here
    return None


check("break_even_rays", break_even_rays)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.break_even_rays)

# %%
check("break_even_rays", solutions.break_even_rays)

# %% [markdown]
# On the rows: for each mesh, three settings against binned 8, with the $k$ of the numpy
# tracer measured in the same report (its rays a second on binned 8's tree, $k = 1 / (\text{rays
# per second} \cdot C_\text{SAH})$). The last column reads the sign: a setting that builds
# slower *and* costs less pays from $R$ rays on; one that builds faster and costs less is ahead
# at any count; one that costs more never catches up.

# %%
crossing = (
    break_even_rays if check("break_even_rays", break_even_rays).ok else solutions.break_even_rays
)
table, waits = [], []  # waits: (rays, setting, mesh) where b pays after R rays
for mesh in names:
    by = {r["setting"]: r for r in rows if r["mesh"] == mesh}
    a = by["binned 8"]
    k_numpy = 1 / (a["mrays_per_s"]["numpy"] * 1e6 * a["sah_cost"])
    for setting in ("sah (full sweep)", "binned 16", "binned 8 + reinsertion"):
        b = by[setting]
        r = crossing(a, b, k_numpy)
        slower = b["build_ms"] > a["build_ms"]
        if b["sah_cost"] < a["sah_cost"] and slower:
            waits.append((r, setting, Path(mesh).name))
            verdict = f"pays after {r:,.0f} rays ({r / 1920 / 1080:.2g} frames of 1920 x 1080)"
        elif b["sah_cost"] <= a["sah_cost"]:
            verdict = "ahead at any ray count" if not slower else "never ahead"
        else:
            verdict = f"ahead only below {r:,.0f} rays" if not slower else "never ahead"
        table.append(
            {
                "mesh": Path(mesh).name,
                "setting b (a: binned 8)": setting,
                "extra build ms": b["build_ms"] - a["build_ms"],
                "SAH saved": a["sah_cost"] - b["sah_cost"],
                "k (numpy), us": 1e6 * k_numpy,
                "b against a": verdict,
            }
        )
display(helpers.table(table))
if waits:
    r, setting, mesh = max(waits)
    print(
        f"the longest wait here: {setting} on {mesh}, {r:,.0f} rays; with a tracer 100 times "
        f"faster per ray than numpy (k / 100) it pays after {100 * r / (1920 * 1080):.3g} frames "
        "of 1920 x 1080"
    )
# the two frame times on the first mesh: binned 8 against the reinsertion optimiser
by = {r["setting"]: r for r in rows if r["mesh"] == names[0]}
a, b = by["binned 8"], by["binned 8 + reinsertion"]
k_numpy = 1 / (a["mrays_per_s"]["numpy"] * 1e6 * a["sah_cost"])
fig, ax = plt.subplots(figsize=(8, 4))
ray_counts = np.logspace(2, 9, 300)
for k, style, tracer in ((k_numpy, "-", "numpy's k"), (k_numpy / 100, "--", "k / 100")):
    frame_a = a["build_ms"] / 1e3 + ray_counts * k * a["sah_cost"]
    frame_b = b["build_ms"] / 1e3 + ray_counts * k * b["sah_cost"]
    ax.semilogx(ray_counts, frame_b / frame_a, style, color="tab:red", label=tracer)
    r = crossing(a, b, k)
    if 0 < r < np.inf:
        ax.plot(r, 1.0, "ko", mfc="none", ms=9)
ax.axhline(1.0, color="k", lw=1)
ax.axhline(b["sah_cost"] / a["sah_cost"], color="grey", ls=":", label="C_b / C_a (the limit)")
ax.set(
    xlabel="rays traced through the tree (R)",
    ylabel="T_b / T_a",
    ylim=(0.9, 1.5),
    title=f"{Path(names[0]).name}: b = {b['setting']} against a = {a['setting']}\n"
    "frame time with T = t_build + R k C (circles: R, where b starts to pay)",
)
ax.legend(fontsize=8)
plt.show()

# %% [markdown]
# The figure follows one pair on the first mesh: the frame time of the slower build over the
# faster one's. For few rays the build dominates and the ratio lies above 1; as the rays grow it
# falls towards the ratio of their SAH costs (the dotted line) and crosses 1 at $R$ (the
# circle). With the numpy tracer every ray is expensive, so the
# slower builds pay quickly (the table's last column counts in frames of 1920 x 1080). But the saving per ray is only the few percent of
# SAH cost that the better tree has, and a compiled tracer spends far less time per ray: its
# $k$ is a hundred times smaller or more, and every $R$ grows by as much (the line under the
# table). There, a build that takes much longer (the table's extra build ms) pays only for a scene that
# stays still over many frames, and a tree rebuilt every frame wants the fast end of the front:
# the decision above, in numbers. (Where the setting builds faster as well, the question does
# not arise.)
