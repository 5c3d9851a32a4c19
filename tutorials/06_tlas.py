# %% [markdown]
# # Stage 6: a TLAS over many instances (article 6)
#
# A top-level tree over the instances' world boxes is rebuilt every frame when instances move.
# Article 6 builds it by agglomerative clustering: repeatedly merge the two clusters that are
# each other's best match (the smallest box around both). bvhlab looks for matches among
# neighbours in Morton order and merges all mutual pairs of a round at once.

# %%
import numpy as np
from helpers import show  # sRGB, labelled panels (tutorials/helpers.py)

import bvhlab
from bvhlab import binned, tlas
from bvhlab.scenes import worlds

# %%
blas = binned.build(bvhlab.load("icosphere:2000"))
for method in tlas.METHODS:
    top = tlas.build(worlds.article6(0.0, blas=blas), method)
    print(f"{method:14s} {top.build_seconds * 1e3:.1f} ms, SAH cost {top.sah_cost():.2f}")

# %%
from bvhlab.trace import trace

scene = worlds.article6(0.5, blas=blas)
top = tlas.build(scene)
bounds = np.stack([scene.world_bounds[:, 0].min(0), scene.world_bounds[:, 1].max(0)])
rays = bvhlab.Rays.looking_at(bounds, 256, 256, direction=(0.3, 1.0, 0.8))
hits = trace(top, rays, backend="warp-cpu")  # warp kernels on the CPU
img = np.where(hits.hit, 0.3 + 0.7 * (hits.inst % 5) / 4, 0).reshape(256, 256)
show(np.repeat(img[..., None], 3, axis=2), "tlas")

# %% [markdown]
# ## Exercise
#
# Time 30 frames of `worlds.article6(t)`: which share of a frame is the TLAS build?
