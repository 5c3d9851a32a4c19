# %% [markdown]
# # 10. Massive instancing: a dragon of dragons
#
# *After part 9b/10 of "How to build a BVH". The scene is the series' own: `dragon.obj`
# (19,332 triangles, 11,042 vertices) with one small dragon at every vertex of the big one,
# 11,042 instances and 213 million instanced triangles, traced on the GPU where warp finds one
# (on warp's CPU backend otherwise: the cell says which). You will write the rule that splits
# the hit record's 32-bit `inst_prim` between instance and triangle, and see what the series'
# fixed split does to this very scene.*
#
# Instancing (notebooks 5 and 6) stores a mesh and its BLAS **once** and places it many times,
# each placement a transform and a world box. Part 9b pushes that to its limit: the TLAS is
# built once over 11,042 instances, and a ray first finds candidate instances in the TLAS,
# then moves into each one's object space and traverses the shared BLAS. The work per ray
# grows with the depth of the two trees, about $\log_2 I + \log_2 P$ steps for $I$ instances
# of $P$ triangles, not with the $I \cdot P$ triangles the picture shows.
#
# ## What instancing saves
#
# Flattened, the scene would be $I \cdot P = 11{,}042 \times 19{,}332 = 213{,}463{,}944$
# triangles: at 48 bytes a `Tri` that is about 10 GB before any BVH, more than most GPUs hold.
# Instanced, it is one 19,332-triangle BLAS plus, per instance, two $4 \times 4$ float
# matrices (the transform and its inverse) and a box, and a TLAS of $2I$ nodes:
#
# $$\text{memory} \approx P\,(48 + 64) + 2P \cdot 32 + I\,(2 \cdot 64 + 24) + 2I \cdot 32
#   \ \text{bytes}.$$
#
# ## The instance/primitive bit split
#
# The 16-byte hit record of part 7 has one 32-bit word for "which triangle of which instance".
# The series packs it as `inst << 20 | prim`: 20 low bits for the triangle (up to
# $2^{20} = 1{,}048{,}576$ per BLAS) and the 12 high bits for the instance, at most
# $2^{12} = 4{,}096$ instances. Part 9b has 11,042. The shift `inst << 20` in a 32-bit word
# keeps only the low 12 bits of the instance id, so instance $i$ is reported as
#
# $$i \bmod 4096 :$$
#
# dragon 5,000 is reported as dragon 904, and its shading uses dragon 904's transform and
# colour. bvhlab sizes the split to the scene instead (`tlas.prim_bits`): just enough low bits
# for the largest BLAS, $b = \lceil \log_2 P \rceil$, and the remaining $32 - b$ for the
# instance, provided
#
# $$I \le 2^{32 - b} \quad\text{and}\quad (I - 1)\,2^b + (P - 1) < 2^{32} - 1$$
#
# (the all-ones word is reserved for a miss). For the dragons, $b = 15$ (since
# $2^{14} < 19{,}332 \le 2^{15}$) leaves 17 bits, room for 131,072 instances.

# %%
import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check
from helpers import show, show_source

import bvhlab
from bvhlab import binned, shading, tlas
from bvhlab.backends.warp_trace import cuda_available
from bvhlab.core import shapes
from bvhlab.core.instances import Instances, rotation, scaling
from bvhlab.core.rays import HIT_DTYPE, Hits
from bvhlab.trace import trace

