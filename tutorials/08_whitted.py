# %% [markdown]
# # 8. Whitted-style ray tracing: shadows, mirrors, the sky and the accumulator
#
# *After part 8 of "How to build a BVH". You will write `reflect` and `refract`, the direct
# light of a point with **shadow rays**, the **reflection loop** with its depth limit and the
# sky, and the **running mean** of jittered frames; each is checked, and your loop renders the
# article's scene beside bvhlab's renderer. Then the built-in scene shows glass depth by depth,
# and a scene far from the origin shows why a new ray must start a little off the surface.*
#
# With a BVH that answers "what does this ray hit first?" quickly, one ray per pixel is no
# longer the limit. Turner Whitted's recursive ray tracer (1980) asks that question again at
# every hit: towards each light (is the point in shadow?), along the mirror direction, and
# through glass. Part 8 of the series builds a small ray tracer of this kind on top of the
# TLAS, the 16-byte hit record and the shading of part 7.
#
# **What the article renders** (its final code): the sixteen bricks-textured teapots of part 7,
# scaled by 1.5 on a 4 x 4 grid 2.5 apart, some hovering, the odd-numbered instances perfect
# mirrors and the rest diffuse; one point light at $(3, 10, 2)$ of colour $(150, 150, 120)$
# falling off as $1/d^2$, plus an ambient $(0.2, 0.2, 0.4)$; an equirectangular HDR photograph
# as the sky; mirror rays recurse at most ten times. Each frame it takes three jittered rays per
# pixel and averages them in a floating-point frame buffer, the **accumulator** that part 7
# introduced. Its diffuse shading has **no shadow ray**: a teapot under another one is lit as if
# nothing were in between.
#
# **What bvhlab adds**: shadow rays (as in Whitted's paper), mirrors of any strength $k_m$
# between 0 and 1, **glass** (refraction with Fresnel), several lights, a procedural sky (the
# article's HDR photograph is not distributed), and a built-in scene (a brick floor, a mirror,
# a glass sphere and a textured torus) that needs no download.
#
# ## The recursion
#
# The light $L(x, d)$ that arrives along a ray $d$ from its first hit $x$ is, for a surface with
# albedo $\rho$, mirror share $k_m$ and normal $n$,
#
# $$L(x, d) = (1 - k_m)\,\rho\Bigl(a + \sum_{\ell} V_\ell\, I_\ell\,
#   \frac{\max(n \cdot \hat l_\ell, 0)}{\lVert p_\ell - x \rVert^2}\Bigr)
#   + k_m\, L\bigl(x', r(d)\bigr),$$
#
# where $a$ is a small ambient term, $I_\ell$ and $p_\ell$ the intensity and position of light
# $\ell$, and $V_\ell \in \{0, 1\}$ its visibility, found by a **shadow ray** from $x$ towards
# the light (any hit will do, no closest hit needed). Article 8 is the case $k_m \in \{0, 1\}$
# with $V_\ell = 1$ always. For glass the last term splits in two,
#
# $$L = F\, L\bigl(x', r(d)\bigr) + (1 - F)\, L\bigl(x'', t(d)\bigr),$$
#
# with the reflected direction $r$, the refracted one $t$ and the Fresnel reflectance $F$. The
# recursion stops after a fixed number of bounces (`depth`); a ray that leaves the scene sees
# the sky. bvhlab's numpy tracer runs it as a **wavefront**, all rays of one bounce as one
# batch of array operations; the warp kernel walks each path depth first.
#
# **Reflection.** Split $d$ into its part along the unit normal, $(d\cdot n)\,n$, and the rest;
# a mirror flips the first:
#
# $$r = d - 2\,(d \cdot n)\, n .$$
#
# **Refraction (Snell's law).** With indices $n_1$ (the side the ray comes from) and $n_2$,
# $n_1 \sin\theta_i = n_2 \sin\theta_t$. Writing $\eta = n_1 / n_2$ and $\cos\theta_i = -d\cdot n$
# (the normal on the ray's side),
#
# $$\cos\theta_t = \sqrt{1 - \eta^2 (1 - \cos^2\theta_i)}, \qquad
#   t = \eta\, d + (\eta \cos\theta_i - \cos\theta_t)\, n .$$
#
# If the root's argument is negative, $\sin\theta_t$ would exceed 1: no light is transmitted,
# everything is reflected (**total internal reflection**), which happens only when leaving the
# denser medium ($\eta > 1$) at a steep enough angle.
#
# **Schlick's Fresnel.** How much light a dielectric reflects grows towards grazing angles;
# Schlick's approximation is
#
# $$F(\theta) = R_0 + (1 - R_0)(1 - \cos\theta)^5, \qquad R_0 = \Bigl(\frac{n_1 - n_2}{n_1 + n_2}\Bigr)^2,$$
#
# with $\theta$ the angle on the less dense side. For glass, $R_0 = 0.04$: head on, 4% is
# reflected.

