"""The data registry and fetcher: mirror, cache, download (through a local stand-in), checks."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
from conftest import shared

import bvhlab
from bvhlab import data
from bvhlab.cli import main


@pytest.fixture
def mirror():
    """The folder of the real files (skips without it); ask for it before ``empty_env``."""
    return shared("bunny.obj").parent


@pytest.fixture
def empty_env(tmp_path, monkeypatch):
    """No mirror, an empty cache in tmp_path."""
    monkeypatch.delenv(data.MIRROR_ENV, raising=False)
    monkeypatch.setenv(data.CACHE_ENV, str(tmp_path / "cache"))
    return tmp_path


def copying_downloader(source_folder: Path, calls: list):
    """A pooch downloader that copies from a local folder (the tests have no network)."""

    def download(url, output_file, pooch_obj):
        calls.append(url)
        name = url.rsplit("/", 1)[-1]
        target = output_file if isinstance(output_file, (str, Path)) else output_file.name
        shutil.copyfile(source_folder / name, target)

    return download


def test_registry_entries_are_complete():
    names = {f.name for f in data.FILES}
    files = {f.file for f in data.FILES}
    assert len(names) == len(files) == len(data.FILES)
    for item in data.FILES:
        assert len(item.sha256) == 64 and int(item.sha256, 16) >= 0
        assert item.size > 0 and item.licence and item.url.startswith("https://")
        assert item.commit == data.registry.UNPINNED or len(item.commit) == 40
        assert data.entry(item.name) is data.entry(item.file) is item
    assert set(data.MESH_FILES) == {
        "armadillo.tri",
        "bigben.tri",
        "unity.tri",
        "dragon.obj",
        "teapot.obj",
        "bunny.obj",
    }
    with pytest.raises(KeyError, match="not a registered data file"):
        data.entry("no-such-mesh")


def test_registry_matches_the_mirror_sha256sums():
    sums = shared("armadillo.tri").parent / "SHA256SUMS"
    listed = dict(reversed(line.split()) for line in sums.read_text().splitlines() if line)
    for item in data.FILES:
        assert listed[item.file] == item.sha256
        assert (sums.parent / item.file).stat().st_size == item.size


def test_verify_the_mirror_and_the_cli(capsys):
    folder = shared("armadillo.tri").parent
    assert set(data.verify(folder).values()) == {"ok"}
    assert main(["data", "verify", str(folder), "--all"]) == 0
    assert "9 ok, 0 missing, 0 bad" in capsys.readouterr().out


def test_registered_triangle_counts():
    for item in data.FILES:
        if item.is_mesh:
            assert len(bvhlab.load(shared(item.file))) == item.triangles, item.file


def test_missing_file_message_names_the_command(empty_env):
    assert data.locate("armadillo") is None
    message = data.missing_message("armadillo")
    assert "bvhlab data fetch armadillo" in message and "BVHLAB_DATA" in message


def test_unreachable_download_says_what_to_do(empty_env):
    def offline(url, output_file, pooch_obj):
        raise ConnectionError("no network")

    with pytest.raises(data.DataUnavailable, match="bvhlab data fetch bunny"):
        data.fetch("bunny", downloader=offline)
    with pytest.raises(ValueError, match="no network"):  # a ValueError too: the CLI's one line
        data.fetch("bunny", downloader=offline)


def test_download_into_the_cache_then_cached(mirror, empty_env):
    source = mirror
    calls = []
    path = data.fetch("bunny", downloader=copying_downloader(source, calls))
    assert path.parent == empty_env / "cache" and path.name == "bunny.obj"
    assert calls == [data.entry("bunny").url]
    assert hashlib.sha256(path.read_bytes()).hexdigest() == data.entry("bunny").sha256
    assert data.fetch("bunny", downloader=copying_downloader(source, calls)) == path
    assert len(calls) == 1  # the second fetch found the cached, checked copy
    assert len(bvhlab.load("bunny")) == 4968


def test_download_with_the_wrong_content_is_refused(empty_env, tmp_path):
    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "teapot.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(data.ChecksumMismatch):
        data.fetch("teapot", downloader=copying_downloader(fake, []))
    assert data.locate("teapot") is None  # nothing bad left in the cache


def test_damaged_mirror_file_is_an_error(tmp_path, monkeypatch):
    mirror = tmp_path / "mirror"
    mirror.mkdir()
    (mirror / "unity.tri").write_text("0 0 0 1 0 0 0 1 0\n")
    monkeypatch.setenv(data.MIRROR_ENV, str(mirror))
    monkeypatch.setenv(data.CACHE_ENV, str(tmp_path / "cache"))
    with pytest.raises(data.ChecksumMismatch, match="unity.tri"):
        data.fetch("unity")
    report = data.verify(mirror)
    assert report["unity.tri"].startswith("bad size") and report["armadillo.tri"] == "missing"
    assert main(["data", "verify", str(mirror)]) == 2


def test_read_only_mirror_is_used_in_place(tmp_path, monkeypatch):
    mirror = tmp_path / "mirror"
    mirror.mkdir()
    shutil.copyfile(shared("teapot.obj"), mirror / "teapot.obj")
    (mirror / "teapot.obj").chmod(0o444)
    mirror.chmod(0o555)
    monkeypatch.setenv(data.MIRROR_ENV, str(mirror))
    monkeypatch.setenv(data.CACHE_ENV, str(tmp_path / "cache"))
    try:
        assert data.fetch("teapot.obj") == mirror / "teapot.obj"
        assert not (tmp_path / "cache").exists()
    finally:
        mirror.chmod(0o755)


def test_cli_list_path_and_errors(capsys, empty_env):
    assert main(["data", "list"]) == 0
    out = capsys.readouterr().out
    assert "armadillo.tri" in out and "research-only" in out and "unclear" in out
    assert main(["data", "path", "armadillo"]) == 2
    assert "bvhlab data fetch armadillo" in capsys.readouterr().err
    assert main(["data", "fetch", "no-such-mesh"]) == 2
    assert "not a registered data file" in capsys.readouterr().err


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.strip() == f"bvhlab {bvhlab.__version__}"


def test_fixtures_are_installed_with_the_package():
    listed = {p.name for p in data.FIXTURES.iterdir()}
    assert {"zero_index.obj", "relative_indices.obj", "two_triangles.tri"} <= listed
    readme = (data.FIXTURES.parent / "README.md").read_text()
    assert all(name in readme for name in listed)
