"""Whether the fitted model explains each training run to its noise level.

Per run and fitted channel, the residual at the solution (measured minus simulated, channel
unit) is set against the channel's AR noise model (:mod:`pipeline.identify.noise`, fitted to
the held segment before the event at the stride where a small AR model describes it), in two
one-sided tests at that stride:

- **level**: ``ratio``, the residual's rms over the held segment's sd (the noise level the
  fit weights by), against 1;
- **whiteness**: a two-sample Ljung-Box over lags 1..h (h = min(20, n / 5)): the
  autocorrelations of the residual whitened by the noise model minus those of the held
  segment whitened by the same filter (:func:`ljung_box`).

Both statistics' null distributions come from the noise model itself (:func:`null_moments`:
held segments and residuals of the run's lengths simulated from it, the model refitted to
each simulated segment): ``log ratio^2`` as a normal and Q as a scaled chi-square with the
simulated mean and variance, which carries the correlation of both series and the noise
model's estimation on a short segment (a plain F(n, m) test of ``ratio^2`` rejects a correct
model about twice too often with a 2 s segment). Without a held segment (the fallback) the
level is F(n, dof) and Q Box-Pierce's chi-square(h - p).

The 2 x channels x runs p-values of a fit are one family, controlled by Holm's step-down
procedure at :data:`ALPHA` (family-wise error: a fit whose model is right has a run flagged
with probability at most about 5 %). A run with a rejected test is not explained by the
model: its residual level (rms over its channels, in noise levels) is the factor the residual
implies for its intervals (:attr:`RunAdequacy.widening`; 1 for a run that is explained).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy import stats

from pipeline.identify.noise import (
    DIFFERENCED,
    ArNoise,
    differenced_noise,
    fit_order,
    held_noise,
    simulate,
    whiten,
)
from pipeline.identify.noise import MIN_SAMPLES as MIN_HELD
from pipeline.identify.problem import RunProblem

ALPHA = 0.05
MAX_LAGS = 20
DRAWS = 128  # simulated residuals per channel for the tests' null distribution
NULL_SEED = 20_260_101
EXPLAINED = "explained to its noise level"
METHOD = ("per run and channel, an AR(p) noise model (p <= 8 by BIC) fitted to the held "
          "segment before the event at the first stride (1, 2, 4, 8, 16 samples) where it "
          "describes it (without one: to the residual's own first differences, labelled); "
          "level test: the residual's rms over the held segment's sd against 1; whiteness "
          "test: two-sample Ljung-Box over lags 1..min(20, n/5), the residual whitened by the "
          "noise model against the held segment whitened by it; both against their "
          "distributions under the noise model (simulated held segments and residuals, "
          f"{DRAWS} draws, moments matched); all tests of the fit's runs and channels "
          f"Holm-controlled at {ALPHA:g}")


@dataclass(frozen=True)
class ChannelAdequacy:
    """One run channel's tests.

    Attributes:
        run, channel, unit: which. noise: its AR noise model. samples: residual samples n.
        ratio: the residual's rms over the noise model's level (the held segment's sd).
        level_p: its test's p-value. lags: Ljung-Box lags h. ljung_box: Q of the whitened
        residual. whiteness_p: its p-value. whitened_ratio: the whitened residual's rms in
        innovation sds (a diagnostic: the whitening filter of a smooth noise amplifies what
        the noise lacks, its high frequencies, by orders of magnitude).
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
    whitened_ratio: float = 0.0
    level_rejected: bool = False
    whiteness_rejected: bool = False

    @property
    def rejected(self) -> bool:
        return self.level_rejected or self.whiteness_rejected


@dataclass(frozen=True)
class RunAdequacy:
    """One training run's verdict.

    Attributes:
        run, kind: which. channels: its channels' tests. ratio: the residual's rms over its
        channels, noise levels (each channel's residual over its held segment's sd).
        adequate: no test rejected. widening: the factor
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


def autocorrelations(w: np.ndarray, lags: int) -> np.ndarray:
    """Autocorrelations of ``w`` (mean removed) at lags 1..``lags``, each times Ljung-Box's
    small-sample factor sqrt((n + 2) / (n - k))."""
    n = len(w)
    x = w - w.mean()
    c0 = float(x @ x)
    k = np.arange(1, lags + 1)
    if c0 <= 0:
        return np.zeros(lags)
    acf: np.ndarray = np.array([float(x[j:] @ x[:-j]) for j in k]) / c0 \
        * np.sqrt((n + 2.0) / (n - k))
    return acf


def ljung_box(w: np.ndarray, lags: int, noise: ArNoise, held: np.ndarray | None = None
              ) -> tuple[float, float, int]:
    """(Q, p-value, degrees of freedom) of the whitened residual ``w`` (module docstring).

    With a held segment (``held``, at the model's stride), a two-sample Ljung-Box: the
    residual's autocorrelations minus those of the held segment whitened by the same filter,
    ``Q = sum_k (rho_k - rho_held_k)^2 / (1/n + 1/m)`` on h degrees of freedom. The held
    segment's in-sample autocorrelations carry whatever the AR model does not describe (a
    filtered noise no small AR model follows into its stop band) as the residual's do, so
    only a difference is the model's; their covariance is ``(I - P) / m`` with ``P`` the
    projection onto the p directions the fitted coefficients move, and the residual's,
    whitened by coefficients estimated on the held samples, ``I / n + P / m``: the sum is
    ``I (1/n + 1/m)``. Without one (the fallback, coefficients from the residual itself),
    Box-Pierce's ``Q = sum_k rho_k^2 n`` on h - p degrees of freedom.
    """
    n = len(w)
    if lags < 1 or n <= lags:
        return 0.0, 1.0, max(lags, 0)
    rho = autocorrelations(w, lags)
    if held is None or noise.source == DIFFERENCED:
        dof = max(lags - noise.order, 1)
        q = n * float(rho @ rho)
        return q, float(stats.chi2.sf(q, dof)), dof
    wh = whiten(held - held.mean(), noise)
    d = rho - autocorrelations(wh, lags)
    q = float(d @ d) / (1.0 / n + 1.0 / len(wh))
    return q, float(stats.chi2.sf(q, lags)), lags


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


def null_moments(noise: ArNoise, n: int, lags: int, draws: int = DRAWS
                 ) -> tuple[float, float, float, float]:
    """(mean, sd) of ``log ratio^2`` and (mean, variance) of the two-sample Q when the
    residual is the noise: ``draws`` pairs of a held segment (``noise.samples``) and a
    residual (``n``, at the model's stride) simulated from the noise model, each pair's ratio
    the residual's rms over the held segment's sd and its Q with the model refitted (same
    order) to the simulated segment. A fixed seed: the numbers are an integral, not a
    draw."""
    rng = np.random.default_rng(NULL_SEED)
    held = simulate(noise, rng, noise.samples, draws)
    res = simulate(noise, rng, n, draws)
    logs = np.log(np.mean(res * res, axis=0) / np.var(held, axis=0, ddof=1))
    qs = [ljung_box(whiten(res[:, b], m), lags, m, held[:, b])[0]
          for b in range(draws) for m in (fit_order(held[:, b], noise.order),)]
    return (float(np.mean(logs)), float(np.std(logs, ddof=1)), float(np.mean(qs)),
            float(np.var(qs, ddof=1)))


def channel_tests(run: str, channel: str, unit: str, residual: np.ndarray,
                  held: np.ndarray | None) -> ChannelAdequacy:
    """The level and whiteness tests of one channel's residual (channel unit) against the
    noise model of its held samples (None, too few or constant: the residual's own
    differences)."""
    # a held segment that does not move (frozen samples) measures no noise
    held_ok = held is not None and len(held) >= MIN_HELD and float(np.std(held)) > 0
    noise = held_noise(held) if held_ok else differenced_noise(residual)  # type: ignore[arg-type]
    r = np.asarray(residual, dtype=float)
    n = len(r)
    ratio = float(np.sqrt(np.mean(r * r)) / noise.level_sd) if n and noise.level_sd > 0 \
        else 0.0
    r = r[::noise.stride]  # the tests at the noise model's stride
    w = whiten(r, noise)
    whitened = float(np.sqrt(np.mean(w * w))) if len(w) else 0.0
    lags = int(min(MAX_LAGS, len(w) // 5))
    held_s = None if not held_ok else np.asarray(held, dtype=float)[::noise.stride]
    q, wp, _ = ljung_box(w, lags, noise, held_s)
    if not n:
        level_p = 1.0
    elif held_s is None:
        level_p = float(stats.f.sf(ratio ** 2, n, noise.dof))
    else:
        mu, sd, q_mean, q_var = null_moments(noise, len(r), lags)
        log_r2 = np.log(max(float(np.mean(r * r)), 1e-300) / float(np.var(held_s, ddof=1)))
        level_p = float(stats.norm.sf((log_r2 - mu) / sd))
        if lags and q_var > 0:  # Q as a scaled chi-square of the simulated mean, variance
            scale, dof = q_var / (2.0 * q_mean), 2.0 * q_mean ** 2 / q_var
            wp = float(stats.chi2.sf(q / scale, dof))
    return ChannelAdequacy(run, channel, unit, noise, n, ratio, level_p, lags, q, wp,
                           whitened)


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
