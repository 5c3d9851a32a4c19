"""Benchmarks: the drivers behind ``bvhlab bench build | trace | numpy | animate | detform |
whitted | whitted-error``.

Every figure is measured against a reference in the same run (Embree through ``embreex``, an
optional ``bench`` extra) and reported as a ratio, since these machines are shared and noisy.
Benchmarks are not tests: nothing here asserts a time.

Each driver is a plain function with keyword-only options that returns its results (rows as
dicts, the keys of the JSON files); ``progress(event, data)``, when given, is called as each
header (``"mesh"``, ``"start"``, ...) and each row (``"row"``, ...) is ready, so that
:mod:`bvhlab.cli.bench` prints a table line by line while a long run goes on. Skipped peers
and failed sets are logged (:mod:`logging`), never printed. The ray sets live in
:mod:`bvhlab.lab.raysets`.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from bvhlab import data, refit, scenes, tlas
from bvhlab.backends.warp_trace import InstancedLaunch, Launch, _warp, cuda_available
from bvhlab.backends.warp_wide import WideLaunch
from bvhlab.builders import BUILDERS, build_bvh
from bvhlab.core.bvh import sah_cost
from bvhlab.core.io import write_bytes
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.lab import peers, plots
from bvhlab.lab.raysets import incoherent_rays, shadow_rays
from bvhlab.oracle import agreement, intersect_brute
from bvhlab.render import render
from bvhlab.scenes import worlds
from bvhlab.scenes.shaded import whitted_scene
from bvhlab.traverse import intersect
from bvhlab.wide import layout_of

log = logging.getLogger(__name__)

#: The shared meshes (file names), from the data registry (``bvhlab.data``).
SHARED_MESHES = data.MESH_FILES
#: The large procedural scene every mesh list ends with.
BIG_SCENE = "icosphere:1300000"
#: The shared mesh of the single-mesh benchmarks (numpy, detform).
DEFAULT_MESH = "armadillo.tri"
#: The oracle costs rays x triangles: at most this many ray-triangle tests per checked set.
ORACLE_BUDGET = 2e8

#: ``progress(event, data)``: called by a driver as each header or row is ready.
Progress = Callable[[str, dict], None]


def _notify(progress: Progress | None, event: str, data: dict) -> None:
    if progress is not None:
        progress(event, data)


def data_dir(explicit: str | os.PathLike | None = None) -> Path | None:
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


def best_of(fn, repeat: int, *, warm_up: bool = False):
    """``(seconds, result)``: the shortest of ``repeat`` timed calls of ``fn`` (after one untimed
    call with ``warm_up``) and the last call's result."""
    if warm_up:
        fn()
    best, result = np.inf, None
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - start)
    return best, result


def timed_rounds(runs: Sequence[Callable], repeat: int, clock=time.perf_counter) -> np.ndarray:
    """(repeat, len(runs)) float64: the time of each of ``runs`` in each of ``repeat`` rounds,
    each round running every one once (after one untimed round), so a change of load hits all
    of them alike, and round ``r`` starting at run ``r mod len(runs)``, so no run always
    follows the same one (what ran just before moves a run's time on a shared machine);
    ``clock`` (``time.thread_time`` for the calling thread's CPU time) reads the time."""
    for run in runs:
        run()
    seconds = np.zeros((max(1, repeat), len(runs)))
    for r in range(max(1, repeat)):  # a loop over rounds
        for i in range(len(runs)):  # a loop over the runs, rotated
            k = (r + i) % len(runs)
            start = clock()
            runs[k]()
            seconds[r, k] = clock() - start
    return seconds


def best_of_rounds(runs: Sequence[Callable], repeat: int, clock=time.perf_counter) -> list[float]:
    """The shortest time of each of ``runs`` over the rounds of :func:`timed_rounds`."""
    return timed_rounds(runs, repeat, clock).min(axis=0).tolist()


def mesh_list(meshes: Sequence[str] | None = None, *, data: str | None = None) -> list[str]:
    """``meshes`` when given, else the shared meshes found in :func:`data_dir` and
    :data:`BIG_SCENE`."""
    if meshes:
        return list(meshes)
    folder = data_dir(data)
    found = [str(folder / m) for m in SHARED_MESHES] if folder else []
    if not found:
        log.warning("(shared meshes not found: pass --data or set BVHLAB_DATA)")
    return found + [BIG_SCENE]


