# %% [markdown]
# # Stage 9: traversal in warp kernels (CPU threads and CUDA)
#
# `bvhlab.kernels` holds warp kernels that walk the same 32-byte nodes as the numpy reference,
# step for step. `backend="warp-cuda"` runs them on an NVIDIA GPU; this notebook falls back to
# `warp-cpu` (all cores) where there is none.

# %%
import time

import numpy as np

import bvhlab
from bvhlab import binned
from bvhlab.backends.warp_trace import cuda_available
from bvhlab.trace import trace

# %%
backend = "warp-cuda" if cuda_available() else "warp-cpu"
mesh = bvhlab.load("spiky:100000")
bvh = binned.build(mesh)
rays = bvhlab.Rays.looking_at(mesh.bounds, 512, 512)
for b in ("numpy", backend):
    trace(bvh, rays[:1000], backend=b)  # warm up (compiles the kernels once)
    start = time.perf_counter()
    hits = trace(bvh, rays, backend=b)
    print(f"{b:10s} {len(rays) / (time.perf_counter() - start) / 1e6:.2f} Mrays/s")

# %%
np.array_equal(trace(bvh, rays, backend="numpy").record, trace(bvh, rays, backend=backend).record)

# %% [markdown]
# ## Exercise
#
# Compare `intersection='mt'` (plain Möller–Trumbore) against the default (watertight + conservative slab): what does robustness cost in Mrays/s?
