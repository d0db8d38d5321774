"""Where the pipeline's parallel work runs: forked processes here, or a Dask cluster.

One engine for every stage that works in parallel (the identification's simulations and
re-runs, the sweep's chunks, the report's figures). A stage opens a *session* with what
every task shares (the identification's run problems; a map's function and items)::

    with open_engine(scheduler, workers) as engine:   # Dask: connects here
        with engine.session(problems) as s:
            residuals = s.map(evaluate, tasks)        # evaluate(problems, task), in task order

The shared value reaches each worker once. The local engine sets it before it forks its
workers, which inherit it (copy-on-write; it need not pickle); the Dask engine sends it to
every worker once (``Client.scatter(broadcast=True)``) and a task carries only its item.
The task function travels by name (a module-level function), items and results pickle.
``map`` gives the results in item order, ``unordered`` as they arrive with their index; a
failure is raised in the caller, that of the first failing item in item order, with its
type. What a stage writes therefore depends neither on the engine nor on the number of
workers or their timing. A local worker that dies (killed by the system) is an error, not a
wait for its lost task.

The local engine runs in the calling process with one worker, without ``fork``, inside a
worker of its own (a nested session) or while another thread's session runs (one pool at
a time). ``distributed`` is imported only when a Dask engine is opened: it takes about a
second to import, which every command would pay otherwise.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import threading
from collections.abc import Callable, Iterator, Sequence
from typing import Any, Protocol, TypeVar

from pipeline.core.errors import PipelineError
from pipeline.core.threads import usable_cpus

T = TypeVar("T")
R = TypeVar("R")

CONNECT_TIMEOUT_S = 5.0
WATCH_S = 1.0  # how often a waiting local session checks that its workers live
ENV_SCHEDULER = "DASK_SCHEDULER_ADDRESS"

#: The shared value of this process's running local session ([] when none), inherited by
#: its forked workers.
_STATE: list[Any] = []
_lock = threading.Lock()


class Session(Protocol):
    """Tasks run with a shared value (module docstring). ``workers``: how many run at once."""

    workers: int

    def map(self, fn: Callable[[Any, T], R], items: Sequence[T]) -> list[R]: ...

    def unordered(self, fn: Callable[[Any, T], R], items: Sequence[T]
                  ) -> Iterator[tuple[int, R]]: ...


class SessionContext(Session, Protocol):
    """A session not yet entered: ``with engine.session(shared) as s``."""

    def __enter__(self) -> Session: ...

    def __exit__(self, *exc: object) -> None: ...


class Engine(Protocol):
    """Opens sessions; a context manager (a Dask engine holds its client in between)."""

    name: str

    def session(self, shared: Any, tasks: int | None = None) -> SessionContext: ...

    def __enter__(self) -> Engine: ...

    def __exit__(self, *exc: object) -> None: ...


def _attempt(fn: Callable[[Any, Any], Any], shared: Any, item: Any) -> tuple[bool, Any]:
    try:
        return True, fn(shared, item)
    except Exception as err:  # raised by the caller, in item order
        return False, err


def _forked(task: tuple[Callable[[Any, Any], Any], int, Any]) -> tuple[int, bool, Any]:
    """A local worker's task: the function, the item's index, the item."""
    fn, i, item = task
    ok, value = _attempt(fn, _STATE[0], item)
    return i, ok, value


def _remote(item: Any, fn: Callable[[Any, Any], Any], shared: Any) -> tuple[bool, Any]:
    """A Dask worker's task (``shared``: the worker's copy of the broadcast value)."""
    return _attempt(fn, shared, item)


class _Outcomes:
    """``map`` and ``unordered`` from ``_outcomes`` (index, ok, value as they arrive)."""

    workers = 1

    def _outcomes(self, fn: Callable[[Any, Any], Any], items: list[Any]
                  ) -> Iterator[tuple[int, bool, Any]]:
        raise NotImplementedError

    def unordered(self, fn: Callable[[Any, T], R], items: Sequence[T]
                  ) -> Iterator[tuple[int, R]]:
        """(index, result) of every item as it arrives; then the first failure, if any."""
        failures: dict[int, BaseException] = {}
        for i, ok, value in self._outcomes(fn, list(items)):
            if ok:
                yield i, value
            else:
                failures[i] = value
        if failures:
            raise failures[min(failures)]

    def map(self, fn: Callable[[Any, T], R], items: Sequence[T]) -> list[R]:
        """``[fn(shared, x) for x in items]``."""
        items = list(items)
        out = dict(self.unordered(fn, items))
        return [out[i] for i in range(len(items))]


class _LocalSession(_Outcomes):
    """Up to ``workers`` forked processes that inherit ``shared`` (or this process)."""

    def __init__(self, shared: Any, workers: int) -> None:
        self.shared = shared
        self.workers = workers
        self._pool: Any = None
        self._locked = False

    def __enter__(self) -> _LocalSession:
        if self.workers > 1 and "fork" in multiprocessing.get_all_start_methods() \
                and not _STATE and _lock.acquire(blocking=False):
            self._locked = True
            _STATE.append(self.shared)
            gc.freeze()  # the workers' collections skip (so do not copy) the parent's objects
            try:
                self._pool = multiprocessing.get_context("fork").Pool(self.workers)
            except BaseException:
                self._release()
                raise
            finally:
                gc.unfreeze()
        else:
            self.workers = 1
        return self

    def _release(self) -> None:
        if self._locked:
            _STATE.clear()
            self._locked = False
            _lock.release()

    def __exit__(self, *exc: object) -> None:
        try:
            if self._pool is not None:
                self._pool.terminate()
                self._pool.join()
                self._pool = None
        finally:
            self._release()

    def _outcomes(self, fn: Callable[[Any, Any], Any], items: list[Any]
                  ) -> Iterator[tuple[int, bool, Any]]:
        if self._pool is None:  # in this process: the first failure stops the rest
            for i, x in enumerate(items):
                yield i, True, fn(self.shared, x)
            return
        pids = {w.pid for w in self._pool._pool}
        results = self._pool.imap_unordered(_forked, [(fn, i, x) for i, x in
                                                      enumerate(items)], chunksize=1)
        for _ in items:
            while True:
                try:
                    outcome = results.next(timeout=WATCH_S)
                    break
                except multiprocessing.TimeoutError:
                    # a worker killed (out of memory, a signal) loses its task and the pool
                    # forks a new one: the result would never come
                    if {w.pid for w in self._pool._pool} != pids:
                        raise PipelineError(None, "a worker process of the local engine "
                                            "died (killed by the system: out of memory?); "
                                            "run the command again (with fewer --workers)"
                                            ) from None
            yield outcome


class LocalEngine:
    """Forked worker processes on this machine.

    Args:
        workers: processes (None: the usable cores, :func:`~pipeline.core.threads.usable_cpus`;
            0 or 1: in the calling process).
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers

    def __enter__(self) -> LocalEngine:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def session(self, shared: Any, tasks: int | None = None) -> _LocalSession:
        """A session sharing ``shared``; ``tasks``: at most that many workers are useful."""
        n = usable_cpus() if self.workers is None else self.workers
        if tasks is not None:
            n = min(n, tasks)
        return _LocalSession(shared, max(n, 1))


