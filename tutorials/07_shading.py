# %% [markdown]
# # 7. Shading: from a hit record to a colour
#
# *After part 7 of "How to build a BVH". You will interpolate a shading normal from the hit
# record and the `TriEx` data, and move normals to world space with the inverse transpose;
# both are checked against `bvhlab.shading`. The mesh is the article's: the Utah teapot,
# `teapot.obj`, 1,024 triangles with uv and normals, textured with `bricks.png`.*
#
# Until now a ray only had to know **whether** and **where** it hit. To show a picture we need
# more: which way the surface faces there (for lighting) and which texel lies there (for
# colour). Part 7 consolidates the code of the series into a small library and, on the way,
# decides what to store where. Its answer is a split in two.
#
# ## Tri, TriEx and the 16-byte hit record
#
# Traversal reads the triangle's three vertices many times per ray (once per triangle tested),
# shading reads the normals and uv once per hit. So the two live in separate arrays:
#
# | record | fields (float32) | bytes | read by |
# |---|---|---|---|
# | `Tri` | `vertex0, vertex1, vertex2, centroid` | 48 | builders, traversal |
# | `TriEx` | `uv0, uv1, uv2, N0, N1, N2`, padding | 64 | the shader, once per hit |
#
# The hot loop then streams 48-byte records through the cache instead of 112-byte ones. What
# traversal hands to the shader is just as lean, the 16-byte **hit record**
# $(t, u, v, \texttt{inst\_prim})$: the distance, two barycentric coordinates, and one 32-bit word
# that packs the instance above the triangle id (notebook 10 is about that split). Everything
# else is rebuilt from it: the point $p = o + t\,d$, and from the three **barycentric weights**
#
# $$(w_0, w_1, w_2) = (1 - u - v,\; u,\; v), \qquad p = w_0 V_0 + w_1 V_1 + w_2 V_2,$$
#
# any per-corner quantity, interpolated the same way:
#
# $$N(u, v) = \frac{w_0 N_0 + w_1 N_1 + w_2 N_2}{\lVert w_0 N_0 + w_1 N_1 + w_2 N_2 \rVert}, \qquad
#   \mathrm{uv}(u, v) = w_0\,\mathrm{uv}_0 + w_1\,\mathrm{uv}_1 + w_2\,\mathrm{uv}_2 .$$
#
# The $u, v$ of Möller–Trumbore (notebook 1) are exactly $w_1$ and $w_2$: the test computes them
# anyway to decide whether the ray is inside the triangle, so they come for free. The
# interpolated normal must be normalised again, since a blend of unit vectors is shorter than
# one; and it is a *shading* normal, smooth across triangles, unlike the flat face normal
# $(V_1 - V_0) \times (V_2 - V_0)$.

# %%
import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
from checks import check
from helpers import show, show_source

import bvhlab
from bvhlab import shading, tlas
from bvhlab.core import shapes
from bvhlab.core.instances import scaling
from bvhlab.core.rays import HIT_DTYPE, view_of
from bvhlab.scenes import shaded

teapot = helpers.series_mesh("teapot", fallback=shapes.torus)  # a stand-in with uv and normals
bricks_file = helpers.data_dir() / "bricks.png"
bricks = (
    shading.Texture.read(bricks_file) if bricks_file.exists() else shaded.skimage_texture("brick")
)
area = np.linalg.norm(
    np.cross(
        teapot.corners[:, 1] - teapot.corners[:, 0], teapot.corners[:, 2] - teapot.corners[:, 0]
    ),
    axis=1,
)
helpers.table(
    [
        {"teapot.obj": "triangles", "bvhlab": len(teapot), "article 7 / notes": "1,024"},
        {"teapot.obj": "of zero area", "bvhlab": int((area == 0).sum()), "article 7 / notes": "32"},
        {"teapot.obj": "Tri bytes", "bvhlab": teapot.tri.dtype.itemsize, "article 7 / notes": "48"},
        {
            "teapot.obj": "TriEx bytes",
            "bvhlab": teapot.tri_ex.dtype.itemsize,
            "article 7 / notes": "64",
        },
        {"teapot.obj": "hit record bytes", "bvhlab": HIT_DTYPE.itemsize, "article 7 / notes": "16"},
    ]
)

