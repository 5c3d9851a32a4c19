"""The one tracing interface: options, dispatch, errors, the shared thread pool."""

import dataclasses

import numpy as np
import pytest
from conftest import mesh_named

from bvhlab import binned, tlas
from bvhlab.core import parallel
from bvhlab.core.instances import Instances
from bvhlab.core.intersection import DEFAULT_INTERSECTION, INTERSECTIONS, TraceOptions
from bvhlab.core.rays import Rays
from bvhlab.trace import BACKENDS, trace


def test_options_are_frozen_typed_and_checked():
    o = TraceOptions()
    assert (o.any_hit, o.order, o.intersection, o.counters, o.threads) == (
        False,
        "near",
        DEFAULT_INTERSECTION,
        False,
        None,
    )
    assert DEFAULT_INTERSECTION == "watertight-conservative"
    assert INTERSECTIONS[DEFAULT_INTERSECTION].watertight
    assert INTERSECTIONS[DEFAULT_INTERSECTION].conservative
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.order = "unordered"
    for bad, match in (
        ({"order": "far"}, "order"),
        ({"intersection": "moller"}, "unknown intersection"),
        ({"threads": 0}, "threads"),
        ({"threads": 2.5}, "threads"),
        ({"any_hit": "yes"}, "any_hit"),
        ({"counters": 1}, "counters"),
    ):
        with pytest.raises(ValueError, match=match):
            TraceOptions(**bad)


def test_options_object_and_keywords_give_the_same_hits():
    tree = binned.build(mesh_named("spiky:2000"))
    rays = Rays.random(tree.mesh.bounds, 500, seed=4)
    options = TraceOptions(intersection="mt", order="unordered", counters=True)
    a = trace(tree, rays, options=options)
    b = trace(tree, rays, intersection="mt", order="unordered", counters=True)
    c = trace(tree, rays, options=TraceOptions(intersection="mt"), order="unordered", counters=True)
    for h in (b, c):
        np.testing.assert_array_equal(a.record, h.record)
        np.testing.assert_array_equal(a.nodes_visited, h.nodes_visited)


def test_trace_refuses_what_it_cannot_trace():
    tree = binned.build(mesh_named("article1"))
    rays = Rays([[0, 0, 5]], [[0, 0, -1]])
    with pytest.raises(ValueError, match="needs a BVH, a TLAS, a WideBVH or a TwoBoxBVH"):
        trace(tree.mesh, rays)
    with pytest.raises(ValueError, match="unknown layout"):
        trace(tree, rays, layout="bvh16")
    with pytest.raises(ValueError, match="unknown backend"):
        trace(tree, rays, backend="opencl")
    with pytest.raises(ValueError, match="unknown trace option"):
        trace(tree, rays, det_epsilon=1e-4)
    with pytest.raises(TypeError):
        trace(tree, rays, "numpy")  # keyword-only
    with pytest.raises(ValueError, match="Rays"):
        trace(tree, np.zeros((1, 3)))
    assert BACKENDS == ("numpy", "warp-cpu", "warp-cuda")


def test_trace_takes_a_tlas():
    blas = binned.build(mesh_named("icosphere:2000"))
    shifts = np.tile(np.eye(4), (3, 1, 1))
    shifts[:, 0, 3] = [0.0, 3.0, 6.0]
    top = tlas.build(Instances.of(blas, shifts))
    rays = Rays([[x, 0.0, 5.0] for x in (0.0, 3.0, 6.0, 9.0)], [[0, 0, -1.0]] * 4)
    hits = trace(top, rays)
    assert list(hits.hit) == [True, True, True, False]
    assert list(hits.inst[:3]) == [0, 1, 2]
    np.testing.assert_allclose(hits.t[:3], hits.t[0], rtol=1e-6)


def test_the_thread_pool_keeps_order_and_checks_threads():
    out = parallel.map_threads(lambda x: x * x, range(10), 4)
    assert out == [x * x for x in range(10)]
    assert parallel.chunk_bounds(10, 4) == [(0, 4), (4, 8), (8, 10)]
    assert parallel.chunk_bounds(0, 4) == []
    seen = np.zeros(1000, int)

    def work(lo, hi):
        seen[lo:hi] += 1

    parallel.run_chunked(work, 1000, 64, 3)
    assert (seen == 1).all()
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            parallel.resolve_threads(bad)


