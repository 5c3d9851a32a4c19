# %% [markdown]
# # 6. A TLAS over many instances: agglomerative clustering
#
# *After part 6 of "How to build a BVH". You will write the article's best-match loop and check
# that it finds the same tree as `bvhlab.tlas.agglomerate`, and pack the article's 32-byte TLAS
# node, two 16-bit child indices in one word; then measure what the loop costs, why
# bvhlab (and the PLOC kernels of `bvhlab.gpu_build`) search only a window of neighbours, and why
# the agglomerative tree comes out costlier than a binned SAH one. The scene is the article's:
# 256 armadillos (`armadillo.tri`, 30,000 triangles, at scale 0.2), each flying at its own speed
# and bouncing off the walls of the cube $[-3, 3]^3$, so the TLAS is rebuilt every frame.*
#
# Stage 5 put a hand-made top-level tree (TLAS) over two instances. With hundreds of moving
# instances, the TLAS must be built by program, and rebuilt every frame, since the instances'
# world boxes move. The BLASes stay as they are; only the top changes, and its input is tiny:
# one box per instance, not one per triangle.
#
# ## Bottom-up: the best-match loop
#
# The builders of stages 1 to 3 work top-down, splitting a node in two. Article 6 goes the other
# way, after Walter et al. (2008): start with every instance box as a cluster of its own, and
# repeatedly merge two clusters into one, until one is left (the root). Which two? For a
# cluster $A$, its **best match** is the cluster whose union with $A$ has the least surface area,
#
# $$\operatorname{best}(A) = \arg\min_{B \neq A} \; \operatorname{area}\bigl(\beta(A) \cup \beta(B)\bigr),$$
#
# and two clusters are merged when they are each other's best match. The article walks a chain
# of best matches until it finds such a pair:
#
# ```
# A = any cluster;  B = best(A)
# while more than one cluster is left:
#     C = best(B)
#     if C == A:   merge A and B into a new cluster N;  A = N;  B = best(A)
#     else:        A = B;  B = C          # B prefers C: follow the chain
# ```
#
# The chain always ends: along it the union areas never grow, so it cannot cycle through more
# than two clusters. Each `best` call scans all $k$ clusters still left, $O(k)$ area
# evaluations. There are $N - 1$ merges; with a short chain between merges the build costs
# $\sum_k O(k) = O(N^2)$, and where chains grow long (up to $k$ steps) it approaches $O(N^3)$.
# For 256 instances that is tens of thousands of area evaluations a frame; for the 11,042
# dragons of notebook 10 it is hopeless.
#
# Why is this a good tree at all? The SAH of stage 2 weighs every node by its area, and the loop
# keeps the area of every new node as small as it can be at the moment of merging: the same
# idea as the SAH, applied greedily from the leaves up.

# %%
import time

import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import WINDOWS_06, check
from helpers import show_source
from IPython.display import display

from bvhlab import binned, build, gpu_build, tlas

armadillo = helpers.series_mesh("armadillo", fallback="spiky:30000")
blas = binned.build(armadillo)
world = helpers.article6_world(blas, time=0.5)  # 256 instances at scale 0.2, bouncing
lo = world.world_bounds[:, 0].astype(np.float32)
hi = world.world_bounds[:, 1].astype(np.float32)
print(
    f"{len(world)} instances of the {len(blas.mesh):,}-triangle {armadillo.name}; "
    f"world box {lo.min(0).round(1)} .. {hi.max(0).round(1)}"
)
# the article rebuilds the TLAS every frame and prints its build time: here are bvhlab's
for method in ("agglomerative", "binned"):
    seconds = min(tlas.build(world, method).build_seconds for _ in range(3))
    print(f"tlas build ({method}): {1e3 * seconds:.2f} ms")
start = time.perf_counter()
solutions.best_match_loop(lo, hi)
print(f"the article's best-match loop in Python: {1e3 * (time.perf_counter() - start):.0f} ms")