# %%
import checks_whitted
import helpers
import matplotlib.pyplot as plt
import numpy as np
import solutions
import whitted_solutions
from checks import check
from checks_whitted import check as check_whitted
from helpers import show, show_source

from bvhlab import scenes, shading, tlas, whitted
from bvhlab.backends import warp_render
from bvhlab.backends.warp_trace import cuda_available
from bvhlab.core.image import linear_to_srgb
from bvhlab.core.rays import Rays  # noqa: F401 (for your cells)
from bvhlab.render import render

backend = "warp-cuda" if cuda_available() else "warp-cpu"

# %% [markdown]
# ### Your turn: reflect and refract
#
# Write `reflect(d, n)` and `refract(d, n, eta)` for $(K, 3)$ arrays of unit directions and unit
# normals (`eta` a float or one per row). `refract` returns a pair: the directions and a
# $(K,)$ boolean array that is true where total internal reflection leaves no refracted ray.
# The checks compare with `whitted.reflect` and `whitted.refract` on random rays, half of them
# entering glass and half leaving it.


# %%
def reflect(d, n):
    """(K, 3) mirror directions of d about n."""
    # your code here
    return None


def refract(d, n, eta):
    """(directions (K, 3), total (K,) bool) by Snell's law, eta = n1 / n2."""
    # your code here
    return None


check("reflect", reflect)

# %%
check("refract", refract)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.reflect)
show_source(solutions.refract)

# %%
check("reflect", solutions.reflect)

# %%
check("refract", solutions.refract)

# %% [markdown]
# Here are the reference functions at work on one flat surface (normal up), for rays coming in
# at 20, 45 and 70 degrees: reflected (dashed) and refracted (solid) into glass from above, and
# out of glass from below. Beside them, Schlick's $F$ over the angle of incidence.

# %%
fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.5))
ax.axhline(0, color="k")
ax.fill_between([-1.6, 1.6], -1.2, 0, color="lightblue", alpha=0.5, label="glass, n = 1.5")
up = np.array([[0.0, 1.0, 0.0]])
for k, degrees in enumerate((20, 45, 70)):
    th = np.radians(degrees)
    colour = f"C{k}"
    for eta, sign in ((1 / 1.5, 1), (1.5, -1)):
        d = np.array([[np.sin(th), -sign * np.cos(th), 0.0]])
        n = sign * up
        start = -d[0] * 1.1
        ax.plot([start[0], 0], [start[1], 0], color=colour, lw=1.5)
        r = whitted.reflect(d, n)[0]
        ax.plot([0, r[0]], [0, r[1]], color=colour, ls="--", lw=1)
        t, total = whitted.refract(d, n, eta)
        if not total[0]:
            ax.plot([0, t[0, 0]], [0, t[0, 1]], color=colour, lw=2.5)
    ax.plot([], [], color=colour, label=f"{degrees} degrees")
ax.set(
    aspect="equal", xlim=(-1.6, 1.6), ylim=(-1.2, 1.2), title="reflect (dashed), refract (thick)"
)
ax.legend(loc="upper left", fontsize=8)
theta = np.linspace(0, np.pi / 2, 200)
ax2.plot(np.degrees(theta), whitted.schlick(np.cos(theta), 1.0, 1.5), label="air to glass")
_, total = solutions.refract(
    np.stack([np.sin(theta), np.cos(theta), 0 * theta], 1), np.tile([0.0, -1.0, 0.0], (200, 1)), 1.5
)
cos_t = np.sqrt(np.maximum(1 - 1.5**2 * np.sin(theta) ** 2, 0))
ax2.plot(
    np.degrees(theta),
    np.where(total, 1.0, whitted.schlick(cos_t, 1.5, 1.0)),
    label="glass to air (1 beyond the critical angle)",
)
ax2.set(
    xlabel="angle of incidence (degrees)",
    ylabel="reflected fraction F",
    title="Schlick's Fresnel, n = 1.5",
)
ax2.legend()
plt.show()

# %% [markdown]
# From above (air into glass) every ray is bent towards the normal and some light is always
# transmitted. From below (leaving the glass) the 20 degree ray bends away from the normal,
# while the 45 and 70 degree rays have no thick line: they are past the critical angle and
# totally reflected. In the Fresnel plot the glass-to-air curve jumps to 1 there; before it,
# Schlick's formula is evaluated with the angle on the *air* side, as it must be.

