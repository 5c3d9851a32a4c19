# %% [markdown]
# # 5. Instances: one BVH, placed many times
#
# *After part 5 of "How to build a BVH". You will move rays into an instance's own space and
# check that tracing them through the untouched BVH gives the same hits as bvhlab's instanced
# traversal; the exercise computes an instance's world box. The scene is the article's: two
# armadillos (`armadillo.tri`, 30,000 triangles), one of them turned.*
#
# Stage 4 moved vertices. Most motion in a scene is simpler: a whole object moves, turns or
# scales, rigidly, like a car driving by or a door swinging. Its triangles keep their shape
# relative to each other; only the object's placement changes. Refitting or rebuilding its
# BVH every frame would be wasted work, and a scene with a hundred copies of one tree would
# store a hundred copies of its triangles.
#
# **Instancing** keeps one BVH per mesh (a *bottom-level* BVH, BLAS) in the mesh's own
# coordinates, its *object space*, and describes each placement by a 4×4 affine matrix $M$
# that maps object space to the world: a point $x$ of the mesh sits in the world at $M
# \binom{x}{1}$. To trace, we do not move the triangles to the world; we move the **ray** into
# object space, where the BVH already is.
#
# ## The inverse-transformed ray
#
# A world ray is $p(t) = o + t\,d$. The object-space point that lands at $p(t)$ is
# $M^{-1}\binom{p(t)}{1}$, and since $M^{-1}$ is affine (linear part $L$, translation $b$),
#
# $$M^{-1} \binom{o + t\,d}{1} = \underbrace{L\,o + b}_{o'} + t\,\underbrace{L\,d}_{d'},$$
#
# so in object space the ray is $o' + t\,d'$ with
#
# $$o' = M^{-1} \binom{o}{1}, \qquad d' = M^{-1} \binom{d}{0}.$$
#
# A point takes the whole inverse (the fourth component 1 brings in the translation); a
# direction takes only the $3\times3$ part (its 0 drops it). The same $t$ appears on both sides:
# the object-space hit at $t$ is the world hit at $t$. That is why article 5 does **not**
# renormalise $d'$: if it did, $t$ would be measured in object-space units, different for every
# instance (a scaled instance stretches them), and hits of different instances could not be
# compared. Unnormalised, the BLAS returns world distances directly, even under non-uniform
# scale or mirroring. The slab test needs $1/d'$, recomputed from $d'$ once per ray and instance.

# %%
import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check
from helpers import show, show_source

import bvhlab
from bvhlab import binned, oracle, tlas, traverse
from bvhlab.core.bvh import box_area
from bvhlab.core.instances import Instances, rotation, translation

armadillo = helpers.series_mesh("armadillo", fallback="spiky:30000")
blas = binned.build(armadillo)
lo, hi = blas.nodes["aabb_min"][0], blas.nodes["aabb_max"][0]
print(
    f"{armadillo.name}: {len(armadillo)} triangles, BLAS of {blas.node_count} nodes, "
    f"root box {lo.round(2)} .. {hi.round(2)}"
)

# %% [markdown]
# The picture shows one ray in both spaces, in 2D (the $x$-$y$ plane): on the left the world,
# with an instance turned by 35° and stretched, its object box (the BLAS root box, carried along
# by $M$) and the ray; on the right object space, with the root box and the ray moved by
# $M^{-1}$. The dots mark the same three values of $t$ on both rays: they sit at the same places
# relative to the box.


# %%
def planar(angle, sx=1.0, sy=1.0, shift=(0.0, 0.0)):
    """A 3x3 homogeneous 2D transform: scale, then turn by `angle` degrees, then shift."""
    a = np.radians(angle)
    turn = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    return np.array([[1, 0, shift[0]], [0, 1, shift[1]], [0, 0, 1]]) @ turn @ np.diag([sx, sy, 1])