# %% [markdown]
# The numbers are the article's: 1,024 triangles (32 of them degenerate, with zero area: they
# never get hit, since Möller–Trumbore rejects a triangle whose determinant is about zero), and
# the three record sizes. Here are the three records drawn to scale, byte by byte:

# %%
records = {
    "Tri (48 B)": [("vertex0", 12), ("vertex1", 12), ("vertex2", 12), ("centroid", 12)],
    "TriEx (64 B)": [
        ("uv0", 8),
        ("uv1", 8),
        ("uv2", 8),
        ("N0", 12),
        ("N1", 12),
        ("N2", 12),
        ("pad", 4),
    ],
    "hit (16 B)": [("t", 4), ("u", 4), ("v", 4), ("inst_prim", 4)],
}
fig, ax = plt.subplots(figsize=(10, 2.6))
colours = plt.cm.tab20(np.linspace(0, 1, 20))
for row, fields in enumerate(records.values()):
    start = 0
    for k, (field, size) in enumerate(fields):
        ax.barh(row, size, left=start, color=colours[(3 * k + row) % 20], ec="k")
        ax.text(start + size / 2, row, field, ha="center", va="center", fontsize=7)
        start += size
ax.set_yticks(range(len(records)), list(records))
ax.invert_yaxis()
ax.set(xlabel="byte offset", title="article 7's records (float32 fields), to scale", xlim=(0, 64))
ax.axvline(32, color="grey", ls=":", lw=1)
plt.show()

# %% [markdown]
# ### Your turn: the shading normal from the hit record
#
# Write `shading_normal(tri_ex, hits)`: for every ray that hit (`np.flatnonzero(hits.hit)`, in
# that order) take its triangle `hits.prim`, its `hits.u`, `hits.v`, and the corner normals
# `tri_ex["N0"]`, `tri_ex["N1"]`, `tri_ex["N2"]` (each $(F, 3)$), and return the interpolated
# unit normals, $(K, 3)$. The check traces a sphere with perturbed vertex normals and compares
# with `shading.surface` (which also turns each normal to face the ray; the check does that for
# you).


# %%
def shading_normal(tri_ex, hits):
    """(K, 3) unit normals at the hits, interpolated from the corner normals."""
    # your code here
    return None


check("shading_normal", shading_normal)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.shading_normal)

# %%
check("shading_normal", solutions.shading_normal)

# %% [markdown]
# ## The teapot, four ways
#
# `shading.shade` turns a hit into a colour in one of four modes. Article 7's own debugging
# picture shows the barycentrics $(w_0, w_1, w_2)$ as red, green and blue; the others show the
# interpolated normal (mapped from $[-1, 1]$ to $[0, 1]$), the uv as red and green, and the
# texture lit by a distant sun, $L = \rho(\mathrm{uv}) \,(0.15 + 0.85 \max(N \cdot S, 0))$.

# %%
scene = shading.Scene.of_mesh(teapot, texture=bricks)
W, H = 320, 240
rays = scene.default_rays(W, H)
hits = tlas.intersect(scene.tlas, rays)
modes = ("barycentric", "normal", "uv")
debug = [shading.shade_scene(scene, hits, rays, m).reshape(H, W, 3) for m in modes]
show(debug, [f"mode {m!r} (values as colours)" for m in modes], linear=False, width=4.2)
textured = shading.shade_scene(scene, hits, rays, "textured").reshape(H, W, 3)
show(textured, "mode 'textured': bricks.png, sun, sRGB", width=6)