# %% [markdown]
# ## Shadow rays and the ray's interval
#
# A point $x$ on a diffuse surface sees light $\ell$ only if nothing lies on the segment from
# $x$ to the light $p_\ell$. The **shadow ray** asks exactly that, and its interval says which
# part of the line counts:
#
# * **where it starts.** $x$ is rounded to float32, a little above or below the true surface;
#   a ray started there can hit the very triangle it leaves, at $t \approx 0$, and shade the
#   point as its own shadow (**shadow acne**). bvhlab's renderer starts it at $x$ moved off the
#   surface along the geometric normal $n_g$ on the ray's side, each coordinate by
#   $\epsilon_i = 2^{-18} \max(|x_i|, 1)$ (`whitted.offset_points`; the section on self-intersection
#   below shows why the offset grows with the coordinate);
# * **where it ends.** With the unnormalised direction $D = p_\ell - x'$ from the moved start
#   $x'$, the light sits at $t = 1$, and the ray's interval is
#
# $$0 \le t \le t_{\max} = 1 - 10^{-4} \quad (\texttt{whitted.SHADOW\_SHORTEN} = 10^{-4}),$$
#
#   so a wall or a lamp shade *beyond* the light cannot block it. With a unit direction, $t$
#   counts distance instead and $t_{\max}$ must be the distance to the light.
#
# Any hit inside the interval blocks the light, so the traversal may stop at the first one it
# finds (`any_hit=True`), which is cheaper than a closest hit. An unblocked light adds
# $I_\ell \max(n \cdot \hat l, 0) / \lVert D \rVert^2$, with $\hat l = D / \lVert D \rVert$ and
# $n$ the shading normal.
#
# ### Your turn: the direct light with shadow rays
#
# Write `direct_light(scene, points, normals, facing)`: for $(K, 3)$ float32 hit points, unit
# shading normals and unit geometric normals (both turned towards the side the ray came from),
# return the $(K, 3)$ light of all of `scene.light_position` and `scene.light_color` (one row
# each per light), without the ambient term. Use `whitted.offset_points(points, facing,
# whitted.OFFSET_RELATIVE, 0.0)` (it returns the points moved above and below the surface),
# `Rays(start, direction, t_max=...)` and `tlas.intersect(scene.tlas, rays, any_hit=True).hit`.
# The check runs it on a scene 10,000 units from the origin, with a slab that shadows the
# floor, two lights, and a lid above each light.


# %%
def direct_light(scene, points, normals, facing):
    """(K, 3) light from the scene's point lights at each point, with shadow rays."""
    # your code here
    return None


check_whitted("direct_light", direct_light)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(whitted_solutions.direct_light)

# %%
check_whitted("direct_light", whitted_solutions.direct_light)

# %% [markdown]
# The article's scene, seen from its camera: 16 teapots, some hovering, lit by the one light
# above. Below, the direct light at each diffuse hit point (mirrors and the sky are left
# black), as article 8 computes it (no shadow ray) and with shadow rays (yours, or the
# reference if yours is not written yet). The right panel marks the points that differ: they
# face the light, but another teapot, or another part of the same one, stands in the way.

# %%
yours = check_whitted("direct_light", direct_light).ok
light_fn = direct_light if yours else whitted_solutions.direct_light
article = checks_whitted.article8_scene()
AW = AH = 48
a_rays = article.default_rays(AW, AH)
a_hits = tlas.intersect(article.tlas, a_rays)
a_surf = shading.surface_at(article, a_hits, a_rays.origins, a_rays.directions)
a_facing = checks_whitted.facing_normals(a_surf.outward, a_rays.directions[a_surf.ray])
diffuse = article.mirror[a_surf.inst] < 1
# article 8's diffuse light: the same formula, no shadow ray
start, _ = whitted.offset_points(a_surf.point, a_facing, whitted.OFFSET_RELATIVE, 0.0)
to_light = article.light_position[0].astype(np.float32) - start
dist2 = (to_light * to_light).sum(axis=1)
cos = (a_surf.normal * to_light).sum(axis=1) / np.sqrt(dist2)
unshadowed = article.light_color[0] * (np.maximum(cos, 0) / dist2)[:, None]
with_shadows = light_fn(article, a_surf.point, a_surf.normal, a_facing)


def picture(values):
    """(K, 3) values at the diffuse hits as an image, left-right as the article shows it."""
    img = np.zeros((AW * AH, 3), np.float32)
    img[a_surf.ray[diffuse]] = values[diffuse]
    return np.fliplr(img.reshape(AH, AW, 3))


lost = (unshadowed > 0).any(axis=1) & (with_shadows == 0).all(axis=1)
marks = np.where(lost[:, None], [1.0, 0.1, 0.1], [0.35, 0.35, 0.35]).astype(np.float32)
show(
    [picture(unshadowed), picture(with_shadows), picture(marks)],
    [
        "direct light, article 8 (no shadow ray)",
        f"with shadow rays ({'yours' if yours else 'the reference'})",
        "red: lit without, dark with shadow rays",
    ],
    width=4.2,
)

