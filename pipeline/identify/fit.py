"""The bounded nonlinear least squares over all training runs at once, with the
identifiability check that holds what the runs cannot tell.

1. A parameter that moves no training run is held. At the start values the Jacobian (forward
   differences, one simulation per run the parameter moves) gives the scaled singular values
   and, from ``(J^T J + P^T P)^-1``, the correlations: a parameter whose scaled column is
   below :data:`UNEXCITED` of the largest is held (not excited); of a pair with
   ``|r| > correlation_limit`` the one with the larger relative standard deviation is held,
   until no pair is left (a run's alignment parameters, whose priors come from the held
   segment, are never held: they carry the alignment's uncertainty into the others). A
   held parameter stays at its prior mean (else its start value).
2. :func:`scipy.optimize.least_squares` (``trf``, bounds, ``x_scale`` the parameter scales)
   over the stacked weighted residuals of every training run and the prior rows, the runs'
   simulations in parallel (:mod:`pipeline.identify.pool`).
3. At the solution the Jacobian again and the same check; a pair found only now is
   held and the fit repeated once.
4. The covariance and the reported intervals (:mod:`pipeline.identify.intervals`: the HAC
   sandwich with per-parameter degrees of freedom, the held parameters' spreads, the runs as
   clusters, profile intervals); the residual diagnostics (:mod:`pipeline.identify.covariance`).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from pipeline.core.errors import CompareError
from pipeline.identify.covariance import Covariance, correlation_of, sandwich
from pipeline.identify.free import (
    FreeParameter,
    alignment_values,
    initial_values,
    is_nuisance,
    run_values,
)
from pipeline.identify.intervals import Intervals, compute_intervals, held_spreads_of
from pipeline.identify.pool import SimulationPool, Task
from pipeline.identify.problem import RunProblem

UNEXCITED = 1e-6
STEP = 1e-3  # forward-difference step, times the parameter's scale


@dataclass(frozen=True)
class CostTerms:
    """The cost's two sums, ``cost = 0.5 (residual_sumsq + prior_sumsq)``, with their counts,
    so that a cost can be read per row.

    Attributes:
        residuals: weighted run residual rows (compared samples times fitted channels, over
            the training runs). residual_sumsq: their sum of squares (in noise levels^2).
        priors: prior rows ``(x - mean) / sd``. prior_sumsq: their sum of squares (prior sd^2).
    """

    residuals: int
    residual_sumsq: float
    priors: int
    prior_sumsq: float

    @property
    def cost(self) -> float:
        """0.5 times the sum of squares of every row."""
        return 0.5 * (self.residual_sumsq + self.prior_sumsq)

    @property
    def residual_rms(self) -> float:
        """RMS of the weighted run residuals, noise levels (1: residuals at the noise level)."""
        return float(np.sqrt(self.residual_sumsq / self.residuals)) if self.residuals else 0.0

    @property
    def prior_rms(self) -> float:
        """RMS of the prior rows, prior sd (0 without priors)."""
        return float(np.sqrt(self.prior_sumsq / self.priors)) if self.priors else 0.0

    @property
    def rms(self) -> float:
        """RMS over every row, ``sqrt(2 cost / (residuals + priors))``."""
        rows = self.residuals + self.priors
        return float(np.sqrt(2.0 * self.cost / rows)) if rows else 0.0


def cost_terms(run_residuals: Sequence[np.ndarray], prior_rows: np.ndarray) -> CostTerms:
    """The :class:`CostTerms` of the stacked weighted run residuals and prior rows."""
    r = np.concatenate([np.ravel(e) for e in run_residuals]) if run_residuals else np.zeros(0)
    p = np.ravel(prior_rows)
    return CostTerms(int(r.size), float(r @ r), int(p.size), float(p @ p))


@dataclass(frozen=True)
class FitResult:
    """The identification's numbers.

    Attributes:
        parameters: every free parameter, in the order given.
        x: final values (held ones at their hold value), same order.
        fitted: indices of the fitted parameters (the covariance's order).
        held: index -> reason.
        covariance: the fitted parameters' covariance and residual diagnostics.
        singular_values: of the scaled Jacobian at the solution (fitted parameters).
        cost: final cost, 0.5 sum of squared weighted residuals and prior rows.
        start_cost: the same at the start values.
        terms, start_terms: the two costs split into run residuals and prior rows, with
            their counts (:class:`CostTerms`).
        evaluations: residual evaluations of the least squares. jacobians: Jacobians.
        simulations: simulations run. message: the optimiser's.
        elapsed_s: wall time of the fit, s.
        intervals: the reported intervals (None when not computed); ``covariance.matrix``
            is then their final covariance.
        residuals: per training run, its weighted residual at the solution (channel after
            channel, noise levels): what :mod:`pipeline.identify.adequacy` tests.
    """

    parameters: tuple[FreeParameter, ...]
    x: np.ndarray
    fitted: tuple[int, ...]
    held: dict[int, str]
    covariance: Covariance
    singular_values: np.ndarray
    cost: float
    start_cost: float
    terms: CostTerms
    start_terms: CostTerms
    evaluations: int
    jacobians: int
    simulations: int
    message: str
    elapsed_s: float
    intervals: Intervals | None = None
    residuals: tuple[np.ndarray, ...] = ()


def scale_of(p: FreeParameter) -> float:
    """A parameter's scale: its start magnitude, its prior sd or 1 % of its bounds' width."""
    s = max(abs(p.start), 0.01 * (p.bounds[1] - p.bounds[0]))
    return float(max(s, p.prior[1] if p.prior else 0.0))


def hold_value(p: FreeParameter) -> float:
    return p.prior[0] if p.prior else p.start


class Objective:
    """The stacked residual and its forward-difference Jacobian over the active parameters."""

    def __init__(self, problems: Sequence[RunProblem], params: Sequence[FreeParameter],
                 base: np.ndarray, active: Sequence[int], pool: SimulationPool,
                 progress: Callable[[str], None] | None, t0: float) -> None:
        self.problems, self.params, self.base = list(problems), list(params), base
        self.active = list(active)
        self.pool, self.progress, self.t0 = pool, progress, t0
        self.moves = [[j for j in self.active
                       if params[j].moves(pr.run, pr.vehicles)] for pr in problems]
        self.priors = [j for j in self.active if params[j].prior is not None]
        self.cache: dict[bytes, list[np.ndarray]] = {}
        self.evaluations = 0
        self.jacobians = 0

    def full(self, z: np.ndarray) -> np.ndarray:
        x = self.base.copy()
        x[self.active] = z
        return x

    def _task(self, i: int, x: np.ndarray) -> Task:
        pr = self.problems[i]
        vehicle, module = run_values(self.params, x, pr.run, pr.vehicles)
        return (i, vehicle, module, initial_values(self.params, x, pr.run),
                [alignment_values(self.params, x, pr.run)])

    def runs(self, z: np.ndarray) -> list[np.ndarray]:
        key = np.asarray(z, dtype=float).tobytes()
        if key not in self.cache:
            x = self.full(z)
            self.cache = {key: [r[0] for r in self.pool.evaluate(
                [self._task(i, x) for i in range(len(self.problems))])]}
        return self.cache[key]

    def prior_rows(self, z: np.ndarray) -> np.ndarray:
        x = self.full(z)
        return np.array([(x[j] - self.params[j].prior[0]) / self.params[j].prior[1]  # type: ignore[index]
                         for j in self.priors])

    def terms(self, z: np.ndarray) -> CostTerms:
        """The cost at ``z`` split into run residuals and prior rows."""
        return cost_terms(self.runs(z), self.prior_rows(z))

    def __call__(self, z: np.ndarray) -> np.ndarray:
        r = np.concatenate([*self.runs(z), self.prior_rows(z)])
        self.evaluations += 1
        if self.progress:
            self.progress(f"evaluation {self.evaluations}: cost {0.5 * float(r @ r):.6g}, "
                          f"{time.monotonic() - self.t0:.1f} s")
        return r

    def steps(self, z: np.ndarray) -> np.ndarray:
        x = self.full(z)
        h = np.array([STEP * scale_of(self.params[j]) for j in self.active])
        for k, j in enumerate(self.active):
            if x[j] + h[k] > self.params[j].bounds[1]:
                h[k] = -h[k]
        return h

    def run_jacobians(self, z: np.ndarray) -> list[np.ndarray]:
        """Per run, d(weighted residual)/d(active parameters), (n_i, active)."""
        base = self.runs(z)
        h = self.steps(z)
        tasks, where = [], []
        x = self.full(z)
        for i, cols in enumerate(self.moves):
            turns = []  # alignment parameters: one simulation, a residual per step
            for j in cols:
                k = self.active.index(j)
                zz = np.array(z, dtype=float)
                zz[k] += h[k]
                if self.params[j].path.startswith("alignment."):
                    turns.append((k, alignment_values(self.params, self.full(zz),
                                                      self.problems[i].run)))
                    continue
                tasks.append(self._task(i, self.full(zz)))
                where.append([(i, k)])
            if turns:
                run, vehicle, module, initial, _ = self._task(i, x)
                tasks.append((run, vehicle, module, initial, [a for _, a in turns]))
                where.append([(i, k) for k, _ in turns])
        out = [np.zeros((len(b), len(self.active))) for b in base]
        for places, rs in zip(where, self.pool.evaluate(tasks), strict=True):
            for (i, k), r in zip(places, rs, strict=True):
                out[i][:, k] = (r - base[i]) / h[k]
        self.jacobians += 1
        return out

    def prior_jacobian(self) -> np.ndarray:
        P = np.zeros((len(self.priors), len(self.active)))
        for row, j in enumerate(self.priors):
            P[row, self.active.index(j)] = 1.0 / self.params[j].prior[1]  # type: ignore[index]
        return P

    def jac(self, z: np.ndarray) -> np.ndarray:
        return np.vstack([*self.run_jacobians(z), self.prior_jacobian()])


def _blocks(obj: Objective, z: np.ndarray, jacs: Sequence[np.ndarray]
            ) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(name, J_c, e_c) per run and channel."""
    out = []
    for pr, e, J in zip(obj.problems, obj.runs(z), jacs, strict=True):
        n = len(pr.tau)
        for c, ch in enumerate(pr.channels):
            out.append((f"{pr.run}:{ch}", J[c * n:(c + 1) * n], e[c * n:(c + 1) * n]))
    return out


def _problems_of(obj: Objective, jacs: Sequence[np.ndarray], limit: float
                 ) -> dict[int, str]:
    """Active parameters to hold (index in ``obj.active`` -> reason)."""
    J = np.vstack([*jacs, obj.prior_jacobian()])
    scale = np.array([scale_of(obj.params[j]) for j in obj.active])
    col = np.linalg.norm(J * scale, axis=0)
    held: dict[int, str] = {}
    top = col.max() if col.size else 0.0
    for k, c in enumerate(col):
        if not c > UNEXCITED * top:
            held[k] = "not excited by the training runs (scaled Jacobian column ~ 0)"
    keep = [k for k in range(len(obj.active)) if k not in held]
    # a run's alignment and initial-attitude parameters have the held segment's prior: never
    # held for a correlation
    nuisance = np.array([is_nuisance(obj.params[j]) for j in obj.active])
    while len(keep) > 1:
        Js = J[:, keep] * scale[keep]
        C = np.linalg.pinv(Js.T @ Js)
        r = correlation_of(C)
        np.fill_diagonal(r, 0.0)
        r[nuisance[keep]] = 0.0
        r[:, nuisance[keep]] = 0.0
        a, b = np.unravel_index(np.argmax(np.abs(r)), r.shape)
        if abs(r[a, b]) <= limit:
            break
        rel = np.sqrt(np.abs(np.diag(C)))
        drop, other = (a, b) if rel[a] >= rel[b] else (b, a)
        held[keep[drop]] = (f"moves with {obj.params[obj.active[keep[other]]].name} at "
                            f"r = {r[a, b]:+.3f} (|r| > {limit:g})")
        keep.pop(drop)
    return held


def with_nuisance_prior(p: FreeParameter, problems: Sequence[RunProblem]) -> FreeParameter:
    """A run's alignment (not the time shift) or initial-attitude parameter without a prior
    gets the held segment's uncertainty (:attr:`RunProblem.nuisance_sd`) as a zero-mean
    prior: the comparison and the simulation took those values from the segment, and what
    the motion cannot tell apart from them (a frame tilt from a thruster's pitch, a decay's
    initial angle from its damping) stays as undecided as the segment left it."""
    if p.prior is not None or not is_nuisance(p):
        return p
    sd = next((pr.nuisance_sd.get(p.path) for pr in problems if pr.run == p.run), None)
    return p if not sd else dataclasses.replace(p, prior=(0.0, sd))


def identify(problems: Sequence[RunProblem], params: Sequence[FreeParameter],
             pool: SimulationPool, *, max_evaluations: int = 40,
             correlation_limit: float = 0.95,
             progress: Callable[[str], None] | None = None,
             sweep: Mapping[str, Any] | None = None, intervals: bool = True) -> FitResult:
    """Fit ``params`` to the training ``problems`` (module docstring: the steps).
    ``sweep``: the ``[uncertainty.parameters]`` distributions (a held parameter's spread,
    :mod:`pipeline.identify.priors`); ``intervals``: compute the reported intervals."""
    t0 = time.monotonic()
    params = [with_nuisance_prior(p, problems) for p in params]
    x = np.array([p.start for p in params], dtype=float)
    held: dict[int, str] = {}
    for j, p in enumerate(params):
        if not any(p.moves(pr.run, pr.vehicles) for pr in problems):
            held[j] = "moves no training run"
    active = [j for j in range(len(params)) if j not in held]
    if not active:
        raise CompareError(None, "identify.parameters: nothing to fit: no free parameter "
                           "moves a training run",
                           key="parameters")
    obj = Objective(problems, params, x, active, pool, progress, t0)
    start_cost = 0.5 * float(np.sum(obj(x[active]) ** 2))
    start_terms = obj.terms(x[active])
    jacs = obj.run_jacobians(x[active])
    evals, jacs_n = 0, 0
    result = None
    for attempt in range(2):
        new = _problems_of(obj, jacs, correlation_limit)
        if attempt > 0 and not new:
            break
        for k, why in new.items():
            held[obj.active[k]] = why
            x[obj.active[k]] = hold_value(params[obj.active[k]])
        active = [j for j in range(len(params)) if j not in held]
        if not active:
            raise CompareError(None, "identify.parameters: nothing to fit: every free "
                               "parameter was held ("
                               + "; ".join(f"{params[j].name}: {w}" for j, w in held.items())
                               + ")", key="parameters")
        evals += obj.evaluations
        jacs_n += obj.jacobians
        obj = Objective(problems, params, x, active, pool, progress, t0)
        lo = np.array([params[j].bounds[0] for j in active])
        hi = np.array([params[j].bounds[1] for j in active])
        result = least_squares(obj, x[active], jac=obj.jac, bounds=(lo, hi), method="trf",
                               x_scale=np.array([scale_of(params[j]) for j in active]),
                               max_nfev=max_evaluations, xtol=1e-5, ftol=1e-5, gtol=1e-8)
        x[active] = result.x
        jacs = obj.run_jacobians(result.x)
    assert result is not None
    evals += obj.evaluations
    jacs_n += obj.jacobians
    cov = sandwich(_blocks(obj, x[active], jacs), obj.prior_jacobian())
    found = None
    if intervals:
        if progress:
            progress("intervals: sandwich, held spreads, runs as clusters, profiles")
        spreads = held_spreads_of(params, x, held, lambda j: any(
            params[j].moves(pr.run, pr.vehicles) for pr in problems), sweep or {})

        def held_jacobians(cols: Sequence[int]) -> list[np.ndarray]:
            return Objective(problems, params, x, cols, pool, None, t0).run_jacobians(x[cols])

        found = compute_intervals(obj, x[active], jacs, spreads, held_jacobians)
        cov = dataclasses.replace(cov, matrix=found.matrix)
    J = np.vstack([*jacs, obj.prior_jacobian()])
    scale = np.array([scale_of(params[j]) for j in active])
    sv = np.linalg.svd(J * scale, compute_uv=False)
    terms = obj.terms(x[active])
    return FitResult(tuple(params), x, tuple(active), held, cov, sv, terms.cost,
                     start_cost, terms, start_terms, evals, jacs_n, pool.simulations,
                     str(result.message), time.monotonic() - t0, found,
                     tuple(obj.runs(x[active])))
