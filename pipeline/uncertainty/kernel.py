"""Many simulations of one scenario in one compiled loop (numba, cached on disk).

Every simulation of a sweep shares the scenario's structure (modules, joints, inputs, initial
state, output times); only the parameter buffer ``fbuf`` (model.kernels.pack) and the
thruster wrenches differ. The inputs are piecewise constant (PWM steps), so each simulation
is integrated segment by segment between the inputs' breakpoints with a constant wrench per
segment. The integrator is Dormand–Prince 5(4) with step-size control and its free
fourth-order dense output (the coefficients of scipy.integrate.RK45), sampled at the output
times: no Python call per step, which is what makes a sweep fast.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray
from scipy.integrate import RK45

from model.kernels import rhs_packed

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

RK_C = np.ascontiguousarray(RK45.C, dtype=np.float64)
RK_A = np.ascontiguousarray(RK45.A, dtype=np.float64)
RK_B = np.ascontiguousarray(RK45.B, dtype=np.float64)
RK_E = np.ascontiguousarray(RK45.E, dtype=np.float64)
RK_P = np.ascontiguousarray(RK45.P, dtype=np.float64)
MAX_STEPS = 2_000_000


@njit(cache=True)
def _norm(x: Array, y: Array, ynew: Array, rtol: float, atol: float) -> float:
    s = 0.0
    for i in range(x.shape[0]):
        sc = atol + rtol * max(abs(y[i]), abs(ynew[i]))
        v = x[i] / sc
        s += v * v
    return float(np.sqrt(s / x.shape[0]))


@njit(cache=True)
def integrate_one(fbuf: Array, ibuf: IntArray, taus: Array, edges: Array, y0: Array,
                  t_out: Array, rtol: float, atol: float, C: Array, A: Array, B: Array,
                  E: Array, P: Array, out: Array) -> int:
    """Integrate one parameter set; fills ``out`` (K, 13N) at ``t_out`` (increasing, s).

    taus: (S, N, 6) wrench per segment [edges[s], edges[s + 1]); edges: (S + 1,), s.
    Returns the number of right-hand-side evaluations (negative: step limit reached).
    """
    n = y0.shape[0]
    nj = max(ibuf[1], 1)
    lam = np.empty((nj, 6))
    K = np.empty((7, n))
    y = y0.copy()
    ynew = np.empty(n)
    ys = np.empty(n)
    err = np.empty(n)
    kout = 0
    nout = t_out.shape[0]
    while kout < nout and t_out[kout] <= edges[0]:
        out[kout] = y
        kout += 1
    nfev = 0
    h = 0.0
    for s in range(edges.shape[0] - 1):
        t = edges[s]
        tend = edges[s + 1]
        tau = taus[s]
        rhs_packed(y, tau, fbuf, ibuf, K[0], lam)
        nfev += 1
        if h <= 0.0:  # first step: Hairer's heuristic, simplified
            d0 = _norm(y, y, y, rtol, atol) + 1e-300
            d1 = _norm(K[0], y, y, rtol, atol) + 1e-300
            h = 0.01 * d0 / d1
            h = min(h, 0.1 * (tend - t))
        steps = 0
        while t < tend:
            steps += 1
            if steps > MAX_STEPS:
                return -nfev
            last = False
            hs = h
            if t + hs >= tend:
                hs = tend - t
                last = True
            for st in range(1, 6):
                for i in range(n):
                    acc = 0.0
                    for j in range(st):
                        acc += A[st, j] * K[j, i]
                    ys[i] = y[i] + hs * acc
                rhs_packed(ys, tau, fbuf, ibuf, K[st], lam)
            for i in range(n):
                acc = 0.0
                for j in range(6):
                    acc += B[j] * K[j, i]
                ynew[i] = y[i] + hs * acc
            rhs_packed(ynew, tau, fbuf, ibuf, K[6], lam)
            nfev += 6
            for i in range(n):
                acc = 0.0
                for j in range(7):
                    acc += E[j] * K[j, i]
                err[i] = hs * acc
            en = _norm(err, y, ynew, rtol, atol)
            if en <= 1.0:
                tnew = tend if last else t + hs
                while kout < nout and t_out[kout] <= tnew:
                    th = (t_out[kout] - t) / hs
                    if th < 0.0:
                        th = 0.0
                    p1 = th
                    p2 = th * th
                    p3 = p2 * th
                    p4 = p3 * th
                    for i in range(n):
                        acc = 0.0
                        for j in range(7):
                            acc += K[j, i] * (P[j, 0] * p1 + P[j, 1] * p2 + P[j, 2] * p3
                                              + P[j, 3] * p4)
                        out[kout, i] = y[i] + hs * acc
                    kout += 1
                t = tnew
                for i in range(n):
                    y[i] = ynew[i]
                    K[0, i] = K[6, i]
                fac = 10.0 if en == 0.0 else min(10.0, 0.9 * en ** -0.2)
                if not last:
                    h = hs * max(0.2, fac)
            else:
                h = hs * max(0.2, 0.9 * en ** -0.2)
    while kout < nout:
        out[kout] = y
        kout += 1
    return nfev


@njit(cache=True)
def integrate_batch(fbufs: Array, ibuf: IntArray, taus: Array, edges: Array, y0: Array,
                    t_out: Array, rtol: float, atol: float, C: Array, A: Array, B: Array,
                    E: Array, P: Array, out: Array, nfev: IntArray) -> None:
    """integrate_one for each row of ``fbufs`` (S, F) and ``taus`` (S, segments, N, 6);
    ``out``: (S, K, 13N); ``nfev``: (S,) evaluations (negative: failed)."""
    for k in range(fbufs.shape[0]):
        nfev[k] = integrate_one(fbufs[k], ibuf, taus[k], edges, y0, t_out, rtol, atol,
                                C, A, B, E, P, out[k])


def run_batch(fbufs: np.ndarray, ibuf: np.ndarray, taus: np.ndarray, edges: np.ndarray,
              y0: np.ndarray, t_out: np.ndarray, rtol: float,
              atol: float) -> tuple[np.ndarray, np.ndarray]:
    """States (S, K, 13N) at ``t_out`` for S parameter buffers, and the evaluations (S,)."""
    S = fbufs.shape[0]
    out = np.empty((S, len(t_out), len(y0)))
    nfev = np.zeros(S, dtype=np.int64)
    integrate_batch(np.ascontiguousarray(fbufs), ibuf, np.ascontiguousarray(taus),
                    np.ascontiguousarray(edges, dtype=float), np.ascontiguousarray(y0),
                    np.ascontiguousarray(t_out, dtype=float), float(rtol), float(atol),
                    RK_C, RK_A, RK_B, RK_E, RK_P, out, nfev)
    return out, nfev
