"""The ``bvhlab`` command line: build, trace, demo, bench."""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from bvhlab.builders import BUILDERS, build_bvh
from bvhlab.trace import BACKENDS


def _add_build_args(p):
    p.add_argument("mesh", help="mesh file (.tri, .obj, .ply, ...) or built-in scene name")
    p.add_argument("--method", choices=BUILDERS, default="binned")
    p.add_argument("--bins", type=int, default=None, help="bins for --method binned (default 8)")


def cmd_build(args) -> int:
    from bvhlab.core.loaders import load

    bvh = build_bvh(load(args.mesh), args.method, args.bins)
    stats = bvh.stats()
    stats["bytes"]["total"] = int(sum(stats["bytes"].values()))
    if args.json:
        print(json.dumps(stats))
        return 0
    print(f"{bvh.mesh.name}: {stats['triangles']} triangles, {args.method} "
          f"{stats['params'] or ''}".rstrip())
    for key in ("nodes", "leaves", "depth", "mean_leaf_size", "sah_cost", "build_ms"):
        value = stats[key]
        print(f"  {key:16s} {value:.3f}" if isinstance(value, float) else f"  {key:16s} {value}")
    print(f"  {'leaf sizes':16s} " + ", ".join(
        f"{size}: {n}" for size, n in enumerate(stats["leaf_size_histogram"]) if n))
    print("  bytes            " + ", ".join(f"{k} {v}" for k, v in stats["bytes"].items()))
    return 0


def cmd_trace(args) -> int:
    from bvhlab.core.loaders import load
    from bvhlab.core.rays import Rays
    from bvhlab.trace import trace

    try:
        with np.load(args.rays) as data:
            if "origins" not in data or "directions" not in data:
                raise ValueError(f"{args.rays}: needs arrays 'origins' and 'directions'")
            rays = Rays(data["origins"], data["directions"],
                        data["tmax"] if "tmax" in data else None)
    except (OSError, EOFError) as err:
        raise ValueError(f"{args.rays}: cannot read rays: {err}") from None
    bvh = build_bvh(load(args.mesh), args.method, args.bins)
    start = time.perf_counter()
    hits = trace(bvh, rays, backend=args.backend)
    seconds = time.perf_counter() - start
    np.savez(args.out, t=hits.t, prim=hits.prim, u=hits.u, v=hits.v)
    print(f"{len(rays)} rays, {int(hits.hit.sum())} hits, {seconds * 1e3:.1f} ms "
          f"({len(rays) / max(seconds, 1e-9) / 1e6:.3f} Mrays/s, {args.backend}) -> {args.out}")
    return 0


def cmd_demo(args) -> int:
    from bvhlab.lab.demo import run, run_world

    if args.world:
        run_world(args.world, out=args.out, size=args.size, backend=args.backend,
                  count=args.count)
    else:
        run(scene=args.scene, out=args.out, size=args.size)
    return 0


def cmd_viz(args) -> int:
    from bvhlab.lab import viz
    from bvhlab.core.loaders import load

    bvh = build_bvh(load(args.mesh), args.method, args.bins)
    if args.what == "levels":
        lo, _, hi = args.depths.partition(":")
        try:
            depths = range(int(lo), int(hi or lo) + 1)
        except ValueError:
            raise ValueError(f"--depths must be first:last, got {args.depths!r}") from None
        viz.plot_levels(bvh, depths, out=args.out, size=args.size)
    else:
        from bvhlab.core.image import write_png

        img, counts = viz.traversal_heatmap(bvh, args.size, args.size, args.what, vmax=args.vmax)
        write_png(args.out, img, srgb=False)
        print(f"{args.what} per ray: mean {counts.mean():.1f}, max {counts.max()}")
    print(f"picture -> {args.out}")
    return 0


def cmd_compare(args) -> int:
    from bvhlab.lab.compare import run

    run(args.meshes, size=args.size, refit_frames=args.frames, backends=tuple(args.backends),
        json_path=args.json, html_path=args.html)
    if args.html:
        print(f"report -> {args.html}")
    return 0


def cmd_robustness(args) -> int:
    from bvhlab.lab.robust import run

    run(quick=args.quick, backends=args.backends, json_path=args.json, svg_path=args.svg)
    if args.svg:
        print(f"plot -> {args.svg}")
    return 0


