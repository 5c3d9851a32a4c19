"""Writes the tutorial notebooks (one per article stage) from the cell lists below.

Run ``python tutorials/build_notebooks.py`` after editing; the notebooks are committed without
outputs and executed by ``tests/test_tutorials.py``.
"""

from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).parent
SHOW = '''from IPython.display import Image, display
from bvhlab.core.image import write_png

def show(rgb, name):
    """Write an (H, W, 3) float image to out/NAME.png and display it."""
    path = f"out/{name}.png"
    write_png(path, rgb, srgb=False)
    display(Image(filename=path))'''

NOTEBOOKS = {
    "01_basics": [
        (
            "md",
            """# Stage 1: a first BVH (article 1)

A bounding volume hierarchy puts every triangle in a leaf and every node in a box that holds
its children. A ray that misses a box misses everything inside it, so traversal skips whole
subtrees. bvhlab stores the tree as one flat array of 32-byte nodes:

| field | type | meaning |
| --- | --- | --- |
| `aabb_min` | 3 x float32 | box minimum |
| `left_first` | uint32 | interior: left child index; leaf: first triangle slot |
| `aabb_max` | 3 x float32 | box maximum |
| `tri_count` | uint32 | 0 for an interior node, else the leaf's triangle count |

The children of an interior node are `left_first` and `left_first + 1`; the root is node 0.""",
        ),
        (
            "code",
            "import numpy as np\nimport bvhlab\nfrom bvhlab import naive, traverse, oracle\n"
            + SHOW,
        ),
        (
            "code",
            'mesh = bvhlab.load("article1")   # the article\'s 64 random triangles\n'
            "bvh = naive.build(mesh)\nbvh.stats()",
        ),
        (
            "md",
            """Article 1 splits a node at the midpoint of its longest axis: a triangle goes
left when its centroid lies below the plane. It stops at two triangles a leaf.""",
        ),
        ("code", "bvh.nodes[:6]"),
        (
            "md",
            """## Traversal

For every ray we walk the tree with a stack. Article 1 visits the left child first, whatever
its distance (`order="unordered"`); the triangle test is Möller–Trumbore.""",
        ),
        (
            "code",
            "rays = bvhlab.Rays.looking_at(mesh.bounds, 160, 160)\n"
            'hits = traverse.intersect(bvh, rays, order="unordered", intersection="mt", counters=True)\n'
            'print("hit", hits.hit.mean(), "nodes per ray", hits.nodes_visited.mean())\n'
            "shade = np.where(hits.hit, 0.3 + 0.7 * (hits.prim % 7) / 6, 0).reshape(160, 160)\n"
            'show(np.repeat(shade[..., None], 3, axis=2), "basics")',
        ),
        (
            "md",
            "The float64 brute-force oracle tests every triangle; the BVH must give the same closest hits:",
        ),
        (
            "code",
            "_, t_ref = oracle.intersect_brute(mesh, rays)\noracle.agreement(hits, t_ref).mean()",
        ),
        (
            "md",
            """## Exercise

Build `bvhlab.load("soup:20000")` with `naive.build` and compare nodes visited per ray for
`order="unordered"` and `order="near"`. Why does the near child first help?""",
        ),
    ],
    "02_sah": [
        (
            "md",
            r"""# Stage 2: the surface area heuristic (article 2)

A ray that hits a node's box hits a child's box with probability about
$A_{child} / A_{node}$ (the ratio of surface areas). Splitting a node of $n$ triangles into
$n_L$ and $n_R$ costs about

$$C = n_L A_L + n_R A_R,$$

and a split is worth it when it beats $n A_{node}$, the cost of keeping a leaf. The full sweep
tries every split in centroid order on every axis. The tree's cost is

$$C_{tree} = c_t \sum_{interior} \frac{A}{A_{root}} + c_i \sum_{leaves} n \frac{A}{A_{root}}.$$""",
        ),
        (
            "code",
            "import numpy as np\nimport bvhlab\nfrom bvhlab import naive, sah, traverse\nfrom bvhlab.lab import viz\n"
            + SHOW,
        ),
        (
            "code",
            'mesh = bvhlab.load("spiky:20000")\n'
            'trees = {"naive": naive.build(mesh), "sah": sah.build(mesh)}\n'
            "for name, t in trees.items():\n"
            "    s = t.stats()\n"
            "    print(f\"{name:6s} SAH cost {s['sah_cost']:.2f}  depth {s['depth']}  build {s['build_ms']:.0f} ms\")",
        ),
        (
            "md",
            """Article 2 also orders traversal: of two children hit, visit the nearer first
and push the other. Closer hits found early cull the far boxes.""",
        ),
        (
            "code",
            "rays = bvhlab.Rays.looking_at(mesh.bounds, 128, 128)\n"
            'for order in ("unordered", "near"):\n'
            '    h = traverse.intersect(trees["sah"], rays, order=order, counters=True)\n'
            '    print(order, "nodes/ray", h.nodes_visited.mean().round(1), "triangles/ray", h.tris_tested.mean().round(2))',
        ),
        ("md", "Heat maps of nodes visited per ray (same colour scale): the SAH tree is cooler."),
        (
            "code",
            "for name, t in trees.items():\n"
            '    img, _ = viz.traversal_heatmap(t, 160, 160, "nodes", vmax=120)\n'
            '    show(img, f"heat_{name}")',
        ),
        (
            "md",
            "## Exercise\n\nWhat happens to the SAH cost and the heat map with `sah.build(mesh, traversal_cost=1)`?",
        ),
    ],
    "03_binned": [
        (
            "md",
            """# Stage 3: binned SAH (article 3)

The full sweep evaluates every split. Binning evaluates only the planes between `bins` equal
slices of the node's centroid range: much less work, slightly worse trees. bvhlab keeps each
node's triangles sorted per axis, so a bin's triangles are one run of the sorted order.""",
        ),
        ("code", "import time\nimport numpy as np\nimport bvhlab\nfrom bvhlab import binned, sah"),
        (
            "code",
            'mesh = bvhlab.load("icosphere:60000")\n'
            "full = sah.build(mesh)\n"
            "print(f\"full sweep: {full.build_seconds * 1e3:.0f} ms, cost {full.stats()['sah_cost']:.2f}\")\n"
            "for bins in (4, 8, 16, 32, 64):\n"
            "    t = binned.build(mesh, bins=bins)\n"
            '    ratio = t.stats()["sah_cost"] / full.stats()["sah_cost"]\n'
            '    print(f"{bins:3d} bins: {t.build_seconds * 1e3:5.0f} ms, cost x{ratio:.4f} of the sweep")',
        ),
        (
            "md",
            "## Exercise\n\nPlot build time against SAH cost for the bin counts above. Where does adding bins stop paying?",
        ),
    ],
    "04_animation": [
        (
            "md",
            """# Stage 4: refit and rebuild (article 4)

When vertices move but the triangles stay the same, a *refit* keeps the tree and recomputes
the boxes bottom-up: leaves from their triangles, interior nodes as the union of their
children. It is fast, but the tree was chosen for the old positions, so its SAH cost grows.""",
        ),
        (
            "code",
            "import numpy as np\nimport bvhlab\nfrom bvhlab import binned, refit\nfrom bvhlab.core.bvh import sah_cost",
        ),
        (
            "code",
            'mesh = bvhlab.load("terrain:40000")\ntree = binned.build(mesh)\n'
            "for frame in range(1, 6):\n"
            "    moved = refit.twist(mesh, 0.4 * frame)\n"
            "    fitted = refit.refit(tree, moved)\n"
            "    fresh = binned.build(moved)\n"
            '    print(f"frame {frame}: refit {fitted.build_seconds*1e3:5.1f} ms, rebuild {fresh.build_seconds*1e3:5.0f} ms, "\n'
            '          f"cost x{sah_cost(fitted) / sah_cost(fresh):.3f}")',
        ),
        (
            "md",
            "An explosion degrades a refitted tree fast; a policy rebuilds once the cost has grown too much:",
        ),
        (
            "code",
            "soup = refit.explode(mesh, 0.0)\npolicy = refit.RefitPolicy(binned.build, threshold=1.5)\n"
            "for frame in range(8):\n"
            "    policy.update(refit.explode(mesh, 0.03 * frame))\n"
            '[(e["action"], round(e["cost_ratio"], 2)) for e in policy.log]',
        ),
        (
            "md",
            "## Exercise\n\nFind the threshold that minimises refit + rebuild + traversal time over 30 frames of `explode`.",
        ),
    ],
    "05_instances": [
        (
            "md",
            r"""# Stage 5: instances (article 5)

An instance shows a BLAS (a BVH over one mesh) through a 4x4 transform $M$. A world ray
$o + t d$ meets it in object space as $M^{-1} o + t\, M^{-1} d$. The direction is *not*
renormalised, so $t$ means the same in both spaces and hits of different instances compare
directly, also with non-uniform scale or mirroring.""",
        ),
        (
            "code",
            "import numpy as np\nimport bvhlab\nfrom bvhlab import binned, tlas, oracle\nfrom bvhlab.scenes import worlds\n"
            "from bvhlab.core.instances import Instances, rotation, scaling, translation\n" + SHOW,
        ),
        (
            "code",
            'blas = binned.build(bvhlab.load("spiky:5000"))\n'
            "scene = Instances.of(blas, np.stack([translation([-1.2, 0, 0]),\n"
            "                                     translation([1.2, 0, 0]) @ scaling([1, -1.5, 0.7])]))\n"
            "top = tlas.build(scene)\n"
            "bounds = np.stack([scene.world_bounds[:, 0].min(0), scene.world_bounds[:, 1].max(0)])\n"
            "rays = bvhlab.Rays.looking_at(bounds, 160, 160)\n"
            "hits = tlas.intersect(top, rays)\n"
            "img = np.where(hits.hit, 0.25 + 0.75 * (hits.inst + 1) / 2, 0).reshape(160, 160)\n"
            'show(np.repeat(img[..., None], 3, axis=2), "instances")',
        ),
        (
            "md",
            "The oracle checks the instanced traversal against all triangles moved into the world:",
        ),
        (
            "code",
            "_, t_ref = oracle.intersect_brute(scene.flatten(), rays)\noracle.agreement(hits, t_ref).mean()",
        ),
        (
            "md",
            "## Exercise\n\nMirror an instance (`scaling([-1, 1, 1])`). Do its normals still face the camera? Why?",
        ),
    ],
    "06_tlas": [
        (
            "md",
            """# Stage 6: a TLAS over many instances (article 6)

A top-level tree over the instances' world boxes is rebuilt every frame when instances move.
Article 6 builds it by agglomerative clustering: repeatedly merge the two clusters that are
each other's best match (the smallest box around both). bvhlab looks for matches among
neighbours in Morton order and merges all mutual pairs of a round at once.""",
        ),
        (
            "code",
            "import time\nimport numpy as np\nimport bvhlab\nfrom bvhlab import binned, tlas\nfrom bvhlab.scenes import worlds\n"
            + SHOW,
        ),
        (
            "code",
            'blas = binned.build(bvhlab.load("icosphere:2000"))\n'
            "for method in tlas.METHODS:\n"
            "    top = tlas.build(worlds.article6(0.0, blas=blas), method)\n"
            '    print(f"{method:14s} {top.build_seconds * 1e3:.1f} ms, SAH cost {top.sah_cost():.2f}")',
        ),
        (
            "code",
            "from bvhlab.trace import trace\n"
            "scene = worlds.article6(0.5, blas=blas)\ntop = tlas.build(scene)\n"
            "bounds = np.stack([scene.world_bounds[:, 0].min(0), scene.world_bounds[:, 1].max(0)])\n"
            "rays = bvhlab.Rays.looking_at(bounds, 256, 256, direction=(0.3, 1.0, 0.8))\n"
            'hits = trace(top, rays, backend="warp-cpu")   # warp kernels on the CPU\n'
            "img = np.where(hits.hit, 0.3 + 0.7 * (hits.inst % 5) / 4, 0).reshape(256, 256)\n"
            'show(np.repeat(img[..., None], 3, axis=2), "tlas")',
        ),
        (
            "md",
            "## Exercise\n\nTime 30 frames of `worlds.article6(t)`: which share of a frame is the TLAS build?",
        ),
    ],
    "07_shading": [
        (
            "md",
            """# Stage 7: textured, shaded meshes (article 7)

Intersection needs only the three vertices of a triangle; shading needs more: normals and
texture coordinates per corner. Article 7 splits the two, and so does `bvhlab.Mesh`:

| record | bytes | read by |
| --- | --- | --- |
| `Tri`: `vertex0..2`, `centroid` (float32) | 48 | the builders and traversal |
| `TriEx`: `uv0..2`, `N0..2`, padding (float32) | 64 | the shader, once per hit |

Traversal returns the 16-byte hit record `(t, u, v, inst_prim)`, and everything else is
rebuilt from it: the point $p = o + t\\,d$, the barycentrics $(w, u, v) = (1-u-v, u, v)$, the
interpolated normal $n = w N_0 + u N_1 + v N_2$, moved to the world by the instance's inverse
transpose $M^{-T}$ (a plain $M$ would tilt normals under non-uniform scale), and the uv
$w\\,uv_0 + u\\,uv_1 + v\\,uv_2$ that picks the texel (v runs bottom to top, as in OBJ files).""",
        ),
        (
            "code",
            "import numpy as np\nimport bvhlab\nfrom bvhlab import scenes, shading, tlas\n" + SHOW,
        ),
        (
            "code",
            'globe = scenes.make("globe")  # pyvista\'s textured globe: ships in its wheel\n'
            "rays = globe.default_rays(256, 192)\n"
            "hits = tlas.intersect(globe.tlas, rays, threads=None)\n"
            "pictures = [shading.shade_scene(globe, hits, rays, mode).reshape(192, 256, 3)\n"
            '            for mode in ("barycentric", "normal", "uv", "textured")]\n'
            'show(np.concatenate([np.concatenate(pictures[:2], 1), np.concatenate(pictures[2:], 1)]), "globe_modes")',
        ),
        (
            "md",
            """Top left is article 7's barycentric picture: red, green and blue are the weights
$w, u, v$, so every triangle shows its three corners. Top right: the interpolated normal.
Bottom: uv as red and green, and the texture with a diffuse sun.

## The article 7 grid

Sixteen instances of one BLAS, each with its own transform, tint and texture (scikit-image's
brick and grass), under one TLAS.""",
        ),
        (
            "code",
            'grid = scenes.make("article7")\nrays = grid.default_rays(320, 200)\n'
            "hits = tlas.intersect(grid.tlas, rays, threads=None)\n"
            'show(shading.shade_scene(grid, hits, rays, "textured").reshape(200, 320, 3), "article7")',
        ),
        (
            "code",
            "s = shading.surface_at(grid, hits, rays.origins, rays.directions)\n"
            'print("hits", len(s.ray), "| instances seen", np.unique(s.inst).size,\n'
            '      "| |n| = 1:", np.allclose(np.linalg.norm(s.normal, axis=1), 1, atol=1e-5))',
        ),
        (
            "md",
            """## Exercise

Give one instance of the grid a non-uniform scale (`bvhlab.core.instances.scaling([3, 0.3, 1])`)
and shade it with normals transformed by $M$ instead of $M^{-T}$. Where does the lighting go
wrong?""",
        ),
    ],
    "08_whitted": [
        (
            "md",
            """# Stage 8: Whitted-style ray tracing (article 8)

At each hit a Whitted ray tracer adds direct light from point lights (a *shadow ray* per
light, any-hit traversal, stops short of the light), then follows a mirror's reflection
$r = d - 2(d\\cdot n)\\,n$, or a dielectric's reflection and refraction (Snell's law,
$\\eta = n_1/n_2$, $\\cos\\theta_t = \\sqrt{1-\\eta^2(1-\\cos^2\\theta_i)}$) weighted by
Schlick's Fresnel term $F = R_0 + (1-R_0)(1-\\cos\\theta)^5$. Where the square root's argument
is negative, all light is reflected: total internal reflection. Paths stop after `depth`
bounces; rays that leave the scene see the sky.

New rays must start off the surface, or float32 rounding lets them hit the surface they
leave (*acne*). bvhlab moves the origin along the normal by $2^{-18}\\max(\\max_i|p_i|, 1)$:
the rounding error of a point grows with its magnitude, so the offset must too.""",
        ),
        (
            "code",
            "import time\nimport numpy as np\nimport bvhlab\nfrom bvhlab import scenes\n"
            "from bvhlab.backends.warp_trace import cuda_available\nfrom bvhlab.render import render\n"
            + SHOW,
        ),
        (
            "code",
            'scene = scenes.make("whitted")\n'
            'backend = "warp-cuda" if cuda_available() else "warp-cpu"\n'
            "r = render(scene, 480, 270, depth=4, backend=backend, progress=False)\n"
            'print(f"{r.rays_cast} rays in {r.seconds:.2f} s on {backend}: {r.mrays_per_s:.2f} Mrays/s")\n'
            'show(r.image, "whitted")',
        ),
        (
            "md",
            "Depth by depth: 0 is direct light only, 1 adds the mirror and the glass surface, and so on.",
        ),
        (
            "code",
            "rows = [render(scene, 240, 135, depth=d, backend=backend, progress=False).image\n"
            "        for d in (0, 1, 2, 4)]\n"
            'show(np.concatenate([np.concatenate(rows[:2], 1), np.concatenate(rows[2:], 1)]), "depths")',
        ),
        (
            "md",
            """## Same image, two backends

The numpy wavefront (all paths one bounce at a time) is the reference; the warp kernel walks
each path depth first. They agree to float rounding:""",
        ),
        (
            "code",
            'a = render(scene, 160, 90, backend="numpy", progress=False)\n'
            "b = render(scene, 160, 90, backend=backend, progress=False)\n"
            'print("max |numpy - warp|", np.abs(a.image - b.image).max(), "| rays", a.rays_cast, b.rays_cast)',
        ),
        (
            "md",
            """## Self-intersection far from the origin

The same scene moved 10,000 units along x. With no offset (traversal's `T_MIN` only) or a
fixed one, secondary and shadow rays hit the triangle they start on; the scaled offset does not.""",
        ),
        (
            "code",
            'far = scenes.make("whitted+10000")\nimages = []\n'
            'for offset in (0.0, 1e-4, "scaled"):\n'
            "    stats = {}\n"
            "    images.append(render(far, 200, 112, offset=offset, progress=False, stats=stats).image)\n"
            "    print(f\"offset {offset!s:7s}: {stats['self_hits']} self-hits\")\n"
            'show(np.concatenate(images, 1), "offsets")',
        ),
        (
            "md",
            """## Exercise

Render with `spp=4` (jittered primary rays) and compare the mirror's edge with `spp=1`. Then
set the glass sphere's `ior` to 1.0: what should the picture show, and does it?""",
        ),
    ],
    "09_gpu": [
        (
            "md",
            """# Stage 9: traversal in warp kernels (CPU threads and CUDA)

`bvhlab.kernels` holds warp kernels that walk the same 32-byte nodes as the numpy reference,
step for step. `backend="warp-cuda"` runs them on an NVIDIA GPU; this notebook falls back to
`warp-cpu` (all cores) where there is none.""",
        ),
        (
            "code",
            "import time\nimport numpy as np\nimport bvhlab\nfrom bvhlab import binned\n"
            "from bvhlab.trace import trace\nfrom bvhlab.backends.warp_trace import cuda_available",
        ),
        (
            "code",
            'backend = "warp-cuda" if cuda_available() else "warp-cpu"\n'
            'mesh = bvhlab.load("spiky:100000")\nbvh = binned.build(mesh)\n'
            "rays = bvhlab.Rays.looking_at(mesh.bounds, 512, 512)\n"
            'for b in ("numpy", backend):\n'
            "    trace(bvh, rays[:1000], backend=b)  # warm up (compiles the kernels once)\n"
            "    start = time.perf_counter(); hits = trace(bvh, rays, backend=b)\n"
            '    print(f"{b:10s} {len(rays) / (time.perf_counter() - start) / 1e6:.2f} Mrays/s")',
        ),
        (
            "code",
            'np.array_equal(trace(bvh, rays, backend="numpy").record, trace(bvh, rays, backend=backend).record)',
        ),
        (
            "md",
            "## Exercise\n\nCompare `intersection='mt'` (plain Möller–Trumbore) against the default (watertight + conservative slab): what does robustness cost in Mrays/s?",
        ),
    ],
}


def main():
    for name, cells in NOTEBOOKS.items():
        nb = new_notebook(
            cells=[
                new_markdown_cell(src) if kind == "md" else new_code_cell(src)
                for kind, src in cells
            ]
        )
        nb.metadata["kernelspec"] = {
            "name": "python3",
            "display_name": "Python 3",
            "language": "python",
        }
        nbformat.write(nb, HERE / f"{name}.ipynb")
        print("wrote", name)


if __name__ == "__main__":
    main()
