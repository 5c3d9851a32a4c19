# %% [markdown]
# # Stage 8: Whitted-style ray tracing (article 8)
#
# At each hit a Whitted ray tracer adds direct light from point lights (a *shadow ray* per
# light, any-hit traversal, stops short of the light), then follows a mirror's reflection
# $r = d - 2(d\cdot n)\,n$, or a dielectric's reflection and refraction (Snell's law,
# $\eta = n_1/n_2$, $\cos\theta_t = \sqrt{1-\eta^2(1-\cos^2\theta_i)}$) weighted by
# Schlick's Fresnel term $F = R_0 + (1-R_0)(1-\cos\theta)^5$. Where the square root's argument
# is negative, all light is reflected: total internal reflection. Paths stop after `depth`
# bounces; rays that leave the scene see the sky.
#
# New rays must start off the surface, or float32 rounding lets them hit the surface they
# leave (*acne*). bvhlab moves the origin along the normal by $2^{-18}\max(\max_i|p_i|, 1)$:
# the rounding error of a point grows with its magnitude, so the offset must too.

# %%
import numpy as np
from helpers import show  # sRGB, labelled panels (tutorials/helpers.py)

from bvhlab import scenes
from bvhlab.backends.warp_trace import cuda_available
from bvhlab.render import render

# %%
scene = scenes.make("whitted")
backend = "warp-cuda" if cuda_available() else "warp-cpu"
r = render(scene, 480, 270, depth=4, backend=backend, progress=False)
print(f"{r.rays_cast} rays in {r.seconds:.2f} s on {backend}: {r.mrays_per_s:.2f} Mrays/s")
show(r.image, "whitted")

# %% [markdown]
# Depth by depth: 0 is direct light only, 1 adds the mirror and the glass surface, and so on.

# %%
rows = [
    render(scene, 240, 135, depth=d, backend=backend, progress=False).image for d in (0, 1, 2, 4)
]
show(np.concatenate([np.concatenate(rows[:2], 1), np.concatenate(rows[2:], 1)]), "depths")

# %% [markdown]
# ## Same image, two backends
#
# The numpy wavefront (all paths one bounce at a time) is the reference; the warp kernel walks
# each path depth first. They agree to float rounding:

# %%
a = render(scene, 160, 90, backend="numpy", progress=False)
b = render(scene, 160, 90, backend=backend, progress=False)
print("max |numpy - warp|", np.abs(a.image - b.image).max(), "| rays", a.rays_cast, b.rays_cast)

# %% [markdown]
# ## Self-intersection far from the origin
#
# The same scene moved 10,000 units along x. With no offset (traversal's `T_MIN` only) or a
# fixed one, secondary and shadow rays hit the triangle they start on; the scaled offset does not.

# %%
far = scenes.make("whitted+10000")
images = []
for offset in (0.0, 1e-4, "scaled"):
    stats = {}
    images.append(render(far, 200, 112, offset=offset, progress=False, stats=stats).image)
    print(f"offset {offset!s:7s}: {stats['self_hits']} self-hits")
show(np.concatenate(images, 1), "offsets")

# %% [markdown]
# ## Exercise
#
# Render with `spp=4` (jittered primary rays) and compare the mirror's edge with `spp=1`. Then
# set the glass sphere's `ior` to 1.0: what should the picture show, and does it?