# %% [markdown]
# The first three panels show **data**, not light, so they are displayed as they are
# (`linear=False`); only the textured render is radiance and goes through the sRGB curve
# (without it, the midtones would look much too dark on screen). In the barycentric panel every triangle
# shows its three corners red, green, blue: you see the mesh's tessellation, dense on the spout
# and handle. The normal panel is smooth across triangle edges (interpolation at work). The uv
# panel shows the teapot's texture layout: the body is cut into patches, each spanning the unit
# square (at the seams the red and green ramps start over), so the bricks image repeats patch
# by patch, which is why the bricks come out small.
#
# ## Texture sampling
#
# The textured panel looks up `bricks.png` at each hit's interpolated uv. A texture is a grid
# of texels; uv $(0, 0)$ is the image's bottom-left corner and $(1, 1)$ its top-right (the OBJ
# convention), while the image's rows run top to bottom. Texel (row, col) has its centre at
# $(\mathrm{col} + \tfrac12, \mathrm{row} + \tfrac12)$, so in texel coordinates the point is
#
# $$x = u\,W - \tfrac12, \qquad y = (1 - v)\,H - \tfrac12 .$$
#
# **Bilinear** filtering blends the four texels around $(x, y)$: with $x_0 = \lfloor x \rfloor$,
# $f_x = x - x_0$ (likewise $y$),
#
# $$c = (1 - f_y)\bigl((1 - f_x)\,T_{y_0, x_0} + f_x\,T_{y_0, x_0 + 1}\bigr)
#   + f_y\bigl((1 - f_x)\,T_{y_0 + 1, x_0} + f_x\,T_{y_0 + 1, x_0 + 1}\bigr),$$
#
# and **wrapping** takes every texel index modulo $W$ or $H$, so a uv beyond $[0, 1]$ (the
# teapot's patches repeat the image) lands on the texture again.
#
# ### Your turn: the texture lookup
#
# Write `sample_texture(pixels, uv)`: `pixels` an $(H, W, 3)$ float array, `uv` $(K, 2)$;
# return the $(K, 3)$ bilinear, wrapped colours. The check compares with
# `shading.Texture.sample` on a 13 x 17 texture (rows and columns differ) at uv inside and far
# outside $[0, 1]$; then your sampler textures the teapot beside the library's.


# %%
def sample_texture(pixels, uv):
    """(K, 3) bilinear colours of the (H, W, 3) texture at uv (K, 2), wrapping round."""
    # your code here
    return None


check("sample_texture", sample_texture)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.sample_texture)

# %%
check("sample_texture", solutions.sample_texture)

# %%
yours = check("sample_texture", sample_texture).ok
sampler = sample_texture if yours else solutions.sample_texture
surf = shading.surface(teapot, hits, rays)
texture_only = {}
for name, colours in (
    ("yours" if yours else "the reference", sampler(bricks.pixels, surf.uv.astype(np.float64))),
    ("shading.Texture.sample", bricks.sample(surf.uv)),
):
    img = np.zeros((W * H, 3), np.float32)
    img[np.flatnonzero(hits.hit)] = colours
    texture_only[name] = img.reshape(H, W, 3)
show(
    list(texture_only.values()),
    [f"texture colour at each hit: {name}" for name in texture_only],
    width=4.8,
)
a_img, b_img = texture_only.values()
print(f"largest difference between the two: {np.abs(a_img - b_img).max():.2e}")

# %% [markdown]
# What to see: the unlit texture colour (no sun, no normal) at every hit, from your sampler
# and from bvhlab's; the two agree to rounding. The bricks come out small and repeat across
# the body's patches because each patch spans the whole $[0, 1]^2$ of uv.
#
# ## Normals under a transform: the inverse transpose
#
# An instance's transform $M$ moves points and directions: $p' = M p$. A normal is not a
# direction on the surface; it is defined by being perpendicular to every tangent $t$:
# $n \cdot t = 0$. Tangents transform like directions, $t' = M t$, and the vector that stays
# perpendicular to all of them is
#
# $$n' = M^{-\mathsf T} n, \qquad\text{since}\quad (M^{-\mathsf T} n) \cdot (M t) =
#   n^{\mathsf T} M^{-1} M\, t = n \cdot t = 0 .$$
#
# For a rotation $M^{-\mathsf T} = M$, and a uniform scale only changes the length (which we
# normalise away), so $M n$ is right there. Under a **non-uniform** scale or a shear it is not.
# Below, the teapot squashed to $\mathrm{diag}(2.5, 0.4, 1)$, lit both ways, and the angle
# between the two normals.