M2 = planar(35, 1.6, 0.8, (1.0, 0.5))
box2 = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], float)
world_box2 = (M2 @ np.c_[box2, np.ones(5)].T).T[:, :2]
o2, d2 = np.array([-2.5, -1.8]), np.array([1.0, 0.65])
inv2 = np.linalg.inv(M2)
o2_obj, d2_obj = (inv2 @ [*o2, 1])[:2], (inv2 @ [*d2, 0])[:2]
ts = np.array([1.5, 3.0, 4.5])
fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4.5))
left.plot(*world_box2.T, "k-", label="object box, placed by M")
aabb = np.array([world_box2.min(0), world_box2.max(0)])
left.add_patch(
    plt.Rectangle(
        aabb[0],
        *(aabb[1] - aabb[0]),
        fill=False,
        ls="--",
        ec="tab:blue",
        label="its axis-aligned world box",
    )
)
for ax, o, d, title in ((left, o2, d2, "world space"), (right, o2_obj, d2_obj, "object space")):
    line = o + np.outer(np.linspace(0, 6, 2), d)
    ax.plot(*line.T, "r-", lw=1)
    ax.plot(*(o + np.outer(ts, d)).T, "ro", ms=5)
    for t in ts:
        ax.annotate(f"t={t}", o + t * d, xytext=(4, -12), textcoords="offset points", fontsize=8)
    ax.set(aspect="equal", title=title, xlabel="x", ylabel="y")
right.plot(*box2.T, "k-", label="BLAS root box")
left.legend(fontsize=8, loc="upper left")
right.legend(fontsize=8, loc="upper left")
plt.show()
print(
    f"|d| = {np.linalg.norm(d2):.3f} in the world, |d'| = {np.linalg.norm(d2_obj):.3f} in object space"
)

# %% [markdown]
# The direction's length changed ($d'$ is not a unit vector) and that is the point: the dots at
# $t = 1.5, 3, 4.5$ are spaced differently in the two pictures, but each lies at the same place
# relative to the box, so a hit found at $t$ on the right is the world hit at $t$ on the left.
#
# ### Your turn: move rays into object space
#
# Write `to_object(origins, directions, inverse)`: `origins` and `directions` $(N, 3)$ float64,
# `inverse` the $4\times4$ matrix $M^{-1}$. Return `(origins', directions')`. Rows are vectors,
# so $L\,o$ for every row is `origins @ L.T`. The check uses an instance that is turned, shifted,
# stretched and mirrored, and compares with `bvhlab.core.instances.to_object_space`; then we
# trace your rays through the untouched BLAS.


# %%
def to_object(origins, directions, inverse):
    """World rays (N, 3) + (N, 3) to an instance's object space; `inverse` is (4, 4)."""
    # your code here
    return None


check("to_object", to_object)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.to_object)

# %%
check("to_object", solutions.to_object)

# %% [markdown]
# ## The article's scene
#
# Article 5 places two armadillos side by side and turns one of them. The top of the structure
# is a tiny tree over the two instances, the *top-level* BVH (TLAS): here `tlas.build`, which
# stage 6 explains; article 5 wrote its three nodes by hand. For every ray the TLAS yields the
# instances whose world boxes it hits, nearest first; each candidate gets the ray moved into its
# object space and traced through the BLAS with $t_{\max}$ set to the closest hit so far.

# %%
size = 0.7 * float(np.max(hi - lo))
transforms = np.stack(
    [translation([-size, 0, 0]), translation([size, 0, 0]) @ rotation([0, 1, 0], np.radians(120))]
)
scene = Instances.of(blas, transforms)
top = tlas.build(scene)
bounds = np.stack([scene.world_bounds[:, 0].min(0), scene.world_bounds[:, 1].max(0)])
width, height = 200, 125
rays = bvhlab.Rays.looking_at(bounds, width, height, direction=(0.0, 0.25, 1.0))
hits = tlas.intersect(top, rays, threads=None)

