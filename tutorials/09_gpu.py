# %% [markdown]
# # 9. Rays on the GPU: one thread per ray
#
# *After part 9 of "How to build a BVH" (9a: the GPU). You will write the loop one GPU thread
# runs, a stack-based traversal of one ray, and check its distances against the float64 oracle;
# then write a real GPU kernel in warp, the slab test over a set of boxes with one thread per
# ray, and run it on the article's sixteen teapots; then measure the cost of divergence and
# look at how a ray walks through the node array in memory. The kernels run on CUDA where warp
# finds a GPU, and on warp's CPU backend (the same kernels compiled for the CPU) where it does
# not; each such cell says which.*
#
# A GPU runs thousands of threads at once, in groups (NVIDIA's **warps**, 32 threads) that
# execute the same instruction in lockstep. Ray tracing maps onto it in the simplest way: one
# thread per ray (per pixel), each running the whole traversal of stage 2 on its own. Part 9a
# does exactly that in an OpenCL kernel, with the node and triangle arrays copied to the
# device as they are, and the TLAS rebuilt on the CPU every frame and uploaded again.
#
# ## What one thread does
#
# There is no recursion on a GPU worth having, so a thread keeps its own small **stack** of node
# ids to visit, in fast per-thread memory:
#
# ```
# t_best = inf;  stack = [root]
# while stack not empty:
#     node = pop()
#     if the ray misses node's box, or enters it beyond t_best: continue
#     if node is a leaf:  t_best = min(t_best, closest hit among its triangles)
#     else:               push both children (ordered: the far one first, the near one on top)
# ```
#
# The stack never holds more than one entry per level of the tree, so its size bounds the tree
# depth a kernel can trace: the series' OpenCL kernels keep 32 entries, its CPU code 64. A
# deeper tree would overflow the stack and corrupt the traversal, so bvhlab caps tree depth at
# build time.
#
# ## Divergence
#
# The threads of a warp share one instruction stream. When one lane tests a leaf while another
# tests boxes, the warp runs both code paths, each lane idle on the other's; and the warp is
# only done when its **slowest** ray is done. With $v_i$ the steps of ray $i$, a warp of $W$
# rays takes $\max_i v_i$ steps for $\sum_i v_i$ steps of useful work, an efficiency of
#
# $$E = \frac{\tfrac{1}{W}\sum_{i=1}^{W} v_i}{\max_i v_i} \;\in\; (0, 1] .$$
#
# Rays through neighbouring pixels visit nearly the same nodes (they are **coherent**), so
# their $v_i$ are close and $E$ is high; rays in random directions from random points are
# not. This is why renderers assign pixels to threads in small tiles, and why secondary rays
# (reflections, shadows, bounces) are slower per ray on a GPU than primary ones.
#
# ## Node layout in memory
#
# Every visited node is one read from memory, and on a GPU that read goes through a cache in
# lines of 64 or 128 bytes. The series' node is 32 bytes (`aabbMin, leftFirst, aabbMax,
# triCount`), and node 1 is left unused so that the two children of a node, at indices
# `leftFirst` and `leftFirst + 1` with `leftFirst` even, sit in **one 64-byte line**: a thread
# that tests both children's boxes (as ordered traversal does) pays for one line, not two. The
# wide layouts of later work (4 or 8 children per node, with boxes quantized to a few bits)
# push the same idea further: fewer, larger nodes, each one fetch.

# %%
import importlib.util
import time

import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check
from helpers import show, show_source

import bvhlab
from bvhlab import binned, oracle, traverse
from bvhlab.backends.warp_trace import cuda_available
from bvhlab.core.bvh import MAX_TREE_DEPTH, NODE_DTYPE
from bvhlab.trace import trace

cuda_available()  # starts warp, without its banner and compile messages in the outputs
armadillo = helpers.series_mesh("armadillo", fallback="spiky:20000")
tree = binned.build(armadillo)
depth = tree.depths()
leaf_depth = depth[tree.nodes["tri_count"] > 0]
helpers.table(
    [
        {"": "node size, bytes", "bvhlab": NODE_DTYPE.itemsize, "series": "32"},
        {"": "nodes of the armadillo tree", "bvhlab": tree.node_count, "series": "-"},
        {
            "": "deepest leaf",
            "bvhlab": int(leaf_depth.max()),
            "series": "stack: 32 (GPU), 64 (CPU)",
        },
        {"": "bvhlab's depth cap", "bvhlab": MAX_TREE_DEPTH, "series": "none"},
    ]
)