def default_mesh(mesh: str | None, *, data: str | None = None, fallback: str | None = None) -> str:
    """``mesh``, else :data:`DEFAULT_MESH` of the shared meshes, else ``fallback``."""
    if mesh is not None:
        return mesh
    folder = data_dir(data)
    if folder is not None:
        return str(folder / DEFAULT_MESH)
    if fallback is None:
        raise ValueError(f"{DEFAULT_MESH} not found: pass --mesh, --data or set BVHLAB_DATA")
    return fallback


def build(
    *,
    meshes: Sequence[str] | None = None,
    data: str | None = None,
    repeat: int = 3,
    progress: Progress | None = None,
) -> list[dict]:
    """Build times of binned (8 bins) and full-sweep SAH against Embree's, and the SAH cost of
    binned 8 and 32 over the full sweep's, one row per mesh (best of ``repeat``; the full sweep
    runs once above 1M triangles). Needs embreex."""
    rows = []
    _notify(progress, "start", {"repeat": repeat})
    for name in mesh_list(meshes, data=data):
        mesh = load(name)
        big = len(mesh) > 1_000_000
        try:
            t_embree, _ = best_of(lambda: peers.embree_scene(mesh), repeat)
        except peers.Unavailable as err:
            raise ValueError(
                f"the reference needs embreex ({err}): pip install 'bvhlab[bench]'"
            ) from None
        t_binned, b8 = best_of(lambda: build_bvh(mesh, "binned", 8), repeat)
        t_sah, full = best_of(lambda: build_bvh(mesh, "sah"), 1 if big else repeat)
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
        _notify(progress, "row", row)
        if not big:  # the registry's further builders and the optimiser, beside binned 8
            row["builders"] = _more_builders(mesh, b8, t_embree, progress)
    return rows


def _more_builders(mesh, b8, t_embree, progress) -> dict:
    """The registry's builders past the series (and binned 8 + reinsertion), one event
    ``"builder"`` each: build time against Embree's, SAH cost against binned 8's, references."""
    out = {}
    base = b8.stats()["sah_cost"]
    extra = [(m, {}) for m in BUILDERS if m not in ("naive", "sah", "binned")]
    for method, params in extra + [("binned", {"optimize": True})]:
        label = method + ("+optimize" if params.get("optimize") else "")
        start = time.perf_counter()
        tree = build_bvh(mesh, method, **params)
        seconds = time.perf_counter() - start
        st = tree.stats()
        curve = tree.params.get("optimize_costs")
        out[label] = {
            "builder": label,
            "ms": 1e3 * seconds,
            "x_embree": seconds / t_embree,
            "sah_cost": st["sah_cost"],
            "cost_vs_binned8": st["sah_cost"] / base,
            "references": st["references"],
            "extra_references": st["duplicated_references"] / len(mesh),
            "nodes": st["nodes"],
            "leaves": st["leaves"],
            "rounds": len(curve) - 1 if curve else None,
            "curve": curve,
        }
        _notify(progress, "builder", out[label])
    return out


#: The wide layouts (bvhlab.wide) measured as rows of ``bench trace``, beside the binary tree.
WIDE_ROWS = ("bvh4", "bvh8", "cwbvh")


def _engines(mesh, gpu: bool, threads: int, binned_tree=None):
    """(name, prepare) pairs; prepare(rays, any_hit) -> run() -> t. Unavailable peers are
    logged and skipped."""
    trees = {"binned": binned_tree or build_bvh(mesh, "binned")}

    def ours(backend, method, n_threads, layout="bvh2"):
        tree = trees[method]

        def prepare(rays, any_hit=False):
            if layout != "bvh2":  # the wide layouts (bvhlab.wide)
                launch = WideLaunch(layout_of(tree, layout), rays, backend=backend, any_hit=any_hit)
                return (lambda: launch(n_threads)), (lambda: launch.result().t)
            if backend == "numpy":
                last = {}

                def run():
                    last["t"] = intersect(tree, rays, any_hit=any_hit, threads=n_threads).t

                return run, lambda: last["t"]
            launch = Launch(tree, rays, backend=backend, any_hit=any_hit)
            return (lambda: launch(n_threads)), (lambda: launch.result().t)

        return prepare

    # the first engine is the reference of the ratio column: Embree on the CPU, the fastest
    # wp.Mesh constructor measured on the GPU (cubql)
    tail = []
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
            log.warning("  (skipped %s: %s)", name, err)
    engines += ours_list
    for name, make in tail:
        try:
            engines.append((name, make()))
        except peers.Unavailable as err:
            log.warning("  (skipped %s: %s)", name, err)
    return engines