# %% [markdown]
# ### Your turn: the best-match loop
#
# Write `best_match_loop(lo, hi)` for boxes `lo`, `hi` of shape $(P, 3)$. Number the clusters as
# `tlas.agglomerate` does: the boxes are clusters $0 \ldots P-1$, the $k$-th merge makes cluster
# $P + k$, and you return four arrays over the $2P-1$ clusters: `left`, `right` (the two merged
# clusters, $-1$ for a box) and `box_lo`, `box_hi`. Keep a Python list of the clusters still
# active (a loop over merges is fine for a few hundred boxes); `bvhlab.core.bvh.box_area(lo, hi)`
# gives the half area of boxes. The check runs your loop on 48 random boxes and compares its
# clusters with bvhlab's.


# %%
def best_match_loop(lo, hi):
    """Article 6's agglomerative build: (left, right, box_lo, box_hi) over 2P - 1 clusters."""
    # your code here
    return None


check("best_match_loop", best_match_loop)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.best_match_loop)

# %%
check("best_match_loop", solutions.best_match_loop)

# %% [markdown]
# The check compares your tree with `tlas.agglomerate(lo, hi, window=P)`, which merges **every**
# mutual pair of a round at once instead of one pair at a time, and still finds the same
# clusters. That is no accident: if $A$ and $B$ are each other's best match, merging a different
# pair elsewhere cannot change that, because a union with a merged cluster $A' \cup B'$ is never
# smaller than with $A'$ alone. So mutual pairs can be merged in any order, or all together.
#
# ## What the loop costs
#
# Count the area evaluations of the article's loop as the number of boxes grows (random boxes),
# against bvhlab's rounds: each round sorts the clusters along a Morton curve (the
# space-filling order of stage 9's LBVH) and lets each one look only at its `WINDOW` = 8
# neighbours on either side, so a round costs $16k$ evaluations.

# %%
rng = np.random.default_rng(0)
sizes, article, windowed = [16, 32, 64, 128, 256, 512], [], []
for n in sizes:
    centre = rng.uniform(-10, 10, (n, 3)).astype(np.float32)
    half = rng.uniform(0.2, 1.0, (n, 3)).astype(np.float32)
    stats = {}
    solutions.best_match_loop(centre - half, centre + half, stats)
    article.append(stats["evaluations"])
    _, rounds = tlas.merge_rounds(centre - half, centre + half)
    left_after = n - np.cumsum([0] + [len(r) for r in rounds[:-1]])
    windowed.append(int((2 * np.minimum(tlas.WINDOW, left_after - 1) * left_after).sum()))
fig, ax = plt.subplots(figsize=(6.5, 4))
ax.loglog(sizes, article, "o-", label="article 6: best-match loop")
ax.loglog(sizes, windowed, "s-", label=f"bvhlab: rounds, window {tlas.WINDOW}")
s = np.array(sizes, float)
ax.loglog(s, article[0] * (s / s[0]) ** 2, "k--", lw=1, label=r"$\propto N^2$")
ax.loglog(s, article[0] * (s / s[0]) ** 3, "k:", lw=1, label=r"$\propto N^3$")
ax.set(xlabel="boxes N", ylabel="union areas evaluated", title="the cost of building a TLAS")
ax.set_xticks(sizes, [str(n) for n in sizes], minor=False)
ax.xaxis.set_minor_formatter(plt.NullFormatter())
ax.legend()
plt.show()
print(dict(zip(sizes, article)))
print(
    f"at {sizes[-1]} boxes: {article[-1]:,} union areas for the best-match loop, {windowed[-1]:,}"
    f" for the windowed rounds ({article[-1] / windowed[-1]:.0f} x fewer)"
)

