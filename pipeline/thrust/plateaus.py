"""PWM step plateaus of a filtered load-cell record and their statistics.

A plateau is a run of constant PWM command (within ``pwm_tolerance_us``) lasting at least
``min_duration_s``. After each step the filtered force needs time to settle (the
thruster's spin-up lag and the filter's own smear: a centred moving mean of W samples
spreads a step over W/fs seconds, half of it *before* the step), so each plateau is
trimmed at both ends:

- given trims (``trim_start_s``, ``trim_end_s``), or by default
- from the data: the level is the median of the plateau between its first third and
  last quarter and the band is ``settle_sigma`` robust standard deviations (1.4826 MAD)
  of that part (at least 0.1 % of the step); the kept window starts after the *last*
  sample of the first third that is outside the band and ends before the *first* sample of
  the last quarter outside it. The median of these settling times over all plateaus is
  then applied to every plateau (trimming each plateau to suit its own noise would
  select against its excursions and bias its variance low). ``min_trim_s`` (e.g. the
  filter's step-response half-width) bounds both trims below.

Standard error: the filtered samples are strongly autocorrelated (a 500-sample mean
filter makes ~500 consecutive samples share most of their noise), so the plateau mean's
standard error is se^2 = s^2 tau / (N - tau) (var(mean) = sigma^2 tau / N and
E[s^2] = sigma^2 (1 - tau / N)), tau = 1 + 2 sum_k rho_k the integrated autocorrelation
time. rho_k is pooled over all plateaus (they share the rig and the filter), corrected
for the bias of removing each plateau's own mean, and summed up to the first lag where
rho_k + rho_{k+1} <= 0 (Geyer's initial positive sequence); a given ``tau_samples``
overrides the estimate. The plateau variances s^2 are smoothed across plateaus by
s^2 = a + b f^2 (constant cell noise plus turbulence growing with thrust) so that the
fit's weights 1/se^2 do not carry the noise of each variance estimate
(``se_model = "plateau"`` keeps each plateau's own).

On generated logs (tests/thrust/test_thrust_coverage.py) this gives chi^2_red ~ 1.1 and
95 % intervals that cover the true coefficients in 95-96 % of 200 trials.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.core.errors import ThrustFitError
from pipeline.thrust.points import ThrustPoints


@dataclass(frozen=True)
class PlateauSettings:
    """How plateaus are found and trimmed.

    Attributes:
        pwm_tolerance_us: PWM changes up to this between samples stay in one plateau, us.
        min_duration_s: shorter constant-PWM runs are transitions, s.
        trim_start_s: fixed trim after each step, s (None: from the settling of the force).
        trim_end_s: fixed trim before the next step, s (None: from the data).
        settle_sigma: settling band, in robust standard deviations of the plateau.
        min_trim_s: lower bound of both automatic trims, s.
        min_samples: plateaus with fewer kept samples are dropped.
        tau_samples: integrated autocorrelation time, samples (None: estimate, pooled).
        se_model: ``"pooled"``: plateau variances smoothed by s^2 = a + b f^2 across the
            plateaus (:func:`variance_model`); ``"plateau"``: each plateau's own variance.
    """

    pwm_tolerance_us: float = 2.0
    min_duration_s: float = 5.0
    trim_start_s: float | None = None
    trim_end_s: float | None = None
    settle_sigma: float = 3.0
    min_trim_s: float = 0.0
    min_samples: int = 20
    tau_samples: float | None = None
    se_model: str = "pooled"

    def __post_init__(self) -> None:
        checks = {
            "pwm_tolerance_us": self.pwm_tolerance_us > 0,
            "min_duration_s": self.min_duration_s > 0,
            "settle_sigma": self.settle_sigma > 0,
            "min_trim_s": self.min_trim_s >= 0,
            "min_samples": self.min_samples >= 2,
            "trim_start_s": self.trim_start_s is None or self.trim_start_s >= 0,
            "trim_end_s": self.trim_end_s is None or self.trim_end_s >= 0,
            "tau_samples": self.tau_samples is None or self.tau_samples >= 1,
            "se_model": self.se_model in ("pooled", "plateau"),
        }
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            raise ThrustFitError(None, f"{bad[0]} = {getattr(self, bad[0])} is out of range "
                                       "(see PlateauSettings)", key=bad[0])


@dataclass(frozen=True)
class Plateau:
    """One PWM plateau after trimming.

    Attributes:
        index: position among the detected plateaus, in time order.
        pwm: PWM command (median over the plateau), us.
        direction: ``"start"`` (first), ``"up"`` or ``"down"`` (PWM higher/lower than the
            previous plateau).
        t_step: time of the step into the plateau, s.
        t_stop: time of the step out of it, s.
        t_start: start of the kept window, s.
        t_end: end of the kept window, s.
        mean: mean filtered force over the kept window, N.
        std: standard deviation of the filtered force, N.
        se: standard error of the mean, N (std / sqrt(N_eff)).
        samples: finite samples in the kept window.
        n_eff: effective number of independent samples, N / tau.
    """

    index: int
    pwm: float
    direction: str
    t_step: float
    t_stop: float
    t_start: float
    t_end: float
    mean: float
    std: float
    se: float
    samples: int
    n_eff: float


@dataclass(frozen=True)
class PlateauSet:
    """The plateaus of one record.

    Attributes:
        plateaus: the kept plateaus, in time order.
        tau_samples: the integrated autocorrelation time used, samples.
        tau_estimated: True when tau came from the data.
        sample_rate_hz: the record's sample rate, Hz.
        dropped: one note per constant-PWM run that was not used, and why.
    """

    plateaus: tuple[Plateau, ...]
    tau_samples: float
    tau_estimated: bool
    sample_rate_hz: float
    dropped: tuple[str, ...] = ()

    def points(self) -> ThrustPoints:
        """The plateau means as fit points (with their standard errors)."""
        return ThrustPoints(
            np.array([p.pwm for p in self.plateaus]),
            np.array([p.mean for p in self.plateaus]),
            np.array([p.se for p in self.plateaus]),
            tuple(p.index for p in self.plateaus),
        )


@dataclass(frozen=True)
class Level:
    """Plateaus grouped by PWM: inverse-variance mean of repeats."""

    pwm: float
    mean: float
    se: float
    plateaus: int
    samples: int


@dataclass(frozen=True)
class Hysteresis:
    """Up- versus down-approach at one PWM level: difference = down - up, N."""

    pwm: float
    up: float
    down: float
    difference: float
    se: float


def _runs(pwm: np.ndarray, tol: float) -> list[tuple[int, int]]:
    """[start, stop) index ranges of finite PWM staying within tol of the run's first value
    (consecutive samples differing by more than tol, or a NaN, also end a run)."""
    finite = np.isfinite(pwm)
    brk = np.ones(pwm.size, dtype=bool)
    if pwm.size > 1:
        d = np.abs(np.diff(pwm))
        brk[1:] = ~(finite[1:] & finite[:-1] & (d <= tol))
    starts = np.flatnonzero(brk & finite)
    ends = np.append(starts[1:], pwm.size)
    out = []
    for s, e in zip(starts, ends, strict=True):
        e = s + int(np.argmax(~finite[s:e])) if not finite[s:e].all() else e
        while s < e:  # split slow drifts (ramps) into pieces within tol of their start
            off = np.flatnonzero(np.abs(pwm[s:e] - pwm[s]) > tol)
            stop = s + int(off[0]) if off.size else e
            out.append((int(s), int(stop)))
            s = stop
    return out


def check_pwm_steps(pwm: np.ndarray, tol_us: float, source: str) -> None:
    """Raise ThrustFitError when there is no PWM at all or it never steps."""
    finite = np.asarray(pwm, dtype=float)
    finite = finite[np.isfinite(finite)]
    if finite.size == 0:
        raise ThrustFitError(source, "no PWM values; give a PWM column or a pwm_schedule")
    if finite.max() - finite.min() <= tol_us:
        raise ThrustFitError(source, f"PWM is constant at {np.median(finite):g} us: no steps "
                                     f"to fit; record a staircase of PWM levels")


def _robust_level(x: np.ndarray) -> tuple[float, float]:
    """Median and robust standard deviation (1.4826 MAD) of the finite values."""
    v = x[np.isfinite(x)]
    if v.size == 0:
        return math.nan, math.nan
    med = float(np.median(v))
    return med, 1.4826 * float(np.median(np.abs(v - med)))


def _auto_trim(f: np.ndarray, jump: float, sigma_k: float) -> tuple[int, int]:
    """Samples to trim at the start and end of a plateau (see the module docstring)."""
    n = f.size
    head_end, tail_start = n // 3, n - n // 4
    level, spread = _robust_level(f[head_end:tail_start])
    if not math.isfinite(level):
        return 0, 0
    band = max(sigma_k * spread, 1e-3 * abs(jump), 1e-12 * (1.0 + abs(level)))
    out = ~(np.abs(f - level) <= band)  # NaN counts as outside: gaps at the ends are trimmed
    head = np.flatnonzero(out[:head_end])
    tail = np.flatnonzero(out[tail_start:])
    start = int(head[-1]) + 1 if head.size else 0
    end = n - (tail_start + int(tail[0])) if tail.size else 0
    return start, end


def _acf_parts(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lag sums of x_i x_{i+k} and of the pair counts (NaN = missing), k = 0..n-1."""
    m = np.isfinite(x).astype(float)
    z = np.where(m > 0, x, 0.0)
    n = x.size
    size = 1 << math.ceil(math.log2(2 * n))
    fz = np.fft.rfft(z, size)
    fm = np.fft.rfft(m, size)
    c = np.fft.irfft(fz * np.conj(fz), size)[:n]
    k = np.fft.irfft(fm * np.conj(fm), size)[:n]
    return c, np.rint(k)