# %%
squash = scaling([2.5, 0.4, 1.0])
flat = shading.Scene.of_mesh(teapot, transform=squash)
# a camera that frames the squashed teapot's whole world box (it is 2.5 times wider now)
eye, target = view_of(flat.instances.world_bounds[0], 45.0, direction=(0.25, 0.5, 1.0))
rays2 = bvhlab.Rays.camera(target + 1.3 * (eye - target), target, W, H, 45.0)
hits2 = tlas.intersect(flat.tlas, rays2)
ray = np.flatnonzero(hits2.hit)
g = flat.triangle(hits2.inst[ray], hits2.prim[ray])
bary = np.stack([1 - hits2.u[ray] - hits2.v[ray], hits2.u[ray], hits2.v[ray]], axis=1)
n_object = np.einsum("nk,nkc->nc", bary, flat.corner_normals[g])
pictures, normals = [], {}
for rule in shading.NORMAL_RULES:
    n = shading.transform_normals(n_object, squash, rule=rule)
    n *= np.where((n * rays2.directions[ray]).sum(1) > 0, -1, 1)[:, None]
    normals[rule] = n
    img = np.zeros((W * H, 3), np.float32)
    img[ray] = 0.8 * (0.15 + 0.85 * np.maximum(n @ shading.SUN, 0))[:, None]
    pictures.append(img.reshape(H, W, 3))
angle = np.zeros(W * H)
angle[ray] = np.degrees(
    np.arccos(np.clip((normals["inverse_transpose"] * normals["matrix"]).sum(1), -1, 1))
)
show(pictures, ["rule 'inverse_transpose' (right)", "rule 'matrix' (wrong)"], width=5)
show(
    angle.reshape(H, W),
    "angle between the two normals",
    colorbar="degrees",
    cmap="viridis",
    width=5.5,
)
print(
    f"median angle {np.median(angle[ray]):.1f} degrees, largest {angle[ray].max():.1f};"
    f" {np.mean(angle[ray] > 90):.0%} of the hit pixels over 90 degrees"
)

# %% [markdown]
# Squashed to 0.4 of its height, the teapot's surfaces face mostly up or down, and the right
# rule (left) lights it evenly from above. $M n$ does the opposite of what is needed: it
# multiplies the normal's $x$ by 2.5 and its $y$ by 0.4, tipping the normals towards the sides
# the teapot was stretched along, so the left flank turns away from the sun and goes dark, and
# the body shows hard bands of light where the normals swing round. The angle map says how
# far off the wrong normals are: tens of degrees at the median (printed under the map), most on
# the flanks and the rim (over 90 degrees in places, the share under the map, where the wrong
# normal even faces away from the ray and is turned round), least on the nearly flat lid, whose normal lies close to the $y$ axis, where a scale
# only changes a normal's length. `bvhlab.shading.surface_at` always uses the inverse transpose, with each instance's
# stored inverse, so no matrix is inverted per hit.
#
# ## The article's grid
#
# Part 7 ends with sixteen instances of the teapot on a 4 x 4 grid, textured with `bricks.png`,
# under one TLAS: the shading data (uv, normals, texture) is per BLAS, the transform per
# instance, and the hit record's instance id joins the two. The article shows that picture in
# barycentric colours; here it is both ways, each teapot turned its own way. (Without
# `teapot.obj` the stand-in mesh takes its place; `shaded.article7()` is bvhlab's built-in
# variant with tori and scikit-image's textures, which needs no download.)

# %%
from bvhlab import binned
from bvhlab.core.image import linear_to_srgb
from bvhlab.core.instances import Instances, rotation

