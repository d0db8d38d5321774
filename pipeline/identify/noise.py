"""A channel's noise model, an autoregression fitted to data the model is not needed for.

The noise of a fitted channel is modelled as a zero-mean AR(p) process

    x_t = phi_1 x_(t-1) + ... + phi_p x_(t-p) + eps_t,   eps_t ~ N(0, s^2) white,

fitted by conditional least squares to the channel over the run's held segment (a decay's
modules held before release, a thrust step's vehicle at rest before the step: the same
segment that gives the noise level, :data:`pipeline.identify.problem.HELD_S`), mean removed,
with the order ``p`` in ``0..MAX_ORDER`` chosen by BIC over a common sample (small orders:
the segment has a few hundred samples). The innovation sd ``s`` is in the channel's unit;
the model's residual whitened by the same filter (:func:`whiten`) should then be white with
sd ``s``.

Without a held segment (fewer than :data:`MIN_SAMPLES` samples) the model is fitted to the
first differences of the residual itself, which a slowly varying model error hardly enters;
its innovation sd is then that of the differences over sqrt(2) (white noise differenced has
twice the variance) and the result is labelled as self-estimated: a level judged against
it says less than one judged against the held segment.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

MAX_ORDER = 8
MIN_SAMPLES = 40
HELD = "held"
DIFFERENCED = "residual differences"


@dataclass(frozen=True)
class ArNoise:
    """One channel's AR noise model.

    Attributes:
        order: p. coefficients: phi_1..phi_p. innovation_sd: s, channel unit (rad or m).
        level_sd: the sd of the data it was fitted to (of every sample, whatever the
            stride), channel unit. samples: how many it was fitted to.
        source: :data:`HELD` (the held segment) or :data:`DIFFERENCED` (the residual's
            own first differences, no held segment). bic: the chosen order's BIC.
        stride: the model is of every ``stride``-th sample (:func:`held_noise`).
    """

    order: int
    coefficients: tuple[float, ...]
    innovation_sd: float
    level_sd: float
    samples: int
    source: str
    bic: float
    stride: int = 1

    @property
    def dof(self) -> int:
        """Degrees of freedom of the innovation variance: samples - 2 p - 1 (the
        conditioning samples, the coefficients and the mean)."""
        return max(self.samples - 2 * self.order - 1, 1)


def _design(x: np.ndarray, p: int, start: int) -> tuple[np.ndarray, np.ndarray]:
    """(lagged columns, target) of x_t for t >= start (start >= p)."""
    y = x[start:]
    X = np.column_stack([x[start - k:len(x) - k] for k in range(1, p + 1)]) if p else \
        np.zeros((len(y), 0))
    return X, y


def fit_order(x: np.ndarray, p: int, source: str = HELD, bic: float = 0.0) -> ArNoise:
    """The AR(p) model of ``x`` (mean removed), conditional least squares on the samples
    after the first p."""
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    X, y = _design(x, p, p)
    phi = np.linalg.lstsq(X, y, rcond=None)[0] if p else np.zeros(0)
    e = y - X @ phi
    s = float(np.sqrt(float(e @ e) / max(len(y) - p - 1, 1)))
    return ArNoise(p, tuple(float(v) for v in phi), s, float(np.std(x, ddof=1)), len(x),
                   source, bic)


def simulate(noise: ArNoise, rng: np.random.Generator, n: int, draws: int) -> np.ndarray:
    """``draws`` series of ``n`` samples of the model (columns), unit innovation sd, started
    300 samples early so that they are stationary."""
    from scipy.signal import lfilter

    burn = 300
    a = np.concatenate([[1.0], -np.asarray(noise.coefficients)])
    return lfilter([1.0], a, rng.normal(size=(n + burn, draws)), axis=0)[burn:]


def fit_ar(x: np.ndarray, max_order: int = MAX_ORDER, source: str = HELD) -> ArNoise:
    """The AR model of ``x`` (mean removed) with the order chosen by BIC (module docstring).
    Orders are compared on the samples after the largest order, then the chosen one is
    refitted on all samples after its own."""
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    n = len(x)
    top = int(min(max_order, max((n - 10) // 4, 0)))
    best: tuple[float, int] | None = None
    for p in range(top + 1):
        X, y = _design(x, p, top)
        phi = np.linalg.lstsq(X, y, rcond=None)[0] if p else np.zeros(0)
        e = y - X @ phi
        s2 = max(float(e @ e) / len(y), np.finfo(float).tiny)
        bic = len(y) * np.log(s2) + p * np.log(len(y))
        if best is None or bic < best[0]:
            best = (bic, p)
    assert best is not None
    bic, p = best
    return fit_order(x, p, source, float(bic))


STRIDES = (1, 2, 4, 8, 16)
DESCRIBED_P = 0.2


def innovation_whiteness(x: np.ndarray, noise: ArNoise) -> float:
    """Ljung-Box p-value of the model's in-sample innovations of ``x`` (lags 1..min(20,
    n/5), h - p degrees of freedom)."""
    from scipy import stats

    w = whiten(x - np.mean(x), noise)
    h = int(min(20, len(w) // 5))
    if h <= noise.order:
        return 1.0
    w = w - w.mean()
    c0 = float(w @ w)
    k = np.arange(1, h + 1)
    rho = np.array([float(w[j:] @ w[:-j]) for j in k]) / c0
    q = len(w) * (len(w) + 2.0) * float(np.sum(rho ** 2 / (len(w) - k)))
    return float(stats.chi2.sf(q, h - noise.order))


def held_noise(held: np.ndarray) -> ArNoise:
    """The held segment's noise model at the first stride (1, 2, 4, 8, 16 samples) at which
    an AR(p <= 8) describes it, its innovations passing Ljung-Box at :data:`DESCRIBED_P`:
    a heavily low-passed signal sampled far above its bandwidth (5 Hz filtered motion
    capture at 200 Hz) has a spectrum no small AR model follows into its stop band, and its
    whitening filter would amplify what little there is there by orders of magnitude. Past
    the last stride with :data:`MIN_SAMPLES` samples, that stride's model."""
    held = np.asarray(held, dtype=float)
    best = None
    for k in STRIDES:
        x = held[::k]
        if len(x) < MIN_SAMPLES and best is not None:
            break
        m = dataclasses.replace(fit_ar(x), stride=k)
        best = m
        if innovation_whiteness(x, m) > DESCRIBED_P:
            break
    assert best is not None
    # the level: the sd of every held sample (the fit's noise level), not only the stride's
    return dataclasses.replace(best, level_sd=float(np.std(held, ddof=1)))


def differenced_noise(residual: np.ndarray, max_order: int = MAX_ORDER) -> ArNoise:
    """The fallback model from the residual's own first differences (module docstring)."""
    d = np.diff(np.asarray(residual, dtype=float))
    m = fit_ar(d, max_order, DIFFERENCED)
    return ArNoise(m.order, m.coefficients, m.innovation_sd / np.sqrt(2.0),
                   float(np.std(d, ddof=1) / np.sqrt(2.0)), m.samples, DIFFERENCED, m.bic)


def whiten(r: np.ndarray, noise: ArNoise) -> np.ndarray:
    """``r_t - sum_k phi_k r_(t-k)`` for t >= p, over the innovation sd (1: white noise at the
    model's level). A differenced-source model whitens the residual's differences."""
    r = np.asarray(r, dtype=float)
    if noise.source == DIFFERENCED:
        r = np.diff(r) / np.sqrt(2.0)
    p = noise.order
    w = r[p:].copy()
    for k, phi in enumerate(noise.coefficients, start=1):
        w -= phi * r[p - k:len(r) - k]
    return w / noise.innovation_sd if noise.innovation_sd > 0 else w