def integrated_autocorrelation(segments: list[np.ndarray], iterations: int = 50) -> float:
    """Pooled integrated autocorrelation time (samples) of mean-removed segments.

    tau = 1 + 2 sum_{k=1}^{K} rho_k with K the first lag where rho_k + rho_{k+1} <= 0
    (Geyer's initial positive sequence) of the pooled, uncorrected estimate. Removing a
    segment's own mean biases its autocovariance by about -sigma^2 tau / N at every lag
    and its variance by the factor 1 - tau/N; with K fixed, the corrected
    rho_k = c_k / sigma^2 + tau / N is summed by fixed-point iteration (a contraction,
    since K << N). Segments are pooled by pair count.
    """
    parts = []
    for s in segments:
        c, k = _acf_parts(s)
        if k[0] >= 2 and c[0] > 0:
            lags = s.size // 2
            with np.errstate(invalid="ignore", divide="ignore"):
                cov = np.where(k[:lags] > 0, c[:lags] / k[:lags], 0.0)
            parts.append((cov, k[:lags], float(k[0])))
    maxlag = max((p[0].size for p in parts), default=0)
    if maxlag < 3:
        return 1.0

    def pooled(tau: float) -> np.ndarray:
        num = np.zeros(maxlag)
        den = np.zeros(maxlag)
        for cov, count, n in parts:
            frac = tau / n
            rho = cov / cov[0] * (1.0 - frac) + frac
            num[: rho.size] += count * rho
            den[: rho.size] += count
        return np.divide(num, den, out=np.zeros_like(num), where=den > 0)

    rho0 = pooled(0.0)
    stop = np.flatnonzero(rho0[1:-1] + rho0[2:] <= 0)
    last = int(stop[0]) + 1 if stop.size else maxlag - 1
    tau = max(1.0, 1.0 + 2.0 * float(np.sum(rho0[1:last])))
    if 2 * last >= min(p[2] for p in parts):  # correction not reliable: keep the raw sum
        return tau
    for _ in range(iterations):
        new = max(1.0, 1.0 + 2.0 * float(np.sum(pooled(tau)[1:last])))
        done = abs(new - tau) <= 1e-9 * new
        tau = new
        if done:
            break
    return tau


