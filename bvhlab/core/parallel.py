"""The one chunked thread pool: traversal, the warp CPU launches and the tile renderer share it.

numpy releases the GIL inside its loops and warp releases it during a launch, so plain threads
overlap; each chunk writes its own slice of a preallocated output, so the result does not
depend on the number of threads.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def resolve_threads(threads: int | None) -> int:
    """``threads`` as a count: ``None`` means one per core; anything below 1 is refused."""
    if threads is None:
        return os.cpu_count() or 1
    if isinstance(threads, bool) or int(threads) != threads or threads < 1:
        raise ValueError(f"threads must be a positive integer or None, got {threads!r}")
    return int(threads)


def chunk_bounds(n: int, chunk: int) -> list[tuple[int, int]]:
    """``[(lo, hi), ...]`` covering ``range(n)`` in pieces of at most ``chunk``."""
    if chunk < 1:
        raise ValueError(f"chunk must be positive, got {chunk}")
    return [(lo, min(n, lo + chunk)) for lo in range(0, n, chunk)]


def map_threads(work: Callable[[T], R], items: Iterable[T], threads: int | None) -> list[R]:
    """``[work(item) for item in items]``, on ``threads`` threads (``None``: one per core).

    One thread, or a single item, runs in the calling thread (no pool, clean tracebacks).
    """
    items: Sequence[T] = list(items)
    count = resolve_threads(threads)
    if count == 1 or len(items) <= 1:
        return [work(item) for item in items]  # a loop over chunks
    with ThreadPoolExecutor(min(count, len(items))) as pool:
        return list(pool.map(work, items))


def run_chunked(
    work: Callable[[int, int], object], n: int, chunk: int, threads: int | None
) -> None:
    """Call ``work(lo, hi)`` for every chunk of ``range(n)``, on ``threads`` threads."""
    map_threads(lambda bounds: work(*bounds), chunk_bounds(n, chunk), threads)