# %% [markdown]
# The article's loop follows the $N^2$ line: on boxes scattered at random the chains between
# merges stay short, so the $N^3$ worst case does not show. bvhlab's windowed rounds grow linearly (times a $\log N$ for the
# sorts, not counted here), so at 512 boxes they already do far less work (the last line
# above). The price: a
# cluster's true best match may lie outside its window, so the windowed tree is a slightly
# different one. The GPU builders take the same road: **PLOC** (`gpu_build.ploc`,
# `gpu_build.tlas(method="ploc")`, Meister and Bittner 2018) is exactly this, one thread per
# cluster searching a radius of neighbours in Morton order, every mutual pair of a round
# merged in parallel; **LBVH** (`method="lbvh"`) skips the search and splits the Morton order
# at its highest differing bit.
#
# ## The merges, round by round
#
# Here are bvhlab's rounds on the article's scene, seen from above (x across, z up the page):
# in grey the 256 instance boxes, in red the clusters a round made, in blue the clusters of
# earlier rounds still waiting for a partner.

# %%
(left, right, box_lo, box_hi), rounds = tlas.merge_rounds(lo, hi)
made = np.full(len(left), -1)  # the round that made each cluster (-1: an instance box)
for r, ids in enumerate(rounds):
    made[ids] = r
used = np.full(len(left), len(rounds))  # the round that merged it into a parent
inner = np.flatnonzero(left >= 0)
used[left[inner]], used[right[inner]] = made[inner], made[inner]
show_rounds = [0, 2, 6, len(rounds) - 3]
fig, axes = plt.subplots(1, 4, figsize=(15, 4.2), sharey=True)
for ax, r in zip(axes, show_rounds):
    for b0, b1 in zip(lo, hi):
        ax.add_patch(
            plt.Rectangle(
                (b0[0], b0[2]), b1[0] - b0[0], b1[2] - b0[2], fill=False, ec="0.8", lw=0.5
            )
        )
    alive = np.flatnonzero((made < r) & (used > r) & (made >= 0))
    for ids, colour, width in ((alive, "tab:blue", 0.7), (rounds[r], "tab:red", 1.4)):
        for k in ids:
            ax.add_patch(
                plt.Rectangle(
                    (box_lo[k, 0], box_lo[k, 2]),
                    *(box_hi[k] - box_lo[k])[[0, 2]],
                    fill=False,
                    ec=colour,
                    lw=width,
                )
            )
    ax.set(
        aspect="equal",
        xlim=(lo[:, 0].min() - 1, hi[:, 0].max() + 1),
        ylim=(lo[:, 2].min() - 1, hi[:, 2].max() + 1),
        xlabel="x",
        title=f"round {r + 1}: {len(rounds[r])} merges (red)",
    )
axes[0].set_ylabel("z")
plt.show()
print(f"{len(rounds)} rounds; merges per round: {[len(r) for r in rounds]}")

# %% [markdown]
# What to see: a round merges only the pairs that are each other's best match within their
# windows, fewer than the 128 pairs 256 boxes could make (the line above counts the merges of
# every round: the first round pairs most boxes, as randomly placed instances mostly have one
# clear nearest neighbour); each later round merges fewer, until a few large regions are joined
# at the top. The number of rounds is close
# to the tree's depth, not to the 255 merges: that is what makes the method parallel.

