"""``bvhlab compare``."""

from __future__ import annotations

from bvhlab.trace import BACKENDS


def register(sub) -> None:
    p = sub.add_parser("compare", help="the build-heuristics report: table, JSON, HTML page")
    p.add_argument("meshes", nargs="+", help="mesh files or built-in scene names")
    p.add_argument("--size", type=int, default=128, help="primary rays: size x size")
    p.add_argument("--frames", type=int, default=5, help="twist frames before the refit")
    p.add_argument("--json", default=None)
    p.add_argument("--html", default="compare.html")
    p.add_argument("--backends", nargs="*", default=["numpy", "warp-cpu"], choices=BACKENDS)
    p.add_argument(
        "--jobs", type=int, default=1, help="joblib workers for the untimed work (-1: all cores)"
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run the grid's untimed work on the Dask cluster at ADDRESS (tcp://host:8786)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from bvhlab.lab.compare import format_table, run

    rows = run(
        args.meshes,
        size=args.size,
        refit_frames=args.frames,
        backends=tuple(args.backends),
        json_path=args.json,
        html_path=args.html,
        n_jobs=args.jobs,
        scheduler=args.scheduler,
    )
    print(format_table(rows, tuple(args.backends)))
    if args.html:
        print(f"report -> {args.html}")
    return 0