def trace(
    *,
    meshes: Sequence[str] | None = None,
    data: str | None = None,
    size: int = 1024,
    incoherent: int | None = None,
    sample: int = 1024,
    threads: int | None = None,
    repeat: int = 3,
    gpu: bool = False,
    progress: Progress | None = None,
) -> list[dict]:
    """Mrays/s of bvhlab and its peers on three ray sets (primary ``size`` x ``size``, or
    1920x1080 with ``gpu``; ``incoherent`` rays, default 1M, 4M with ``gpu``; shadow rays, any
    hit), with agreement against the float64 oracle on ``sample`` rays a set.

    Returns one row per mesh and engine: ``{"mesh", "engine", SET: {"mrays_per_s",
    "agreement", "ratio_to_first"}}`` for each set the engine ran (a failed set is logged and
    left out). Events: ``"mesh"`` (the mesh, its ray sets and the engines' names) and ``"row"``.
    """
    threads = threads or os.cpu_count()
    width, height = (1920, 1080) if gpu else (size, size)
    n_incoherent = incoherent or (4_000_000 if gpu else 1_000_000)
    results = []
    for name in mesh_list(meshes, data=data):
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
        n_check = int(min(sample, max(64, ORACLE_BUDGET // len(mesh))))
        samples = {
            k: rng.choice(len(r), min(len(r), n_check), replace=False) for k, r in sets.items()
        }
        refs = {k: intersect_brute(mesh, r[samples[k]])[1] for k, r in sets.items()}
        info = {
            "mesh": mesh.name,
            "triangles": len(mesh),
            "width": width,
            "height": height,
            "rays": {k: len(r) for k, r in sets.items()},
            "checked": n_check,
            "repeat": repeat,
            "sets": list(sets),
        }
        if gpu:
            wp = _warp()
            info["gpu"] = wp.get_device("cuda:0").name
            info["warp"] = wp.__version__
        _notify(progress, "mesh", info)
        engines = _engines(mesh, gpu, threads, binned_tree)
        base = {}
        for label, prepare in engines:
            row = {"mesh": mesh.name, "engine": label}
            for key, rays in sets.items():
                small = "trimesh" in label
                subset = samples[key][: min(2000, n_check)] if small else None
                batch = rays[subset] if small else rays
                try:
                    run, fetch = prepare(batch, key == "shadow")
                    n_repeat = 1 if ("numpy" in label or small) else repeat
                    if n_repeat > 1:
                        run()  # warm-up: compiles or loads kernels, commits lazy builds
                    seconds, _ = best_of(run, n_repeat)
                    t = fetch()
                except Exception as err:  # a peer failing on one set should not end the run
                    log.warning("  (%s on %s: %s: %s)", label, key, type(err).__name__, err)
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
            results.append(row)
            _notify(progress, "row", row)
    return results


def numpy_traversal(
    *,
    mesh: str | None = None,
    data: str | None = None,
    size: int = 1024,
    threads: int | None = None,
    progress: Progress | None = None,
) -> list[dict]:
    """The numpy reference on ``size`` x ``size`` primary rays: one row per builder and order
    with Mrays/s, nodes and triangles per ray, hit percentage and agreement with the oracle on
    1024 rays. ``mesh`` defaults to :data:`DEFAULT_MESH`."""
    mesh = load(default_mesh(mesh, data=data))
    rays = Rays.looking_at(mesh.bounds, size, size)
    threads = threads or os.cpu_count()
    sample = np.random.default_rng(0).choice(len(rays), min(len(rays), 1024), replace=False)
    _, t_ref = intersect_brute(mesh, rays[sample])
    _notify(
        progress,
        "start",
        {
            "mesh": mesh.name,
            "triangles": len(mesh),
            "size": size,
            "threads": threads,
            "checked": len(sample),
        },
    )
    rows = []
    for method in ("naive", "sah", "binned"):
        bvh = build_bvh(mesh, method)
        for order in ("near", "unordered"):
            seconds, hits = best_of(
                lambda: intersect(bvh, rays, order=order, counters=True, threads=threads), 1
            )
            visited, tested = hits.nodes_visited, hits.tris_tested
            row = {
                "mesh": mesh.name,
                "method": method,
                "order": order,
                "mrays_per_s": len(rays) / seconds / 1e6,
                "nodes_per_ray": float(visited.mean()),
                "tris_per_ray": float(tested.mean()),
                "hit_percent": float(100 * hits.hit.mean()),
                "agreement": float(agreement(hits.t[sample], t_ref).mean()),
            }
            rows.append(row)
            _notify(progress, "row", row)
    return rows


def animate(
    *,
    mesh: str = "icosphere:1000000",
    frames: int = 5,
    instances: int = 11_042,
    instance_mesh: str = "spiky:20000",
    size: int = 1024,
    repeat: int = 5,
    progress: Progress | None = None,
) -> dict[str, list[dict]]:
    """Stages 4-6: refit against rebuild per frame (twist, wave, explode of ``mesh``), TLAS
    builds over ``instances`` copies of ``instance_mesh``, and article 6 frame times (TLAS
    rebuild + ``size`` x ``size`` primary rays) on each warp backend.

    Returns ``{"refit": rows, "tlas": rows, "article6": rows}``; events ``"refit-start"``,
    ``"refit"``, ``"tlas-start"``, ``"tlas"``, ``"tlas-done"``, ``"article6-start"``,
    ``"article6"``.
    """
    if frames < 1:
        raise ValueError("--frames must be >= 1")
    moving = load(mesh)
    out = {"refit": [], "tlas": [], "article6": []}
    _notify(progress, "refit-start", {"mesh": moving.name, "triangles": len(moving)})
    soup = refit.explode(moving, 0.0)
    for name, base, move in (
        ("twist", moving, lambda f: refit.twist(moving, 0.3 * f)),
        ("wave", moving, lambda f: refit.wave(moving, 0.5 * f)),
        ("explode", soup, lambda f: refit.explode(moving, 0.05 * f)),
    ):
        tree = build_bvh(base, "binned")
        for frame in range(1, frames + 1):  # a loop over animation frames
            moved = move(frame)
            fitted = refit.refit(tree, moved)
            fresh = build_bvh(moved, "binned")
            row = {
                "animation": name,
                "frame": frame,
                "refit_ms": 1e3 * fitted.build_seconds,
                "rebuild_ms": 1e3 * fresh.build_seconds,
                "refit_over_rebuild": fitted.build_seconds / fresh.build_seconds,
                "cost_ratio": sah_cost(fitted) / sah_cost(fresh),
            }
            out["refit"].append(row)
            _notify(progress, "refit", row)

    crowd = worlds.article10(instances, mesh=instance_mesh)
    _notify(
        progress,
        "tlas-start",
        {"instances": len(crowd), "triangles": crowd.triangle_count, "repeat": repeat},
    )
    costs = {}
    for method in tlas.METHODS:
        seconds, top = best_of(lambda: tlas.build(crowd, method), repeat)
        costs[method] = top.sah_cost()
        row = {"method": method, "build_ms": 1e3 * seconds, "sah_cost": costs[method]}
        out["tlas"].append(row)
        _notify(progress, "tlas", row)
    _notify(
        progress,
        "tlas-done",
        {"agglomerative_over_binned": costs["agglomerative"] / costs["binned"]},
    )

    backends = ["warp-cpu"] + (["warp-cuda"] if cuda_available() else [])
    _notify(progress, "article6-start", {"size": size})
    blas = build_bvh(load("icosphere:2000"), "binned")
    for backend in backends:
        times, builds = [], []
        try:
            for frame in range(frames + 1):  # a loop over frames; the first warms up
                start = time.perf_counter()
                scene = worlds.article6(frame / 30, blas=blas)
                top = tlas.build(scene)
                bounds = np.stack(
                    [scene.world_bounds[:, 0].min(0), scene.world_bounds[:, 1].max(0)]
                )
                rays = Rays.looking_at(bounds, size, size, direction=(0.3, 1.0, 0.8))
                InstancedLaunch(top, rays, backend=backend)(None).result()
                if frame:
                    times.append(time.perf_counter() - start)
                    builds.append(top.build_seconds)
        except Exception as err:  # e.g. no CPU compiler on a GPU machine
            log.warning("  %-10s failed: %s: %s", backend, type(err).__name__, err)
            continue
        row = {
            "backend": backend,
            "frame_ms": 1e3 * float(np.median(times)),
            "frames": len(times),
            "tlas_build_ms": 1e3 * float(np.median(builds)),
            "mrays_per_s": size**2 / float(np.median(times)) / 1e6,
        }
        out["article6"].append(row)
        _notify(progress, "article6", row)
    return out


def detform(
    *, mesh: str | None = None, data: str | None = None, size: int = 1024, repeat: int = 5
) -> dict:
    """The series' parallel test written as one branch (``abs(det) < eps``) or two
    (``det > -eps and det < eps``), warp-cpu on one thread, alternating runs, best of each.

    Returns ``{"mesh", "size", "repeat", "mrays_per_s": {form: Mrays/s}, "abs_over_two_sided"}``
    (the last is a time ratio). ``mesh`` defaults to :data:`DEFAULT_MESH`, else spiky:30000.
    """
    model = load(default_mesh(mesh, data=data, fallback="spiky:30000"))
    tree = build_bvh(model, "binned")
    rays = Rays.looking_at(model.bounds, size, size)
    launches = {
        form: Launch(
            tree,
            rays,
            backend="warp-cpu",
            intersection="mt-series-two-sided" if form == "two-sided" else "mt-series",
        )
        for form in ("abs", "two-sided")
    }
    best = {form: np.inf for form in launches}
    for launch in launches.values():
        launch(1)  # warm-up
    for _ in range(repeat):  # alternate, so drift hits both forms alike
        for form, launch in launches.items():
            start = time.perf_counter()
            launch(1)
            best[form] = min(best[form], time.perf_counter() - start)
    return {
        "mesh": model.name,
        "size": size,
        "repeat": repeat,
        "mrays_per_s": {form: len(rays) / seconds / 1e6 for form, seconds in best.items()},
        "abs_over_two_sided": best["abs"] / best["two-sided"],
    }


def default_whitted_backends() -> list[str]:
    """numpy, warp-cpu, and warp-cuda where there is a GPU."""
    return ["numpy", "warp-cpu"] + (["warp-cuda"] if cuda_available() else [])


def whitted_frames(
    *,
    scene: str = "whitted",
    width: int = 1280,
    height: int = 720,
    spp: int = 1,
    depth: int = 4,
    repeat: int = 3,
    backends: Sequence[str] | None = None,
    progress: Progress | None = None,
) -> list[dict]:
    """Stage 8 frame times: ``scene`` at ``width`` x ``height``, ``spp`` rays per pixel, path
    depth ``depth``, on each backend (best of ``repeat`` for the warp backends); the first
    backend (numpy by default) is the reference of ``"speedup"``."""
    loaded = scenes.make_scene(scene)
    backends = list(backends or default_whitted_backends())
    _notify(
        progress,
        "start",
        {
            "scene": loaded.name,
            "triangles": loaded.instances.triangle_count,
            "width": width,
            "height": height,
            "spp": spp,
            "depth": depth,
        },
    )
    rows, base = [], None
    for backend in backends:
        best = None
        for _ in range(1 if backend == "numpy" else repeat):
            r = render(loaded, width, height, spp, depth, backend, progress=False)
            best = r if best is None or r.seconds < best.seconds else best
        base = base or best.seconds
        row = {
            "scene": loaded.name,
            "backend": backend,
            "frame_ms": 1e3 * best.seconds,
            "rays": best.rays_cast,
            "mrays_per_s": best.mrays_per_s,
            "speedup": base / best.seconds,
        }
        rows.append(row)
        _notify(progress, "row", row)
    return rows


#: The offsets of the speed-against-error study: label -> ``offset`` argument of render.render.
ERROR_OFFSETS = {
    "none (acne: t_min = 0)": 0.0,
    "fixed 1e-4": 1e-4,
    "fixed 1e-2": 1e-2,
    "scaled 2^-22": (2.0**-22, 0.0),
    "scaled 2^-20": (2.0**-20, 0.0),
    "scaled 2^-18 (default)": "scaled",
    "scaled 2^-16": (2.0**-16, 0.0),
    "scaled 2^-13": (2.0**-13, 0.0),
}
#: The shading paths of the study: (backend, float type).
ERROR_PATHS = (("numpy", np.float64), ("numpy", np.float32), ("warp-cpu", np.float32))
#: PSNR is capped here in the plot (identical images have an infinite PSNR).
PSNR_CAP_DB = 99.0


def whitted_error(
    *,
    width: int = 320,
    height: int = 180,
    depth: int = 4,
    far: Sequence[float] = (0.0, 1000.0, 10000.0),
    progress: Progress | None = None,
) -> list[dict]:
    """Speed against error of the shading paths: numpy in float64 and float32 and the warp-cpu
    kernel (float32), each with every offset of :data:`ERROR_OFFSETS`, on the Whitted scene at
    the origin and moved ``far`` units away. Error is against the numpy float64 render with
    the default offset of the same placement (PSNR and SSIM through scikit-image, RMS through
    OpenImageIO); self-hits (numpy only) count the rays that hit the triangle they leave.
    Needs scikit-image."""
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    rows = []
    for distance in far:
        scene = whitted_scene(distance)
        reference = render(
            scene, width, height, depth=depth, dtype=np.float64, progress=False
        ).image
        for backend, dtype in ERROR_PATHS:
            for label, offset in ERROR_OFFSETS.items():
                stats = {} if backend == "numpy" else None
                r = render(
                    scene,
                    width,
                    height,
                    depth=depth,
                    dtype=dtype,
                    offset=offset,
                    backend=backend,
                    progress=False,
                    stats=stats,
                )
                is_reference = backend == "numpy" and dtype == np.float64 and offset == "scaled"
                row = {
                    "scene": scene.name,
                    "far": distance,
                    "path": f"{backend} {np.dtype(dtype).name}",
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
                _notify(progress, "row", row)
    return rows


def whitted_error_svg(
    rows: list[dict], path: str | os.PathLike | None, *, width: int, height: int, depth: int
) -> str:
    """The plot of :func:`whitted_error`'s rows: seconds against PSNR, one panel per placement;
    written to ``path`` (atomically) when given; returns the SVG text."""
    placements = list(dict.fromkeys(r["far"] for r in rows))
    panels = [
        (
            f"scene moved {far:g}",
            [
                (
                    r["seconds"],
                    min(r["psnr_db"], PSNR_CAP_DB),
                    r["offset"].split(" (")[0],
                    r["path"],
                )
                for r in rows
                if r["far"] == far and not r["reference"]
            ],
        )
        for far in placements
    ]
    figure = plots.scatter(
        panels,
        xlabel="seconds per frame (log)",
        ylabel=f"PSNR (dB, capped at {PSNR_CAP_DB:g})",
        title=f"Whitted scene {width}x{height}, depth {depth}: error against "
        f"numpy float64 with the default offset",
        log_x=True,
    )
    svg = plots.figure_bytes(figure, "svg")
    if path is not None:
        write_bytes(path, svg)
    return svg.decode("utf-8")


def _oiio_rms(a: np.ndarray, b: np.ndarray) -> float:
    """RMS difference by OpenImageIO's ImageBufAlgo.compare (a cross-check of scikit-image)."""
    import OpenImageIO as oiio

    bufs = []
    for img in (a, b):
        buf = oiio.ImageBuf(oiio.ImageSpec(img.shape[1], img.shape[0], 3, "float"))
        buf.set_pixels(oiio.ROI(), np.ascontiguousarray(img, np.float32))
        bufs.append(buf)
    return float(oiio.ImageBufAlgo.compare(bufs[0], bufs[1], 1e-6, 1e-6).rms_error)
