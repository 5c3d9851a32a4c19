"""``bvhlab render``."""

from __future__ import annotations

import time

import numpy as np

from bvhlab.trace import BACKENDS


def register(sub) -> None:
    p = sub.add_parser("render", help="render a built-in scene or a mesh (stages 7 and 8)")
    p.add_argument(
        "scene",
        help="a scene of bvhlab.scenes (whitted, globe, article7, whitted+D: moved D units, "
        "or any mesh or world there, grey and lit) or a mesh file",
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

    from bvhlab import scenes, shading
    from bvhlab.core.image import write_exr, write_png
    from bvhlab.render import render

    if os.path.isfile(args.scene):
        from bvhlab.core.loaders import load

        texture = shading.Texture.read(args.texture) if args.texture else None
        mesh = load(args.scene)
        scene = shading.Scene.of_mesh(mesh, texture=texture, name=mesh.name).lit()
    else:
        if args.texture:
            raise ValueError("--texture applies to a mesh file, not to a built-in scene")
        scene = scenes.make_scene(args.scene)
    stem, ext = os.path.splitext(args.out)
    if ext.lower() != ".png":
        raise ValueError(f"--out must end in .png (an .exr is written beside it), got {args.out!r}")
    if args.mode == "whitted":
        r = render(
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
        from bvhlab.tlas import intersect

        rays = scene.default_rays(args.width, args.height)
        start = time.perf_counter()
        hits = intersect(scene.tlas, rays, threads=None)
        image = shading.shade_scene(scene, hits, rays, args.mode).reshape(
            args.height, args.width, 3
        )
        note = f"{time.perf_counter() - start:.2f} s (numpy, {args.mode})"
    exr, png = f"{stem}.exr", f"{stem}.png"
    write_exr(exr, image)
    write_png(png, image)
    print(f"{scene.name} {args.width}x{args.height}: {note} -> {png}, {exr}")
    return 0