def cmd_render(args) -> int:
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
        r = whitted.render(scene, args.width, args.height, args.spp, args.depth, args.backend,
                           dtype=np.dtype(args.precision).type, seed=args.seed)
        image, note = r.image, (f"{r.seconds:.2f} s, {r.rays_cast} rays, "
                                f"{r.mrays_per_s:.2f} Mrays/s on {args.backend}")
    else:
        from bvhlab.tlas import intersect

        rays = scene.shaded.default_rays(args.width, args.height)
        start = time.perf_counter()
        hits = intersect(scene.shaded.tlas, rays, threads=None)
        image = shading.shade_scene(scene.shaded, hits, rays, args.mode).reshape(
            args.height, args.width, 3)
        note = f"{time.perf_counter() - start:.2f} s (numpy, {args.mode})"
    exr, png = shading.write_images(image, stem)
    print(f"{scene.name} {args.width}x{args.height}: {note} -> {png}, {exr}")
    return 0


def cmd_bench(args) -> int:
    from bvhlab.lab import bench

    return bench.main(args)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bvhlab", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build", help="build a BVH and print its statistics")
    _add_build_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_build)

    p = sub.add_parser("trace", help="closest hits for rays from an .npz file")
    _add_build_args(p)
    p.add_argument("--rays", required=True, help=".npz with origins, directions (N, 3), tmax (N,)")
    p.add_argument("--out", required=True, help=".npz to write t, prim, u, v")
    p.add_argument("--backend", choices=BACKENDS, default="numpy")
    p.set_defaults(func=cmd_trace)

    p = sub.add_parser("demo", help="the three builders side by side on a built-in scene")
    p.add_argument("--scene", default="spiky:100000")
    p.add_argument("--out", default="demo.png", help="picture of the render")
    p.add_argument("--size", type=int, default=512, help="image width and height")
    p.add_argument("--world", choices=("article5", "article6", "article10"), default=None,
                   help="render an instanced scene (TLAS + BLAS) instead")
    p.add_argument("--count", type=int, default=None, help="instances (article6, article10)")
    p.add_argument("--backend", choices=BACKENDS, default="warp-cpu", help="for --world")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("bench", help="benchmarks (reference measured in the same run)")
    bsub = p.add_subparsers(dest="what", required=True)
    b = bsub.add_parser("build", help="build times against Embree's, SAH cost against full sweep")
    b.add_argument("--meshes", nargs="*", default=None, help="default: ../shared/data and icosphere:1300000")
    b.add_argument("--data", default=None, help="folder of the shared meshes")
    b.add_argument("--repeat", type=int, default=3)
    b.set_defaults(func=cmd_bench)
    t = bsub.add_parser("trace", help="Mrays/s of bvhlab and its peers on three ray sets")
    t.add_argument("--meshes", nargs="*", default=None, help="default: ../shared/data and icosphere:1300000")
    t.add_argument("--data", default=None, help="folder of the shared meshes")
    t.add_argument("--size", type=int, default=1024, help="primary rays: size x size (CPU)")
    t.add_argument("--incoherent", type=int, default=None, help="default 1M (CPU), 4M (GPU)")
    t.add_argument("--sample", type=int, default=1024, help="rays a set checked against the oracle")
    t.add_argument("--threads", type=int, default=None)
    t.add_argument("--repeat", type=int, default=3)
    t.add_argument("--gpu", action="store_true", help="CUDA engines, 1920x1080 and 4M rays")
    t.add_argument("--json", default=None, help="also write the results here")
    t.set_defaults(func=cmd_bench)
    n = bsub.add_parser("numpy", help="numpy traversal: builders x near/unordered, nodes per ray")
    n.add_argument("--mesh", default=None, help="default: armadillo.tri of the shared meshes")
    n.add_argument("--data", default=None, help="folder of the shared meshes")
    n.add_argument("--size", type=int, default=1024)
    n.add_argument("--threads", type=int, default=None)
    n.set_defaults(func=cmd_bench)
    f = bsub.add_parser("detform", help="single-branch vs two-sided parallel test (warp-cpu)")
    f.add_argument("--mesh", default=None, help="default: armadillo.tri of the shared meshes")
    f.add_argument("--data", default=None)
    f.add_argument("--size", type=int, default=1024)
    f.add_argument("--repeat", type=int, default=5)
    f.set_defaults(func=cmd_bench)
    a = bsub.add_parser("animate", help="refit vs rebuild, TLAS builds, article 6 frame times")
    a.add_argument("--mesh", default="icosphere:1000000", help="mesh to animate")
    a.add_argument("--frames", type=int, default=5)
    a.add_argument("--instances", type=int, default=11_042)
    a.add_argument("--instance-mesh", default="spiky:20000")
    a.add_argument("--size", type=int, default=1024)
    a.add_argument("--repeat", type=int, default=5)
    a.set_defaults(func=cmd_bench)

    w = bsub.add_parser("whitted", help="stage 8 frame time and Mrays/s per backend")
    w.add_argument("--scene", default="whitted")
    w.add_argument("--width", type=int, default=1280)
    w.add_argument("--height", type=int, default=720)
    w.add_argument("--spp", type=int, default=1)
    w.add_argument("--depth", type=int, default=4)
    w.add_argument("--repeat", type=int, default=3, help="best of, for the warp backends")
    w.add_argument("--backends", nargs="*", default=None, choices=BACKENDS,
                   help="default: numpy, warp-cpu, and warp-cuda where there is a GPU")
    w.set_defaults(func=cmd_bench)
    e = bsub.add_parser("whitted-error", help="float32/float64 and offsets: time against error")
    e.add_argument("--width", type=int, default=320)
    e.add_argument("--height", type=int, default=180)
    e.add_argument("--depth", type=int, default=4)
    e.add_argument("--far", type=float, nargs="*", default=[0.0, 1000.0, 10000.0],
                   help="distances to move the scene from the origin")
    e.add_argument("--json", default=None)
    e.add_argument("--svg", default="whitted-error.svg")
    e.set_defaults(func=cmd_bench)

    p = sub.add_parser("render", help="render a built-in scene or a mesh (stages 7 and 8)")
    p.add_argument("scene", help="whitted, globe, article7 (or whitted+D: moved D units), or a "
                                 "mesh file")
    p.add_argument("-o", "--out", default="render.png", help="PNG (sRGB); an EXR of the float "
                                                             "buffer is written beside it")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=360)
    p.add_argument("--spp", type=int, default=1, help="jittered samples per pixel")
    p.add_argument("--depth", type=int, default=4, help="reflections + refractions per path")
    p.add_argument("--backend", choices=BACKENDS, default="warp-cpu")
    p.add_argument("--mode", default="whitted",
                   choices=("whitted", "barycentric", "normal", "uv", "textured"),
                   help="whitted ray tracing, or one of stage 7's shading modes")
    p.add_argument("--texture", default=None, help="image for a mesh file's uv (any format "
                                                   "OpenImageIO reads)")
    p.add_argument("--precision", choices=("float32", "float64"), default="float32",
                   help="shading precision (float64: numpy backend only)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=cmd_render)

    p = sub.add_parser("viz", help="pictures of a BVH: traversal heat map or level boxes")
    _add_build_args(p)
    p.add_argument("what", choices=("nodes", "tris", "levels"),
                   help="heat map of nodes visited / triangles tested per ray, or level boxes")
    p.add_argument("--depths", default="0:6", help="levels to draw, as first:last (levels)")
    p.add_argument("--size", type=int, default=512)
    p.add_argument("--vmax", type=float, default=None, help="top of the heat map's colour bar")
    p.add_argument("--out", default="bvh.png")
    p.set_defaults(func=cmd_viz)

    p = sub.add_parser("compare", help="the build-heuristics report: table, JSON, HTML page")
    p.add_argument("meshes", nargs="+", help="mesh files or built-in scene names")
    p.add_argument("--size", type=int, default=128, help="primary rays: size x size")
    p.add_argument("--frames", type=int, default=5, help="twist frames before the refit")
    p.add_argument("--json", default=None)
    p.add_argument("--html", default="compare.html")
    p.add_argument("--backends", nargs="*", default=["numpy", "warp-cpu"], choices=BACKENDS)
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("robustness", help="speed against error of the intersection variants")
    p.add_argument("--quick", action="store_true", help="small cases")
    p.add_argument("--json", default=None)
    p.add_argument("--svg", default="robustness.svg", help="plot of speed against error")
    p.add_argument("--backends", nargs="*", default=["numpy", "warp-cpu"], choices=BACKENDS)
    p.set_defaults(func=cmd_robustness)

    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:
        print(f"bvhlab: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