# %% [markdown]
# ## The article's node: 32 bytes, two children in one word
#
# bvhlab stores a TLAS in the same 32-byte node as a BLAS (`aabb_min`, `left_first`,
# `aabb_max`, `tri_count`), and like every builder of stages 1 to 3 it keeps the two children
# of a node side by side: the right child is `left_first + 1`, so one index is enough. The
# article's best-match loop cannot do that cheaply: it writes a new node each time two clusters
# merge, and those two clusters were made at any earlier moment, anywhere in the array. So its
# node stores **both** children. To stay at 32 bytes (two 16-byte halves; two nodes to a 64-byte
# cache line), it packs them as the two 16-bit halves of one 32-bit word, `leftRight`:
#
# $$\texttt{leftRight} = \text{left} + 2^{16}\,\text{right}, \qquad
#   \text{left} = \texttt{leftRight} \mathbin{\&} \texttt{0xFFFF}, \qquad
#   \text{right} = \texttt{leftRight} \gg 16 .$$
#
# A leaf has `leftRight = 0` (node 0 is the root, never anyone's child, so no real pair packs
# to 0), and its last word, `BLAS`, says which instance it holds:
#
# | bytes | field | type | holds |
# |---|---|---|---|
# | 0-11 | `aabbMin` | 3 x float32 | the box's low corner |
# | 12-13 | `leftRight`, low half | uint16 | the left child (interior) |
# | 14-15 | `leftRight`, high half | uint16 | the right child (interior) |
# | 16-27 | `aabbMax` | 3 x float32 | the box's high corner |
# | 28-31 | `BLAS` | uint32 | the instance (leaf) |
#
# (x86, ARM and GPUs store a word lowest byte first, little-endian, so the left child is bytes
# 12-13.) The price of 16 bits: a child index is at most $2^{16} - 1 = 65{,}535$.
#
# ### Your turn: pack and unpack
#
# Write `pack_children(left, right)`, arrays of child indices to one `uint32` word each, and
# `unpack_children(left_right)`, the words back to `(left, right)`: numpy, one expression for
# the whole array (the shift `<<`, `>>` and the mask `&` work elementwise). The checks try
# 5,000 pairs over the whole 16-bit range.


# %%
def pack_children(left, right):
    """Two child indices per node (arrays of ints below 2**16) in one uint32 word each."""
    # your code here
    return None


def unpack_children(left_right):
    """The (left, right) child indices of packed uint32 words."""
    # your code here
    return None


display(check("pack_children", pack_children), check("unpack_children", unpack_children))

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.pack_children)
show_source(solutions.unpack_children)

# %%
display(
    check("pack_children", solutions.pack_children),
    check("unpack_children", solutions.unpack_children),
)

# %% [markdown]
# Now the TLAS of the article's scene (the 256 bouncing armadillos, the agglomerative build) in
# the article's layout, with your functions where their checks pass: each interior node gets
# `leftRight` = its two children, each leaf `leftRight = 0` and its instance; then unpacked
# again and compared with bvhlab's tree. Below, the 32 bytes of two of its nodes as they lie in
# memory: the root, the interior node with the largest child index, and a leaf.

# %%
pack = pack_children if check("pack_children", pack_children).ok else solutions.pack_children
unpack = (
    unpack_children if check("unpack_children", unpack_children).ok else solutions.unpack_children
)
top = tlas.build(world, "agglomerative")
article_nodes = solutions.to_article_nodes(top.nodes, top.inst_index, pack)
left_child, right_child, instance = solutions.from_article_nodes(article_nodes, unpack)
inner = (top.nodes["tri_count"] == 0) & (top.nodes["left_first"] > 0)
leaf = top.nodes["tri_count"] > 0
same = (
    np.array_equal(left_child[inner], top.nodes["left_first"][inner])
    and np.array_equal(right_child[inner], top.nodes["left_first"][inner] + 1)
    and np.array_equal(instance[leaf], top.inst_index[top.nodes["left_first"][leaf]])
)
print(
    f"{len(article_nodes)} nodes of {article_nodes.dtype.itemsize} bytes; unpacked, the same "
    f"children and instances as bvhlab's tree: {same}"
)
deep = int(np.flatnonzero(inner)[np.argmax(top.nodes["left_first"][inner])])
fields = [  # (first byte, last byte + 1, name, colour)
    (0, 12, "aabbMin", "tab:blue"),
    (12, 14, "left", "tab:orange"),
    (14, 16, "right", "tab:red"),
    (16, 28, "aabbMax", "tab:green"),
    (28, 32, "BLAS", "tab:purple"),
]
a_leaf = int(np.flatnonzero(leaf)[-1])
fig, axes = plt.subplots(3, 1, figsize=(13, 5.4))
for ax, node in zip(axes, (0, deep, a_leaf)):
    raw = article_nodes[node : node + 1].view(np.uint8)
    for first, end, name, colour in fields:
        for b in range(first, end):
            ax.add_patch(plt.Rectangle((b, 0), 1, 1, fc=colour, alpha=0.35, ec="k", lw=0.5))
            ax.text(b + 0.5, 0.5, f"{raw[b]:02x}", ha="center", va="center", family="monospace")
        value = {
            "aabbMin": np.round(article_nodes["aabb_min"][node], 2),
            "aabbMax": np.round(article_nodes["aabb_max"][node], 2),
            "left": left_child[node],
            "right": right_child[node],
            "BLAS": article_nodes["blas"][node],
        }[name]
        ax.text((first + end) / 2, -0.35, f"{name} = {value}", ha="center", va="center", fontsize=9)
    ax.set(xlim=(0, 32), ylim=(-0.7, 1.05), yticks=[], title=f"node {node}: bytes (hex)")
    ax.set_xticks(range(0, 33, 4))
    ax.set_xlabel("byte offset in the node")
