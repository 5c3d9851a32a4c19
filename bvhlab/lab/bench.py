"""Benchmarks: ``bvhlab bench build`` and ``bvhlab bench trace``.

Every figure is measured against a reference in the same run (Embree through ``embreex``, an
optional ``bench`` extra) and printed as a ratio, since these machines are shared and noisy.
Benchmarks are not tests: nothing here asserts a time.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from bvhlab.builders import build_bvh
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays

SHARED_MESHES = (
    "armadillo.tri",
    "bigben.tri",
    "unity.tri",
    "dragon.obj",
    "teapot.obj",
    "bunny.obj",
)
BIG_SCENE = "icosphere:1300000"


def data_dir(explicit=None) -> Path | None:
    """The folder of the shared meshes: ``explicit``, ``$BVHLAB_DATA``, or ``../shared/data``
    beside the checkout or the working directory."""
    candidates = [
        explicit,
        os.environ.get("BVHLAB_DATA"),
        Path(__file__).resolve().parents[2] / "shared" / "data",
        Path.cwd().parent / "shared" / "data",
    ]
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    return None


def _best_of(fn, repeat: int):
    best, result = np.inf, None
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def _mesh_list(args):
    if args.meshes:
        return list(args.meshes)
    folder = data_dir(args.data)
    found = [str(folder / m) for m in SHARED_MESHES] if folder else []
    if not found:
        print("(shared meshes not found: pass --data or set BVHLAB_DATA)")
    return found + [BIG_SCENE]


def bench_build(args) -> int:
    from bvhlab.lab import peers

    rows = []
    header = (
        f"{'mesh':18s} {'tris':>8s} {'embree ms':>9s} {'binned8 ms':>10s} {'x embree':>8s} "
        f"{'sah ms':>8s} {'x embree':>8s} {'sah cost':>8s} {'b8/sah':>7s} {'b32/sah':>7s}"
    )
    print(
        "build times are the best of", args.repeat, "runs (full sweep: one run above 1M triangles)"
    )
    print(header)
    for name in _mesh_list(args):
        mesh = load(name)
        big = len(mesh) > 1_000_000
        try:
            t_embree, _ = _best_of(lambda: peers.embree_scene(mesh), args.repeat)
        except peers.Unavailable as err:
            raise ValueError(
                f"the reference needs embreex ({err}): pip install 'bvhlab[bench]'"
            ) from None
        t_binned, b8 = _best_of(lambda: build_bvh(mesh, "binned", 8), args.repeat)
        t_sah, full = _best_of(lambda: build_bvh(mesh, "sah"), 1 if big else args.repeat)
        b32 = build_bvh(mesh, "binned", 32)
        ref = full.stats()["sah_cost"]
        row = {
            "mesh": mesh.name,
            "triangles": len(mesh),
            "embree_ms": 1e3 * t_embree,
            "binned8_ms": 1e3 * t_binned,
            "sah_ms": 1e3 * t_sah,
            "sah_cost": ref,
            "binned8_cost_ratio": b8.stats()["sah_cost"] / ref,
            "binned32_cost_ratio": b32.stats()["sah_cost"] / ref,
        }
        rows.append(row)
        print(
            f"{row['mesh'][:18]:18s} {len(mesh):8d} {row['embree_ms']:9.1f} {row['binned8_ms']:10.1f} "
            f"{t_binned / t_embree:8.2f} {row['sah_ms']:8.0f} {t_sah / t_embree:8.2f} {ref:8.2f} "
            f"{row['binned8_cost_ratio']:7.4f} {row['binned32_cost_ratio']:7.4f}",
            flush=True,
        )
    return 0


def surface_points(mesh, n: int, rng) -> np.ndarray:
    """(n, 3) float64 points uniform over the mesh's triangles (by count, not area)."""
    c = mesh.corners[rng.integers(0, len(mesh), n)].astype(np.float64)
    r1, r2 = rng.random((2, n, 1))
    s = np.sqrt(r1)
    return (1 - s) * c[:, 0] + s * (1 - r2) * c[:, 1] + s * r2 * c[:, 2]