class _DaskSession(_Outcomes):
    """Tasks on the cluster, each worker holding one copy of ``shared``."""

    def __init__(self, client: Any, shared: Any) -> None:
        self.client = client
        self.shared = shared
        self._ref: Any = None
        self.workers = 1

    def __enter__(self) -> _DaskSession:
        if self.shared is not None:
            # wrapped in a list: a list or dict would be scattered element by element
            self._ref = self.client.scatter([self.shared], broadcast=True, hash=False)[0]
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})))
        return self

    def __exit__(self, *exc: object) -> None:
        if self._ref is not None:
            self._ref.release()
            self._ref = None

    def _outcomes(self, fn: Callable[[Any, Any], Any], items: list[Any]
                  ) -> Iterator[tuple[int, bool, Any]]:
        from distributed import as_completed

        futures = self.client.map(_remote, items, fn=fn, shared=self._ref, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):  # type: ignore[no-untyped-call]
            ok, value = fut.result()
            yield index[fut.key], ok, value


class DaskEngine:
    """The Dask distributed cluster whose scheduler is at ``address`` (its workers must
    import this project's code)."""

    name = "dask"

    def __init__(self, address: str) -> None:
        self.address = address
        self.client: Any = None

    def __enter__(self) -> DaskEngine:
        self.client = connect(self.address)
        return self

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None

    def session(self, shared: Any, tasks: int | None = None) -> _DaskSession:
        """A session sharing ``shared`` (sent to every worker once)."""
        if self.client is None:
            raise RuntimeError("open the Dask engine (with DaskEngine(...) as engine) first")
        return _DaskSession(self.client, shared)


def connect(address: str) -> Any:
    """A distributed.Client on ``address``; PipelineError naming it when it does not answer
    (``key="scheduler"``: the command puts it on the manifest key that gave it)."""
    from distributed import Client

    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError, ValueError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise PipelineError(None, f"the Dask scheduler at {address} does not answer "
                            f"({reason[:120]}); start it or give another --scheduler",
                            key="scheduler") from None


def scheduler_address(given: str | None, manifest_value: str | None) -> str | None:
    """``--scheduler``, else the manifest's, else DASK_SCHEDULER_ADDRESS (None: none)."""
    return given or manifest_value or os.environ.get(ENV_SCHEDULER) or None


def open_engine(scheduler: str | None = None, workers: int | None = None
                ) -> LocalEngine | DaskEngine:
    """The Dask engine on ``scheduler`` when one is given, else the local one with
    ``workers`` processes; use it as a context manager."""
    return DaskEngine(scheduler) if scheduler else LocalEngine(workers)


def _nth(job: tuple[Callable[[Any], Any], Sequence[Any]], i: int) -> Any:
    fn, items = job
    return fn(items[i])


def fork_map(fn: Callable[[T], R], items: Sequence[T], workers: int | None = None) -> list[R]:
    """``[fn(x) for x in items]`` on up to ``workers`` forked processes (default: the
    usable cores).

    ``fn`` and the items need not pickle (the workers inherit them; only indices travel),
    the results must. The first failure in item order is raised, with its type.
    """
    items = list(items)
    with LocalEngine(workers).session((fn, items), tasks=len(items)) as s:
        return s.map(_nth, range(len(items)))