# %% [markdown]
# The deepest leaf of the binned tree over the armadillo's 30,000 triangles is well within the
# series' 32-entry GPU stack, so its kernel is safe on this mesh. (The series itself has no
# depth limit, only the fixed stacks: a mesh with many tiny triangles in one spot can build a
# tree deeper than 32 levels, which is why bvhlab caps the depth at build time.)
#
# ### Your turn: the thread's loop
#
# Write `trace_one(bvh, origin, direction)` for one ray ((3,) float32 arrays): the loop above,
# with a Python list as the stack. `bvh.nodes` is the node array (fields `aabb_min`,
# `aabb_max`, `left_first`, `tri_count`); a leaf's triangles are
# `bvh.tri_index[left_first : left_first + tri_count]` into `bvh.mesh.tri` (fields `vertex0`,
# `vertex1`, `vertex2`). For the box use `traverse.intersect_boxes(origin, inv, t_best, lo, hi)`
# with `inv = traverse.inverse_directions(direction)` (it returns `traverse.NO_HIT` on a miss),
# and for the triangles `traverse.intersect_triangles(origin, direction, v0, v1, v2)`, which
# returns `(t, u, v)` arrays with `t = inf` on a miss. Return the closest `t`. Order does not
# matter for correctness; the check traces 256 rays and compares with the float64 oracle.


# %%
def trace_one(bvh, origin, direction):
    """Closest hit distance of one ray: a stack of node ids, as one GPU thread runs it."""
    # your code here
    return None


check("trace_one", trace_one)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.trace_one)

# %%
check("trace_one", solutions.trace_one)

# %% [markdown]
# ## Your turn: a warp kernel
#
# Part 9a writes that loop as an OpenCL kernel: a function that the GPU runs once per pixel,
# each run (a **thread**, a "work item" in OpenCL) knowing only its own index, with the node
# and triangle arrays copied to the device memory as they are. bvhlab's kernels are written in
# [warp](https://nvidia.github.io/warp/), which reads a Python function decorated with
# `@wp.kernel`, compiles it for CUDA or for the CPU, and runs it on `dim` threads:
#
# ```python
# @wp.kernel
# def scale(x: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
#     i = wp.tid()          # this thread's index, 0 .. dim - 1
#     out[i] = 2.0 * x[i]   # each thread reads and writes its own element
#
# wp.launch(scale, dim=n, inputs=[x], outputs=[out], device="cuda:0")  # or device="cpu"
# ```
#
# The arrays are `wp.array`s on the device (`wp.array(numpy_array, dtype=wp.vec3,
# device=...)`; `.numpy()` copies one back). Inside a kernel, `wp.vec3` arithmetic works as in
# numpy, `wp.cw_mul(a, b)` and `wp.cw_div(a, b)` are the per-component product and quotient,
# `wp.min(a, b)` and `wp.max(a, b)` work per component on vectors, `v[0]` is a component, and
# loops are plain `for b in range(n):`. One rule of warp's: a variable that a loop changes must
# be created with its type, `t_best = wp.float32(wp.inf)`, `best = wp.int32(-1)`.
#
# The smallest piece of the thread's work that is a kernel on its own: **which of a set of boxes
# does my ray enter first?** A TLAS traversal asks it of the instance boxes at every step. For
# box $b$ and a ray $o + t\,d$, with the reciprocal $r = 1/d$ computed once per ray (the
# article's `rD`), the slab test of stage 1 per axis $k$:
#
# $$t_{1,k} = (b_{\min,k} - o_k)\,r_k, \qquad t_{2,k} = (b_{\max,k} - o_k)\,r_k,$$
#
# $$t_\text{near} = \max_k \min(t_{1,k}, t_{2,k}), \qquad
#   t_\text{far} = \min_k \max(t_{1,k}, t_{2,k}),$$
#
# and the ray enters the box, nearer than the best box so far, when
# $t_\text{far} \ge t_\text{near}$, $t_\text{near} < t_\text{best}$ and $t_\text{far} > 0$;
# then that box becomes the best, and $t_\text{best} = t_\text{near}$.
#
# Write the kernel `nearest_box`: thread `ray = wp.tid()` loops over all boxes and writes the
# entry distance of the nearest box it enters to `t_entry[ray]` and that box's index to
# `box_id[ray]` (`wp.inf` and -1 where it enters none). The check launches it on 1,024 rays
# among 24 overlapping boxes (rays parallel to an axis among them) on warp's device here, and
# compares with bvhlab's slab test.

