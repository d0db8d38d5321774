"""The covariance of the identified parameters, honest about correlated residuals.

The fit minimises ``sum_c sum_t e_ct^2 + sum_j ((x_j - mu_j) / s_j)^2``, ``e = r / sigma_c``
(channel ``c``'s residual over its noise level; the second sum: the Gaussian priors). At
the solution, with ``J_c`` the Jacobian of channel ``c``'s weighted residual (rows: samples)
and ``P = diag(1/s_j)`` the prior rows, the estimator's covariance is the sandwich

    C = A^-1 B A^-1,   A = sum_c J_c^T J_c + P^T P,   B = sum_c S_c + P^T P,

with ``S_c`` the long-run covariance of channel ``c``'s score ``g_t = J_t^T e_t``, estimated
by Newey and West (Bartlett weights):

    S_c = n/(n-p) sum_{|k|<=L_c} (1 - |k|/(L_c+1)) sum_t g_t g_{t+k}^T.

When the residuals are white with the assumed noise level, ``S_c = J_c^T J_c`` and ``C`` is the
textbook ``(J^T J)^-1``; when they are larger (model error), ``S_c`` scales by their variance;
when they are correlated (filtered tracking data, unmodelled slow motion), the lag terms add
what the autocorrelation takes from the information: for a slowly varying Jacobian
``S_c ~ tau_c s_c^2 J_c^T J_c``, ``tau_c = 1 + 2 sum_k rho_k``, i.e. ``n_eff = n / tau_c``.
The bandwidth ``L_c`` is twice the lag at which Geyer's initial positive sequence of the
channel's residual autocorrelation ends (at most n/4); ``tau_c`` and ``n_eff`` are reported.
Priors enter with their own variance (they are not scaled by the residuals).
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
        effective_samples: n / tau. bandwidth: Newey-West lag L, samples.
    """

    name: str
    samples: int
    rms: float
    tau: float
    effective_samples: float
    bandwidth: int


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


def score_covariance(J: np.ndarray, e: np.ndarray, bandwidth: int, dof_factor: float
                     ) -> np.ndarray:
    """Newey-West long-run covariance of the score rows ``g_t = J_t e_t`` (Bartlett)."""
    g = J * e[:, None]
    S = g.T @ g
    for k in range(1, bandwidth + 1):
        w = 1.0 - k / (bandwidth + 1.0)
        c = g[:-k].T @ g[k:]
        S += w * (c + c.T)
    return S * dof_factor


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
        return np.sqrt(np.clip(np.diag(self.matrix), 0.0, None))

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
        rho = autocorrelation(e)
        tau, lag = geyer(rho)
        L = int(min(2 * lag, len(e) // 4))
        A = A + J.T @ J
        B = B + score_covariance(J, e, L, dof)
        ss += float(e @ e)
        notes.append(ChannelNoise(name, len(e), float(np.sqrt(np.mean(e * e))), tau,
                                  len(e) / tau, L))
    Ai = np.linalg.pinv(A)
    C = Ai @ B @ Ai
    return Covariance(0.5 * (C + C.T), Ai * ss / max(n - p, 1), tuple(notes))


def scaled_singular_values(J: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Singular values of the Jacobian with each column times its parameter's scale."""
    if J.size == 0:
        return np.zeros(0)
    return np.linalg.svd(J * scale[None, :], compute_uv=False)