# %% [markdown]
# (bvhlab's camera is right-handed and the article's left-handed, so bvhlab's image of the
# same view comes out mirrored; every picture of the article's scene here is flipped back.) The
# camera sits below the teapots (at $y = -2$) and looks up at the sky, so most of what it sees
# of the diffuse teapots are their undersides, turned away from the light above and dark either
# way. Where a surface does face the light, the shadow rays find part of it covered, mostly
# near the teapots' lower edges and where one teapot hovers over another.

# %% [markdown]
# ## The loop: mirrors, the depth limit and the sky
#
# The article's tracer is recursive: at a mirror it makes the reflected ray, starts it a little
# off the surface, and returns whatever that ray sees, `Trace(reflected, depth + 1)`; a diffuse
# hit returns its shaded colour, a miss the sky, and a mirror met at the depth limit black. A
# call whose last act is to return another call's result is a **tail call**: nothing is left to
# do when it comes back, so the recursion is a loop. With a mirror that reflects only a share
# $k_m$ of the light (bvhlab's `scene.mirror`), each ray carries a **weight** $w$, the product
# of the shares of the mirrors it met so far, and every colour it adds is multiplied by $w$:
#
# $$C \mathrel{+}= w\,(1 - k_m)\,\rho\,\bigl(a + E(x)\bigr) \text{ at a hit}, \qquad
#   C \mathrel{+}= w\, \mathrm{sky}(d) \text{ at a miss}, \qquad w \leftarrow w\, k_m \text{ for the
#   reflected ray},$$
#
# with $E(x)$ the direct light (your `direct_light`) and $a$ = `whitted.AMBIENT`. `depth` is
# the number of reflections a path may take: depth 0 shades the first hit and stops, depth $D$
# makes $D + 1$ rounds of closest hits. Without the limit, a ray between two facing mirrors
# would bounce for ever.
#
# In numpy the loop runs over **bounces**, not over rays: all rays of one round are one batch.
# A pure mirror path never splits, so each ray of a round belongs to one pixel, and the batch
# shrinks as rays leave the scene or land on diffuse surfaces.
#
# ### Your turn: the reflection loop
#
# Write `whitted_loop(scene, rays, depth, light)` returning the $(N, 3)$ float32 linear colour of
# each ray, for scenes of mirrors and diffuse surfaces (no glass; article 8 has none). Per round:
# `tlas.intersect(scene.tlas, Rays(o, d))`; the misses add `weight * scene.background(d)`;
# `shading.surface_at(scene, hits, o, d)` gives the hits' `ray`, `point`, `normal` (shading,
# facing the ray), `outward` (geometric) and `inst`; `shading.albedo_at(scene, s)` their albedo;
# `scene.mirror[s.inst]` their $k_m$; `light(scene, points, normals, facing)` the direct light.
# Reflect with your `reflect` (or `whitted.reflect`) about the shading normal and start the
# reflected ray at the first of `whitted.offset_points(...)`. The check passes its own
# `light`, so only the loop is checked, at depths 0 and 1, on a scene with a mirror sphere and
# two part mirrors facing each other.


# %%
def whitted_loop(scene, rays, depth, light):
    """(N, 3) float32 colour of each ray's path over mirrors and diffuse surfaces."""
    # your code here
    return None


check_whitted("whitted_loop", whitted_loop)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(whitted_solutions.whitted_loop)

# %%
check_whitted("whitted_loop", whitted_solutions.whitted_loop)

# %% [markdown]
# ## The article's scene: your loop beside bvhlab's renderer
#
# Here is the scene as `checks_whitted.article8_scene` builds it, and what differs from the
# article and why:

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(checks_whitted.article8_scene)