# %%
import kernel_solutions
import warp as wp
from checks import kernel_device, launch_nearest_box, nearest_box_numpy
from matplotlib.colors import ListedColormap

print(f"warp {wp.__version__}; the kernels of this notebook run on: {kernel_device()}")
if kernel_device() == "cpu":
    print("no CUDA device here: warp compiles each kernel for the CPU instead (same source)")


@wp.kernel
def nearest_box(
    origins: wp.array(dtype=wp.vec3),
    directions: wp.array(dtype=wp.vec3),
    box_min: wp.array(dtype=wp.vec3),
    box_max: wp.array(dtype=wp.vec3),
    t_entry: wp.array(dtype=wp.float32),
    box_id: wp.array(dtype=wp.int32),
):
    ray = wp.tid()  # noqa: F841 (the stub does not use it yet)
    # your code here: the loop over the boxes, then t_entry[ray] = ..., box_id[ray] = ...


check("nearest_box", nearest_box)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(kernel_solutions.nearest_box.func)

# %%
check("nearest_box", kernel_solutions.nearest_box)

# %% [markdown]
# ### The kernel on the article's scene
#
# Part 9a's scene is part 7's: sixteen teapots (`teapot.obj`) on a $4 \times 4$ grid, each at
# scale 3 and turned its own way. Its TLAS has one leaf box per teapot, so the kernel's boxes
# are the 16 instance world boxes, and its rays one per pixel of the camera. Below: which box
# each pixel's ray enters first, and at what distance, beside the same answer from bvhlab's
# numpy slab test. (Your kernel where the check above passes, else the reference.)

# %%
from bvhlab import tlas
from bvhlab.core import shapes
from bvhlab.core.instances import Instances, rotation, scaling

