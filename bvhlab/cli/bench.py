"""``bvhlab bench``."""

from __future__ import annotations

from bvhlab.trace import BACKENDS


def register(sub) -> None:
    p = sub.add_parser("bench", help="benchmarks (reference measured in the same run)")
    bsub = p.add_subparsers(dest="what", required=True)
    b = bsub.add_parser("build", help="build times against Embree's, SAH cost against full sweep")
    b.add_argument(
        "--meshes", nargs="*", default=None, help="default: ../shared/data and icosphere:1300000"
    )
    b.add_argument("--data", default=None, help="folder of the shared meshes")
    b.add_argument("--repeat", type=int, default=3)
    b.set_defaults(func=run)
    t = bsub.add_parser("trace", help="Mrays/s of bvhlab and its peers on three ray sets")
    t.add_argument(
        "--meshes", nargs="*", default=None, help="default: ../shared/data and icosphere:1300000"
    )
    t.add_argument("--data", default=None, help="folder of the shared meshes")
    t.add_argument("--size", type=int, default=1024, help="primary rays: size x size (CPU)")
    t.add_argument("--incoherent", type=int, default=None, help="default 1M (CPU), 4M (GPU)")
    t.add_argument("--sample", type=int, default=1024, help="rays a set checked against the oracle")
    t.add_argument("--threads", type=int, default=None)
    t.add_argument("--repeat", type=int, default=3)
    t.add_argument("--gpu", action="store_true", help="CUDA engines, 1920x1080 and 4M rays")
    t.add_argument("--json", default=None, help="also write the results here")
    t.set_defaults(func=run)
    n = bsub.add_parser("numpy", help="numpy traversal: builders x near/unordered, nodes per ray")
    n.add_argument("--mesh", default=None, help="default: armadillo.tri of the shared meshes")
    n.add_argument("--data", default=None, help="folder of the shared meshes")
    n.add_argument("--size", type=int, default=1024)
    n.add_argument("--threads", type=int, default=None)
    n.set_defaults(func=run)
    f = bsub.add_parser("detform", help="single-branch vs two-sided parallel test (warp-cpu)")
    f.add_argument("--mesh", default=None, help="default: armadillo.tri of the shared meshes")
    f.add_argument("--data", default=None)
    f.add_argument("--size", type=int, default=1024)
    f.add_argument("--repeat", type=int, default=5)
    f.set_defaults(func=run)
    a = bsub.add_parser("animate", help="refit vs rebuild, TLAS builds, article 6 frame times")
    a.add_argument("--mesh", default="icosphere:1000000", help="mesh to animate")
    a.add_argument("--frames", type=int, default=5)
    a.add_argument("--instances", type=int, default=11_042)
    a.add_argument("--instance-mesh", default="spiky:20000")
    a.add_argument("--size", type=int, default=1024)
    a.add_argument("--repeat", type=int, default=5)
    a.set_defaults(func=run)

    w = bsub.add_parser("whitted", help="stage 8 frame time and Mrays/s per backend")
    w.add_argument("--scene", default="whitted")
    w.add_argument("--width", type=int, default=1280)
    w.add_argument("--height", type=int, default=720)
    w.add_argument("--spp", type=int, default=1)
    w.add_argument("--depth", type=int, default=4)
    w.add_argument("--repeat", type=int, default=3, help="best of, for the warp backends")
    w.add_argument(
        "--backends",
        nargs="*",
        default=None,
        choices=BACKENDS,
        help="default: numpy, warp-cpu, and warp-cuda where there is a GPU",
    )
    w.set_defaults(func=run)
    e = bsub.add_parser("whitted-error", help="float32/float64 and offsets: time against error")
    e.add_argument("--width", type=int, default=320)
    e.add_argument("--height", type=int, default=180)
    e.add_argument("--depth", type=int, default=4)
    e.add_argument(
        "--far",
        type=float,
        nargs="*",
        default=[0.0, 1000.0, 10000.0],
        help="distances to move the scene from the origin",
    )
    e.add_argument("--json", default=None)
    e.add_argument("--svg", default="whitted-error.svg")
    e.set_defaults(func=run)


def run(args) -> int:
    from bvhlab.lab import bench

    return bench.main(args)