# without dragon.obj: a sphere with smooth normals stands in (the shading needs normals)
dragon = helpers.series_mesh("dragon", fallback=lambda: shapes.smooth_sphere(20_000))
blas = binned.build(dragon)
rng = np.random.default_rng(10)
count = len(dragon.vertices)
# one small dragon at each vertex of the big one, turned at random about y
matrices = rotation([0, 1, 0], rng.uniform(0, 2 * np.pi, count)) @ scaling([0.03] * 3)
matrices[:, :3, 3] = dragon.vertices
crowd = Instances.of(blas, matrices)
top = tlas.build(crowd)
flat_bytes = count * len(dragon) * HIT_DTYPE.itemsize * 3  # 48-byte Tri = 3 x 16 bytes
instanced_bytes = (
    dragon.tri.nbytes
    + dragon.tri_ex.nbytes
    + blas.nodes.nbytes
    + crowd.transforms.nbytes
    + crowd.inverses.nbytes
    + crowd.world_bounds.nbytes
    + top.nodes.nbytes
)
helpers.table(
    [
        {"": "instances", "bvhlab": f"{len(crowd):,}", "series (part 9b)": "11,042"},
        {"": "triangles per instance", "bvhlab": f"{len(dragon):,}", "series (part 9b)": "19,332"},
        {
            "": "instanced triangles",
            "bvhlab": f"{len(crowd) * len(dragon):,}",
            "series (part 9b)": "213,463,944",
        },
        {
            "": "primitive bits (tlas.prim_bits)",
            "bvhlab": top.prim_bits,
            "series (part 9b)": "20 (fixed)",
        },
        {
            "": "instance bits",
            "bvhlab": 32 - top.prim_bits,
            "series (part 9b)": "12 (fixed): 4,096 instances",
        },
        {
            "": "flattened Tri arrays",
            "bvhlab": f"{flat_bytes / 1e9:.1f} GB",
            "series (part 9b)": "-",
        },
        {
            "": "instanced scene + trees",
            "bvhlab": f"{instanced_bytes / 1e6:.1f} MB",
            "series (part 9b)": "-",
        },
        {
            "": "TLAS build",
            "bvhlab": f"{1e3 * top.build_seconds:.0f} ms",
            "series (part 9b)": "built once",
        },
    ]
)
matrix_bytes = crowd.transforms.nbytes + crowd.inverses.nbytes
print(
    f"instanced: {instanced_bytes / 1e6:.1f} MB ({matrix_bytes / instanced_bytes:.0%} of it the"
    f" instances' matrices), flattened: {flat_bytes / 1e9:.1f} GB, {flat_bytes / instanced_bytes:,.0f}"
    f" x as much; the TLAS over {len(crowd):,} boxes built in {1e3 * top.build_seconds:.0f} ms"
)

# %% [markdown]
# With `dragon.obj` the counts are the series' (11,042 instances, 213,463,944 instanced
# triangles, the article's numbers in the last column). The line under the table weighs the
# instanced scene against the flattened one and times the windowed agglomerative TLAS of
# notebook 6 over the instance boxes; the article's $O(N^2)$ loop would need on the order of
# $10^8$ area evaluations for 11,042 boxes.
#
# ### Your turn: the bit split
#
# Write `split_bits(n_instances, max_prims)`: the number of low bits for the triangle id (ids
# $0 \ldots P-1$ need `int(P - 1).bit_length()` bits, at least 1), raising `ValueError` where
# the instance ids do not fit the other bits or the largest packed word would reach the miss
# value `0xFFFFFFFF`. The check compares with `tlas.split_bits` on cases that fit and cases that
# do not.


# %%
def split_bits(n_instances, max_prims):
    """Low bits of inst_prim for the primitive id; ValueError when the instances do not fit."""
    # your code here
    return None


check("split_bits", split_bits)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.split_bits)

# %%
check("split_bits", solutions.split_bits)

# %% [markdown]
# ## The crowd, traced
#
# The TLAS and the shared BLAS go to warp's traversal kernels (`warp-cuda` where warp finds a
# GPU, else `warp-cpu`, the same kernels compiled for the CPU; the cell prints which), and
# `shading.Scene` gives every instance its own colour.

# %%
backend = "warp-cuda" if cuda_available() else "warp-cpu"
if backend == "warp-cpu":
    print("no CUDA device here: tracing on warp-cpu (the same kernels, compiled for the CPU)")
else:
    print(f"tracing on {backend}")
