"""Output files that are never lost: atomic, checked writes.

Every file bvhlab writes (hits, pictures, JSON, HTML, SVG) goes through :func:`atomic_path` or
:func:`atomic_write`: the data goes to a temporary file in the destination's own folder (so the
final rename stays on one file system), is flushed to disk (``fsync``), and only then renamed
over the destination. A failure anywhere (a full disk, a writer that reports an error, an
exception in the caller's block) removes the temporary and leaves an existing file untouched.
:func:`prepare_output` lets a command check its destinations before it starts hours of work.
"""

from __future__ import annotations

import contextlib
import logging
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

log = logging.getLogger(__name__)

#: Prefix of the temporary files (hidden on Unix, so a half-written file never looks final).
TEMP_PREFIX = ".bvhlab-"


def prepare_output(path: str | os.PathLike, *, create: bool = True) -> Path:
    """Check that ``path`` can be written, before any work: its folder exists (created when
    ``create``) and is a writable folder, and ``path`` itself is not a folder.

    Returns the path as a :class:`~pathlib.Path`; raises :class:`OSError` naming the path
    otherwise.
    """
    target = Path(os.fspath(path))
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise IsADirectoryError(f"{target}: is a folder, not a file")
    if create and not folder.exists():
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise OSError(
                f"{target}: cannot create its folder {folder}: {err.strerror or err}"
            ) from None
    if not folder.is_dir():
        raise NotADirectoryError(f"{target}: {folder} is not a folder")
    # the one sure test of writability (root ignores mode bits; read-only mounts do not):
    # create and remove a temporary file there
    try:
        fd, probe = tempfile.mkstemp(prefix=TEMP_PREFIX, dir=folder)
    except OSError as err:
        raise OSError(f"{target}: cannot write in {folder}: {err.strerror or err}") from None
    os.close(fd)
    os.unlink(probe)
    return target


def _fsync_file(path: str) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_folder(folder: str) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # some platforms cannot open a folder; the rename is still atomic
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, allow_empty: bool = False) -> Iterator[str]:
    """A temporary path beside ``path`` (same folder, same extension, so writers that pick the
    format by extension still do) for the caller to write; on leaving the block without an
    exception it is fsync'ed and renamed to ``path``.

    The caller's writer must raise on failure. A block that raises, or leaves an empty file
    (unless ``allow_empty``), leaves ``path`` as it was and removes the temporary. The folder is
    created if missing.
    """
    target = prepare_output(path)
    folder = str(target.parent) if str(target.parent) else "."
    fd, temp = tempfile.mkstemp(
        prefix=TEMP_PREFIX + target.stem + "-", suffix=target.suffix, dir=folder
    )
    os.close(fd)
    try:
        yield temp
        if not os.path.isfile(temp) or (not allow_empty and os.path.getsize(temp) == 0):
            raise OSError(f"{target}: the writer left no data")
        _fsync_file(temp)
        os.chmod(temp, _file_mode(target))
        os.replace(temp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temp)
        raise
    _fsync_folder(folder)
    log.debug("wrote %s", target)


def _file_mode(target: Path) -> int:
    """The mode ``open`` would give a new file (0o666 less the umask), or the mode of the file
    being replaced: mkstemp's private 0o600 must not reach the user's outputs."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextlib.contextmanager
def atomic_write(
    path: str | os.PathLike, mode: str = "w", *, encoding: str | None = "utf-8"
) -> Iterator[IO]:
    """``open(path, mode)`` that is atomic and checked: write to the yielded file; ``path`` is
    replaced only once every byte is on disk (see :func:`atomic_path`).

    ``mode`` is ``"w"`` (text, ``encoding``) or ``"wb"`` (bytes).
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_write writes a whole file: mode 'w' or 'wb', got {mode!r}")
    with atomic_path(path, allow_empty=True) as temp:
        kwargs = {} if "b" in mode else {"encoding": encoding}
        with open(temp, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_write(path, "w") as f:
        f.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_write(path, "wb") as f:
        f.write(data)
    return Path(path)
