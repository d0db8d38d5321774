"""The runs' simulations in parallel: one engine session for the whole fit.

The run problems are the session's shared value (:mod:`pipeline.core.engine`): the local
engine's forked workers inherit them, a Dask cluster's workers get one copy each; only
parameter values travel to a worker and residual vectors back. With one usable core, or
without ``fork``, everything runs in the calling process.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from pipeline.core.engine import Engine, LocalEngine, Session, SessionContext
from pipeline.identify.problem import RunProblem

#: (run index, vehicle values, module values, initial-attitude values, alignment values of
#: each residual wanted)
Task = tuple[int, Mapping[str, float], Mapping[str, Mapping[str, float]], Mapping[str, float],
             Sequence[Mapping[str, float]]]


def evaluate_task(problems: Sequence[RunProblem], task: Task) -> list[np.ndarray]:
    """One simulation of a task's run and its residuals at each alignment (what a worker
    runs)."""
    i, vehicle, module, initial, alignments = task
    p = problems[i]
    sim = p.simulate(vehicle, module, initial)
    return [p.residual(sim, a) for a in alignments]


class SimulationPool:
    """``evaluate(tasks)``: per task (one simulation), the residuals at each of its
    alignment values, on ``engine`` (default: the local one with ``workers`` processes).
    Use as a context manager."""

    def __init__(self, problems: Sequence[RunProblem], workers: int | None = None,
                 engine: Engine | None = None) -> None:
        self.problems = tuple(problems)
        self.engine = engine if engine is not None else LocalEngine(workers)
        self._context: SessionContext | None = None
        self._session: Session | None = None
        self.simulations = 0

    def __enter__(self) -> SimulationPool:
        self._context = self.engine.session(self.problems)
        self._session = self._context.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        context, self._context, self._session = self._context, None, None
        if context is not None:
            context.__exit__(*exc)

    def evaluate(self, tasks: Sequence[Task]) -> list[list[np.ndarray]]:
        """The residual vectors of each task, in task order (the first failure is raised)."""
        if self._session is None:
            raise RuntimeError("use the pool as a context manager (with SimulationPool(...))")
        self.simulations += len(tasks)
        return self._session.map(evaluate_task, list(tasks))