def incoherent_rays(mesh, n: int, seed: int = 0) -> Rays:
    """Rays between random points on and around the mesh: each end is, with even odds, on the
    surface or uniform in the mesh's box grown by 10%; unit directions, no ``t_max``. Each ray
    starts a thousandth of the way to its other end, off the surface its point may lie on."""
    rng = np.random.default_rng(seed)
    lo, hi = mesh.bounds.astype(np.float64)
    grow = 0.1 * (hi - lo)

    def ends():
        box = lo - grow + rng.random((n, 3)) * (hi - lo + 2 * grow)
        return np.where(rng.random((n, 1)) < 0.5, surface_points(mesh, n, rng), box)

    a, b = ends(), ends()
    d = b - a
    d[np.linalg.norm(d, axis=1) == 0] = (1.0, 0.0, 0.0)
    return Rays(a + 1e-3 * d, d / np.linalg.norm(d, axis=1, keepdims=True))


def shadow_rays(mesh, primary: Rays, hits) -> Rays:
    """Segments from the primary hit points towards a point light above the mesh; each starts
    a thousandth of the way along, so no engine needs its own self-intersection offset."""
    lo, hi = mesh.bounds.astype(np.float64)
    light = (lo + hi) / 2 + np.array([0.6, 1.5, 0.8]) * (hi - lo)
    p = hits.points(primary)[hits.hit].astype(np.float64)
    d = light - p
    return Rays(p + 1e-3 * d, 0.999 * d, np.float32(0.998))


#: The wide layouts (bvhlab.wide) measured as rows of ``bench trace``, beside the binary tree.
WIDE_ROWS = ("bvh4", "bvh8", "cwbvh")


def _engines(mesh, gpu: bool, threads: int, binned_tree=None):
    """(name, prepare) pairs; prepare(rays, any_hit) -> run() -> t. Unavailable peers are
    reported and skipped."""
    from bvhlab.backends.warp_trace import Launch
    from bvhlab.lab import peers
    from bvhlab.traverse import intersect

    trees = {"binned": binned_tree or build_bvh(mesh, "binned")}

    def ours(backend, method, n_threads, layout="bvh2"):
        tree = trees[method]

        def prepare(rays, any_hit=False):
            if layout != "bvh2":  # the wide layouts (bvhlab.wide), robust intersection
                from bvhlab.backends.warp_wide import WideLaunch
                from bvhlab.wide import layout_of

                launch = WideLaunch(layout_of(tree, layout), rays, backend, any_hit=any_hit)
                return (lambda: launch(n_threads)), (lambda: launch.result().t)
            if backend == "numpy":
                last = {}

                def run():
                    last["t"] = intersect(tree, rays, any_hit=any_hit, threads=n_threads).t

                return run, lambda: last["t"]
            launch = Launch(tree, rays, backend, any_hit=any_hit)
            return (lambda: launch(n_threads)), (lambda: launch.result().t)

        return prepare

    # the first engine is the reference of the ratio column: Embree on the CPU, the fastest
    # wp.Mesh constructor measured on the GPU (cubql)
    if gpu:
        peer_list = [
            (f"wp.Mesh cuda {c}", lambda c=c: peers.warp_mesh(mesh, "cuda:0", c))
            for c in ("cubql", "lbvh", "sah", "median")
        ]
        ours_list = [(f"bvhlab warp-cuda ({m})", ours("warp-cuda", m, 1)) for m in trees]
        ours_list += [
            (f"bvhlab warp-cuda {lay}", ours("warp-cuda", "binned", 1, lay)) for lay in WIDE_ROWS
        ]
    else:
        peer_list = [
            ("embreex (1 thread)", lambda: peers.embree(mesh)),
            ("open3d (all cores)", lambda: peers.open3d(mesh)),
        ]
        peer_list += [
            (f"wp.Mesh cpu {c}", lambda c=c: peers.warp_mesh(mesh, "cpu", c))
            for c in ("sah", "median")
        ]
        ours_list = [
            ("bvhlab warp-cpu 1 thread", ours("warp-cpu", "binned", 1)),
            (f"bvhlab warp-cpu {threads} threads", ours("warp-cpu", "binned", threads)),
            ("bvhlab numpy", ours("numpy", "binned", threads)),
        ]
        for lay in WIDE_ROWS:
            ours_list += [
                (f"bvhlab warp-cpu {lay} 1 thr", ours("warp-cpu", "binned", 1, lay)),
                (f"bvhlab warp-cpu {lay} {threads} thr", ours("warp-cpu", "binned", threads, lay)),
            ]
        tail = [("trimesh python (small set)", lambda: peers.trimesh_python(mesh))]
    engines = []
    for name, make in peer_list:
        try:
            engines.append((name, make()))
        except peers.Unavailable as err:
            print(f"  (skipped {name}: {err})")
    engines += ours_list
    for name, make in [] if gpu else tail:
        try:
            engines.append((name, make()))
        except peers.Unavailable as err:
            print(f"  (skipped {name}: {err})")
    return engines