# %%
teapot_mesh = article.instances.blas[0].mesh
helpers.table(
    [
        {
            "": "teapots",
            "article 8": "16 (1,024 triangles each)",
            "here": f"{len(article.instances)} {teapot_mesh.name} ({len(teapot_mesh):,} triangles each)",
        },
        {
            "": "mirrors",
            "article 8": "odd instances, perfect",
            "here": f"instances {', '.join(map(str, np.flatnonzero(article.mirror == 1)))}",
        },
        {
            "": "light",
            "article 8": "(3, 10, 2), colour (150, 150, 120)",
            "here": f"{tuple(article.light_position[0].tolist())}, {tuple(article.light_color[0].tolist())}",
        },
        {
            "": "ambient",
            "article 8": "(0.2, 0.2, 0.4)",
            "here": f"{float(whitted.AMBIENT):g} (bvhlab's, grey)",
        },
        {"": "shadow rays", "article 8": "none", "here": "one per light"},
        {
            "": "reflections",
            "article 8": "at most 10",
            "here": f"at most {whitted.MAX_PATH_DEPTH} (bvhlab's limit)",
        },
        {
            "": "reflected ray starts",
            "article 8": "0.001 along the new direction",
            "here": "2^-18 max(|x_i|, 1) along the normal",
        },
        {"": "sky", "article 8": "HDR photograph, sqrt, x 0.65", "here": "procedural"},
        {"": "texture lookup", "article 8": "nearest texel", "here": "bilinear"},
        {
            "": "texture colours",
            "article 8": "8-bit values used as linear",
            "here": "sRGB decoded to linear",
        },
        {
            "": "display",
            "article 8": "square root of the 8-bit value",
            "here": "sRGB curve, then 8 bits",
        },
    ]
)

# %% [markdown]
# Your loop (or the reference) and `bvhlab.render` (the numpy backend, the same wavefront)
# render the article's view at depth 4 (to keep this notebook quick; bvhlab allows 8, the
# article 10: try `whitted.MAX_PATH_DEPTH`). They follow the same formulas in the same order, so the
# two images should agree to float32 rounding. The warp kernel (the fast backend, a thread per
# path, walking it depth first) must agree with both, though not bit for bit: it computes the
# same formulas in a different order of operations.

# %%
yours = check_whitted("whitted_loop", whitted_loop).ok
loop_fn = whitted_loop if yours else whitted_solutions.whitted_loop
DEPTH = 4
mine = loop_fn(article, a_rays, DEPTH, light_fn).reshape(AH, AW, 3)
library = render(article, AW, AH, depth=DEPTH, backend="numpy", progress=False)
gap = np.abs(mine - library.image).max(axis=2)
show(
    [np.fliplr(mine), np.fliplr(library.image), np.fliplr(gap)],
    [
        f"{'your' if yours else 'the reference'} whitted_loop, depth {DEPTH}",
        f"bvhlab.render, numpy, depth {DEPTH}",
        "largest channel difference",
    ],
    colorbar="|difference|",
    cmap="viridis",
    vmax=1e-4,
    width=4.2,
)
kernel = render(article, AW, AH, depth=DEPTH, backend=backend, progress=False)
kernel_gap = np.abs(kernel.image - library.image).max(axis=2)
print(
    f"yours against numpy: largest difference {gap.max():.2e} (tolerance 1e-4: float32 "
    f"rounding); pixels beyond 1e-4: {int((gap > 1e-4).sum())} of {AW * AH}\n"
    f"{backend} against numpy: largest difference {kernel_gap.max():.2e}, mean "
    f"{kernel_gap.mean():.1e}; pixels beyond 1e-4: {int((kernel_gap > 1e-4).sum())}; rays cast "
    f"{kernel.rays_cast} and {library.rays_cast}"
)

# %% [markdown]
# What to see: the mirror teapots are the grey and sky-blue ones; they show the sky and, where a
# neighbour stands in the reflected direction, that neighbour's bricks, sometimes reflected
# again. The right panel is the difference between the two renders on a colour scale that ends
# at the tolerance; the lines under it give the largest differences and the number of pixels
# beyond the tolerance, for your loop and for the warp kernel.

# %% [markdown]
# ## The Whitted scene, depth by depth
#
# The built-in scene has a brick floor, a mirror, a glass sphere (`ior` 1.5) and a textured
# torus, with two point lights. `depth` counts reflections and refractions: depth 0 is primary
# rays and shadow rays only.

# %%
print(
    f"rendering on {backend}"
    + ("" if backend == "warp-cuda" else " (no GPU here: warp's CPU backend)")
)
scene = scenes.make("whitted")
print(f"{len(scene.instances)} instances; mirror {scene.mirror}, ior {scene.ior}")
depths = (0, 1, 2, 4)
panels = [render(scene, 240, 135, depth=k, backend=backend, progress=False) for k in depths]
frame = panels[-1]
print(f"depth 4: {frame.rays_cast} rays in {frame.seconds:.2f} s: {frame.mrays_per_s:.2f} Mrays/s")

# %%
show(
    [p.image for p in panels],
    [f"depth {k}: {p.rays_cast} rays" for k, p in zip(depths, panels)],
    width=3.6,
)
print(
    "rays added per level of depth: "
    + ", ".join(
        f"depth {k0} to {k1}: {(p1.rays_cast - p0.rays_cast) / (k1 - k0):,.0f}"
        for k0, k1, p0, p1 in zip(depths, depths[1:], panels, panels[1:])
    )
)

