"""Figures side by side in forked worker processes.

matplotlib draws in Python (the GIL): threads do not overlap, processes do. The report's
inputs are loaded once in the parent; ``fork`` gives each worker the loaded tables and the
imported modules for free (copy-on-write), and each worker builds and renders whole
figures, sending back only their bytes. Results come back in input order, so the outputs
do not depend on scheduling. ``RECONFLAB_THREADS=1`` (or a single usable core, or a
platform without ``fork``) runs everything in the calling process.
"""

from __future__ import annotations

import gc
import multiprocessing
import threading
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from pipeline.core.threads import usable_cpus

T = TypeVar("T")
R = TypeVar("R")

#: The job of the pool being run: (function, items), inherited by the forked workers.
_JOB: tuple[Callable[[Any], Any], Sequence[Any]] | None = None
_lock = threading.Lock()


def _run(i: int) -> tuple[bool, Any]:
    assert _JOB is not None
    fn, items = _JOB
    try:
        return True, fn(items[i])
    except Exception as err:  # raised by the parent, in input order
        return False, err


def fork_map(fn: Callable[[T], R], items: Sequence[T], workers: int | None = None) -> list[R]:
    """``[fn(x) for x in items]``, on up to ``workers`` forked processes (default: the
    usable cores, see :func:`pipeline.core.threads.usable_cpus`).

    ``fn`` and the items need not be picklable (the workers inherit them); the results
    must be. An exception in ``fn`` is raised here, that of the first item failing in
    input order (pipeline errors keep their type).
    """
    global _JOB
    items = list(items)
    n = min(usable_cpus() if workers is None else workers, len(items))
    if n <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        return [fn(x) for x in items]
    # one pool at a time: in a worker (nested call) or while another thread's pool runs,
    # the items are done here, in this thread
    if _JOB is not None or not _lock.acquire(blocking=False):
        return [fn(x) for x in items]
    try:
        _JOB = (fn, items)
        gc.freeze()  # the workers' collections skip (so do not copy) the parent's objects
        try:
            with multiprocessing.get_context("fork").Pool(n) as pool:
                results = pool.map(_run, range(len(items)), chunksize=1)
        finally:
            _JOB = None
            gc.unfreeze()
    finally:
        _lock.release()
    for ok, value in results:
        if not ok:
            raise value
    return [value for _, value in results]
