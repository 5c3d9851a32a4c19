"""Outputs: atomic writes that replace only regular files, follow links, keep modes, never
leave temporaries (Ctrl-C and SIGTERM included), and keep partial results apart."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest

from bvhlab.core.io import (
    TEMP_PREFIX,
    atomic_path,
    atomic_write,
    partial_path,
    prepare_output,
    write_bytes,
    write_text,
    writes_in_place,
)

ROOT = Path(__file__).resolve().parents[1]


def temporaries(*folders) -> list[str]:
    return [n for f in folders for n in os.listdir(f) if n.startswith(TEMP_PREFIX)]


def test_a_device_is_written_in_place_never_replaced():
    before = os.stat("/dev/null")
    write_text("/dev/null", "discarded")
    with atomic_path("/dev/null") as temp:  # writers that need a path (pictures, plots)
        Path(temp).write_bytes(b"discarded too")
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and after.st_ino == before.st_ino
    assert after.st_mode == before.st_mode
    assert writes_in_place("/dev/null") and writes_in_place("/dev/stdout")


def _read_fifo(path, into: list) -> threading.Thread:
    def read():
        with open(path, "rb") as f:
            into.append(f.read())

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread


@pytest.mark.parametrize("how", ["stream", "path"])
def test_a_fifo_is_written_in_place(tmp_path, how):
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = _read_fifo(fifo, got)
    if how == "stream":
        write_text(fifo, '{"rows": 28}')
    else:
        with atomic_path(fifo) as temp:
            Path(temp).write_text('{"rows": 28}')
    reader.join(timeout=10)
    assert got == [b'{"rows": 28}']
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)  # still the FIFO
    assert temporaries(tmp_path) == []


def test_stdout_redirected_to_a_file_is_written_not_replaced(tmp_path):
    out = tmp_path / "captured.txt"
    script = "from bvhlab.core.io import write_text; write_text('/dev/stdout', 'hits\\n')"
    with open(out, "w") as f:
        before = os.fstat(f.fileno()).st_ino
        subprocess.run(
            [sys.executable, "-c", script],
            stdout=f,
            check=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
            timeout=60,
        )
    assert out.read_text() == "hits\n" and out.stat().st_ino == before
    assert temporaries(tmp_path) == []


def test_a_symlink_is_followed_and_stays_a_link(tmp_path):
    real_folder, link_folder = tmp_path / "results", tmp_path / "links"
    real_folder.mkdir()
    link_folder.mkdir()
    target = real_folder / "report.json"
    target.write_text("old")
    target.chmod(0o640)
    link = link_folder / "latest.json"
    link.symlink_to(target)
    write_text(link, "new")
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() == "new" and target.stat().st_mode & 0o777 == 0o640
    write_bytes(link, b"newer")  # through atomic_path too
    assert link.is_symlink() and target.read_bytes() == b"newer"
    assert temporaries(real_folder, link_folder) == []


def test_a_dangling_symlink_creates_its_target(tmp_path):
    link = tmp_path / "latest.json"
    link.symlink_to(tmp_path / "made.json")
    write_text(link, "{}")
    assert link.is_symlink() and (tmp_path / "made.json").read_text() == "{}"


def test_a_link_to_a_device_writes_the_device(tmp_path):
    link = tmp_path / "sink"
    link.symlink_to("/dev/null")
    write_text(link, "gone")
    assert link.is_symlink() and stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert temporaries(tmp_path) == []


@pytest.mark.parametrize("umask, expected", [(0o022, 0o644), (0o027, 0o640), (0o077, 0o600)])
def test_new_files_get_the_umask_mode(tmp_path, umask, expected):
    old = os.umask(umask)
    try:
        for i, write in enumerate((write_text, write_bytes)):
            path = tmp_path / f"fresh{i}.json"
            write(path, "{}" if write is write_text else b"{}")
            assert path.stat().st_mode & 0o777 == expected
        with atomic_path(tmp_path / "picture.png") as temp:
            Path(temp).write_bytes(b"png")
        assert (tmp_path / "picture.png").stat().st_mode & 0o777 == expected
    finally:
        os.umask(old)


@pytest.mark.parametrize("mode", [0o644, 0o600, 0o664, 0o444])
def test_a_replaced_file_keeps_its_mode(tmp_path, mode):
    path = tmp_path / "kept.json"
    path.write_text("old")
    path.chmod(mode)
    write_text(path, "new")
    assert path.stat().st_mode & 0o777 == mode and path.read_text() == "new"


def test_a_failed_block_leaves_the_file_and_no_temporary(tmp_path):
    path = tmp_path / "result.npz"
    write_bytes(path, b"complete")
    for interrupt in (RuntimeError, KeyboardInterrupt):
        with pytest.raises(interrupt), atomic_write(path, "wb") as f:
            np.save(f, np.arange(3))
            raise interrupt()
    assert path.read_bytes() == b"complete"
    assert temporaries(tmp_path) == []


def test_partial_results_go_beside_the_complete_one(tmp_path):
    assert partial_path(tmp_path / "c.json") == tmp_path / "c.partial.json"
    assert partial_path("out/report.html") == Path("out/report.partial.html")
    assert partial_path("/dev/stdout") == Path("/dev/stdout")


def test_prepare_output_refuses_a_missing_device_and_a_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such device"):
        prepare_output("/dev/no-such-device-bvhlab")
    with pytest.raises(IsADirectoryError):
        prepare_output(tmp_path)


# a command that is writing its output when the signal comes
SLOW_COMMAND = textwrap.dedent(
    """
    import sys, time
    from bvhlab import cli
    from bvhlab.core.io import atomic_write

    def slow(args):
        with atomic_write(sys.argv[1]) as f:
            f.write("half a result")
            print("writing", flush=True)
            time.sleep(60)
        return 0

    cli.build.run = slow
    sys.exit(cli.main(["build", "article1"]))
    """
)


@pytest.mark.parametrize(
    "signum, status, line",
    [(signal.SIGINT, 130, "bvhlab: interrupted"), (signal.SIGTERM, 143, "bvhlab: terminated")],
)
def test_a_signal_mid_write_ends_with_one_line_and_no_temporaries(tmp_path, signum, status, line):
    out = tmp_path / "result.json"
    out.write_text("complete")
    proc = subprocess.Popen(
        [sys.executable, "-c", SLOW_COMMAND, str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        # the default SIGINT action, whatever this process inherited (a shell starts background
        # jobs with SIGINT ignored, and Python then leaves it ignored)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        assert proc.stdout.readline().strip() == "writing"
        assert len(temporaries(tmp_path)) == 1  # the write is under way
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == status
    assert [x for x in err.splitlines() if x.startswith("bvhlab:")] == [line], err
    assert "Traceback" not in err
    assert out.read_text() == "complete"
    assert temporaries(tmp_path) == []


def test_bvh_save_takes_the_umask_mode_and_keeps_a_replaced_files_mode(tmp_path):
    from bvhlab.builders import build_bvh
    from bvhlab.core.bvh import BVH
    from bvhlab.core.shapes import make

    tree = build_bvh(make("icosphere:80"), "binned")
    old = os.umask(0o022)
    try:
        fresh = tmp_path / "fresh.npz"
        tree.save(fresh)
        assert stat.S_IMODE(fresh.stat().st_mode) == 0o644
        kept = tmp_path / "kept.npz"
        kept.write_bytes(b"old")
        kept.chmod(0o640)
        tree.save(kept)
        assert stat.S_IMODE(kept.stat().st_mode) == 0o640
        assert len(BVH.load(kept).nodes) == len(tree.nodes)
    finally:
        os.umask(old)