W, H = 480, 320
colours = plt.cm.turbo(np.arange(count) / count)[:, :3]  # colour by instance id: blue .. red
scene = shading.Scene(top, colours)
b = crowd.world_bounds
eye = np.array([0.0, 60.0, 230.0])
rays = bvhlab.Rays.camera(eye, (0.0, 45.0, 0.0), W, H, 40.0)
hits = trace(top, rays, backend=backend)
image = shading.shade_scene(scene, hits, rays, "textured").reshape(H, W, 3)
head = dragon.vertices[np.argmax(dragon.vertices[:, 0])]  # the dragon's snout, at max x
close = bvhlab.Rays.camera(
    head + np.array([-5.0, 6.0, 14.0]), head + np.array([-6.0, 0.0, 0.0]), 320, 320, 40.0
)
close_image = shading.shade_scene(scene, trace(top, close, backend=backend), close, "textured")
show(
    [image, close_image.reshape(320, 320, 3)],
    [
        f"{count:,} dragons of {len(dragon):,} triangles ({backend}, sRGB)",
        "close up near the snout: single dragons",
    ],
    width=6.5,
)
fig, key = plt.subplots(figsize=(9, 0.55))
fig.colorbar(
    plt.cm.ScalarMappable(plt.Normalize(0, count - 1), plt.cm.turbo),
    cax=key,
    orientation="horizontal",
    label="colour key: instance id (the dragon's vertex in dragon.obj)",
)
plt.show()
print(
    f"{hits.hit.mean():.0%} of {len(rays):,} rays hit; {np.unique(hits.inst[hits.hit]).size:,} "
    "different dragons seen"
)

# %% [markdown]
# Every speck of the big dragon is a small dragon of its own, turned its own way, coloured by
# its instance id from blue (the first vertex of `dragon.obj`) to red (the last); the close-up
# shows single dragons. The colours come in patches: the file lists its vertices roughly region
# by region, so neighbouring dragons have nearby ids (the key under the pictures maps colour to
# id). The rays do not see all the instanced triangles of the table: each one walks down the
# TLAS, enters the few instances whose world boxes it crosses, and walks their BLAS in object
# space.
#
# ## The series' 12-bit field on this scene
#
# Now pack the same hits as the series does, `inst << 20 | prim` in a 32-bit word, and read them
# back.

# %%
inst, prim = hits.inst[hits.hit], hits.prim[hits.hit]
series_word = ((inst.astype(np.uint64) << 20) | prim.astype(np.uint64)) & 0xFFFFFFFF
record = hits.record.copy()
record["inst_prim"][hits.hit] = series_word.astype(np.uint32)
series_hits = Hits(record, prim_bits=20)
wrong = series_hits.inst[hits.hit] != inst
print(
    f"{wrong.mean():.0%} of the hit pixels name the wrong dragon; the triangle ids survive: "
    f"{bool(np.array_equal(series_hits.prim[hits.hit], prim))}"
)
wrong_image = shading.shade_scene(scene, series_hits, rays, "textured").reshape(H, W, 3)
show(
    [image, wrong_image],
    [f"instance ids in {32 - top.prim_bits} bits (bvhlab)", "in 12 bits (the series' split)"],
    width=6.5,
)

# %%
ids = np.arange(count)
fig, ax = plt.subplots(figsize=(8, 3.4))
ax.plot(ids, ids, color="tab:blue", label=f"bvhlab: {top.prim_bits} + {32 - top.prim_bits} bits")
ax.plot(ids, ids % 4096, color="tab:red", label="series: 20 + 12 bits, i mod 4096")
ax.axhline(4095, color="grey", ls=":", lw=1)
ax.set(
    xlabel="instance id",
    ylabel="instance id read back",
    title="the instance field wraps past 4,095",
)
ax.legend()
plt.show()

# %% [markdown]
# With the series' split, the hit pixels of every dragon from 4,096 on (the warm colours) report
# the wrong instance (their share is printed above). The geometry is right, since
# traversal never reads the packed word, only the shading after it: the wrong dragon's colour,
# and its transform for the normal, so the lighting of those dragons comes from another
# dragon's orientation. In the right-hand picture the red and yellow parts of the body turn
# into the blues and greens of the first 4,096 dragons. This is the "code-reading hazard" of
# the series' part 9b, in a picture: nothing crashes, the image is just wrong. bvhlab sizes
# the split to fit, or raises a `ValueError` when the scene cannot fit 32 bits at all.
#
# ## Exercise: how many dragons fit?
#
# With bvhlab's split, what is the largest number of instances of a 19,332-triangle dragon whose
# hit records still fit the 32-bit word? Find it with `tlas.split_bits` (or your own), by
# trying counts (a bisection is quick), and pass it.

# %%
answer = None  # the largest instance count

check("most_dragons", answer)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.most_instances)

# %%
check("most_dragons", solutions.most_instances(tlas.split_bits, len(dragon)))