# %% [markdown]
# At depth 0 nothing is reflected or refracted. The glass sphere (`ior` 1.5) takes no direct
# light, so it is black; the mirror behind it ($k_m = 0.9$) shows only its 10% of diffuse grey,
# and the pink sphere ($k_m = 0.35$) is plain matte. The shadows on the floor are all there
# already (glass casts an opaque shadow, as in Whitted's paper). Depth 1 fills the mirror with a
# reflection of the scene and puts highlights on the pink sphere, while the glass sphere shows
# its Fresnel reflection at the rim and stays dark inside: a ray refracted into it must refract
# a second time to get out, and has no bounce left. Depth 2 lets those rays leave: the floor
# appears through the sphere upside down, as through a lens. Depth 4 adds rays that bounce
# inside the sphere or between sphere and mirror (the sky now shows in the sphere's lower
# half, reflected inside the glass). The ray counts grow more slowly each step (the line under
# the pictures gives what each level of depth adds), because most paths have already left the
# scene.

# %% [markdown]
# ## Jittered primary rays and the float accumulator
#
# One ray through each pixel's centre samples the scene at one point of the pixel: an edge
# that crosses the pixel is either in or out, so edges come out as stairs (**aliasing**), and
# a thin object can fall between the centres altogether. A pixel's colour should be the
# *average* over its area. A **jittered** ray goes through a uniformly random point of its
# pixel, $(i + \xi_1,\ j + \xi_2)$ with $\xi_1, \xi_2 \in [0, 1)$, so the mean of $n$ jittered
# samples tends to that average, its noise falling as $1/\sqrt n$.
#
# Averaging needs somewhere to keep the sum. Part 7 replaced the 8-bit screen as the
# renderer's target with a **float accumulator**, three floats per pixel: it keeps light
# brighter than 1 (a highlight, the sky) instead of clamping it at 255, and it keeps the small
# differences that 8 bits round away. Only at the end is each pixel converted to 8 bits, once
# (the article: `min(255, int(255 * c))`; bvhlab's pictures apply the sRGB curve first).
# Article 8's final code takes three jittered samples per pixel every frame and adds a third
# of each to the accumulator, cleared every frame because its teapots move. With a still
# camera and scene the average can run over the frames instead, and the image keeps improving;
# after frame $k$ (counting from 0) the **running mean** is
#
# $$\bar C_k = \bar C_{k-1} + \frac{C_k - \bar C_{k-1}}{k + 1}, \qquad \bar C_0 = C_0 ,$$
#
# the mean of frames $0..k$, with no sum to overflow and no need to keep the frames.
#
# ### Your turn: the accumulation step
#
# Write `accumulate(mean, sample, frame)`: the mean of frames `0 .. frame - 1` and the new
# frame, both $(H, W, 3)$ float32, in; the mean of frames `0 .. frame` out, float32. The check
# feeds it 20 frames, some of their values above 1.


# %%
def accumulate(mean, sample, frame):
    """(H, W, 3) float32 running mean after frame `frame` (counting from 0)."""
    # your code here
    return None


check_whitted("accumulate", accumulate)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(whitted_solutions.accumulate)

# %%
check_whitted("accumulate", whitted_solutions.accumulate)

# %% [markdown]
# Sixteen jittered frames of the article's view, one sample per pixel each, averaged with your
# `accumulate` (or the reference). In the crops below, magnified so that single pixels show: after
# 1 frame each pixel shows one random point of itself, so the teapots' edges are ragged and the
# bricks speckled; after 4 and 16 frames the edge pixels settle into blends of teapot and sky
# (partial coverage) and the speckles into the bricks' average colour.

# %%
yours = check_whitted("accumulate", accumulate).ok
acc_fn = accumulate if yours else whitted_solutions.accumulate
FRAMES, JW = 16, 64
jittered = article.default_rays(JW, JW, spp=FRAMES, seed=8)  # frame f: rays f*JW*JW ...
warp_render.prepare(article, backend)  # the kernel renders the frames: quicker than numpy
samples, _ = warp_render.trace_paths_warp(article, jittered, 4, "scaled", backend)
samples = samples.reshape(FRAMES, JW, JW, 3)
mean = np.zeros((JW, JW, 3), np.float32)
kept = {}
for frame in range(FRAMES):  # a loop over frames
    mean = acc_fn(mean, samples[frame], frame)
    if frame + 1 in (1, 4, 16):
        kept[frame + 1] = np.fliplr(mean)
crop = (slice(28, 60), slice(8, 40))

# %% [markdown]
# Why not keep the running mean in 8 bits, as the screen stores it? The step a new frame adds,
# $(C_k - \bar C_{k-1}) / (k + 1)$, shrinks as the frames add up; once it is below half of
# $1/255$ it rounds to nothing, and the 8-bit mean stops moving: it freezes wherever it
# happened to be instead of converging. Below, beside the crops after 1, 4 and 16 frames, the
# same 16 frames averaged both ways (the 8-bit one also clamps each frame at 1, as an 8-bit
# screen must), against the exact mean:

# %%
exact = (
    np.cumsum(samples.astype(np.float64), axis=0) / np.arange(1, FRAMES + 1)[:, None, None, None]
)
float_mean = np.zeros((JW, JW, 3), np.float32)
byte_mean = np.zeros((JW, JW, 3), np.uint8)
errors = {"float32 accumulator": [], "8-bit accumulator": []}
for frame in range(FRAMES):  # a loop over frames
    float_mean = whitted_solutions.accumulate(float_mean, samples[frame], frame)
    as_bytes = np.clip(samples[frame], 0, 1) * 255
    byte_mean = np.round(byte_mean + (as_bytes - byte_mean) / (frame + 1)).astype(np.uint8)
    target = np.clip(exact[frame], 0, 1)
    errors["float32 accumulator"].append(np.abs(np.clip(float_mean, 0, 1) - target).mean() * 255)
    errors["8-bit accumulator"].append(np.abs(byte_mean / 255 - target).mean() * 255)
fig, axes = plt.subplots(1, 4, figsize=(15, 3.4), width_ratios=(1, 1, 1, 1.6))
for ax, k in zip(axes, kept):
    ax.imshow(linear_to_srgb(kept[k][crop]))
    ax.set(title=f"after {k} frame{'s' * (k > 1)}", xticks=[], yticks=[])
ax = axes[-1]
for label, err in errors.items():
    ax.plot(range(1, FRAMES + 1), err, marker="o", label=label)
ax.set(
    xlabel="frames averaged",
    ylabel="mean error (8-bit steps)",
    title="running mean against the exact mean",
)
ax.legend()
fig.tight_layout()
plt.show()
print(
    f"after {FRAMES} frames the 8-bit accumulator is {errors['8-bit accumulator'][-1]:.2f} "
    f"steps of 1/255 off the exact mean on average, the float32 one "
    f"{errors['float32 accumulator'][-1]:.1e}"
)

# %% [markdown]
# ## Self-intersection: how far off the surface?
#
# A new ray starts at the hit point $x = o + t\,d$, computed in float32. Rounding puts $x$ a
# little above or below the true surface, and a ray started below it hits the very triangle it
# leaves, at $t \approx 0$: speckles of false shadow called **acne**. The cure is to start the
# new ray a small distance $\epsilon$ off the surface along the normal. But how small? The
# rounding error of a coordinate grows with its size: float32 has 24 bits, so a coordinate near
# $10^4$ is rounded to multiples of $2^{13-23} \approx 10^{-3}$. A fixed $\epsilon = 10^{-4}$,
# fine near the origin, is smaller than one rounding step there. bvhlab scales the offset with
# the point,
#
# $$\epsilon(x) = 2^{-18} \max\bigl(\max_i |x_i|,\ 1\bigr),$$
#
# about 32 rounding steps wherever the point is (Wächter and Binder's "A Fast and Robust Method
# for Avoiding Self-Intersection", in *Ray Tracing Gems*, 2019, scales its offset with the
# point's magnitude for the same reason).
#
# **Why the renderer, not the traversal.** bvhlab's traversal has no guard of its own: a ray's
# interval starts at its $t_{\min}$, 0 by default, exactly as in Embree and OptiX (notebook 1).
# Only the renderer knows that a ray is secondary, which surface it leaves and on which side it
# must start (a reflected or shadow ray outside, a refracted one inside), so the renderer sets
# the start: it moves the origin off the surface by $\epsilon(x)$ and leaves $t_{\min} = 0$. A
# guard inside the traversal would also apply to camera rays and to a user's own queries, where
# a hit at $t = 0$ is a real hit; and a fixed one, like the series' $t > 10^{-4}$ (bvhlab's
# `intersection="mt-series"`), is too small far from the origin and too large on a finely
# detailed model near it. To see what the offset prevents we do one bounce by hand: take the
# primary hits of the scene moved 10,000 units along $x$, start a shadow ray at each float32
# hit point towards the first light, and test it against **its own triangle** with
# $t_{\min} = 0$ after an offset of 0, a fixed $10^{-4}$, and the scaled rule.

# %%
from bvhlab import shading, tlas
from bvhlab.traverse import intersect_triangles

FW, FH = 192, 108
OFFSETS = ("no offset", "fixed 1e-4", "scaled")


