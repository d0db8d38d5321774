"""The training runs as clusters: each shared parameter estimated per run beside the pooled
estimate, their heterogeneity, and a pooled interval that includes it.

Per run ``r`` the fit is started from the pooled estimate and takes one Gauss-Newton step on
that run's residuals and the priors of the parameters it moves (the others stay pooled):
``d_r = -(J_r^T J_r + P_r^T P_r)^+ (J_r^T e_r + P_r^T p_r)``, exact for a model linear in its
parameters and no simulation beyond the pooled fit's Jacobian. Its covariance is the run's
own sandwich ``A_r^+ (S_r + P_r^T P_r) A_r^+`` (:mod:`pipeline.identify.sandwich`).

For a vehicle parameter that at least two runs estimate (``k`` runs, estimates ``y_i``,
variances ``v_i``, ``w_i = 1/v_i``): Cochran's ``Q = sum w_i (y_i - ybar_w)^2`` (chi-square on
``k - 1`` under homogeneity), ``I^2 = max(0, (Q - (k-1)) / Q)`` and DerSimonian and Laird's
between-run variance ``tau^2 = max(0, (Q - (k-1)) / (sum w - sum w^2 / sum w))``. When
``Q``'s p-value is below :data:`HETEROGENEITY_P` (Q has little power with 2 to 5 runs, hence
0.10, the meta-analysts' usual level) the runs disagree beyond their own intervals and the
pooled interval becomes a random-effects one with Hartung and Knapp's small-sample
adjustment: with ``w*_i = 1 / (v_i + tau^2)`` and ``q = sum w*_i (y_i - y*)^2 / (k - 1)``,
the variance is ``q / sum w*_i`` and the quantile ``t_{0.975, k-1}``. (The modified form
``max(1, q)`` of Roever, Knapp and Friede 2015 held the mean of three disagreeing runs in
98.6 % of 500 draws, too wide; the plain form in the 3-sd band around 95 %,
tests/identify/test_identify_intervals.py.) The interval stays centred on the pooled
(joint) estimate and is never narrower than the pooled sandwich's. Per-run parameters
(``runs.RUN...``) are exempt: they have one run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

HETEROGENEITY_P = 0.10
MIN_RUNS = 2


@dataclass(frozen=True)
class RunEstimate:
    """One run's estimate of a shared parameter.

    Attributes:
        run: the run. estimate: its value. sd: its sd (the run's own sandwich).
    """

    run: str
    estimate: float
    sd: float


@dataclass(frozen=True)
class Heterogeneity:
    """A shared parameter across the runs.

    Attributes:
        index: its place in the fitted order. runs: the per-run estimates.
        q: Cochran's Q. dof: k - 1. p: Q's p-value. i2: I^2 (0..1).
        tau: between-run sd (DerSimonian-Laird), the parameter's unit.
        random_mean: the random-effects mean. hk_sd: the Hartung-Knapp sd.
        heterogeneous: whether p < :data:`HETEROGENEITY_P` (the pooled interval widened).
    """

    index: int
    runs: tuple[RunEstimate, ...]
    q: float
    dof: int
    p: float
    i2: float
    tau: float
    random_mean: float
    hk_sd: float
    heterogeneous: bool


def run_step(J: np.ndarray, e: np.ndarray, P: np.ndarray, p: np.ndarray, S: np.ndarray,
             cols: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """(d, cov) of one run's Gauss-Newton step from the pooled estimate over the parameters
    ``cols`` it moves (module docstring); ``P``, ``p``: the prior rows' Jacobian and values,
    ``S``: the run's long-run score covariance (fitted order)."""
    c = list(cols)
    Jc, Pc = J[:, c], P[:, c]
    A = Jc.T @ Jc + Pc.T @ Pc
    Ai = np.linalg.pinv(A, rcond=1e-12)
    d = -Ai @ (Jc.T @ e + Pc.T @ p)
    cov = Ai @ (S[np.ix_(c, c)] + Pc.T @ Pc) @ Ai
    return d, 0.5 * (cov + cov.T)


def heterogeneity(index: int, runs: Sequence[RunEstimate]) -> Heterogeneity | None:
    """Cochran's Q, I^2 and the Hartung-Knapp random-effects sd of one shared parameter
    (module docstring); None with fewer than :data:`MIN_RUNS` usable runs."""
    use = [r for r in runs if np.isfinite(r.sd) and r.sd > 0 and np.isfinite(r.estimate)]
    k = len(use)
    if k < MIN_RUNS:
        return None
    y = np.array([r.estimate for r in use])
    v = np.array([r.sd for r in use]) ** 2
    w = 1.0 / v
    ybar = float(w @ y / w.sum())
    q = float(w @ (y - ybar) ** 2)
    dof = k - 1
    p = float(stats.chi2.sf(q, dof))
    i2 = max(0.0, (q - dof) / q) if q > 0 else 0.0
    tau2 = max(0.0, (q - dof) / (w.sum() - (w @ w) / w.sum()))
    ws = 1.0 / (v + tau2)
    mean = float(ws @ y / ws.sum())
    qs = float(ws @ (y - mean) ** 2) / dof
    hk = float(np.sqrt(qs / ws.sum()))
    return Heterogeneity(index, tuple(runs), q, dof, p, i2, float(np.sqrt(tau2)), mean, hk,
                         p < HETEROGENEITY_P)
