"""The covariance of the identified parameters, honest about correlated residuals.

The fit minimises ``sum_c sum_t e_ct^2 + sum_j ((x_j - mu_j) / s_j)^2``, ``e = r / sigma_c``
(channel ``c``'s residual over its noise level; the second sum: the Gaussian priors). At
the solution, with ``J_c`` the Jacobian of channel ``c``'s weighted residual (rows: samples)
and ``P = diag(1/s_j)`` the prior rows, the estimator's covariance is the sandwich

    C = A^-1 B A^-1,   A = sum_c J_c^T J_c + P^T P,   B = sum_c S_c + P^T P,

with ``S_c`` the long-run covariance of channel ``c``'s score ``g_t = J_t^T e_t``. The
Jacobian of a simulated response varies slowly against the residual's correlation (filtered
tracking noise: about 0.1 s), so

    S_c = tau_c n/(n-p) sum_t g_t g_t^T,   tau_c = 1 + 2 sum_k rho_k,

``rho_k`` the channel residual's autocorrelation and ``tau_c`` its integrated
autocorrelation time by Geyer's initial positive sequence: the information of
``n_eff = n / tau_c`` effective samples. When the residuals are white with the assumed noise
level, ``S_c = J_c^T J_c`` and ``C`` is the textbook ``(J^T J)^-1``; when they are larger
(model error) ``S_c`` scales by their variance. A Newey-West (Bartlett) estimate with
twice Geyer's lag as bandwidth, used before, fell about 10 % short in variance on 5 Hz
filtered noise (the Bartlett weights cut the positive lags): its 95 % intervals held the
truth 93 % of the time, this estimate's 96 % (benchmarks/bench_identify.py). ``tau_c`` and
``n_eff`` are reported. Priors enter with their own variance (not scaled by the residuals).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Z95 = 1.959963984540054


@dataclass(frozen=True)
class ChannelNoise:
    """What the residual of one run's channel says about its noise.

    Attributes:
        name: ``RUN:BODY.AXIS``. samples: n. rms: RMS of the weighted residual (1: the
            assumed noise level). tau: integrated autocorrelation time, samples.
        effective_samples: n / tau. lag: the lag at which Geyer's initial positive
            sequence ended, samples.
    """

    name: str
    samples: int
    rms: float
    tau: float
    effective_samples: float
    lag: int


def autocorrelation(e: np.ndarray) -> np.ndarray:
    """Sample autocorrelation of ``e`` at lags 0..n-1 (FFT, mean removed)."""
    x = np.asarray(e, dtype=float) - np.mean(e)
    n = len(x)
    f = np.fft.rfft(x, 2 * n)
    acov = np.fft.irfft(f * np.conj(f))[:n]
    return acov / acov[0] if acov[0] > 0 else np.eye(1, n).ravel()


def geyer(rho: np.ndarray) -> tuple[float, int]:
    """(tau, last lag) of Geyer's initial positive sequence: pairs rho_2m + rho_2m+1 summed
    while positive (and non-increasing)."""
    tau, prev, m = -1.0, np.inf, 0
    while 2 * m + 1 < len(rho):
        g = rho[2 * m] + rho[2 * m + 1]
        if g <= 0:
            break
        g = min(g, prev)
        tau += 2 * g
        prev = g
        m += 1
    return max(tau, 1.0), 2 * m + 1


def score_covariance(J: np.ndarray, e: np.ndarray, tau: float, dof_factor: float
                     ) -> np.ndarray:
    """The long-run covariance of the score rows ``g_t = J_t e_t`` for a Jacobian that varies
    slowly against the residual's correlation: ``tau sum_t g_t g_t^T`` (module docstring)."""
    g = J * e[:, None]
    long_run: np.ndarray = tau * (g.T @ g) * dof_factor
    return long_run


@dataclass(frozen=True)
class Covariance:
    """The covariance of the fitted parameters and the residual diagnostics.

    Attributes:
        matrix: C, fitted order. naive: ``s^2 (J^T J + P^T P)^-1`` (white-residual
            assumption, s^2 the mean squared weighted residual), for comparison.
        channels: per run and channel, the residual's noise diagnostics.
    """

    matrix: np.ndarray
    naive: np.ndarray
    channels: tuple[ChannelNoise, ...]

    @property
    def sd(self) -> np.ndarray:
        sd: np.ndarray = np.sqrt(np.clip(np.diag(self.matrix), 0.0, None))
        return sd

    @property
    def correlation(self) -> np.ndarray:
        return correlation_of(self.matrix)


def correlation_of(C: np.ndarray) -> np.ndarray:
    """The correlation matrix of a covariance (zero rows stay zero, diagonal 1)."""
    sd = np.sqrt(np.clip(np.diag(C), 0.0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = C / np.outer(sd, sd)
    r = np.where(np.isfinite(r), r, 0.0)
    np.fill_diagonal(r, 1.0)
    return np.clip(r, -1.0, 1.0)


def sandwich(blocks: Sequence[tuple[str, np.ndarray, np.ndarray]], prior_rows: np.ndarray,
             ) -> Covariance:
    """The covariance from the channel blocks ``(name, J_c, e_c)`` and the prior rows ``P``
    (module docstring)."""
    p = prior_rows.shape[1]
    n = sum(len(e) for _, _, e in blocks)
    dof = n / max(n - p, 1)
    A = prior_rows.T @ prior_rows
    B = prior_rows.T @ prior_rows
    ss = 0.0
    notes = []
    for name, J, e in blocks:
        tau, lag = geyer(autocorrelation(e))
        A = A + J.T @ J
        B = B + score_covariance(J, e, tau, dof)
        ss += float(e @ e)
        notes.append(ChannelNoise(name, len(e), float(np.sqrt(np.mean(e * e))), tau,
                                  len(e) / tau, lag))
    Ai = np.linalg.pinv(A)
    C = Ai @ B @ Ai
    return Covariance(0.5 * (C + C.T), Ai * ss / max(n - p, 1), tuple(notes))


def scaled_singular_values(J: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Singular values of the Jacobian with each column times its parameter's scale."""
    if J.size == 0:
        return np.zeros(0)
    return np.linalg.svd(J * scale[None, :], compute_uv=False)