# the same rays, moved by hand into the second instance's space and traced through the BLAS
o_obj, d_obj = solutions.to_object(
    rays.origins.astype(np.float64), rays.directions.astype(np.float64), scene.inverses[1]
)
mine = traverse.intersect(blas, bvhlab.Rays(o_obj, d_obj))
second = hits.hit & (hits.inst == 1)
print(
    f"rays whose closest hit is instance 1: {second.sum()}; by hand, same triangle on "
    f"{np.mean(mine.prim[second] == hits.prim[second]):.1%} of them, "
    f"largest |t difference| {np.abs(mine.t[second] - hits.t[second]).max():.2e}"
)

# shade by the angle between the ray and the triangle's normal, turned into the world (stage 7)
tri = armadillo.tri[np.maximum(hits.prim, 0)]
n_obj = np.cross(tri["vertex1"] - tri["vertex0"], tri["vertex2"] - tri["vertex0"]).astype(
    np.float64
)
n_world = np.einsum("iba,ib->ia", scene.inverses[np.maximum(hits.inst, 0), :3, :3], n_obj)  # M^-T n
n_world /= np.maximum(np.linalg.norm(n_world, axis=1, keepdims=True), 1e-30)
cosine = np.abs(np.einsum("ij,ij->i", n_world, rays.directions))
tint = np.array([[0.9, 0.55, 0.3], [0.35, 0.6, 0.9]])[np.maximum(hits.inst, 0)]
picture = np.where(hits.hit[:, None], (0.1 + 0.9 * cosine)[:, None] * tint, 0.02)
show(
    picture.reshape(height, width, 3),
    "two instances of one BLAS (orange: instance 0; blue: 1, turned 120°)",
    width=8,
)

# %% [markdown]
# Both armadillos are the same 30,000 triangles and the same tree; only the matrices differ.
# Rays moved by your `to_object` and traced through the untouched BLAS hit the same triangles at
# the same $t$ as bvhlab's instanced traversal, to the last bit (the printed line: the library
# moves rays in float64 and traces them in float32, exactly as you did). The oracle
# checks a sample of the rays against all 60,000 triangles moved into the world (brute force
# in float64 is slow: 300 rays here):

# %%
sample = np.random.default_rng(1).choice(len(rays), 300, replace=False)
_, t_ref = oracle.intersect_brute(scene.flatten(), rays[sample])
agree = oracle.agreement(tlas.intersect(top, rays[sample]), t_ref)
print(
    f"agreement with the float64 brute force: {agree.mean():.2%} of {len(sample)} rays "
    f"({int(np.isfinite(t_ref).sum())} of them hit)"
)

# %% [markdown]
# ### Your turn: traverse the TLAS
#
# Write `trace_tlas(top, origin, direction)` for one world ray (float64 (3,) arrays), returning
# `(t, instance)`: the closest hit distance and the id of the instance hit (`(inf, -1)` on a
# miss). Walk `top.nodes` with a stack as in notebook 1 (a node's box by
# `traverse.intersect_boxes`, passing the closest hit so far; an interior node's children are
# `left_first` and `left_first + 1`). A TLAS leaf's `left_first`, `tri_count` select instance
# ids from `top.inst_index`; for each, move the ray into its object space with your
# `to_object` and `top.instances.inverses[k]`, and trace it through its BLAS,
# `top.instances.blas[top.instances.blas_id[k]]`, with `traverse.intersect(blas,
# bvhlab.Rays(o, d, t_max=t_best))`. The check compares with `tlas.intersect` on six scaled and
# turned instances.


# %%
def trace_tlas(top, origin, direction):
    """(closest t or inf, instance id or -1) of one world ray through the TLAS ``top``."""
    # your code here
    return None


check("trace_tlas", trace_tlas)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.trace_tlas)

# %%
check("trace_tlas", solutions.trace_tlas)

# %% [markdown]
# Yours (or the reference, if yours is not written yet) on the article's two armadillos, one
# ray at a time, beside `tlas.intersect`:

# %%
yours = check("trace_tlas", trace_tlas).ok
walk = trace_tlas if yours else solutions.trace_tlas
some = np.arange(0, len(rays), 251)
mine = [
    walk(top, rays.origins[i].astype(np.float64), rays.directions[i].astype(np.float64))
    for i in some
]
same_t = np.allclose(np.array([m[0] for m in mine]), hits.t[some], rtol=1e-5)
same_inst = np.array_equal(np.array([m[1] for m in mine]), np.where(hits.hit, hits.inst, -1)[some])
print(
    f"{'your' if yours else 'the reference'} trace_tlas on {len(some)} rays of the view: the "
    f"same t as tlas.intersect: {same_t}; the same instances: {same_inst}"
)

# %% [markdown]
# ## The instance's world box
#
# The TLAS needs a box per instance **in world space**. The BLAS root box is axis-aligned in
# object space, but $M$ turns it into a slanted box. Article 5 takes the eight corners of the
# root box, moves each by $M$, and bounds them:
#
# $$\beta_{\text{world}} = \Big[\min_{c} M\binom{c}{1},\ \max_{c} M\binom{c}{1}\Big],
#   \qquad c \in \{x_{\min}, x_{\max}\} \times \{y_{\min}, y_{\max}\} \times \{z_{\min}, z_{\max}\}.$$
#
# This box contains the instance (it contains the turned root box, which contains every
# triangle) but it is looser than a box around the turned triangles: rotation puts the root
# box's empty corners to work. The plot shows how much area a turned instance's world box has,
# over the area of the tight box around its turned triangles, as it spins about $y$.

# %%
angles = np.linspace(0, 180, 37)
loose, tight = [], []
for angle in angles:
    m = rotation([0, 1, 0], np.radians(angle))
    b = Instances.of(blas, m).world_bounds[0]
    loose.append(box_area(b[0], b[1]))
    corners = armadillo.vertices @ m[:3, :3].T
    tight.append(box_area(corners.min(0), corners.max(0)))
loose, tight = np.array(loose), np.array(tight)
fig, ax = plt.subplots(figsize=(6.5, 3.8))
ax.plot(angles, loose / loose[0], label="world box from the 8 corners")
ax.plot(angles, tight / loose[0], label="tight box around the turned mesh")
ax.set(
    xlabel="turn about y (degrees)",
    ylabel="surface area / unturned box's",
    title="a turned instance's world box",
)
ax.legend()
plt.show()
widest = int(np.argmax(loose))
print(
    f"the corner box swells by up to {loose[widest] / loose[0] - 1:.0%} at {angles[widest]:.0f}°"
    f" ({loose[widest] / tight[widest]:.2f} x the area of the tight box there), while the tight"
    f" box's area changes by at most {np.abs(tight / tight[0] - 1).max():.0%}"
)

# %% [markdown]
# At 0°, 90° and 180° the two agree (a quarter turn about $y$ maps an axis-aligned box onto an
# axis-aligned box); in between, the corner box swells far more than the mesh's own extent
# changes (the line under the plot gives both). By the surface area
# heuristic, a box with more area is hit by more rays, so a turned instance costs more rays
# entering its BLAS for nothing. Refitting the world box from the transformed *vertices* would be
# tight, but it costs a pass over all vertices per instance and frame: exactly what instancing
# avoids. (bvhlab's `Instances.world_bounds` uses the eight corners, like the article.)
#
# Article 5 has no measurement to reproduce; the checks here are the agreement of the hits with
# the brute force above, and the exercise below.
#
# ## Exercise: a world box by hand
#
# Write `world_box(box_min, box_max, transform)`: the world box of an instance whose BLAS root box
# is `box_min`..`box_max` ((3,) each) and whose matrix is `transform` (4×4, object to world).
# Return `(lo, hi)`. The check compares with `Instances.world_bounds` for a turned, scaled and
# mirrored instance.


# %%
def world_box(box_min, box_max, transform):
    """(lo, hi): the world box of the 8 corners of box_min..box_max moved by transform."""
    # your code here
    return None


check("world_box", world_box)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.world_box)

# %%
check("world_box", solutions.world_box)
