"""Refinements of a run-matched simulation against the measurement (steps 2 and 6).

:func:`refine_event_time`: a least-squares time shift of a start from rest.
:class:`TiltProblem`: the ``joint`` tilt estimate as a least-squares problem, parameters
(tilt rotation vector, event-time shift) -> the position residual that the yaw-restricted
Umeyama alignment of measured against re-simulated positions leaves (m); the identification
stage reuses it. :func:`refine_tilt` solves it with :func:`scipy.optimize.least_squares`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import least_squares, minimize_scalar
from scipy.spatial.transform import Rotation

from model.rotation import quat_conjugate, quat_multiply, rotation_matrix
from pipeline.core.frames import RigidTransform, umeyama_yaw
from pipeline.core.posetable import positions, quaternions, spline_pose
from pipeline.runsim.record import TiltIteration
from pipeline.runsim.state import MeasuredState


def _rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (rad) of unit quaternions (n, 4), the log map."""
    q = np.where(q[:, :1] < 0, -q, q)
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[:, :1])
    result: np.ndarray = np.where(s > 1e-12, v * angle / np.maximum(s, 1e-300), 2.0 * v)
    return result


def refine_event_time(measured: pd.DataFrame, sim: pd.DataFrame, bodies: Sequence[str],
                      state: MeasuredState, t_event: float, window_s: float,
                      search_s: float) -> tuple[float, float, float]:
    """Least-squares time shift of a simulated start from rest against the measured motion.

    A simulation started from rest at the held pose with inputs fixed in sim time does not
    depend on when the motion started, so the start is found by shifting the measurement.
    The motion since the start is compared frame-invariantly: per body the rotation vector
    of ``u_0* (x) u(tau)`` (rad) and ``R_0^T (p(tau) - p_0)`` (m), over ``tau`` in
    [0, window_s]. The simulated motion is scaled by an amplitude ratio ``k`` fitted in closed
    form at each shift (``k = <s, m> / <s, s>``), so that a model whose acceleration is off
    by some per cent (wrong inertia, a rod mass the model lacks) does not bias the start;
    the shift minimises ``|m|^2 - <s, m>^2 / |s|^2``.

    Returns:
        (refined t_event, RMS misfit per component, amplitude ratio k).
    """

    tm = measured["t"].to_numpy(dtype=float)
    ts = sim["t"].to_numpy(dtype=float)
    if ts[-1] < window_s or int(np.sum(ts <= window_s)) < 5:
        return t_event, float("nan"), float("nan")
    sims, meas = [], []
    for b in bodies:
        ps, qs = positions(sim, b), quaternions(sim, b)
        sims.append((ps, qs, rotation_matrix(qs[0])))
        q0 = np.asarray(state.quaternions[b])
        meas.append((q0, rotation_matrix(q0), state.positions[b], positions(measured, b),
                     quaternions(measured, b)))

    def parts(delta: float) -> tuple[float, float, float, int]:
        start = t_event + delta
        k = np.flatnonzero((tm >= start) & (tm <= start + window_s))
        tau = tm[k] - start
        ss = sm = mm = 0.0
        for (ps, qs, rs0), (q0, r0, p0, pm, qm) in zip(sims, meas, strict=True):
            pi, qi = spline_pose(ts, ps, qs, tau)
            s_vec = np.hstack([_rotvec(quat_multiply(quat_conjugate(qs[0]), qi)),
                               (pi - ps[0]) @ rs0])
            m_vec = np.hstack([_rotvec(quat_multiply(quat_conjugate(q0), qm[k])),
                               (pm[k] - p0) @ r0])
            ss += float(np.sum(s_vec * s_vec))
            sm += float(np.sum(s_vec * m_vec))
            mm += float(np.sum(m_vec * m_vec))
        return ss, sm, mm, len(k) * len(sims) * 6

    def cost(delta: float) -> float:
        ss, sm, mm, n = parts(delta)
        return (mm - sm * sm / ss) / n if ss > 0 else mm / n

    lo = max(-search_s, tm[0] - t_event)
    hi = min(search_s, tm[-1] - t_event - window_s)
    if hi <= lo:
        return t_event, float("nan"), float("nan")
    grid = np.linspace(lo, hi, 61)
    costs = [cost(d) for d in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = minimize_scalar(cost, bounds=(a, b), method="bounded", options={"xatol": 1e-5})
    ss, sm, _, _ = parts(float(res.x))
    return t_event + float(res.x), float(np.sqrt(max(res.fun, 0.0))), sm / ss if ss else 1.0


def tilt_of(v: np.ndarray) -> np.ndarray:
    """Tilt matrix of a horizontal rotation vector ``[a, b]`` (rad)."""
    return Rotation.from_rotvec([v[0], v[1], 0.0]).as_matrix()


def vec_of(tilt: np.ndarray) -> np.ndarray:
    """Horizontal rotation vector ``[a, b]`` (rad) of a tilt matrix (its vertical component
    is zero for a tilt)."""
    return Rotation.from_matrix(tilt).as_rotvec()[:2]


def position_residuals(measured: pd.DataFrame, sim: pd.DataFrame, bodies: Sequence[str],
                        t_event: float, tilt: np.ndarray,
                        idx: np.ndarray) -> tuple[np.ndarray, RigidTransform]:
    """Measured minus aligned simulated positions (m) of all bodies at the measured samples
    ``idx``, the alignment being the yaw-restricted Umeyama with the given tilt. Before its
    start the simulation holds its initial pose (the modules were held there)."""
    tm = measured["t"].to_numpy(dtype=float)[idx] - t_event
    ts = sim["t"].to_numpy(dtype=float)
    tau = np.clip(tm, ts[0], ts[-1])
    xs, ys = [], []
    for b in bodies:
        xs.append(spline_pose(ts, positions(sim, b), quaternions(sim, b), tau)[0])
        ys.append(positions(measured, b)[idx])
    x, y = np.concatenate(xs), np.concatenate(ys)
    tr, _ = umeyama_yaw(x, y, tilt)
    return (y - tr.apply_points(x)).ravel(), tr


Simulate = Callable[[np.ndarray], tuple[pd.DataFrame, object, RigidTransform]]
"""tilt matrix -> (simulated table, its scenario, placement): one re-simulation."""


@dataclass
class TiltProblem:
    """The ``joint`` tilt estimate as least squares over ``p = [a, b, dt]``.

    ``(a, b)``: the tilt's horizontal rotation vector, rad; ``dt``: shift of the event time,
    s (only a time base shift of the measured samples, no re-simulation). The residual is
    :func:`position_residuals` at the measured samples ``idx`` (m). Simulations are cached
    per tilt, so the Jacobian's time column and repeated points cost nothing.

    Attributes:
        measured: the measured pose table. bodies: the compared bodies.
        t_event: the event time the shift is from, s. idx: measured samples used.
        simulate: one re-simulation for a tilt matrix.
        with_time: whether ``dt`` is free (else fixed at 0).
    """

    measured: pd.DataFrame
    bodies: Sequence[str]
    t_event: float
    idx: np.ndarray
    simulate: Simulate
    with_time: bool = True
    _cache: dict[tuple[float, float], tuple] = field(default_factory=dict, repr=False)

    def simulation(self, p: np.ndarray) -> tuple:
        key = (float(p[0]), float(p[1]))
        if key not in self._cache:
            self._cache[key] = self.simulate(tilt_of(p[:2]))
        return self._cache[key]

    def residuals(self, p: np.ndarray) -> np.ndarray:
        """Measured minus aligned simulated positions (m), flattened."""
        dt = float(p[2]) if self.with_time else 0.0
        return position_residuals(self.measured, self.simulation(p)[0], self.bodies,
                                  self.t_event + dt, tilt_of(p[:2]), self.idx)[0]

    def jacobian(self, p: np.ndarray, h: float = 1e-3) -> np.ndarray:
        """Forward differences (1 mrad, 1 ms) of :meth:`residuals`."""
        r0 = self.residuals(p)
        cols = []
        for k in range(3 if self.with_time else 2):
            dp = np.zeros(3)
            dp[k] = h
            cols.append((self.residuals(p + dp) - r0) / h)
        return np.column_stack(cols)


#: least_squares' step test is relative, |dx| < xtol (xtol + |x|): the unknowns, in units of
#: their tolerances, are offset by OFFSET, so that xtol ~ 1 / OFFSET makes it absolute
#: (|step| below one tolerance unit) to 1e-3 for tilts below 500 tolerances.
OFFSET = 1e6
TIME_TOLERANCE_S = 1e-4


@dataclass(frozen=True)
class TiltFit:
    """The joint tilt estimate's result.

    Attributes:
        p: [a, b (rad), dt (s)] of the best evaluation.
        converged: the last step was below the tolerances.
        iterations: every trial step (the start and the Jacobian columns excluded).
        simulation: the simulation at ``p`` (table, scenario, placement).
        simulations: re-simulations run (Jacobian columns included).
    """

    p: np.ndarray
    converged: bool
    iterations: tuple[TiltIteration, ...]
    simulation: tuple
    simulations: int


@dataclass
class _Trace:
    """The best point so far and the trial steps from it."""

    best: np.ndarray
    cost: float = np.inf
    started: bool = False
    iterations: list[TiltIteration] = field(default_factory=list)

    def record(self, p: np.ndarray, r: np.ndarray) -> None:
        if self.started:
            rpy = RigidTransform(tilt_of(p[:2]), np.zeros(3)).rpy_deg
            self.iterations.append(TiltIteration(
                (float(rpy[0]), float(rpy[1]), float(rpy[2])), float(p[2]),
                float(np.sqrt(np.mean(r**2) * 3)),
                float(np.degrees(np.linalg.norm(p[:2] - self.best[:2])))))
        self.started = True
        cost = float(r @ r)
        if cost <= self.cost:
            self.best, self.cost = p, cost


def refine_tilt(problem: TiltProblem, tilt0: np.ndarray, tolerance_deg: float,
                max_iterations: int) -> TiltFit:
    """Least squares (:func:`scipy.optimize.least_squares`, trust-region reflective,
    unbounded) of :meth:`TiltProblem.residuals` from the tilt ``tilt0``, until a step is below
    ``tolerance_deg`` in tilt and 0.1 ms in time (or ``2 max_iterations + 1`` evaluations)."""
    n = 3 if problem.with_time else 2
    scale = np.array([np.radians(tolerance_deg)] * 2 + [TIME_TOLERANCE_S])[:n]
    trace = _Trace(np.array([*vec_of(tilt0), 0.0]))

    def to_p(u: np.ndarray) -> np.ndarray:
        p = np.zeros(3)
        p[:n] = (u - OFFSET) * scale
        return p

    def fun(u: np.ndarray) -> np.ndarray:
        p = to_p(u)
        r = problem.residuals(p)
        trace.record(p, r)
        return r

    def jac(u: np.ndarray) -> np.ndarray:
        result: np.ndarray = problem.jacobian(to_p(u))[:, :n] * scale
        return result

    u0 = np.full(n, OFFSET) + np.asarray(trace.best[:n]) / scale
    res = least_squares(fun, u0, jac=jac, method="trf", x_scale=1.0,
                        xtol=(1.0 - 1e-3) / OFFSET, ftol=None, gtol=1e-12,
                        max_nfev=2 * max_iterations + 1)
    return TiltFit(trace.best, bool(res.status > 0), tuple(trace.iterations),
                   problem.simulation(trace.best), len(problem._cache))