teapot = helpers.series_mesh("teapot", fallback=shapes.torus)
k = np.arange(16)
placed = rotation([0.0, 1.0, 0.0], 0.4 * k) @ scaling([3.0] * 3)
size = 3.0 * float(np.abs(teapot.bounds).max())
placed[:, :3, 3] = np.stack([(k % 4 - 1.5), np.zeros(16), (k // 4 - 1.5)], 1) * 2.4 * size
teapots = Instances.of(binned.build(teapot), placed)
box_lo, box_hi = teapots.world_bounds[:, 0], teapots.world_bounds[:, 1]
SW, SH = 320, 200
grid_rays = bvhlab.Rays.camera((0.0, 6.0 * size, 12.0 * size), (0.0, 0.0, 0.0), SW, SH, 32.0)
kernel = nearest_box if check("nearest_box", nearest_box).ok else kernel_solutions.nearest_box
launch_nearest_box(kernel, grid_rays.origins[:1], grid_rays.directions[:1], box_lo, box_hi)
start = time.perf_counter()  # timed after a first launch: compiling is not running
t_kernel, box_kernel = launch_nearest_box(
    kernel, grid_rays.origins, grid_rays.directions, box_lo, box_hi
)
kernel_ms = 1e3 * (time.perf_counter() - start)
t_numpy, box_numpy = nearest_box_numpy(grid_rays.origins, grid_rays.directions, box_lo, box_hi)
fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
ids = np.ma.masked_less(box_kernel.reshape(SH, SW), 0)
sixteen = ListedColormap(plt.cm.tab20.colors[:16]).with_extremes(bad="white")
im = axes[0].imshow(ids, cmap=sixteen, vmin=-0.5, vmax=15.5, interpolation="nearest")
fig.colorbar(im, ax=axes[0], ticks=range(16), label="box id (the teapot instance)")
depth = np.ma.masked_invalid(np.where(box_kernel >= 0, t_kernel, np.nan).reshape(SH, SW))
im = axes[1].imshow(depth, cmap="viridis")
fig.colorbar(im, ax=axes[1], label="t_entry (world units)")
axes[0].set_title("nearest box entered (white: none)")
axes[1].set_title("where it enters it")
for ax in axes:
    ax.set(xlabel="pixel x", ylabel="pixel y")
plt.show()
agree = (box_kernel == box_numpy) & np.isclose(t_kernel, t_numpy, rtol=1e-5)
print(
    f"{agree.sum():,} of {len(grid_rays):,} rays: the same box and distance as numpy; "
    f"{(box_kernel >= 0).mean():.0%} of the rays enter a box; the launch took {kernel_ms:.1f} "
    f"ms on {kernel_device()} ({len(grid_rays) * 16 / kernel_ms / 1e3:.0f} M slab tests a second)"
)

# %% [markdown]
# The boxes overlap on screen where teapots stand behind one another, and there each pixel
# shows the nearer one: the loop kept the smallest $t_\text{near}$, not the last box that
# passed. A box is far larger than its teapot (its corners are empty space), which is why a
# TLAS leaf is only a first filter: the ray then moves into the instance's object space and
# traverses its BLAS (notebook 5).
#
# ### The whole frame, as part 9a does it
#
# Part 9a rebuilds the TLAS on the CPU every frame, copies it to the device, and traces every
# pixel there: TLAS, then per instance its BLAS, then the triangles. bvhlab's kernels do the
# same for this scene (`trace` with `backend="warp-cuda"` where there is a GPU, else
# `"warp-cpu"`); the numbers the article gives, and bvhlab's here:

# %%
backend = "warp-cuda" if cuda_available() else "warp-cpu"
build_ms = 1e3 * min(tlas.build(teapots).build_seconds for _ in range(3))
grid_top = tlas.build(teapots)
trace(grid_top, grid_rays, backend=backend)  # compile and upload first: then time a frame
start = time.perf_counter()
grid_hits = trace(grid_top, grid_rays, backend=backend)
trace_ms = 1e3 * (time.perf_counter() - start)
helpers.table(
    [
        {"": "instances", "part 9a": "16 teapots", "bvhlab here": f"{len(teapots)}"},
        {"": "triangles a teapot", "part 9a": "1,024", "bvhlab here": f"{len(teapot):,}"},
        {"": "rays a frame", "part 9a": "640 x 640", "bvhlab here": f"{SW} x {SH}"},
        {
            "": "TLAS build, on the CPU",
            "part 9a": "every frame",
            "bvhlab here": f"{build_ms:.1f} ms",
        },
        {"": "GPU stack", "part 9a": "32 entries", "bvhlab here": f"{MAX_TREE_DEPTH} entries"},
        {
            "": "trace a frame",
            "part 9a": "not given",
            "bvhlab here": f"{trace_ms:.0f} ms on {backend}",
        },
    ]
)

# %%
depth = np.where(grid_hits.hit, grid_hits.t, np.nan).reshape(SH, SW)
fig, ax = plt.subplots(figsize=(6.5, 4.2))
im = ax.imshow(np.ma.masked_invalid(depth), cmap="viridis")
fig.colorbar(im, ax=ax, label="hit distance t")
ax.set(xlabel="pixel x", ylabel="pixel y", title=f"the 16 teapots traced on {backend}")
plt.show()
print(
    f"{grid_hits.hit.mean():.0%} of the rays hit a teapot, against {(box_kernel >= 0).mean():.0%} "
    f"that enter an instance box; every hit lies in a box the ray enters: "
    f"{bool((box_kernel[grid_hits.hit] >= 0).all())}"
)

# %% [markdown]
# ## The kernel, and how to compare its answers
#
# bvhlab's warp kernels (`bvhlab.kernels.traverse`) are this loop, ordered, one thread per ray.
# Here they trace the armadillo on the GPU where there is one (`warp-cuda`), otherwise on warp's
# CPU backend, which compiles the same kernel for the CPU's cores.

# %%
backend = "warp-cuda" if cuda_available() else "warp-cpu"
if backend == "warp-cpu":
    print("no CUDA device here: the kernel runs on warp-cpu (same kernel, compiled for the CPU)")
W = H = 128
rays = bvhlab.Rays.looking_at(armadillo.bounds, W, H)
fast = trace(tree, rays, backend=backend, counters=True)
reference = traverse.intersect(tree, rays, counters=True)
sample = np.arange(0, len(rays), 37)  # the float64 oracle tests every triangle: a sample
_, t_oracle = oracle.intersect_brute(
    armadillo, bvhlab.Rays(rays.origins[sample], rays.directions[sample])
)
helpers.table(
    [
        {
            "backend": name,
            "rays": len(rays),
            "hits": int(h.hit.sum()),
            f"agree with the oracle ({len(sample)} rays)": f"{oracle.agreement(h.t[sample], t_oracle).mean():.2%}",
            "t bit-equal to numpy": bool(np.array_equal(h.t, reference.t)),
        }
        for name, h in ((backend, fast), ("numpy", reference))
    ]
)

# %% [markdown]
# Compare hits **by distance**, with `oracle.agreement` (equal within a relative $10^{-4}$, both
# misses count as agreeing), never with `np.array_equal`. On the CPU the kernel and numpy may
# happen to agree to the last bit (the last column), but on a GPU they do not: CUDA compiles
# $a \cdot b + c$ into one **fused multiply-add**, rounded once instead of twice, so the slab
# and triangle tests differ from numpy's in the last bits of $t$. Both are right to float32
# precision; only the comparison with a tolerance says so on every device. (Likewise, two
# triangles hit at the same distance, on a shared edge, may be reported either way: compare
# $t$, not the triangle id.)
#
# ## Divergence, measured
#
# The kernel counts the nodes each ray visits (`counters=True`). On the left, that count per
# pixel; on the right, the efficiency $E$ of each warp, with warps made of $8 \times 4$ pixel
# tiles as a renderer would assign them.

# %%
visits = fast.nodes_visited.reshape(H, W).astype(float)
tiles = visits.reshape(H // 4, 4, W // 8, 8).transpose(0, 2, 1, 3).reshape(H // 4, W // 8, 32)
busy = tiles.max(axis=2) > 0
efficiency = np.where(busy, tiles.mean(axis=2) / np.maximum(tiles.max(axis=2), 1), np.nan)
show(visits, "nodes visited per ray", linear=False, colorbar="nodes", cmap="viridis", width=5)
show(
    np.kron(efficiency, np.ones((4, 8))),
    "warp efficiency E (8x4 tiles)",
    linear=False,
    colorbar="E = mean / max",
    cmap="viridis",
    width=5,
    vmax=1,
)
tile_hits = fast.hit.reshape(H // 4, 4, W // 8, 8).transpose(0, 2, 1, 3).reshape(H // 4, W // 8, 32)
hits_per_tile = tile_hits.sum(axis=2)
for where, name in (
    (busy & (hits_per_tile > 0) & (hits_per_tile < 32), "straddle the silhouette (some rays hit)"),
    (busy & (hits_per_tile == 32), "lie inside the body (every ray hits)"),
    (busy & (hits_per_tile == 0), "lie in the background (every ray misses)"),
):
    low, high = np.percentile(efficiency[where], [25, 75])
    print(
        f"{where.sum():4d} tiles {name}: the middle half have E from {low:.2f} to {high:.2f},"
        f" {np.mean(efficiency[where] == 1):.0%} have E = 1"
    )

# %% [markdown]
# The visits are highest along the silhouette, where rays graze the surface and pass through
# many boxes before they hit or leave; a tile that straddles the silhouette mixes rays that hit
# early with rays that search long and miss, and its efficiency is the lowest (the lines under
# the figures give the range of each kind of tile). Tiles far out in the background have
# $E = 1$: their rays all enter the same few boxes at the top of the tree and leave (the blank
# tiles at the bottom right miss even the root box); background tiles near the body hold rays
# that search deeper boxes before they miss, and drop lower. Tiles inside the body sit in
# between: the rays hit nearby triangles, but through boxes of different depth. Now the same count of rays arranged three ways: coherent tiles, the same
# primary rays in random order (each warp a random set of pixels), and random rays from random
# points in random directions, like the bounces of a path tracer.

# %%
rng = np.random.default_rng(9)
tile_order = np.arange(W * H).reshape(H // 4, 4, W // 8, 8).transpose(0, 2, 1, 3).reshape(-1)
incoherent = bvhlab.Rays.random(armadillo.bounds, W * H, seed=9)
random_visits = trace(tree, incoherent, backend=backend, counters=True).nodes_visited
arrangements = {
    "primary, 8x4 tiles": fast.nodes_visited[tile_order],
    "primary, shuffled": rng.permutation(fast.nodes_visited),
    "random rays": random_visits,
}
mean_efficiency = {}
fig, ax = plt.subplots(figsize=(7, 3.8))
for name, v in arrangements.items():
    per_warp = v.reshape(-1, 32).astype(float)
    top = per_warp.max(axis=1)
    e = per_warp[top > 0].mean(axis=1) / top[top > 0]
    mean_efficiency[name] = e.mean()
    ax.hist(
        e,
        bins=np.linspace(0, 1, 41),
        histtype="step",
        lw=2,
        label=f"{name}: mean E = {e.mean():.2f}",
    )
ax.set(xlabel="warp efficiency E", ylabel="warps", title="divergence: 32 rays a warp")
ax.legend(loc="upper left")
plt.show()
tiled, shuffled, scattered = mean_efficiency.values()
print(
    f"mean E: {tiled:.2f} in tiles, {shuffled:.2f} shuffled ({shuffled / tiled:.2f} x the tiles'),"
    f" {scattered:.2f} for random rays"
)

# %% [markdown]
# Tiles of neighbouring pixels give the highest mean $E$ (the spike at 1 is the background).
# Shuffling the very same rays lowers it (the line under the histogram gives the means and
# their ratio): each warp now mixes background rays (a
# few visits) with silhouette rays (many), and waits for the worst. Random rays are incoherent by
# nature and worse still. On a GPU the lost share is time: a warp at $E = 0.5$ leaves half its
# lanes idle. This is why the series' kernels process pixels in tiles, and why GPU path tracers
# sort or regroup secondary rays.
#
# ## One ray's walk through memory
#
# Which bytes does a ray read? Here the node ids one ray visits (the numpy reference's
# ordered traversal, `traverse.visited_nodes`), as byte offsets in the node array, step by step.
# The grey bands are 64-byte cache lines: a node and its sibling share one.

# %%
centre = bvhlab.Rays(rays.origins[[H // 2 * W + W // 2]], rays.directions[[H // 2 * W + W // 2]])
path = traverse.visited_nodes(tree, centre)[0]
offset = path * NODE_DTYPE.itemsize
line = offset // 64
cached = np.array([line[k] in line[:k] for k in range(len(line))])  # a line this ray read before
fig, ax = plt.subplots(figsize=(9, 3.8))
ax.semilogy(np.arange(len(path)), offset + NODE_DTYPE.itemsize, "o-", ms=4, label="node read")
ax.semilogy(
    np.flatnonzero(cached),
    offset[cached] + NODE_DTYPE.itemsize,
    "s",
    color="tab:red",
    ms=9,
    mfc="none",
    label="in a 64-byte line this ray already read (its sibling's)",
)
ax.set(
    xlabel="step of the traversal",
    ylabel="byte offset + 32 in the node array",
    title=f"one ray: {len(path)} nodes, {len(path) * NODE_DTYPE.itemsize} bytes of a "
    f"{tree.nodes.nbytes // 1024} KiB node array",
)
ax.legend(loc="lower right")
plt.show()
print(f"{len(path)} nodes in {len(np.unique(line))} distinct 64-byte lines")

# %% [markdown]
# The walk starts at offset 0 (the root) and goes down one level a step, each level about
# twice as far into the array (the log scale makes these steps equal): bvhlab writes the tree
# level by level, so a level's nodes lie together and deeper ones further on. Consecutive reads
# are never near each other. Then the ray pops the stack, returning to far children it pushed
# on the way down, higher up the tree; those lie in the 64-byte line of the sibling it already
# read (red squares), which is the pair layout paying off: a cache would still hold that line.
# A wide BVH attacks the jumps themselves: one node holds 4 or 8 children's boxes, so a ray
# makes about half (or a third) as many dependent reads to reach a leaf (below).

# %%
if importlib.util.find_spec("bvhlab.wide") is None:
    print("bvhlab.wide (the wide layouts) is not in this version of bvhlab")
else:
    from bvhlab import wide

    compressed = wide.collapse(tree, "cwbvh")
    q_lo, q_hi = wide.decoded_boxes(compressed)  # the boxes as the kernel reads them
    deep = int(np.flatnonzero(compressed.node_depth == 3)[0])
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    for ax, k in zip(axes, (0, deep)):
        used = compressed.child_kind[k] > 0
        for c in np.flatnonzero(used):
            lo, hi = compressed.child_lo[k, c], compressed.child_hi[k, c]
            ax.add_patch(plt.Rectangle(lo[:2], *(hi - lo)[:2], fill=False, ec=f"C{c}", ls="--"))
            lo, hi = q_lo[k, c], q_hi[k, c]
            ax.add_patch(plt.Rectangle(lo[:2], *(hi - lo)[:2], fill=False, ec=f"C{c}", lw=1.5))
        lo, hi = q_lo[k][used].min(0), q_hi[k][used].max(0)
        pad = 0.05 * (hi - lo)
        ax.set(
            aspect="equal",
            xlim=(lo[0] - pad[0], hi[0] + pad[0]),
            xlabel="x",
            ylabel="y",
            ylim=(lo[1] - pad[1], hi[1] + pad[1]),
            title=f"wide node {k} (depth {compressed.node_depth[k]}): {used.sum()} children",
        )
    axes[0].plot([], [], "k--", label="exact child box")
    axes[0].plot([], [], "k-", label="8-bit quantized box (what the kernel reads)")
    # below the panels, where it hides no box edge
    axes[0].legend(loc="upper left", bbox_to_anchor=(0.0, -0.14), ncol=2, fontsize=8)
    plt.show()
    print(
        f"{len(compressed.nodes)} compressed nodes of {compressed.nodes.dtype.itemsize} bytes "
        f"({compressed.nodes.nbytes // 1024} KiB) for the {tree.node_count} binary nodes of "
        f"{NODE_DTYPE.itemsize} bytes ({tree.nodes.nbytes // 1024} KiB)"
    )

# %% [markdown]
# One compressed wide node (`bvhlab.wide`, the 8-wide layout of Ylitie et al. 2017) holds up
# to 8 child boxes in 80 bytes: each box is stored as 8-bit offsets on a grid spanning the
# node, rounded outwards, so the quantized boxes (solid) always contain the exact ones (dashed)
# and a ray can never miss a child it should enter; at worst it enters a little empty space.
# The tree shrinks to a fraction of the binary one, and each of a ray's dependent reads now
# tests 8 boxes at once.

# %% [markdown]
# ## Exercise: the efficiency of rows
#
# Some simple renderers give each warp 32 consecutive pixels of one row instead of a tile.
# With the per-ray counts `reference.nodes_visited` (the numpy traversal of the $128 \times 128$
# primary rays above, in row order), compute the mean over warps of $E$ for warps of 32
# consecutive rays, leaving out warps whose rays all miss ($\max_i v_i = 0$). Is it better or
# worse than the tiles' mean in the histogram?

# %%
answer = None  # the mean warp efficiency of rows of 32 pixels

check("warp_efficiency", answer)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.warp_efficiency)

# %%
check("warp_efficiency", solutions.warp_efficiency(reference.nodes_visited))

# %% [markdown]
# Rows are much worse than tiles on the same rays: a row of 32 pixels spans a quarter of the
# image's width, so far more rows than $8 \times 4$ tiles straddle the silhouette (a tile's
# edge is 24 pixels long, a row's 66), and each one that does waits for its slowest ray.