@pytest.mark.parametrize("backend", ["numpy", "warp-cpu"])
def test_every_layout_traces_through_the_one_call(backend):
    from bvhlab.trace import TRACE_LAYOUTS, in_layout
    from bvhlab.twobox import TwoBoxBVH

    if backend == "warp-cpu":
        pytest.importorskip("warp")
    mesh = mesh_named("spiky:2000")
    tree = binned.build(mesh)
    rays = Rays.random(mesh.bounds, 256, seed=11)
    binary = trace(tree, rays, backend=backend)
    assert binary.hit.any() and not binary.hit.all()
    for layout in TRACE_LAYOUTS:
        hits = trace(tree, rays, backend=backend, layout=layout)
        np.testing.assert_array_equal(hits.prim, binary.prim, err_msg=layout)
        np.testing.assert_array_equal(hits.t, binary.t, err_msg=layout)
    assert isinstance(in_layout(tree, "twobox"), TwoBoxBVH)
    assert in_layout(tree, "bvh2") is tree
    with pytest.raises(ValueError, match="unknown layout 'bvh3'.*twobox"):
        trace(tree, rays, backend=backend, layout="bvh3")
    # the bounded box test: the warp kernels of the two-box and bvh4 layouts, refused elsewhere
    if backend == "warp-cpu":
        for layout in ("twobox", "bvh4"):
            hits = trace(tree, rays, backend=backend, layout=layout, slab="bounded")
            np.testing.assert_array_equal(hits.record, binary.record, err_msg=layout)
        hits = trace(in_layout(tree, "bvh4"), rays, backend=backend, slab="bounded")
        np.testing.assert_array_equal(hits.record, binary.record)
    refused = ("bvh2", "bvh8", "cwbvh") if backend == "warp-cpu" else TRACE_LAYOUTS
    for layout in refused:
        with pytest.raises(ValueError, match="slab 'bounded' is a box test of the warp kernels"):
            trace(tree, rays, backend=backend, layout=layout, slab="bounded")
        if layout in ("bvh4", "bvh8", "cwbvh"):  # a wide tree passed in
            with pytest.raises(ValueError, match="slab 'bounded' is a box test of the warp"):
                trace(in_layout(tree, layout), rays, backend=backend, slab="bounded")
    with pytest.raises(ValueError, match="unknown slab test 'fma'"):
        trace(tree, rays, backend=backend, slab="fma")


def test_the_trace_command_takes_the_twobox_layout(tmp_path, capsys):
    from bvhlab.cli import main
    from bvhlab.core.loaders import load

    pytest.importorskip("warp")
    rays = Rays.random(load("icosphere:2000").bounds, 200, seed=3)
    np.savez(tmp_path / "rays.npz", origins=rays.origins, directions=rays.directions)
    outs = {}
    layouts = (("bvh2", "exact"), ("twobox", "exact"), ("twobox", "bounded"), ("bvh4", "bounded"))
    for layout, slab in layouts:
        outs[layout, slab] = tmp_path / f"{layout}-{slab}.npz"
        argv = ["trace", "icosphere:2000", "--rays", str(tmp_path / "rays.npz")]
        argv += ["--out", str(outs[layout, slab]), "--backend", "warp-cpu", "--layout", layout]
        assert main([*argv, "--slab", slab]) == 0
    a = np.load(outs["bvh2", "exact"])
    assert np.isfinite(a["t"]).any()
    for key in layouts[1:]:
        b = np.load(outs[key])
        np.testing.assert_array_equal(a["t"], b["t"])
        np.testing.assert_array_equal(a["prim"], b["prim"])
    # refused before the build, with the fix named
    argv = ["trace", "icosphere:2000", "--rays", str(tmp_path / "rays.npz")]
    argv += ["--out", str(tmp_path / "x.npz"), "--slab", "bounded"]
    capsys.readouterr()
    assert main(argv) != 0
    assert "use layout 'twobox' or 'bvh4' with backend 'warp-cpu'" in capsys.readouterr().err
    assert not (tmp_path / "x.npz").exists()
