"""The warp binned SAH builder against the numpy binned build and tinybvh's, in one run.

    .venv/bin/python benchmarks/warp_binned.py [MESH ...] [--repeat 3] [--numpy-repeat 1]
        [--threads 1 2] [--backend warp-cpu] [--levels] [--json out/warp_binned.json]

Per mesh (default armadillo and sphere:1300000): the numpy binned build (``bvhlab.binned``,
8 bins, cost rule "sah"), the warp build on ``"warp-cpu"`` with each thread count of
``--threads`` (the first call, which compiles or loads the kernels, is not timed; best of
``--repeat``), and tinybvh's binned ``Build`` on one thread (skipped with a message where it
cannot be compiled). Prints wall seconds, the process's CPU seconds of the best warp run, the
ratios to numpy and to tinybvh, the SAH costs (``bvhlab.core.bvh.sah_cost``; tinybvh's own
``SAHCost``), whether the warp tree equals the numpy tree, the best warp run's page faults (fresh
memory it touched, a fault a page), the seconds per kernel of the best warp run (summed over the
levels), and the load average before and after. Machines are shared and
noisy: read the ratios of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from bvhlab import binned, warp_binned
from bvhlab.core.bvh import sah_cost
from bvhlab.core.loaders import load
from bvhlab.lab import tinybvh as tb

DEFAULT_MESHES = ("armadillo.tri", "sphere:1300000")


def _minor_faults() -> int:
    """The process's page faults served without I/O so far (0 where the OS does not say)."""
    try:
        import resource
    except ImportError:  # not a Unix
        return 0
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def timed(fn, repeat: int):
    """``(wall seconds, cpu seconds, result, page faults)`` of the fastest of ``repeat`` calls
    (the faults: fresh memory touched, one per page, 4 KiB or a huge 2 MiB one)."""
    best = (float("inf"), float("inf"), None, 0)
    for _ in range(max(1, repeat)):  # a loop over repeats
        faults = _minor_faults()
        wall, cpu = time.perf_counter(), time.process_time()
        result = fn()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        faults = _minor_faults() - faults
        if wall < best[0]:
            best = (wall, cpu, result, faults)
    return best


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("meshes", nargs="*", default=list(DEFAULT_MESHES))
    parser.add_argument("--repeat", type=int, default=3, help="timed warp and tinybvh builds")
    parser.add_argument("--numpy-repeat", type=int, default=1, help="timed numpy builds")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, os.cpu_count() or 1])
    parser.add_argument(
        "--backend", default="warp-cpu", choices=warp_binned.BACKENDS, help="where warp builds"
    )
    parser.add_argument(
        "--levels", action="store_true", help="print each tree level's nodes and time"
    )
    parser.add_argument("--json", help="write the rows here")
    args = parser.parse_args(argv)
    rows = []
    print(f"load average before: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for name in args.meshes:  # a loop over meshes
        mesh = load(name)
        row = {"mesh": mesh.name, "triangles": len(mesh)}
        t_np, cpu_np, reference, _ = timed(lambda: binned.build(mesh), args.numpy_repeat)
        row.update(numpy_s=t_np, numpy_cpu_s=cpu_np, numpy_sah=sah_cost(reference))
        print(f"\n{mesh.name}: {len(mesh):,} triangles")
        print(
            f"  numpy binned 8        {t_np:8.3f} s  (cpu {cpu_np:.3f} s)  SAH {row['numpy_sah']:.4f}"
        )
        try:
            peer, _ = tb.timed_build(mesh, "binned")
            t_tb = min(tb.timed_build(mesh, "binned")[1] for _ in range(max(1, args.repeat)))
            row.update(tinybvh_s=t_tb, tinybvh_sah=peer.sah_cost)
            print(
                f"  tinybvh binned        {t_tb:8.3f} s  SAH {peer.sah_cost:.4f} (its own SAHCost)"
            )
        except tb.Unavailable as err:
            t_tb = None
            print(f"  (skipped tinybvh: {err})")
        for threads in args.threads:  # a loop over thread counts

            def build(threads=threads):
                return warp_binned.build(mesh, threads=threads, backend=args.backend)

            build()  # compiles the kernels (or loads them from warp's cache): not timed
            t_w, cpu_w, tree, faults = timed(build, args.repeat)
            same = (
                tree.nodes.tobytes() == reference.nodes.tobytes()
                and (tree.tri_index == reference.tri_index).all()
            )
            sah = sah_cost(tree)
            key = f"warp_{threads}t"
            row.update({f"{key}_s": t_w, f"{key}_cpu_s": cpu_w, f"{key}_sah": sah})
            row[f"{key}_same_tree"] = bool(same)
            row[f"{key}_page_faults"] = faults
            phases = {
                k: v for k, v in tree.device_phases.items() if k not in ("total", "per_level")
            }
            row[f"{key}_per_level"] = tree.device_phases["per_level"]
            row[f"{key}_phases"] = phases
            vs_tb = f", {t_w / t_tb:.2f}x tinybvh" if t_tb else ""
            print(
                f"  {args.backend} {threads} thread{'s' if threads > 1 else ' '}    {t_w:8.3f} s  "
                f"(cpu {cpu_w:.3f} s)  {t_np / t_w:.2f}x faster than numpy{vs_tb}  "
                f"SAH {sah:.4f} ({sah / row['numpy_sah']:.4f}x numpy, same tree: {same}), "
                f"{faults:,d} page faults"
            )
            print(
                "      per kernel: "
                + ", ".join(
                    f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                    for k, v in phases.items()
                )
            )
            if args.levels:
                print("      per level (nodes, ms, ns a node):")
                for depth, lv in enumerate(tree.device_phases["per_level"]):  # a loop over depth
                    what = (
                        f"  (from here each of the {lv['nodes']:,d} subtrees built by one thread)"
                        if lv.get("finish")
                        else ""
                    )
                    print(
                        f"        {depth:2d}  {lv['nodes']:8,d}  {lv['seconds'] * 1e3:8.1f}  "
                        f"{lv['seconds'] / lv['nodes'] * 1e9:9.0f}{what}"
                    )
        rows.append(row)
    print(f"\nload average after: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    main()