def own_triangle_hits(scene):
    """Primary hits of ``scene`` and, per offset rule, whether the shadow ray from each float32
    hit point towards the first light meets the very triangle it leaves."""
    rays = scene.default_rays(FW, FH)
    hits = tlas.intersect(scene.tlas, rays)
    surf = shading.surface_at(scene, hits, rays.origins, rays.directions)
    m = scene.instances.transforms[surf.inst].astype(np.float32)
    own = scene.corners[scene.triangle(surf.inst, hits.prim[surf.ray])]  # object space (K, 3, 3)
    world = np.einsum("kab,kcb->kca", m[:, :3, :3], own) + m[:, None, :3, 3]
    to_light = scene.light_position[0] - surf.point
    to_light /= np.linalg.norm(to_light, axis=1, keepdims=True)
    side = np.where((surf.outward * to_light).sum(1) > 0, 1, -1)[:, None].astype(np.float32)
    self_hits = {}
    for name, eps in zip(
        OFFSETS,
        (
            np.float32(0),
            np.float32(1e-4),
            whitted.offset_distance(surf.point, whitted.OFFSET_RELATIVE, 0.0),
        ),
    ):
        start = surf.point + eps * side * surf.outward
        t, _, _ = intersect_triangles(
            start, to_light, world[:, 0], world[:, 1], world[:, 2], t_min=0.0
        )
        self_hits[name] = np.isfinite(t)
    return surf, self_hits


surf, far_self_hits = own_triangle_hits(scenes.make("whitted+10000"))
panels, labels = [], []
for name, self_hit in far_self_hits.items():
    img = np.full((FW * FH, 3), 0.05, np.float32)
    img[surf.ray] = 0.35
    img[surf.ray[self_hit]] = (1.0, 0.1, 0.1)
    panels.append(img.reshape(FH, FW, 3))
    labels.append(f"{name}: {self_hit.sum()} of {len(self_hit)} self-hits ({self_hit.mean():.0%})")
show(panels, labels, linear=False, width=5.5)
print("; ".join(labels))
_, near_self_hits = own_triangle_hits(scenes.make("whitted"))
print(
    "the same scene at the origin: "
    + "; ".join(f"{name}: {hit.sum()} self-hits" for name, hit in near_self_hits.items())
)

# %% [markdown]
# Red marks the hit points whose shadow ray meets the very triangle it leaves. With no offset
# most of them do (the shares are printed under the panels), in a speckle pattern of acne all
# over the floor and the curved objects.
# The fixed $10^{-4}$ clears the floor but not the spheres and the torus, and that is the
# arithmetic above at work: what matters is the rounding error *along the normal*. The floor's
# normal is $y$, and its points have $y \approx 0$, where float32 is fine-grained; the curved
# surfaces have normals with an $x$ part, and $x \approx 10^4$ is rounded to steps of about
# $10^{-3}$, ten times the fixed offset. The scaled offset leaves only a handful of the
# thousands (the last count of the first line). In bvhlab's renderer the offset is the only guard (the traversal's interval starts at
# 0), so it must clear the surface on every secondary ray; it also keeps a ray off neighbouring
# triangles of a curved surface, and refracted rays (which start *inside* the surface, offset
# the other way) need it as much. At the origin (the second line) both offsets are clean and
# only the missing one shows acne, which is why the bugs of a fixed offset hide in small test
# scenes.
#
# ## Exercise: the critical angle
#
# Light inside the glass sphere ($n_1 = 1.5$) meets the surface towards air ($n_2 = 1$). Above
# which angle of incidence is it totally reflected? Find it with your `refract` (try angles
# from 0 to 90 degrees on a flat surface, as the figure did) or from Snell's law, and pass it
# in degrees.

# %%
answer = None  # the critical angle in degrees

check("critical_angle", answer)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(solutions.critical_angle)

# %%
check("critical_angle", solutions.critical_angle(whitted.refract))

# %% [markdown]
# ## Exercise: what article 8 lights that lies in shadow
#
# Article 8's diffuse shading has no shadow ray. Render the article's scene
# (`checks_whitted.article8_scene()`) from its camera at **48 x 48** pixels, one ray through
# each pixel centre (`scene.default_rays(48, 48)`), and take the diffuse hit points
# (`scene.mirror < 1` for their instance) whose shading normal faces the light
# ($n \cdot (p_\ell - x') > 0$, with $x'$ the start of the shadow ray). What share of them (a
# number between 0 and 1) does a shadow ray find blocked? Those are the points the article
# lights wrongly; among them, your `direct_light` gives 0 exactly where the ray is blocked.

# %%
answer = None  # the share, between 0 and 1

check_whitted("shadow_share", answer)

# %% tags=["hide-output"] jupyter={"outputs_hidden": true}
show_source(whitted_solutions.shadow_share)

# %%
check_whitted(
    "shadow_share",
    whitted_solutions.shadow_share(checks_whitted.article8_scene(), 48, 48),
)
