"""The sandwich covariance with a heteroskedasticity- and autocorrelation-consistent (HAC)
middle, from each training run's score time series, and each parameter's effective degrees
of freedom.

At the solution, run ``r``'s score at sample ``t`` is ``g_t = sum_c J_ct^T e_ct`` (over the
run's fitted channels ``c``; ``e`` the residual over its noise level, ``J`` its Jacobian), so
cross-channel correlation (a model error seen in every channel at once) is in it. Its
long-run covariance is the Newey-West-type kernel estimate

    S_r = n_eff/(n_eff-p_r) sum_{|k| < L_r} w(k / L_r) Gamma_k,   Gamma_k = sum_t g_t g_{t+k}^T,

with Parzen's kernel ``w`` (positive semi-definite, bias of order 2: it keeps the short
positive lags of filtered noise at nearly full weight, where Bartlett's cuts them) and the
bandwidth ``L_r = 2 m_r`` (:data:`BANDWIDTH_PER_LAG`), ``m_r`` the largest lag at which
Geyer's initial positive sequence of a channel's residual autocorrelation ends
(:func:`pipeline.identify.covariance.geyer`), ``1 <= L_r <= n - 1``. Why not a plug-in rule:
at the solution the score sums to zero, so a kernel estimate's long lags cancel its short
ones; Andrews' (1991) AR(1) plug-in takes filtered noise (lag-one correlation 0.95) for a
long AR(1) and gave L of 110-150 samples on 16 s decays, whose intervals then covered in
about 75 % (MC sd 1.7 times the reported; seeds 7_400_000-7_400_047). The small-sample
factor is ``n_eff / (n_eff - p_r)`` with ``n_eff = n / tau`` (Geyer's integrated
autocorrelation time, the largest over the run's channels): the parameters' fit removes
``p_r`` effective samples, not ``p_r`` samples. On a line fit through 5 Hz filtered noise at
50 Hz this gives 93.5 % (n = 400) and 94.5 % (n = 800) coverage with MC sd / reported sd
1.03 and 1.02; with fewer than about 10 effective samples (2 Hz noise, n = 120) it still
falls short (86 %, ratio 1.26; seeds 7_400_200, 400 draws each).
The covariance is ``C = A^-1 (sum_r S_r + P^T P) A^-1``, ``A = J^T J + P^T P`` (``P``: the
prior rows).

Degrees of freedom (Satterthwaite): a kernel estimate of a long-run variance is distributed
about as ``chi2_nu / nu`` with ``nu_r = 2 n / (L c_w)``, ``c_w = int w^2 = 0.539`` for
Parzen's kernel (Priestley 1981, 6.2.4), capped at ``n_eff - p_r``. Parameter ``j``'s variance
is the sum of the runs' parts ``v_rj = a_j^T S_r a_j`` (``a_j`` row ``j`` of ``A^-1``) and the
priors' (known, infinite degrees of freedom), so

    nu_j = (sum_r v_rj + v_prior,j)^2 / sum_r v_rj^2 / nu_r,

and its 95 % interval uses Student's ``t_{0.975, nu_j}``. A thrust step's few effective
samples give a small ``nu`` and a wide quantile; a long decay's, about 1.96.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pipeline.identify.covariance import autocorrelation, geyer

PARZEN_C2 = 0.539285  #: int_{-1}^{1} w(x)^2 dx of Parzen's kernel
BANDWIDTH_PER_LAG = 2.0  #: L = this times the lag where Geyer's sequence ended
DOF_MAX = 1e6  #: an infinite degrees of freedom, written as a number


def parzen(x: np.ndarray) -> np.ndarray:
    """Parzen's lag window at ``|x| = |k| / L`` (0 beyond 1)."""
    a = np.abs(np.asarray(x, dtype=float))
    return np.where(a <= 0.5, 1.0 - 6.0 * a ** 2 + 6.0 * a ** 3,
                    np.where(a <= 1.0, 2.0 * (1.0 - a) ** 3, 0.0))


