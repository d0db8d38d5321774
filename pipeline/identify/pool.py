"""The runs' simulations in parallel: one pool of forked workers for the whole fit.

The run problems are set before the pool forks, so each worker inherits them (scenarios,
measured samples) and only parameter values travel to it and residual vectors back. With one
usable core, or without ``fork``, everything runs in the calling process.
"""

from __future__ import annotations

import gc
import multiprocessing
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.core.threads import usable_cpus
from pipeline.identify.problem import RunProblem

#: The problems of the pool being run (inherited by the forked workers).
_PROBLEMS: Sequence[RunProblem] = ()

#: (run index, vehicle values, module values, initial-attitude values, alignment values of
#: each residual wanted)
Task = tuple[int, Mapping[str, float], Mapping[str, Mapping[str, float]], Mapping[str, float],
             Sequence[Mapping[str, float]]]


def _evaluate(task: Task) -> tuple[bool, Any]:
    i, vehicle, module, initial, alignments = task
    try:
        p = _PROBLEMS[i]
        sim = p.simulate(vehicle, module, initial)
        return True, [p.residual(sim, a) for a in alignments]
    except Exception as err:  # raised by the parent, in task order
        return False, err


class SimulationPool:
    """``evaluate(tasks)``: per task (one simulation), the residuals at each of its
    alignment values,
    on up to ``workers`` processes. Use as a context manager."""

    def __init__(self, problems: Sequence[RunProblem], workers: int | None = None) -> None:
        self.problems = list(problems)
        self.workers = max(1, usable_cpus() if workers is None else workers)
        self._pool: Any = None
        self.simulations = 0

    def __enter__(self) -> SimulationPool:
        global _PROBLEMS
        _PROBLEMS = self.problems
        if self.workers > 1 and "fork" in multiprocessing.get_all_start_methods():
            gc.freeze()
            try:
                self._pool = multiprocessing.get_context("fork").Pool(self.workers)
            finally:
                gc.unfreeze()
        return self

    def __exit__(self, *exc: object) -> None:
        global _PROBLEMS
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None
        _PROBLEMS = ()

    def evaluate(self, tasks: Sequence[Task]) -> list[list[np.ndarray]]:
        """The residual vectors of each task, in task order (the first failure is raised)."""
        self.simulations += len(tasks)
        if self._pool is None:
            results = [_evaluate(t) for t in tasks]
        else:
            results = self._pool.map(_evaluate, list(tasks), chunksize=1)
        for ok, value in results:
            if not ok:
                raise value
        return [value for _, value in results]


_JOB: tuple[Any, Sequence[Any]] | None = None


def _job(i: int) -> tuple[bool, Any]:
    assert _JOB is not None
    fn, items = _JOB
    try:
        return True, fn(items[i])
    except Exception as err:
        return False, err


def fork_map(fn: Any, items: Sequence[Any], workers: int | None = None) -> list[Any]:
    """``[fn(x) for x in items]`` on up to ``workers`` forked processes (the workers inherit
    ``fn`` and the items; the results must pickle); the first failure in item order is
    raised."""
    global _JOB
    items = list(items)
    n = min(max(1, usable_cpus() if workers is None else workers), len(items))
    if n <= 1 or "fork" not in multiprocessing.get_all_start_methods() or _JOB is not None:
        return [fn(x) for x in items]
    _JOB = (fn, items)
    gc.freeze()
    try:
        with multiprocessing.get_context("fork").Pool(n) as pool:
            results = pool.map(_job, range(len(items)), chunksize=1)
    finally:
        _JOB = None
        gc.unfreeze()
    for ok, value in results:
        if not ok:
            raise value
    return [value for _, value in results]
