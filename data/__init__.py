"""Real meshes and images by name: a registry (:mod:`bvhlab.data.registry`) and a fetcher.

A file is looked for, in this order:

1. in the offline mirror named by the environment variable ``BVHLAB_DATA`` (a folder holding the
   files under their names; read-only is fine, nothing is written there);
2. in the per-user cache (``pooch.os_cache("bvhlab")``, or ``BVHLAB_CACHE`` when set);
3. downloaded into the cache from the address in the registry.

Every file is checked against the registry's sha256 wherever it is found; a file that does not
match is an error, never used. When a file is neither mirrored, cached nor reachable,
:class:`DataUnavailable` says what to run.

>>> from bvhlab import data
>>> path = data.fetch("armadillo")        # doctest: +SKIP
>>> data.entry("armadillo.tri").triangles
30000
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
from collections.abc import Callable
from pathlib import Path

from bvhlab.data.registry import FILES, MESH_FILES, DataFile

__all__ = [
    "FILES",
    "MESH_FILES",
    "DataFile",
    "DataUnavailable",
    "ChecksumMismatch",
    "entry",
    "is_registered",
    "fetch",
    "locate",
    "cache_dir",
    "mirror_dir",
    "missing_message",
    "verify",
    "FIXTURES",
]

log = logging.getLogger(__name__)

#: Environment variable naming an offline, read-only mirror of the files.
MIRROR_ENV = "BVHLAB_DATA"
#: Environment variable that overrides the per-user download cache.
CACHE_ENV = "BVHLAB_CACHE"
#: Small files the project makes itself (malformed meshes for the loader tests), shipped here.
FIXTURES = Path(__file__).resolve().parent / "fixtures"
_HASH_CHUNK = 1 << 20

_BY_NAME = {f.name: f for f in FILES} | {f.file: f for f in FILES}


class DataUnavailable(FileNotFoundError, ValueError):
    """A registered file is neither in the mirror, nor in the cache, nor downloadable."""


class ChecksumMismatch(ValueError):
    """A file was found but its sha256 differs from the registry's."""


def is_registered(name: str) -> bool:
    """True when ``name`` is a registered short name or file name."""
    return name in _BY_NAME


def entry(name: str) -> DataFile:
    """The registry entry of ``name`` (``"armadillo"`` or ``"armadillo.tri"``).

    Raises
    ------
    KeyError
        For a name that is not registered (the message lists the names).
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        names = ", ".join(f.name for f in FILES)
        raise KeyError(f"{name!r} is not a registered data file (known: {names})") from None


def mirror_dir() -> Path | None:
    """The folder ``BVHLAB_DATA`` names, or ``None`` when it is unset or empty."""
    value = os.environ.get(MIRROR_ENV)
    return Path(value) if value else None


def cache_dir() -> Path:
    """The per-user download cache (``BVHLAB_CACHE`` or ``pooch.os_cache("bvhlab")``)."""
    value = os.environ.get(CACHE_ENV)
    if value:
        return Path(value)
    import pooch

    return Path(pooch.os_cache("bvhlab"))


def missing_message(name: str) -> str:
    """What to do when ``name`` is not available: the command that fetches it, or the mirror."""
    item = entry(name)
    mirror = mirror_dir()
    where = f"BVHLAB_DATA={mirror}" if mirror else "BVHLAB_DATA unset"
    return (
        f"{item.file} not found ({where}; cache {cache_dir()}): run `bvhlab data fetch "
        f"{item.name}` (downloads {item.url}), or set BVHLAB_DATA to a folder that holds it"
    )


@functools.lru_cache(maxsize=64)
def _sha256(path: str, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(_HASH_CHUNK), b""):
            digest.update(block)
    return digest.hexdigest()


def file_sha256(path) -> str:
    """Hex sha256 of a file (remembered per path, size and modification time)."""
    st = os.stat(path)
    return _sha256(os.fspath(path), st.st_size, st.st_mtime_ns)


def _checked(path: Path, item: DataFile) -> Path:
    digest = file_sha256(path)
    if digest != item.sha256:
        raise ChecksumMismatch(
            f"{path}: sha256 {digest} differs from the registry's {item.sha256} for "
            f"{item.file}; the file is damaged or another version (delete it and run "
            f"`bvhlab data fetch {item.name}`)"
        )
    return path


def locate(name: str) -> Path | None:
    """The checked local path of ``name`` (mirror first, then cache), or ``None``; never downloads.

    Raises
    ------
    ChecksumMismatch
        When a local copy exists but does not match the registry.
    """
    item = entry(name)
    mirror = mirror_dir()
    for folder in (mirror, cache_dir()):
        if folder is not None and (folder / item.file).is_file():
            return _checked(folder / item.file, item)
    return None


def fetch(name: str, *, downloader: Callable | None = None, progress: bool = False) -> Path:
    """The local path of a registered file, downloading it into the cache when needed.

    Parameters
    ----------
    name : str
        A registered name (``"armadillo"``) or file name (``"armadillo.tri"``).
    downloader : callable, optional
        A pooch downloader ``(url, output_file, pooch)``; default pooch's HTTP downloader.
    progress : bool
        Show a download progress bar (tqdm).

    Returns
    -------
    Path
        The file, checked against the registry's sha256.

    Raises
    ------
    DataUnavailable
        Neither mirrored, cached nor downloadable; the message says what to do.
    ChecksumMismatch
        A copy was found or downloaded whose sha256 differs from the registry's.
    """
    found = locate(name)
    if found is not None:
        return found
    item = entry(name)
    import pooch

    if downloader is None:
        downloader = pooch.HTTPDownloader(progressbar=progress)
    cache = cache_dir()
    log.info("downloading %s from %s into %s", item.file, item.url, cache)
    try:
        path = pooch.retrieve(
            item.url,
            known_hash=f"sha256:{item.sha256}",
            fname=item.file,
            path=cache,
            downloader=downloader,
        )
    except ValueError as err:  # pooch's hash mismatch
        if "hash" in str(err).lower():
            raise ChecksumMismatch(f"{item.file} downloaded from {item.url}: {err}") from None
        raise DataUnavailable(f"{missing_message(name)} (download failed: {err})") from None
    except Exception as err:  # network errors come in many types (requests, ssl, socket, ...)
        raise DataUnavailable(
            f"{missing_message(name)} (download failed: {type(err).__name__}: {err})"
        ) from None
    return Path(path)


def verify(folder=None) -> dict[str, str]:
    """Check every registered file in ``folder`` (default: the mirror, else the cache).

    Returns
    -------
    dict
        ``{file name: "ok" | "missing" | "bad sha256 ..." | "bad size ..."}``.
    """
    folder = Path(folder) if folder is not None else (mirror_dir() or cache_dir())
    report = {}
    for item in FILES:
        path = folder / item.file
        if not path.is_file():
            report[item.file] = "missing"
            continue
        size = path.stat().st_size
        if size != item.size:
            report[item.file] = f"bad size {size} (registry: {item.size})"
            continue
        digest = file_sha256(path)
        report[item.file] = "ok" if digest == item.sha256 else f"bad sha256 {digest}"
    return report