def long_run(g: np.ndarray, bandwidth: float) -> np.ndarray:
    """``sum_{|k| < L} w(k/L) Gamma_k`` of the score series ``g`` (n, p), every lag's
    cross-covariance at once by FFT (a model error can make ``L`` thousands of samples)."""
    n = g.shape[0]
    K = min(int(np.ceil(bandwidth)), n)
    w = parzen(np.arange(K) / bandwidth)
    F = np.fft.rfft(g, 2 * n, axis=0)
    # Gamma_k[a, b] = sum_t g_ta g_(t+k)b at index k of the inverse transform
    gamma = np.fft.irfft(np.conj(F)[:, :, None] * F[:, None, :], 2 * n, axis=0)[:K]
    S = np.tensordot(w, gamma, axes=(0, 0))
    long_run: np.ndarray = S + S.T - w[0] * gamma[0]
    return long_run


@dataclass(frozen=True)
class RunScore:
    """One training run's score and what its long-run covariance rests on.

    Attributes:
        run: the run. samples: n (time samples). bandwidth: L, samples.
        dof: nu_r, the degrees of freedom of its long-run covariance estimate.
        S: its long-run covariance (fitted order), dimensionless information units.
    """

    run: str
    samples: int
    bandwidth: float
    dof: float
    S: np.ndarray


@dataclass(frozen=True)
class Hac:
    """The HAC sandwich.

    Attributes:
        matrix: C (fitted order). A_inv: ``(J^T J + P^T P)^-1``.
        prior_part: ``A^-1 P^T P A^-1`` (the priors' known share of C).
        runs: per training run, its score.
    """

    matrix: np.ndarray
    A_inv: np.ndarray
    prior_part: np.ndarray
    runs: tuple[RunScore, ...]

    def run_parts(self) -> np.ndarray:
        """v_rj: (runs, parameters), each run's share of each parameter's variance."""
        return np.array([np.einsum("ij,jk,ki->i", self.A_inv, r.S, self.A_inv)
                         for r in self.runs]).reshape(len(self.runs), -1)

    def dof(self, extra_known: np.ndarray | None = None) -> np.ndarray:
        """nu_j by Satterthwaite (module docstring); ``extra_known``: more variance of known
        size (the held parameters' spread) added to the numerator."""
        v = self.run_parts()
        total = v.sum(axis=0) + np.diag(self.prior_part)
        if extra_known is not None:
            total = total + extra_known
        nu = np.array([r.dof for r in self.runs])[:, None]
        den = np.sum(v ** 2 / nu, axis=0)
        with np.errstate(divide="ignore", invalid="ignore"):
            out = np.where(den > 0, total ** 2 / np.where(den > 0, den, 1.0), DOF_MAX)
        return np.clip(out, 1.0, DOF_MAX)


def run_score(run: str, J: np.ndarray, e: np.ndarray, channels: int, moved: int) -> RunScore:
    """The score series of one run (``J``, ``e`` stacked channel after channel, each
    ``n`` samples) and its long-run covariance; ``moved``: parameters the run moves."""
    n = len(e) // channels
    p = J.shape[1]
    g = np.einsum("cnp,cn->np", J.reshape(channels, n, p), e.reshape(channels, n))
    seq = [geyer(autocorrelation(c)) for c in e.reshape(channels, n)]
    tau = max(t for t, _ in seq)
    L = float(np.clip(BANDWIDTH_PER_LAG * max(m for _, m in seq), 1.0, max(n - 1, 1)))
    n_eff = n / tau
    room = max(n_eff - moved, 1.0)
    cols = np.flatnonzero(np.any(g != 0.0, axis=0))  # the parameters the run moves
    S = np.zeros((p, p))
    S[np.ix_(cols, cols)] = long_run(g[:, cols], L) * (n_eff / room)
    dof = min(2.0 * n / (L * PARZEN_C2), room)
    return RunScore(run, n, L, float(dof), S)


def hac_sandwich(runs: Sequence[tuple[str, np.ndarray, np.ndarray, int, int]],
                 prior_rows: np.ndarray) -> Hac:
    """The sandwich from ``(run, J_r, e_r, channels, moved)`` per training run and the prior
    rows ``P`` (module docstring)."""
    PtP = prior_rows.T @ prior_rows
    A = PtP.copy()
    scores = []
    for run, J, e, channels, moved in runs:
        A = A + J.T @ J
        scores.append(run_score(run, J, e, channels, moved))
    Ai = np.linalg.pinv(A)
    B = PtP + sum((s.S for s in scores), np.zeros_like(A))
    C = Ai @ B @ Ai
    prior_part = Ai @ PtP @ Ai
    return Hac(0.5 * (C + C.T), Ai, 0.5 * (prior_part + prior_part.T), tuple(scores))