k = np.arange(16)
size = float(np.abs(teapot.bounds).max())
grid_m = rotation([0.0, 1.0, 0.0], 0.4 * k)
grid_m[:, :3, 3] = np.stack([(k % 4 - 1.5), np.zeros(16), (k // 4 - 1.5)], 1) * 2.5 * size
grid = shading.Scene(
    tlas.build(Instances.of(binned.build(teapot), grid_m)),
    [(0.9, 0.9, 0.9)] * 16,
    [0] * 16,
    [bricks],
    name="article 7's grid",
    camera={"eye": (0.0, 6.0 * size, 10.0 * size), "target": (0.0, 0.0, 0.0), "fov": 45.0},
    light_position=(2.0 * size, 14.0 * size, 10.0 * size),
    light_color=(260.0 * size**2, 260.0 * size**2, 250.0 * size**2),
)
rays3 = grid.default_rays(W, H)
hits3 = tlas.intersect(grid.tlas, rays3)
show(
    [
        shading.shade_scene(grid, hits3, rays3, "barycentric").reshape(H, W, 3),
        linear_to_srgb(shading.shade_scene(grid, hits3, rays3, "textured").reshape(H, W, 3)),
    ],
    [f"{len(teapot):,}-triangle {teapot.name}: barycentrics", "textured with bricks, sRGB"],
    linear=False,
    width=5.2,
)
print(
    f"{len(grid.instances)} instances; hit {hits3.hit.mean():.0%} of the rays; "
    f"{np.unique(hits3.inst[hits3.hit]).size} instances seen"
)

# %% [markdown]
# ## The float accumulator
#
# Article 7 also prepares the application side for what follows: instead of writing each
# pixel's colour straight into the 8-bit screen, the tracer writes into a **floating-point
# frame buffer**, three floats per pixel, which the article calls the **accumulator**. Only
# when the frame is shown is it converted to 8 bits a channel, once. Two reasons:
#
# * **range.** Light has no upper bound: a highlight or the sky can be brighter than white. An
#   8-bit channel stops at 255, and what was clamped there is lost for every later step (a
#   mirror that reflects half of it, a tone curve, an average);
# * **precision.** 8 bits hold 256 levels. Stored as *linear* light, the dark end gets very few
#   of them, and the display's curve (sRGB, or the article's square root) then stretches those
#   few levels over a wide range of shades: visible **bands**. Sums and averages of such values
#   also round at every step; notebook 8 averages jittered frames in this buffer and shows where
#   8-bit rounding leads.
#
# Here is the textured grid above, lit ten times more dimly (a dark scene, or the shadowed
# parts of a bright one): converted to 8 bits as linear values and then shown through the sRGB
# curve (left), and kept in float until the one conversion at the end (right).

# %%
dim = 0.1 * shading.shade_scene(grid, hits3, rays3, "textured").reshape(H, W, 3)
stored_8bit = np.minimum(255, (255 * dim).astype(np.int32)) / 255  # article 7's conversion
banded = linear_to_srgb(stored_8bit.astype(np.float32))
smooth = np.round(255 * linear_to_srgb(dim)) / 255
colours = [
    np.unique(np.round(255 * img).reshape(-1, 3), axis=0).shape[0] for img in (banded, smooth)
]
show(
    [banded, smooth],
    [
        f"linear in 8 bits, then sRGB: {colours[0]} colours",
        f"float until the end: {colours[1]} colours",
    ],
    linear=False,
    width=5.2,
)

# %% [markdown]
# Stored as linear 8-bit values, the dim image keeps only the colours counted in the left title;
# the background's smooth gradient turns into steps, and the shading on the teapots into flat
# patches. Kept in float, every shade survives until the single conversion for the screen.

# %% [markdown]
# ## Exercise: the normal to world space
#
# Write `normal_to_world(normals, matrix)`: unit object-space normals $(K, 3)$ and an
# object-to-world $4 \times 4$ matrix; return the unit world normals. Use only the $3 \times 3$
# part (a normal does not move with the translation) and remember that numpy rows are vectors:
# $M^{-\mathsf T} n$ for a row $n$ is `n @ inv(M3)`. The check uses a matrix with a shear and a
# non-uniform scale, and tells you if you wrote $M n$.


# %%
def normal_to_world(normals, matrix):
    """(K, 3) unit world normals: the inverse transpose of matrix[:3, :3] applied to normals."""
    # your code here
    return None


check("normal_to_world", normal_to_world)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.normal_to_world)

# %%
check("normal_to_world", solutions.normal_to_world)
