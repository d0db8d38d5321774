"""An ordered, bounded thread map for the ingest and filter hot paths.

SQLite, the decompressors, scipy's filters and numpy's large-array loops release the GIL,
so the topics of a bag, or the bodies of a table, can be processed on several cores at once
(as pyarrow reads Parquet). Results come back in input order, so the output does not
depend on thread timing. ``RECONFLAB_THREADS=N`` caps the threads (for a shared machine;
1 runs everything in the calling thread).
"""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Callable, Generator, Iterable
from concurrent.futures import ThreadPoolExecutor
from itertools import islice
from typing import TypeVar

from pipeline.core.errors import PipelineError

T = TypeVar("T")
R = TypeVar("R")


THREADS_VARIABLE = "RECONFLAB_THREADS"
"""Environment variable capping the threads (1: all work in the calling thread)."""


def usable_cpus() -> int:
    """Threads the pipeline may use: the cores this process may run on (its affinity mask,
    not the machine's count), at most ``$RECONFLAB_THREADS`` when that is set."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        cores = os.cpu_count() or 1
    cap = os.environ.get(THREADS_VARIABLE, "").strip()
    if not cap:
        return cores
    if not cap.isdigit() or int(cap) < 1:
        raise PipelineError(THREADS_VARIABLE, f"must be a whole number >= 1, got {cap!r}")
    return min(cores, int(cap))


def ordered_map(
    fn: Callable[[T], R], items: Iterable[T], workers: int | None = None
) -> Generator[R]:
    """``map(fn, items)`` on ``workers`` threads (default: the usable cores).

    Items are drawn in the caller's thread, at most ``workers`` of them ahead of the
    result being consumed (memory holds few results at once); results are yielded in
    input order and an exception from ``fn`` is raised where its result is due. With one
    worker it is the plain ``map``, in the caller's thread.
    """
    workers = usable_cpus() if workers is None else workers
    if workers <= 1:
        yield from map(fn, items)
        return
    todo = iter(items)
    pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="reconflab")
    try:
        running = deque(pool.submit(fn, item) for item in islice(todo, workers))
        while running:
            result = running.popleft().result()
            for item in islice(todo, 1):
                running.append(pool.submit(fn, item))
            yield result
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
