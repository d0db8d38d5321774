"""Whether the fitted model explains each training run to its noise level.

Per run and fitted channel, the residual at the solution (measured minus simulated, channel
unit) is whitened by the channel's AR noise model (:mod:`pipeline.identify.noise`, fitted to
the held segment before the event) and two one-sided tests are made:

- **level**: the mean square of the whitened residual, ``ratio^2``, against 1. With ``n``
  whitened samples and the innovation variance estimated on ``dof`` held samples,
  ``ratio^2`` is F(n, dof) distributed when the residual is the noise;
- **whiteness**: Ljung-Box over lags 1..h (h = min(20, n / 5)) of the whitened residual,
  ``Q = sum_k rho_k^2 / v_k`` against chi-square(h). The variance of each autocorrelation is
  ``v_k = (n - k) / (n (n + 2)) + 1 / m``: Ljung-Box's for a white series plus the part the
  noise model's coefficients, estimated on ``m`` held samples, leave in the whitened
  autocorrelations (at most 1/m each; conservative).

The 2 x channels x runs p-values of a fit are one family, controlled by Holm's step-down
procedure at :data:`ALPHA` (family-wise error: a fit whose model is right has a run flagged
with probability at most 5 %). A run with a rejected test is not explained by the model: its
whitened residual level (rms over its channels, in noise levels) is the factor the residual
implies for its intervals (:attr:`RunAdequacy.widening`; 1 for a run that is explained).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from pipeline.identify.noise import DIFFERENCED, ArNoise, differenced_noise, fit_ar, whiten
from pipeline.identify.noise import MIN_SAMPLES as MIN_HELD
from pipeline.identify.problem import RunProblem

ALPHA = 0.05
MAX_LAGS = 20
EXPLAINED = "explained to its noise level"
METHOD = ("per run and channel, the residual whitened by an AR(p) noise model (p <= 8 by BIC) "
          "fitted to the held segment before the event (without one: to the residual's own "
          "first differences, labelled); level test: mean square of the whitened residual "
          "against F(n, dof of the noise model); whiteness test: Ljung-Box over lags "
          "1..min(20, n/5) with each autocorrelation's variance (n-k)/(n(n+2)) + 1/m for the "
          "noise model's estimation on m held samples, against chi-square; all tests of the "
          f"fit's runs and channels Holm-controlled at {ALPHA:g}")


@dataclass(frozen=True)
class ChannelAdequacy:
    """One run channel's tests.

    Attributes:
        run, channel, unit: which. noise: its AR noise model. samples: whitened samples n.
        ratio: rms of the whitened residual, noise levels. level_p: its test's p-value.
        lags: Ljung-Box lags h. ljung_box: Q. whiteness_p: its p-value.
        level_rejected, whiteness_rejected: after Holm over the fit's family.
    """

    run: str
    channel: str
    unit: str
    noise: ArNoise
    samples: int
    ratio: float
    level_p: float
    lags: int
    ljung_box: float
    whiteness_p: float
    level_rejected: bool = False
    whiteness_rejected: bool = False

    @property
    def rejected(self) -> bool:
        return self.level_rejected or self.whiteness_rejected


@dataclass(frozen=True)
class RunAdequacy:
    """One training run's verdict.

    Attributes:
        run, kind: which. channels: its channels' tests. ratio: rms of the whitened residual
        over its channels, noise levels. adequate: no test rejected. widening: the factor
        the residual level implies for the run's intervals (``max(1, ratio)`` when not
        adequate, else 1). sentence: the verdict.
    """

    run: str
    kind: str
    channels: tuple[ChannelAdequacy, ...]
    ratio: float
    adequate: bool
    widening: float
    sentence: str


@dataclass(frozen=True)
class Adequacy:
    """The fit's verdict.

    Attributes:
        runs: per training run. alpha: the family-wise level. tests: the family's size.
        adequate: every run explained. sentence: the verdict. method: how it was found.
    """

    runs: tuple[RunAdequacy, ...]
    alpha: float
    tests: int
    adequate: bool
    sentence: str
    method: str = METHOD

    def run(self, name: str) -> RunAdequacy | None:
        return next((r for r in self.runs if r.run == name), None)


def ljung_box(w: np.ndarray, lags: int, noise_samples: int) -> tuple[float, float]:
    """(Q, p-value) of the whitened series ``w`` (module docstring; ``noise_samples``: m,
    0 for Ljung-Box's own variance)."""
    n = len(w)
    x = w - w.mean()
    c0 = float(x @ x)
    if lags < 1 or c0 <= 0:
        return 0.0, 1.0
    k = np.arange(1, lags + 1)
    rho = np.array([float(x[j:] @ x[:-j]) for j in k]) / c0
    v = (n - k) / (n * (n + 2.0)) + (1.0 / noise_samples if noise_samples else 0.0)
    q = float(np.sum(rho ** 2 / v))
    return q, float(stats.chi2.sf(q, lags))


def holm(p: Sequence[float], alpha: float = ALPHA) -> list[bool]:
    """Holm's step-down rejections of the p-values at family-wise level ``alpha``."""
    order = np.argsort(p, kind="stable")
    m = len(p)
    out = [False] * m
    for rank, i in enumerate(order):
        if p[i] > alpha / (m - rank):
            break
        out[i] = True
    return out


def channel_tests(run: str, channel: str, unit: str, residual: np.ndarray,
                  held: np.ndarray | None) -> ChannelAdequacy:
    """The level and whiteness tests of one channel's residual (channel unit) against the
    noise model of its held samples (None or too few: the residual's own differences)."""
    held_ok = held is not None and len(held) >= MIN_HELD
    noise = fit_ar(held) if held_ok else differenced_noise(residual)  # type: ignore[arg-type]
    w = whiten(residual, noise)
    n = len(w)
    ratio = float(np.sqrt(np.mean(w * w))) if n else 0.0
    level_p = float(stats.f.sf(ratio ** 2, n, noise.dof)) if n else 1.0
    lags = int(min(MAX_LAGS, n // 5))
    q, wp = ljung_box(w, lags, noise.samples if noise.source != DIFFERENCED else 0)
    return ChannelAdequacy(run, channel, unit, noise, n, ratio, level_p, lags, q, wp)


def _sentence(run: str, ratio: float, adequate: bool, widening: float) -> str:
    if adequate:
        return f"{run}: {EXPLAINED} (whitened residuals {ratio:.2f} times the noise)"
    return (f"{run}: the model misses this run: residuals {ratio:.3g} times the noise; "
            f"intervals widened as below (factor {widening:.3g})")


def assess(problems: Sequence[RunProblem], residuals: Sequence[np.ndarray],
           alpha: float = ALPHA) -> Adequacy:
    """The verdict of a fit from its training runs' problems and weighted residuals at the
    solution (``residuals[i]``: problem i's, channel after channel, noise levels)."""
    per_run = []
    for pr, e in zip(problems, residuals, strict=True):
        n = len(pr.tau)
        held = getattr(pr, "held", None)
        per_run.append([channel_tests(pr.run, c, u, e[j * n:(j + 1) * n] * pr.sigma[j],
                                      None if held is None else held[:, j])
                        for j, (c, u) in enumerate(zip(pr.channels, pr.units, strict=True))])
    flat = [c for chans in per_run for c in chans]
    rejected = holm([p for c in flat for p in (c.level_p, c.whiteness_p)], alpha)
    flat = [dataclasses.replace(c, level_rejected=rejected[2 * i],
                                whiteness_rejected=rejected[2 * i + 1])
            for i, c in enumerate(flat)]
    runs, at = [], 0
    for pr, chans in zip(problems, per_run, strict=True):
        mine = tuple(flat[at:at + len(chans)])
        at += len(chans)
        total = sum(c.samples for c in mine)
        ratio = float(np.sqrt(sum(c.ratio ** 2 * c.samples for c in mine) / total)) \
            if total else 0.0
        ok = not any(c.rejected for c in mine)
        widening = 1.0 if ok else max(1.0, ratio)
        runs.append(RunAdequacy(pr.run, pr.kind, mine, ratio, ok, widening,
                                _sentence(pr.run, ratio, ok, widening)))
    missed = [r for r in runs if not r.adequate]
    if not missed:
        sentence = f"the fit: {EXPLAINED} on every training run"
    else:
        top = max(r.ratio for r in missed)
        sentence = (f"the fit: the model misses {len(missed)} of {len(runs)} training runs "
                    f"({', '.join(r.run for r in missed)}): residuals up to {top:.3g} times "
                    "the noise; intervals widened as below")
    return Adequacy(tuple(runs), alpha, len(flat) * 2, not missed, sentence)