def bench_trace(args) -> int:
    """Mrays/s of bvhlab and its peers on three ray sets, with agreement against the oracle."""
    import json

    from bvhlab.oracle import agreement, intersect_brute
    from bvhlab.traverse import intersect

    gpu = args.gpu
    threads = args.threads or os.cpu_count()
    names = args.meshes or _mesh_list(args)
    width, height = (1920, 1080) if gpu else (args.size, args.size)
    n_incoherent = args.incoherent or (4_000_000 if gpu else 1_000_000)
    results = []
    for name in names:
        mesh = load(name)
        primary = Rays.looking_at(mesh.bounds, width, height)
        binned_tree = build_bvh(mesh, "binned")
        first = intersect(binned_tree, primary, threads=threads)
        sets = {
            "primary": primary,
            "incoherent": incoherent_rays(mesh, n_incoherent),
            "shadow": shadow_rays(mesh, primary, first),
        }
        rng = np.random.default_rng(1)
        # the brute-force oracle costs rays x triangles: fewer rays on big meshes
        n_check = int(min(args.sample, max(64, 2e8 // len(mesh))))
        samples = {
            k: rng.choice(len(r), min(len(r), n_check), replace=False) for k, r in sets.items()
        }
        refs = {k: intersect_brute(mesh, r[samples[k]])[1] for k, r in sets.items()}
        print(
            f"\n{mesh.name}: {len(mesh)} triangles; primary {width}x{height}, "
            f"{len(sets['incoherent'])} incoherent, {len(sets['shadow'])} shadow rays (any hit); "
            f"agreement with the float64 oracle on {n_check} rays a set"
        )
        if gpu:
            from bvhlab.backends.warp_trace import _warp

            wp = _warp()
            print(
                f"GPU: {wp.get_device('cuda:0').name}, warp {wp.__version__}; best of {args.repeat}"
            )
        engines = _engines(mesh, gpu, threads, binned_tree)
        print(
            f"{'engine':30s}"
            + "".join(f" {k + ' Mr/s':>16s} {'ratio':>6s} {'agree':>7s}" for k in sets)
        )
        base = {}
        for label, prepare in engines:
            row = {"mesh": mesh.name, "engine": label}
            line = f"{label[:30]:30s}"
            for key, rays in sets.items():
                small = "trimesh" in label
                subset = samples[key][: min(2000, n_check)] if small else None
                batch = rays[subset] if small else rays
                try:
                    run, fetch = prepare(batch, key == "shadow")
                    repeat = 1 if ("numpy" in label or small) else args.repeat
                    if repeat > 1:
                        run()  # warm-up: compiles or loads kernels, commits lazy builds
                    seconds, _ = _best_of(run, repeat)
                    t = fetch()
                except Exception as err:  # a peer failing on one set should not end the run
                    print(f"  ({label} on {key}: {type(err).__name__}: {err})")
                    line += f" {'-':>16s} {'':>6s} {'':>7s}"
                    continue
                mrays = len(batch) / seconds / 1e6
                picked = slice(None) if small else samples[key]
                t_sample = t[: len(subset)] if small else t[picked]
                ref = refs[key][: len(subset)] if small else refs[key]
                if key == "shadow":
                    ok = np.isfinite(t_sample) == np.isfinite(ref)
                else:
                    ok = agreement(t_sample, ref)
                base.setdefault(key, mrays)
                row[key] = {
                    "mrays_per_s": mrays,
                    "agreement": float(ok.mean()),
                    "ratio_to_first": mrays / base[key],
                }
                line += f" {mrays:16.4g} {mrays / base[key]:6.2f} {ok.mean():7.4f}"
            results.append(row)
            print(line, flush=True)
        print("ratio: Mrays/s over the table's first engine, measured in this run")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
        print(f"-> {args.json}")
    return 0


def bench_numpy(args) -> int:
    """The numpy reference on primary rays: builders x orders, with nodes and triangles per ray."""
    from bvhlab.oracle import agreement, intersect_brute
    from bvhlab.traverse import intersect

    name = args.mesh
    if name is None:
        folder = data_dir(args.data)
        if folder is None:
            raise ValueError("armadillo.tri not found: pass --mesh, --data or set BVHLAB_DATA")
        name = str(folder / "armadillo.tri")
    mesh = load(name)
    rays = Rays.looking_at(mesh.bounds, args.size, args.size)
    threads = args.threads or os.cpu_count()
    sample = np.random.default_rng(0).choice(len(rays), min(len(rays), 1024), replace=False)
    _, t_ref = intersect_brute(mesh, rays[sample])
    print(
        f"{mesh.name}: {len(mesh)} triangles, {args.size}x{args.size} primary rays, numpy "
        f"traversal on {threads} threads (chunks of rays); agreement on {len(sample)} rays"
    )
    print(
        f"{'builder':8s} {'order':10s} {'Mrays/s':>8s} {'nodes/ray':>9s} {'tris/ray':>8s} "
        f"{'hit %':>6s} {'agree':>6s}"
    )
    for method in ("naive", "sah", "binned"):
        bvh = build_bvh(mesh, method)
        for order in ("near", "unordered"):
            seconds, (hits, visited, tested) = _best_of(
                lambda: intersect(bvh, rays, order=order, counters=True, threads=threads), 1
            )
            print(
                f"{method:8s} {order:10s} {len(rays) / seconds / 1e6:8.3f} {visited.mean():9.1f} "
                f"{tested.mean():8.2f} {100 * hits.hit.mean():6.1f} "
                f"{agreement(hits.t[sample], t_ref).mean():6.4f}",
                flush=True,
            )
    return 0


def bench_animate(args) -> int:
    """Stages 4-6: refit against rebuild per frame, TLAS builds, article 6 frame times."""
    from bvhlab import refit, tlas
    from bvhlab.core.bvh import sah_cost
    from bvhlab.scenes import worlds

    mesh = load(args.mesh)
    if args.frames < 1:
        raise ValueError("--frames must be >= 1")
    print(
        f"refit vs rebuild (binned), {mesh.name}, {len(mesh)} triangles; cost = SAH cost of "
        f"the refitted tree over a fresh build of the same frame"
    )
    print(
        f"{'animation':10s} {'frame':>5s} {'refit ms':>9s} {'rebuild ms':>10s} {'refit/rebuild':>13s} "
        f"{'cost ratio':>10s}"
    )
    soup = refit.explode(mesh, 0.0)
    for name, base, move in (
        ("twist", mesh, lambda f: refit.twist(mesh, 0.3 * f)),
        ("wave", mesh, lambda f: refit.wave(mesh, 0.5 * f)),
        ("explode", soup, lambda f: refit.explode(mesh, 0.05 * f)),
    ):
        tree = build_bvh(base, "binned")
        for frame in range(1, args.frames + 1):  # a loop over animation frames
            moved = move(frame)
            fitted = refit.refit(tree, moved)
            fresh = build_bvh(moved, "binned")
            print(
                f"{name:10s} {frame:5d} {1e3 * fitted.build_seconds:9.1f} "
                f"{1e3 * fresh.build_seconds:10.1f} {fitted.build_seconds / fresh.build_seconds:13.3f} "
                f"{sah_cost(fitted) / sah_cost(fresh):10.3f}",
                flush=True,
            )

    crowd = worlds.article10(args.instances, mesh=args.instance_mesh)
    print(
        f"\nTLAS over {len(crowd)} instances ({crowd.triangle_count} instanced triangles), "
        f"best of {args.repeat}"
    )
    costs = {}
    for method in tlas.METHODS:
        seconds, t = _best_of(lambda: tlas.build(crowd, method), args.repeat)
        costs[method] = t.sah_cost()
        print(f"  {method:14s} {1e3 * seconds:8.1f} ms   SAH cost {costs[method]:.3f}")
    print(f"  agglomerative / binned SAH cost: {costs['agglomerative'] / costs['binned']:.3f}")

    from bvhlab.backends.warp_trace import InstancedLaunch, cuda_available

    backends = ["warp-cpu"] + (["warp-cuda"] if cuda_available() else [])
    print(
        f"\narticle 6: 256 moving instances, TLAS rebuild + {args.size}x{args.size} primary rays a frame"
    )
    blas = build_bvh(load("icosphere:2000"), "binned")
    for backend in backends:
        times, builds = [], []
        try:
            for frame in range(args.frames + 1):  # a loop over frames; the first warms up
                start = time.perf_counter()
                scene = worlds.article6(frame / 30, blas=blas)
                top = tlas.build(scene)
                bounds = np.stack(
                    [scene.world_bounds[:, 0].min(0), scene.world_bounds[:, 1].max(0)]
                )
                rays = Rays.looking_at(bounds, args.size, args.size, direction=(0.3, 1.0, 0.8))
                InstancedLaunch(top, rays, backend)(None).result()
                if frame:
                    times.append(time.perf_counter() - start)
                    builds.append(top.build_seconds)
        except Exception as err:  # e.g. no CPU compiler on a GPU machine
            print(f"  {backend:10s} failed: {type(err).__name__}: {err}")
            continue
        print(
            f"  {backend:10s} frame {1e3 * np.median(times):8.1f} ms (median of {len(times)}), "
            f"of which TLAS build {1e3 * np.median(builds):.2f} ms; "
            f"{args.size**2 / np.median(times) / 1e6:.2f} Mrays/s"
        )
    return 0


def bench_detform(args) -> int:
    """The series' parallel test written as one branch (``abs(det) < eps``) or two
    (``det > -eps and det < eps``), warp-cpu on one thread, alternating runs, best of each."""
    from bvhlab.backends.warp_trace import Launch
    from bvhlab.traverse import SERIES_DET_EPSILON

    folder = data_dir(args.data)
    mesh = load(args.mesh or (str(folder / "armadillo.tri") if folder else "spiky:30000"))
    tree = build_bvh(mesh, "binned")
    rays = Rays.looking_at(mesh.bounds, args.size, args.size)
    launches = {
        form: Launch(
            tree, rays, "warp-cpu", det_epsilon=SERIES_DET_EPSILON, two_sided=form == "two-sided"
        )
        for form in ("abs", "two-sided")
    }
    best = {form: np.inf for form in launches}
    for launch in launches.values():
        launch(1)  # warm-up
    for _ in range(args.repeat):  # alternate, so drift hits both forms alike
        for form, launch in launches.items():
            start = time.perf_counter()
            launch(1)
            best[form] = min(best[form], time.perf_counter() - start)
    for form, seconds in best.items():
        print(f"{form:10s} {len(rays) / seconds / 1e6:.3f} Mrays/s")
    print(
        f"single-branch time / two-sided time: {best['abs'] / best['two-sided']:.3f} "
        f"({mesh.name}, {args.size}x{args.size} primary rays, best of {args.repeat})"
    )
    return 0


def bench_whitted(args) -> int:
    """Stage 8 frame times: the Whitted scene at ``width x height``, one ray per pixel, depth
    ``depth``, on each backend; the numpy reference in the same run gives the ratios."""
    from bvhlab import whitted

    scene = whitted.load_scene(args.scene)
    backends = args.backends or (["numpy", "warp-cpu"] + (["warp-cuda"] if _has_cuda() else []))
    print(
        f"{scene.name}: {scene.shaded.instances.triangle_count} instanced triangles, "
        f"{args.width}x{args.height}, spp {args.spp}, depth {args.depth}"
    )
    base = None
    for backend in backends:
        best = None
        for _ in range(1 if backend == "numpy" else args.repeat):
            r = whitted.render(
                scene, args.width, args.height, args.spp, args.depth, backend, progress=False
            )
            best = r if best is None or r.seconds < best.seconds else best
        base = base or best.seconds
        print(
            f"  {backend:10s} frame {1e3 * best.seconds:9.1f} ms  {best.rays_cast:>9d} rays "
            f"{best.mrays_per_s:8.2f} Mrays/s  numpy time / this: {base / best.seconds:7.1f}",
            flush=True,
        )
    return 0


def _has_cuda() -> bool:
    from bvhlab.backends.warp_trace import cuda_available

    return cuda_available()


#: The offsets of the speed-against-error study: label -> ``offset`` argument of whitted.render.
ERROR_OFFSETS = {
    "none (T_MIN only)": 0.0,
    "fixed 1e-4": 1e-4,
    "fixed 1e-2": 1e-2,
    "scaled 2^-22": (2.0**-22, 0.0),
    "scaled 2^-20": (2.0**-20, 0.0),
    "scaled 2^-18 (default)": "scaled",
    "scaled 2^-16": (2.0**-16, 0.0),
    "scaled 2^-13": (2.0**-13, 0.0),
}


def bench_whitted_error(args) -> int:
    """Speed against error of the shading paths: numpy in float64 and float32 and the warp-cpu
    kernel (float32), each with every offset of :data:`ERROR_OFFSETS`, on the Whitted scene at
    the origin and moved ``--far`` units away. Error is against the numpy float64 render with
    the default offset of the same placement (PSNR and SSIM through scikit-image, RMS through
    OpenImageIO); self-hits (numpy only) count the rays that hit the triangle they leave."""
    import json

    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    from bvhlab import whitted

    paths = [("numpy", np.float64), ("numpy", np.float32), ("warp-cpu", np.float32)]
    rows = []
    print(
        f"{'scene':14s} {'path':16s} {'offset':24s} {'seconds':>8s} {'PSNR dB':>8s} "
        f"{'SSIM':>7s} {'RMS':>9s} {'self-hits':>9s}"
    )
    for far in args.far:
        scene = whitted.whitted_scene(far)
        reference = whitted.render(
            scene, args.width, args.height, depth=args.depth, dtype=np.float64, progress=False
        ).image
        for backend, dtype in paths:
            for label, offset in ERROR_OFFSETS.items():
                stats = {} if backend == "numpy" else None
                r = whitted.render(
                    scene,
                    args.width,
                    args.height,
                    depth=args.depth,
                    dtype=dtype,
                    offset=offset,
                    backend=backend,
                    progress=False,
                    stats=stats,
                )
                is_reference = backend == "numpy" and dtype == np.float64 and offset == "scaled"
                path = f"{backend} {np.dtype(dtype).name}"
                row = {
                    "scene": scene.name,
                    "far": far,
                    "path": path,
                    "offset": label,
                    "seconds": r.seconds,
                    "rays": r.rays_cast,
                    "psnr_db": None
                    if is_reference
                    else float(peak_signal_noise_ratio(reference, r.image, data_range=1.0)),
                    "ssim": float(
                        structural_similarity(reference, r.image, channel_axis=2, data_range=1.0)
                    ),
                    "rms": _oiio_rms(reference, r.image),
                    "self_hits": None if stats is None else stats["self_hits"],
                    "reference": is_reference,
                }
                rows.append(row)
                psnr = "ref" if is_reference else f"{row['psnr_db']:.1f}"
                hits = "-" if stats is None else str(stats["self_hits"])
                print(
                    f"{scene.name:14s} {path:16s} {label:24s} {r.seconds:8.3f} {psnr:>8s} "
                    f"{row['ssim']:7.4f} {row['rms']:9.2e} {hits:>9s}",
                    flush=True,
                )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    if args.svg:
        from bvhlab.lab.plots import scatter_svg

        panels = [
            (
                f"scene moved {far:g}",
                [
                    (r["seconds"], min(r["psnr_db"], 99.0), r["offset"].split(" (")[0], r["path"])
                    for r in rows
                    if r["far"] == far and not r["reference"]
                ],
            )
            for far in args.far
        ]
        scatter_svg(
            panels,
            args.svg,
            "seconds per frame (log)",
            "PSNR (dB, capped at 99)",
            f"Whitted scene {args.width}x{args.height}, depth {args.depth}: error against "
            f"numpy float64 with the default offset",
            log_x=True,
        )
        print(f"plot -> {args.svg}")
    return 0


def _oiio_rms(a: np.ndarray, b: np.ndarray) -> float:
    """RMS difference by OpenImageIO's ImageBufAlgo.compare (a cross-check of scikit-image)."""
    import OpenImageIO as oiio

    bufs = []
    for img in (a, b):
        buf = oiio.ImageBuf(oiio.ImageSpec(img.shape[1], img.shape[0], 3, "float"))
        buf.set_pixels(oiio.ROI(), np.ascontiguousarray(img, np.float32))
        bufs.append(buf)
    return float(oiio.ImageBufAlgo.compare(bufs[0], bufs[1], 1e-6, 1e-6).rms_error)


def main(args) -> int:
    return {
        "build": bench_build,
        "trace": bench_trace,
        "numpy": bench_numpy,
        "animate": bench_animate,
        "detform": bench_detform,
        "whitted": bench_whitted,
        "whitted-error": bench_whitted_error,
    }[args.what](args)
