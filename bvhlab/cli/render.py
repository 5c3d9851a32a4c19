"""``bvhlab render``."""

from __future__ import annotations

import time

import numpy as np

from bvhlab.cli.common import add_intersect_arg
from bvhlab.trace import BACKENDS


def register(sub) -> None:
    p = sub.add_parser("render", help="render a built-in scene or a mesh (stages 7 and 8)")
    p.add_argument(
        "scene", help="whitted, globe, article7 (or whitted+D: moved D units), or a mesh file"
    )
    p.add_argument(
        "-o",
        "--out",
        default="render.png",
        help="PNG (sRGB); an EXR of the float buffer is written beside it",
    )
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--spp", type=int, default=1, help="jittered samples per pixel")
    p.add_argument("--depth", type=int, default=4, help="reflections + refractions per path")
    p.add_argument("--backend", choices=BACKENDS, default="warp-cpu")
    add_intersect_arg(p, " of the shading modes other than whitted")
    p.add_argument(
        "--mode",
        default="whitted",
        choices=("whitted", "barycentric", "normal", "uv", "textured"),
        help="whitted ray tracing, or one of stage 7's shading modes",
    )
    p.add_argument(
        "--texture", default=None, help="image for a mesh file's uv (any format OpenImageIO reads)"
    )
    p.add_argument(
        "--precision",
        choices=("float32", "float64"),
        default="float32",
        help="shading precision (float64: numpy backend only)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    from bvhlab import shading, whitted

    if os.path.isfile(args.scene):
        from bvhlab.core.loaders import load

        texture = shading.Texture.read(args.texture) if args.texture else None
        mesh = load(args.scene)
        scene = whitted.Scene.lit(shading.Scene.of_mesh(mesh, texture=texture, name=mesh.name))
    else:
        if args.texture:
            raise ValueError("--texture applies to a mesh file, not to a built-in scene")
        scene = whitted.load_scene(args.scene)
    stem, ext = os.path.splitext(args.out)
    if ext.lower() != ".png":
        raise ValueError(f"--out must end in .png (an .exr is written beside it), got {args.out!r}")
    if args.mode == "whitted":
        r = whitted.render(
            scene,
            args.width,
            args.height,
            args.spp,
            args.depth,
            args.backend,
            dtype=np.dtype(args.precision).type,
            seed=args.seed,
        )
        image, note = (
            r.image,
            (
                f"{r.seconds:.2f} s, {r.rays_cast} rays, "
                f"{r.mrays_per_s:.2f} Mrays/s on {args.backend}"
            ),
        )
    else:
        from bvhlab.trace import trace

        rays = scene.shaded.default_rays(args.width, args.height)
        start = time.perf_counter()
        hits = trace(scene.shaded.tlas, rays, intersection=args.intersect)
        image = shading.shade_scene(scene.shaded, hits, rays, args.mode).reshape(
            args.height, args.width, 3
        )
        note = f"{time.perf_counter() - start:.2f} s (numpy, {args.mode})"
    exr, png = shading.write_images(image, stem)
    print(f"{scene.name} {args.width}x{args.height}: {note} -> {png}, {exr}")
    return 0
