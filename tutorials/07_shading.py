# %% [markdown]
# # Stage 7: textured, shaded meshes (article 7)
#
# Intersection needs only the three vertices of a triangle; shading needs more: normals and
# texture coordinates per corner. Article 7 splits the two, and so does `bvhlab.Mesh`:
#
# | record | bytes | read by |
# | --- | --- | --- |
# | `Tri`: `vertex0..2`, `centroid` (float32) | 48 | the builders and traversal |
# | `TriEx`: `uv0..2`, `N0..2`, padding (float32) | 64 | the shader, once per hit |
#
# Traversal returns the 16-byte hit record `(t, u, v, inst_prim)`, and everything else is
# rebuilt from it: the point $p = o + t\,d$, the barycentrics $(w, u, v) = (1-u-v, u, v)$, the
# interpolated normal $n = w N_0 + u N_1 + v N_2$, moved to the world by the instance's inverse
# transpose $M^{-T}$ (a plain $M$ would tilt normals under non-uniform scale), and the uv
# $w\,uv_0 + u\,uv_1 + v\,uv_2$ that picks the texel (v runs bottom to top, as in OBJ files).

# %%
import numpy as np
from helpers import show  # sRGB, labelled panels (tutorials/helpers.py)

from bvhlab import scenes, shading, tlas

# %%
globe = scenes.make("globe")  # pyvista's textured globe: ships in its wheel
rays = globe.default_rays(256, 192)
hits = tlas.intersect(globe.tlas, rays, threads=None)
pictures = [
    shading.shade_scene(globe, hits, rays, mode).reshape(192, 256, 3)
    for mode in ("barycentric", "normal", "uv", "textured")
]
show(
    np.concatenate([np.concatenate(pictures[:2], 1), np.concatenate(pictures[2:], 1)]),
    "globe_modes",
)

# %% [markdown]
# Top left is article 7's barycentric picture: red, green and blue are the weights
# $w, u, v$, so every triangle shows its three corners. Top right: the interpolated normal.
# Bottom: uv as red and green, and the texture with a diffuse sun.
#
# ## The article 7 grid
#
# Sixteen instances of one BLAS, each with its own transform, tint and texture (scikit-image's
# brick and grass), under one TLAS.

# %%
grid = scenes.make("article7")
rays = grid.default_rays(320, 200)
hits = tlas.intersect(grid.tlas, rays, threads=None)
show(shading.shade_scene(grid, hits, rays, "textured").reshape(200, 320, 3), "article7")

# %%
s = shading.surface_at(grid, hits, rays.origins, rays.directions)
print(
    "hits",
    len(s.ray),
    "| instances seen",
    np.unique(s.inst).size,
    "| |n| = 1:",
    np.allclose(np.linalg.norm(s.normal, axis=1), 1, atol=1e-5),
)

# %% [markdown]
# ## Exercise
#
# Give one instance of the grid a non-uniform scale (`bvhlab.core.instances.scaling([3, 0.3, 1])`)
# and shade it with normals transformed by $M$ instead of $M^{-T}$. Where does the lighting go
# wrong?
