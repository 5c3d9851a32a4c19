import json

import numpy as np
from conftest import shared

from bvhlab.cli import main
from bvhlab.core.loaders import load
from bvhlab.core.rays import Rays
from bvhlab.oracle import agreement, intersect_brute


def test_build_json(capsys):
    assert main(["build", str(shared("bunny.obj")), "--method", "sah", "--json"]) == 0
    stats = json.loads(capsys.readouterr().out)
    for key in ("triangles", "nodes", "leaves", "depth", "build_ms", "sah_cost", "bytes"):
        assert key in stats
    assert stats["triangles"] == 4968


def test_build_text_for_a_scene(capsys):
    assert main(["build", "article1", "--method", "binned", "--bins", "4"]) == 0
    assert "sah_cost" in capsys.readouterr().out


def test_trace_end_to_end(tmp_path):
    rays = Rays.random(load("icosphere:2000").bounds, 300, seed=5)
    np.savez(
        tmp_path / "rays.npz",
        origins=rays.origins,
        directions=rays.directions,
        tmax=np.full(len(rays), 2.0, np.float32),
    )
    out = tmp_path / "hits.npz"
    assert (
        main(
            [
                "trace",
                "icosphere:2000",
                "--rays",
                str(tmp_path / "rays.npz"),
                "--out",
                str(out),
                "--method",
                "naive",
            ]
        )
        == 0
    )
    hits = np.load(out)
    assert hits["t"].dtype == np.float32 and hits["prim"].dtype == np.int64
    assert np.all((hits["prim"] == -1) == np.isinf(hits["t"]))
    _, t_ref = intersect_brute("icosphere:2000", Rays(rays.origins, rays.directions, 2.0))
    assert agreement(hits["t"], t_ref).all()


def test_errors_exit_2(tmp_path, capsys):
    assert main(["build", "no-such-mesh"]) == 2
    assert "error" in capsys.readouterr().err
    np.savez(tmp_path / "r.npz", origins=np.zeros((2, 3)))
    assert (
        main(
            [
                "trace",
                "article1",
                "--rays",
                str(tmp_path / "r.npz"),
                "--out",
                str(tmp_path / "h.npz"),
            ]
        )
        == 2
    )
    assert (
        main(
            [
                "trace",
                "article1",
                "--rays",
                str(tmp_path / "missing.npz"),
                "--out",
                str(tmp_path / "h.npz"),
            ]
        )
        == 2
    )


def test_demo_writes_a_picture(tmp_path, capsys):
    from bvhlab.core.image import read_image

    out = tmp_path / "demo.png"
    assert main(["demo", "--scene", "icosphere:2000", "--size", "32", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "naive" in text and "sah" in text and "binned" in text
    img = read_image(out)
    assert img.shape == (32, 32, 3) and img.max() > 0.2 and img.min() == 0


def test_trace_backends_agree(tmp_path):
    import pytest

    pytest.importorskip("warp", reason="warp-lang is not installed")
    rays = Rays.random(load("spiky:2000").bounds, 400, seed=9)
    np.savez(tmp_path / "rays.npz", origins=rays.origins, directions=rays.directions)
    outs = {}
    for backend in ("numpy", "warp-cpu"):
        out = tmp_path / f"{backend}.npz"
        assert (
            main(
                [
                    "trace",
                    "spiky:2000",
                    "--rays",
                    str(tmp_path / "rays.npz"),
                    "--out",
                    str(out),
                    "--backend",
                    backend,
                ]
            )
            == 0
        )
        outs[backend] = np.load(out)
    for key in ("t", "prim", "u", "v"):
        np.testing.assert_array_equal(outs["numpy"][key], outs["warp-cpu"][key])


def test_demo_renders_an_instanced_world(tmp_path):
    from bvhlab.core.image import read_image

    out = tmp_path / "world.png"
    assert (
        main(
            [
                "demo",
                "--world",
                "article6",
                "--count",
                "16",
                "--size",
                "48",
                "--backend",
                "numpy",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    img = read_image(out)
    assert img.shape == (48, 48, 3) and img.max() > 0.2