def variance_model(means: np.ndarray, variances: np.ndarray) -> np.ndarray:
    """Smooth per-plateau variances with s^2 = a + b f^2 (a, b >= 0): constant cell noise
    plus turbulence proportional to the thrust. Fitted by non-negative least squares with
    relative residuals (one reweighting pass); returns the modelled variances, N^2.

    A plateau variance from a few correlation times is noisy (some 20-40 %); weights
    1/s_i^2 taken one by one would carry that noise into the fit and its chi-square.
    """
    from scipy.optimize import nnls

    v = np.asarray(variances, dtype=float)
    f2 = np.asarray(means, dtype=float) ** 2
    if v.size < 3 or not np.all(np.isfinite(v)) or v.max() <= 0:
        return v.copy()
    a = np.column_stack([np.ones_like(f2), f2])
    scale = np.maximum(v, 1e-3 * v.max())
    for _ in range(2):
        coef, _ = nnls(a / scale[:, None], v / scale)
        model = a @ coef
        if not np.all(model > 0):
            return v.copy()
        scale = model
    result: np.ndarray = model
    return result


def detect_plateaus(t: np.ndarray, pwm: np.ndarray, force: np.ndarray,
                    settings: PlateauSettings = PlateauSettings(),
                    source: str = "log") -> PlateauSet:
    """Find, trim and summarise the PWM plateaus of a filtered force record.

    Args:
        t: time, s, strictly increasing (uniform sampling expected).
        pwm: PWM command, us (NaN where unknown).
        force: filtered thrust, N (NaN where missing).
        settings: detection and trimming settings.
        source: file name for error messages.

    Raises:
        ThrustFitError: constant PWM, or no plateau long enough.
    """
    t = np.asarray(t, dtype=float)
    pwm = np.asarray(pwm, dtype=float)
    force = np.asarray(force, dtype=float)
    if not (t.shape == pwm.shape == force.shape) or t.ndim != 1 or t.size < 2:
        raise ThrustFitError(source, "t, pwm and force must be 1-D arrays of equal length >= 2")
    fs = 1.0 / float(np.median(np.diff(t)))
    check_pwm_steps(pwm, settings.pwm_tolerance_us, source)
    runs = []
    dropped: list[str] = []
    for a, b in _runs(pwm, settings.pwm_tolerance_us):
        dur = t[b - 1] - t[a]
        seg = pwm[a:b]
        if dur < settings.min_duration_s:
            continue
        if seg.max() - seg.min() > 2 * settings.pwm_tolerance_us:
            dropped.append(f"{t[a]:.3f}-{t[b - 1]:.3f} s: PWM drifts {seg.min():g}.."
                           f"{seg.max():g} us (a ramp, not a plateau)")
            continue
        runs.append((a, b, float(np.median(seg))))
    if not runs:
        raise ThrustFitError(source, f"no PWM plateau of at least {settings.min_duration_s:g} s "
                                     f"found; hold each PWM level for longer (or lower "
                                     f"min_duration_s)")
    kept: list[tuple[int, int, int, float, str]] = []  # (run, start, stop, pwm, direction)
    directions = []
    autos = []
    prev_pwm: float | None = None
    prev_level: float | None = None
    for a, b, level_pwm in runs:
        directions.append("start" if prev_pwm is None else
                          ("up" if level_pwm > prev_pwm else "down"))
        prev_pwm = level_pwm
        f = force[a:b]
        n = b - a
        here, _ = _robust_level(f[n // 3: n - n // 4])
        if prev_level is not None and math.isfinite(here):
            jump = abs(here - prev_level)
        else:
            jump = float(np.nanmax(f) - np.nanmin(f)) if np.isfinite(f).any() else 0.0
        prev_level = here
        autos.append(_auto_trim(f, jump, settings.settle_sigma))
    # one trim for every plateau: the median settling time, so that no plateau is cut to
    # suit its own noise (which would bias its variance low)
    min_trim = math.ceil(settings.min_trim_s * fs - 1e-6)
    ts = (math.ceil(settings.trim_start_s * fs - 1e-6) if settings.trim_start_s is not None
          else max(int(np.median([x[0] for x in autos])), min_trim))
    te = (math.ceil(settings.trim_end_s * fs - 1e-6) if settings.trim_end_s is not None
          else max(int(np.median([x[1] for x in autos])), min_trim))
    for i, ((a, b, level_pwm), direction) in enumerate(zip(runs, directions, strict=True)):
        n = b - a
        good = int(np.isfinite(force[a + ts:b - te]).sum()) if ts < n - te else 0
        if good < settings.min_samples:
            dropped.append(f"{t[a]:.3f}-{t[b - 1]:.3f} s at {level_pwm:g} us: {good} samples "
                           f"left after trimming (need {settings.min_samples})")
            continue
        kept.append((i, a + ts, b - te, level_pwm, direction))
    if not kept:
        raise ThrustFitError(source, "every PWM plateau is too short after trimming the step "
                                     "transients; hold each level longer or set --trim")
    deviations = []
    stats = []
    for i, s, e, level_pwm, direction in kept:
        a, b, _ = runs[i]
        w = force[s:e]
        v = w[np.isfinite(w)]
        mean = float(v.mean())
        std = float(v.std(ddof=1)) if v.size > 1 else 0.0
        deviations.append(w - mean)
        stats.append((i, level_pwm, direction, float(t[a]), float(t[b - 1]), float(t[s]),
                      float(t[e - 1]), mean, std, int(v.size)))
    if settings.tau_samples is not None:
        tau, estimated = float(settings.tau_samples), False
    else:
        tau, estimated = integrated_autocorrelation(deviations), True
    variances = np.array([st[8] ** 2 for st in stats])
    if settings.se_model == "pooled":
        variances = variance_model(np.array([st[7] for st in stats]), variances)
    plateaus = []
    for (i, level_pwm, direction, t_step, t_stop, t0, t1, mean, std, count), var in zip(
            stats, variances, strict=True):
        # var(mean) = sigma^2 tau / N and E[s^2] = sigma^2 (1 - tau / N)
        se = math.sqrt(var * tau / (count - tau)) if count > 2 * tau else math.sqrt(var)
        plateaus.append(Plateau(index=i, pwm=level_pwm, direction=direction, t_step=t_step,
                                t_stop=t_stop, t_start=t0, t_end=t1, mean=mean, std=std,
                                se=se, samples=count, n_eff=count / tau))
    return PlateauSet(tuple(plateaus), tau, estimated, fs, tuple(dropped))


def group_levels(plateaus: tuple[Plateau, ...], tol_us: float = 2.0) -> list[Level]:
    """Plateaus at the same PWM (within tol_us) combined by inverse-variance weighting."""
    out: list[Level] = []
    for group in _groups(plateaus, tol_us):
        w = np.array([1.0 / max(p.se, 1e-300) ** 2 for p in group])
        mean = float(np.sum(w * [p.mean for p in group]) / np.sum(w))
        out.append(Level(pwm=float(np.mean([p.pwm for p in group])), mean=mean,
                         se=float(1.0 / math.sqrt(np.sum(w))), plateaus=len(group),
                         samples=sum(p.samples for p in group)))
    return out


def hysteresis(plateaus: tuple[Plateau, ...], tol_us: float = 2.0) -> list[Hysteresis]:
    """Down- minus up-approach force at every level visited from both sides."""
    out = []
    for group in _groups(plateaus, tol_us):
        up = [p for p in group if p.direction == "up"]
        down = [p for p in group if p.direction == "down"]
        if not up or not down:
            continue
        mu, su = _combine(up)
        md, sd = _combine(down)
        out.append(Hysteresis(pwm=float(np.mean([p.pwm for p in group])), up=mu, down=md,
                              difference=md - mu, se=math.hypot(su, sd)))
    return out


def _combine(ps: list[Plateau]) -> tuple[float, float]:
    w = np.array([1.0 / max(p.se, 1e-300) ** 2 for p in ps])
    return (float(np.sum(w * [p.mean for p in ps]) / np.sum(w)),
            float(1.0 / math.sqrt(np.sum(w))))


def _groups(plateaus: tuple[Plateau, ...], tol_us: float) -> list[list[Plateau]]:
    groups: list[list[Plateau]] = []
    for p in sorted(plateaus, key=lambda p: p.pwm):
        if groups and p.pwm - groups[-1][0].pwm <= tol_us:
            groups[-1].append(p)
        else:
            groups.append([p])
    return groups


@dataclass(frozen=True)
class TareReference:
    """The no-thrust segment a load-cell log was tared on: the fit's zero reference.

    Attributes:
        t_start: first tare sample, s.
        t_end: last tare sample, s.
        samples: raw samples averaged into the tare.
        se_n: standard error of the tare (the mean subtracted from every sample), N.
        plateaus: indices of the plateaus whose kept window overlaps the tare segment
            (their means observe the offset; the tare is then not added as well).
        noise_plateau: index of the plateau whose noise gave ``se_n``.
        method: how ``se_n`` was found.
    """

    t_start: float
    t_end: float
    samples: int
    se_n: float
    plateaus: tuple[int, ...]
    noise_plateau: int
    method: str


def tare_reference(plateaus: PlateauSet, metadata: Mapping[str, Any] | None
                   ) -> TareReference | None:
    """The tare of a load-cell record (``metadata["tare"]``, written by the ingest stage)
    as the fit's zero reference; None when no tare is recorded.

    The tare is the plain mean of the N_t raw samples of the no-thrust segment, so
    se_t^2 = sigma_lr^2 / N_t with sigma_lr^2 the long-run (zero-frequency) variance of the
    zero-thrust noise. The filter has unit gain at zero frequency, so sigma_lr^2 is the same
    before and after it, and a plateau's se_p^2 = s^2 tau / (N_p - tau) estimates
    sigma_lr^2 / N_p: se_t = se_p sqrt(N_p / N_t), p the plateau of the smallest |force|
    (its noise is the nearest to the no-thrust noise; a + b f^2 of the variance model).
    """
    tare = metadata.get("tare") if isinstance(metadata, Mapping) else None
    if not isinstance(tare, Mapping) or not plateaus.plateaus:
        return None
    try:
        t0, t1 = float(tare["t_start"]), float(tare["t_end"])
        count = int(tare.get("samples") or round((t1 - t0) * plateaus.sample_rate_hz) + 1)
    except (KeyError, TypeError, ValueError):
        return None
    if not (math.isfinite(t0) and math.isfinite(t1)) or count < 1:
        return None
    inside = tuple(p.index for p in plateaus.plateaus if p.t_start <= t1 and p.t_end >= t0)
    ref = min(plateaus.plateaus, key=lambda p: abs(p.mean))
    se = ref.se * math.sqrt(ref.samples / count)
    return TareReference(t_start=t0, t_end=t1, samples=count, se_n=float(se), plateaus=inside,
                         noise_plateau=ref.index,
                         method="se_p sqrt(N_p / N_tare), p the plateau of the smallest |force|")
