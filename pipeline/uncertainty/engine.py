"""Where the chunks run: the pipeline's engine (:mod:`pipeline.core.engine`), the local
forked pool (all cores) or a Dask distributed cluster.

Results come back in any order and are stored as they arrive (:class:`ChunkStore`); the
sweep assembles them in task order, so the numbers do not depend on the engine or on the
number of workers. The Dask scheduler's address comes from the manifest (``scheduler``),
``--scheduler`` or Dask's own ``DASK_SCHEDULER_ADDRESS``; one that does not answer is an
error naming it.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence

from pipeline.core.engine import ENV_SCHEDULER, DaskEngine, LocalEngine
from pipeline.core.errors import PipelineError
from pipeline.uncertainty.chunks import ChunkResult, ChunkStore, ChunkTask, simulate_chunk


def make_silent() -> bool:
    """True under ``make -s`` (MAKEFLAGS' first word holds the one-letter flags)."""
    flags = os.environ.get("MAKEFLAGS", "").split()
    return bool(flags) and not flags[0].startswith("-") and "s" in flags[0]


class Progress:
    """``uncertainty: N/M chunks`` on stderr: one updated line on a terminal, else a line at
    every tenth; quiet under make -s or when disabled."""

    def __init__(self, total: int, enabled: bool = True, label: str = "uncertainty") -> None:
        self.total, self.done = total, 0
        self.enabled = enabled and not make_silent() and total > 0
        self.label = label
        self.tty = sys.stderr.isatty()
        self.open = False  # a terminal line without its newline yet
        self.shown = -1

    def step(self, n: int = 1) -> None:
        self.done += n
        if not self.enabled:
            return
        text = f"{self.label}: {self.done}/{self.total} chunks"
        if self.tty:
            print("\r" + text, end="", file=sys.stderr, flush=True)
            self.open = True
            if self.done >= self.total:
                self.close()
        elif (10 * self.done) // self.total > self.shown:
            self.shown = (10 * self.done) // self.total
            print(text, file=sys.stderr, flush=True)

    def close(self) -> None:
        """End the terminal line (before an error message or when done)."""
        if self.open:
            print(file=sys.stderr, flush=True)
            self.open = False


def _pending(tasks: Sequence[ChunkTask], store: ChunkStore | None,
             results: dict[int, ChunkResult]) -> list[int]:
    todo = []
    for i, t in enumerate(tasks):
        r = store.load(t) if store is not None else None
        if r is None:
            todo.append(i)
        else:
            results[i] = r
    return todo


def run_tasks(tasks: Sequence[ChunkTask], *, engine: str = "pool", workers: int | None = None,
              scheduler: str | None = None, store: ChunkStore | None = None,
              progress: Progress | None = None,
              work: Callable[[ChunkTask], ChunkResult] = simulate_chunk) -> list[ChunkResult]:
    """Every task's result, in task order (finished chunks in ``store`` are not re-run).

    Args:
        engine: ``pool`` (forked processes; ``workers`` of them, default all cores;
            ``workers=0``: in this process) or ``dask`` (the scheduler at ``scheduler``).
    """
    prog = progress or Progress(len(tasks), enabled=False)
    try:
        return _run(tasks, engine, workers, scheduler, store, prog, work)
    finally:
        prog.close()


def _run(tasks: Sequence[ChunkTask], engine: str, workers: int | None, scheduler: str | None,
         store: ChunkStore | None, prog: Progress,
         work: Callable[[ChunkTask], ChunkResult]) -> list[ChunkResult]:
    results: dict[int, ChunkResult] = {}
    todo = _pending(tasks, store, results)
    prog.step(len(results))

    def done(i: int, r: ChunkResult) -> None:
        if store is not None:
            store.save(tasks[i], r)
        results[i] = r
        prog.step()

    if not todo:
        return [results[i] for i in range(len(tasks))]
    if engine == "dask":
        if not scheduler:
            raise PipelineError(None, "engine dask needs a scheduler address: give "
                                "--scheduler, uncertainty.scheduler or "
                                f"{ENV_SCHEDULER}", key="scheduler")
        chosen: DaskEngine | LocalEngine = DaskEngine(scheduler)
    else:  # the pool: every core unless told (0: in this process)
        chosen = LocalEngine((os.cpu_count() or 1) if workers is None else workers)
    with chosen, chosen.session(work, tasks=len(todo)) as session:
        for k, r in session.unordered(_apply, [tasks[i] for i in todo]):
            done(todo[k], r)
    return [results[i] for i in range(len(tasks))]


def _apply(work: Callable[[ChunkTask], ChunkResult], task: ChunkTask) -> ChunkResult:
    """A worker's task: ``work`` (the session's shared value) on one chunk."""
    return work(task)