fig.tight_layout()
plt.show()

# %% [markdown]
# In node 0 the children are small numbers, so only the low byte of each half is used; in
# the deeper node the left child needs both bytes of its half (read the two bytes backwards,
# high byte second, to get the number). The leaf's `leftRight` is 0 and its `BLAS` word names
# its instance. A box takes 24 of the 32 bytes; the packed word makes room for the instance id,
# which bvhlab's layout keeps in `inst_index` instead.
#
# What the 16 bits allow: child indices up to 65,535, so a node array of at most 65,536 nodes.
# The article's pool holds $2N$ nodes for $N$ instances, so that is 32,768 instances. Past it,
# the packing does not fail, it silently mixes the children up:

# %%
for instances in (256, 11_042, 40_000):
    nodes = 2 * instances
    print(
        f"{instances:>6,} instances: {nodes:>6,} nodes, largest child index {nodes - 1:,}: "
        + ("fits 16 bits" if nodes - 1 <= solutions.MAX_CHILD_INDEX else "does not fit")
    )
wrapped = solutions.unpack_children(solutions.pack_children(np.array([70_000]), np.array([3])))
print(f"pack(70,000, 3) unpacks as ({wrapped[0][0]:,}, {wrapped[1][0]:,})")
try:  # bvhlab's converter refuses such a tree instead
    solutions.to_article_nodes(np.zeros(80_000, top.nodes.dtype), top.inst_index)
except ValueError as err:
    print("to_article_nodes:", err)

# %% [markdown]
# ## The cost gap: agglomerative against binned SAH
#
# The agglomerative builders, PLOC and LBVH put exactly one instance in each leaf, so their
# trees have $2N = 512$ nodes (with the unused node 1). bvhlab's binned builder may stop
# splitting where the SAH says a leaf of a few instances is cheaper; to compare like with like
# the last row builds the binned tree with the traversal cost set to zero (the cost rule of
# article 3), where a split always pays and every leaf holds one instance.

# %%
rows = []
candidates = {
    "agglomerative, window 8": lambda: tlas.build(world, "agglomerative"),
    "agglomerative, all boxes": lambda: tlas.TLAS(
        world,
        *tlas.flatten(*tlas.agglomerate(lo, hi, window=len(lo))),
        tlas.prim_bits(world),
        "agglomerative",
        0.0,
    ),
    "PLOC (warp-cpu)": lambda: gpu_build.tlas(world, method="ploc"),
    "LBVH (warp-cpu)": lambda: gpu_build.tlas(world, method="lbvh"),
    "binned SAH (tlas.build)": lambda: tlas.build(world, "binned"),
    # the same binned builder with C_trav = 0 ("article3"): splitting always pays, so every
    # leaf holds one instance, as in the agglomerative trees
    "binned SAH, one instance a leaf": lambda: tlas.TLAS(
        world,
        *build.build_boxes(
            lo, hi, (lo + hi) / 2, lambda level: binned.choose_split(level, rule="article3")
        ),
        tlas.prim_bits(world),
        "binned",
        0.0,
    ),
}
for name, make in candidates.items():
    top = make()
    leaves = int((top.nodes["tri_count"] > 0).sum())
    rows.append(
        {
            "TLAS builder": name,
            "nodes": len(top.nodes),
            "leaves": leaves,
            "SAH cost": top.sah_cost(),
        }
    )
