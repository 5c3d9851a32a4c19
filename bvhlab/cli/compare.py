"""``bvhlab compare``."""

from __future__ import annotations

import argparse

from bvhlab.cli import _args
from bvhlab.cli.common import check_backend
from bvhlab.core.io import prepare_output
from bvhlab.core.loaders import load
from bvhlab.lab import compare
from bvhlab.trace import BACKENDS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("compare", help="the build-heuristics report: table, JSON, HTML page")
    p.add_argument("meshes", nargs="+", help="mesh files or built-in scene names")
    p.add_argument("--size", type=_args.IMAGE_SIDE, default=128, help="primary rays: size x size")
    p.add_argument("--frames", type=_args.FRAMES, default=5, help="twist frames before the refit")
    p.add_argument("--json", default=None)
    p.add_argument("--html", default="compare.html")
    p.add_argument("--backends", nargs="*", default=["numpy", "warp-cpu"], choices=BACKENDS)
    p.add_argument(
        "--layouts",
        nargs="*",
        default=[],
        choices=["bvh4", "bvh8", "cwbvh"],
        help="also rows for the binned tree collapsed into these wide layouts (bvhlab.wide)",
    )
    p.add_argument(
        "--jobs",
        type=_args.JOBS,
        default=1,
        help="joblib workers for the untimed work (-1: all cores)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the grid's untimed work on the Dask cluster at ADDRESS (tcp://host:8786)",
    )
    p.add_argument(
        "--metrics",
        action="store_true",
        help="instead of the build report: every builder's quality metrics (SAH, EPO, LCV, "
        "ray-distribution cost) beside measured costs, and how well each predicts them",
    )
    p.add_argument(
        "--builders",
        nargs="+",
        default=None,
        metavar="LABEL",
        help="with --metrics: only these of the study's builders, by label ('naive', "
        "'sah (full sweep)', 'binned 4' .. 'binned 32', 'sbvh', 'binned 8 + reinsertion', "
        "'lbvh', 'ploc'; default all)",
    )
    p.add_argument(
        "--epo-backend",
        default="warp-cpu",
        choices=["warp-cpu", "warp-cuda", "numpy"],
        help="with --metrics: where the EPO areas are computed (the warp kernel or the numpy "
        "reference; the same areas)",
    )
    p.set_defaults(func=run)


def check_meshes(names: list[str]) -> None:
    """Load every mesh before any work, so a bad one is named at once (not after the others
    have run)."""
    for index, name in enumerate(names):
        try:
            load(name)
        except (ValueError, OSError) as err:
            raise ValueError(f"mesh {index + 1} of {len(names)} ({name}): {err}") from None


def run(args: argparse.Namespace) -> int:
    for backend in args.backends:
        check_backend(backend)
    for path in (args.json, args.html):
        if path:
            prepare_output(path)
    check_meshes(args.meshes)
    if args.metrics:
        return run_metrics(args)
    rows = compare.run(
        args.meshes,
        size=args.size,
        refit_frames=args.frames,
        backends=tuple(args.backends),
        json_path=args.json,
        html_path=args.html,
        n_jobs=args.jobs,
        scheduler=args.scheduler,
        layouts=tuple(args.layouts),
    )
    print(compare.format_table(rows, tuple(args.backends)))
    for label, path in (("results", args.json), ("report", args.html)):
        if path:
            print(f"{label} -> {path}")
    return 0


def run_metrics(args: argparse.Namespace) -> int:
    """``--metrics``: the study of :mod:`bvhlab.lab.metric_study` (``--layouts`` adds wide
    layouts to the binary trees)."""
    from bvhlab.lab import metric_study

    result = metric_study.run(
        args.meshes,
        size=args.size,
        layouts=("bvh2", *args.layouts),
        backends=tuple(args.backends),
        json_path=args.json,
        html_path=args.html,
        n_jobs=args.jobs,
        epo_backend=args.epo_backend,
        settings=metric_study.settings_named(args.builders),
    )
    print(metric_study.format_rows(result["rows"]))
    print()
    print(metric_study.format_table(result["correlations"]))
    for key, metric in result["best"].items():
        print(f"best predictor of {key}: {metric}")
    for label, path in (("results", args.json), ("report", args.html)):
        if path:
            print(f"{label} -> {path}")
    return 0