helpers.table(rows)

# %%
fig, ax = plt.subplots(figsize=(7, 3.2))
ax.barh([r["TLAS builder"] for r in rows], [r["SAH cost"] for r in rows], color="tab:blue")
ax.invert_yaxis()
ax.set(xlabel="SAH cost of the TLAS (lower is better)", title="256 armadillos, time 0.5")
for k, r in enumerate(rows):
    ax.text(r["SAH cost"], k, f" {r['SAH cost']:.2f}", va="center")
ax.set_xlim(0, 1.2 * max(r["SAH cost"] for r in rows))
plt.show()
by_name = {r["TLAS builder"]: r["SAH cost"] for r in rows}
cheapest = min(by_name, key=by_name.get)
print(
    f"cheapest: {cheapest}; agglomerative (window 8) costs "
    f"{100 * (by_name['agglomerative, window 8'] / by_name[cheapest] - 1):.1f}% more, "
    f"LBVH {100 * (by_name['LBVH (warp-cpu)'] / by_name[cheapest] - 1):.1f}% more"
)

# %% [markdown]
# What to see (the line under the figure gives the numbers): the binned SAH tree is the
# cheapest, and searching **all** boxes instead of a window does not close the gap.
# `tlas.build(world, "binned")` keeps some instances together (fewer leaves and nodes in the
# table), but that is worth little: the binned tree with one instance a leaf, the same 512 nodes
# as the agglomerative ones, costs almost the same. So the gap is not about leaf sizes: it is
# the heuristic. The best-match rule is greedy twice over. It makes every merge as small as it
# can be *now*, never asking whether a slightly larger pair would leave better pairs for later;
# and it never looks at the SAH itself, which weighs a node's area by what lies below it, while
# the top-down binned builder chooses each split by that weight. LBVH is the worst: its Morton
# splits ignore the boxes' sizes. So why do builders use agglomeration at all? Because it is
# fast and parallel (the windowed rounds, PLOC on the GPU), and the gap is the few percent printed above; the
# lesson is to **measure** the tree, not trust the name. (The "Warp CUDA warning" above only
# says that warp found no GPU here: the PLOC and LBVH kernels ran on warp-cpu, and build the
# same trees there.)
#
# ## Exercise: the cheapest window
#
# A wider window finds truer best matches. Does it find cheaper trees? Build the TLAS over
# `world` with `tlas.agglomerate(lo, hi, window=w)` for every `w` in `WINDOWS_06` (turn the
# result into nodes with `tlas.flatten` and into a `tlas.TLAS(world, nodes, index,
# tlas.prim_bits(world), "agglomerative", 0.0)` for its `sah_cost()`), and pass the window with
# the lowest SAH cost.

# %%
print("windows to try:", WINDOWS_06)
answer = None  # your window here

check("cheapest_window", answer)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
costs = {}
for w in WINDOWS_06:
    nodes, index = tlas.flatten(*tlas.agglomerate(lo, hi, window=w))
    costs[w] = tlas.TLAS(
        world, nodes, index, tlas.prim_bits(world), "agglomerative", 0.0
    ).sah_cost()
print({w: round(c, 3) for w, c in costs.items()})
show_source(solutions.cheapest_window)

# %%
check("cheapest_window", solutions.cheapest_window(costs))

# %% [markdown]
# The costs go up and down with the window: the widest window (the article's exact best
# matches) is not the cheapest. That is the greedy heuristic again: a "better" best match at one
# merge can leave worse pairs for the merges after it. Windows of 8 and 16 come close to the
# cheapest tree for a fraction of the search (the line below says how close), which is why
# bvhlab uses 8.

# %%
cheapest_cost = min(costs.values())
print(
    ", ".join(
        f"window {w}: {costs[w] / cheapest_cost - 1:.1%} above the cheapest tree"
        for w in (8, 16, max(costs))
    )
)
