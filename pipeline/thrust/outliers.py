"""Outlying plateaus: a Bonferroni-corrected studentized-residual test against the curve.

A plateau mean scatters about the curve by its own standard error se_i *and* by what
changes from one plateau to the next on the rig (recirculation, a sagging battery, the
motor's state): Var(y_i) = se_i^2 + tau_i^2, tau_i^2 the rig's plateau-to-plateau variance
component. On the demo's rig the plateaus scatter 36 to 55 times their own se, so a test
against se_i alone would flag every plateau; the test here uses the total standard
deviation s_i = sqrt(se_i^2 + tau_i^2).

Test (per curve, the forward and reverse branch each on their own): the curve is refitted
by weighted least squares with weights 1/s_i^2 (the design of the calibration: eq. 34, its
deadband and offset), h_ii is the leverage of plateau i in that fit, and

    z_i = r_i / (s_i sqrt(1 - h_ii))

is its studentized residual (with s_i known, the leave-one-out and the internal forms
coincide: r_i / (1 - h_ii) has variance s_i^2 / (1 - h_ii)). A plateau is an outlier when
|z_i| exceeds the two-sided Bonferroni threshold q(1 - alpha / (2 m)) over the m plateaus
tested, so that a clean log flags any plateau with probability at most alpha = 0.05
(:data:`ALPHA`). q is the normal quantile when the total standard deviations are given
(the rig's component treated as known). When they come from the fit's own scatter
(:func:`scatter_sd`, the fallback), z_i is the externally studentized (leave-one-out)
residual of :func:`deleted_z` and q is Student's t with dof = the plateaus informing the
scatter - 1 - parameters (:func:`_dof`).

Several outliers (stepwise, as Rosner's generalized ESD): the plateau of largest |z| above
the threshold is flagged and the rest tested again without it, until none exceeds it (m
stays the number of plateaus tested at first). A single pass also flags the neighbours a
far outlier pulls the curve towards (a plateau at zero thrust has the smallest sd of all):
with one plateau 7 sd high at 1520 us, a single pass flagged a second plateau in 29 of 100
generated logs, the stepwise test in 4 (the 5 % it allows).

The tare's observation of the offset (a point of the fit, no plateau) keeps its own se and
is neither tested nor counted in m.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline.thrust.fit import QUADRATIC, TARE_LABEL, Calibration, CurveFit, design_matrix
from pipeline.thrust.points import ThrustPoints

FORMS = ("constant", "proportional")  #: the fallback's forms of tau^2 g_i (as the rig's REML)
ALPHA = 0.05  #: family-wise false-alarm probability of the test over all plateaus of a curve
CHI2_1_MEDIAN = 0.45493642311957283  #: median of chi-square with 1 dof (the MAD condition)
CLIP = 6.6348966010212145  #: chi-square(1) 0.99 quantile: squared residuals clipped here
CLIPPED_MEAN = 0.9818573063891706  #: E min(chi2_1, CLIP) = P(chi2_3 <= c) + c P(chi2_1 > c)

#: per-point total standard deviation, N, for the points of one curve (given the points)
TotalSd = Callable[[ThrustPoints], np.ndarray]


@dataclass(frozen=True)
class PlateauResidual:
    """One plateau against the curve.

    Attributes:
        index: the plateau's index (its label among the fit points).
        curve: ``"both"``, ``"forward"`` or ``"reverse"``.
        pwm: its command.
        residual: mean minus the curve refitted with weights 1/sd^2 (all plateaus), N.
        se: its own standard error, N.
        sd: its total standard deviation sqrt(se^2 + tau^2), N (from the scatter: the
            component estimated without this plateau).
        leverage: h_ii of that fit.
        z: studentized residual r / (sd sqrt(1 - h)) (from the scatter: leave-one-out,
            :func:`deleted_z`).
        threshold: the |z| threshold of the pass that tested it.
        outlier: |z| above the threshold.
    """

    index: int
    curve: str
    pwm: float
    residual: float
    se: float
    sd: float
    leverage: float
    z: float
    threshold: float
    outlier: bool


@dataclass(frozen=True)
class OutlierTest:
    """The test of every plateau of a calibration.

    Attributes:
        alpha: family-wise level per curve.
        plateaus: every plateau tested, in label order (a plateau in the deadband of two
            separate curves appears once per curve).
        thresholds: curve -> the |z| threshold used.
        reference: ``"normal"`` (total sd given) or ``"student-t"`` (from the scatter).
        sd_source: where the total standard deviations came from.
        scatter: curve -> (form, tau^2) of the fallback component tau^2 g_i (tau^2 in N^2
            for ``"constant"``, 1 for ``"proportional"``), or empty when the standard
            deviations were given.
    """

    alpha: float
    plateaus: tuple[PlateauResidual, ...]
    thresholds: dict[str, float]
    reference: str
    sd_source: str
    scatter: dict[str, tuple[str, float]]

    @property
    def flagged(self) -> tuple[int, ...]:
        """Indices of the plateaus flagged on any curve."""
        return tuple(sorted({p.index for p in self.plateaus if p.outlier}))

    def method(self) -> str:
        """The test in one sentence (for the document and the page)."""
        return (f"studentized residual z = r / (sd sqrt(1 - h)) of each plateau against the "
                f"curve refitted with weights 1/sd^2, sd = sqrt(se^2 + tau^2) ({self.sd_source});"
                f" outlier when |z| exceeds the two-sided Bonferroni threshold "
                f"q(1 - {self.alpha:g} / (2 m)) over the m plateaus of the curve "
                f"({self.reference} quantile)")


def wls_leverage(design: np.ndarray, y: np.ndarray, sd: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(residuals y - A x, leverages h_ii, x) of min sum ((y - A x) / sd)^2."""
    a = np.asarray(design, dtype=float)
    w = 1.0 / np.asarray(sd, dtype=float)
    aw = a * w[:, None]
    scale = np.linalg.norm(aw, axis=0)
    scale[scale == 0] = 1.0
    q, r = np.linalg.qr(aw / scale)
    x = np.linalg.solve(r, q.T @ (y * w)) / scale
    return y - a @ x, np.sum(q * q, axis=1), x


def bonferroni_threshold(m: int, alpha: float = ALPHA, dof: float | None = None) -> float:
    """|z| threshold q(1 - alpha / (2 m)): normal (dof None) or Student's t with dof."""
    from scipy import stats

    p = 1.0 - alpha / (2.0 * max(m, 1))
    return float(stats.norm.ppf(p) if dof is None else stats.t.ppf(p, dof))


def _solve_level(excess: Callable[[float], float], hi: float) -> float:
    """The s >= 0 where the non-increasing ``excess`` crosses 0 (0 when it starts <= 0)."""
    if excess(0.0) <= 0:
        return 0.0
    hi = max(hi, 1e-300)
    while excess(hi) > 0:
        hi *= 4.0
    from scipy.optimize import brentq

    return float(brentq(excess, 0.0, hi, xtol=1e-14 * hi, rtol=1e-12))


def _upper(u: np.ndarray, shape: np.ndarray) -> float | None:
    """A starting upper bound of the level s (None: no row has a positive shape)."""
    pos = shape > 1e-12 * float(np.max(shape, initial=0.0))
    if not np.any(pos):
        return None
    return float(np.max(u[pos] / shape[pos]))


def _median_level(u: np.ndarray, se2: np.ndarray, shape: np.ndarray) -> float:
    """s with median(u / (se^2 + s shape)) = the chi-square(1) median (the MAD condition)."""
    hi = _upper(u, shape)
    if hi is None:
        return 0.0
    return _solve_level(lambda s: float(np.median(u / (se2 + s * shape))) - CHI2_1_MEDIAN, hi)


def _clipped_level(u: np.ndarray, se2: np.ndarray, shape: np.ndarray) -> float:
    """s with mean(min(u / v, c)) = E min(chi2_1, c), v = se^2 + s shape, c = :data:`CLIP`:
    a winsorized mean, nearly as efficient as the plain mean on clean data and moved by an
    outlier at most as much as by a residual at c."""
    hi = _upper(u, shape)
    if hi is None:
        return 0.0
    return _solve_level(
        lambda s: float(np.mean(np.minimum(u / (se2 + s * shape), CLIP))) - CLIPPED_MEAN, hi)


def _shape(form: str, curve: np.ndarray) -> np.ndarray:
    """g_i of the component tau^2 g_i: 1 (constant) or f_i^2 (proportional)."""
    return np.ones_like(curve) if form == "constant" else curve**2


def scatter_sd(design: np.ndarray, y: np.ndarray, se: np.ndarray, tested: np.ndarray,
               form: str, curve_columns: int = 2, iterations: int = 5,
               start: float | None = None) -> tuple[np.ndarray, float, float]:
    """The total standard deviations from the fit's own scatter (the fallback for the
    rig's variance component): sd_i^2 = se_i^2 + tau^2 g_i, g_i = 1 (``"constant"``) or
    f_i^2 (``"proportional"``, f_i the fitted curve without the offset, the first
    ``curve_columns`` columns of the design).

    u_i = r_i^2 / (1 - h_ii) has expectation sd_i^2 in the fit weighted by 1/sd^2. tau^2
    starts from the median (MAD) condition median(u_i / sd_i^2) = 0.4549 (the chi-square(1)
    median), which a minority of outliers cannot move, and is then refined, iterating the
    weights 1/sd^2, by the winsorized mean mean(min(u_i / sd_i^2, c)) = E min(chi2_1, c) =
    0.9819, c = 6.63 the chi-square(1) 0.99 quantile (nearly the plain mean's efficiency,
    an outlier counting at most c). Only the ``tested`` rows (plateaus) enter; the others
    keep sd = se. ``start``: a tau^2 to start from instead (the winsorized steps only).

    Returns:
        (sd per row, N; tau^2; the clipped log-likelihood
        -1/2 sum(log sd_i^2 + min(u_i / sd_i^2, c)) that compares the forms).
    """
    se2 = np.asarray(se, dtype=float) ** 2
    t = np.asarray(tested, dtype=bool)
    a = np.asarray(design, dtype=float)
    floor = 1e-24 * max(float(np.max(y * y)), 1.0)
    sd = np.sqrt(np.maximum(se2, floor))
    tau2 = 0.0
    if start is not None:
        tau2 = start
        r, h, x = wls_leverage(a, y, sd)
        sd[t] = np.sqrt(np.maximum(se2[t] + tau2 * _shape(form, a[:, :curve_columns]
                                                           @ x[:curve_columns])[t], floor))
    for it in range(iterations + 1):
        r, h, x = wls_leverage(a, y, sd)
        u = (r**2 / np.maximum(1.0 - h, 1e-12))[t]
        g = _shape(form, a[:, :curve_columns] @ x[:curve_columns])[t]
        if it == iterations:
            break
        level = _median_level if it == 0 and start is None else _clipped_level
        tau2 = level(u, se2[t], g)
        sd = np.sqrt(np.maximum(se2, floor))
        sd[t] = np.sqrt(np.maximum(se2[t] + tau2 * g, floor))
    v = sd[t] ** 2
    loglik = -0.5 * float(np.sum(np.log(v) + np.minimum(u / v, CLIP)))
    return sd, tau2, loglik


def choose_form(design: np.ndarray, y: np.ndarray, se: np.ndarray, tested: np.ndarray,
                curve_columns: int = 2) -> tuple[str, np.ndarray, float]:
    """The fallback's form of larger clipped log-likelihood (one parameter each, so no
    penalty decides): (form, sd, tau^2)."""
    best = None
    for form in FORMS:
        sd, tau2, loglik = scatter_sd(design, y, se, tested, form, curve_columns)
        if best is None or loglik > best[3]:
            best = (form, sd, tau2, loglik)
    assert best is not None
    return best[0], best[1], best[2]


def deleted_z(design: np.ndarray, y: np.ndarray, se: np.ndarray, tested: np.ndarray,
              form: str, curve_columns: int = 2, start: float | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
    """Leave-one-out z of each tested row when the sd come from the scatter: without row
    i, tau^2 by :func:`scatter_sd` (the given form) and the curve x_(i) by weights
    1/sd^2; then z_i = (y_i - A_i x_(i)) / sqrt(sd_i^2 + A_i Cov(x_(i)) A_i^T), sd_i^2 =
    se_i^2 + tau^2 g_i. An outlier thus inflates neither the scatter it is measured against
    nor the curve. ``start``: tau^2 of all rows, where each fit without a row starts (two
    winsorized steps from there).

    Returns:
        (z, sd_i) per row (NaN for the rows not tested).
    """
    a = np.asarray(design, dtype=float)
    se = np.asarray(se, dtype=float)
    z = np.full(len(y), np.nan)
    sds = np.full(len(y), np.nan)
    for i in np.flatnonzero(tested):
        keep = np.arange(len(y)) != i
        sd, tau2, _ = scatter_sd(a[keep], y[keep], se[keep], tested[keep], form, curve_columns,
                                 *((2, start) if start is not None else ()))
        w = 1.0 / sd
        q, r = np.linalg.qr(a[keep] * w[:, None])
        x = np.linalg.solve(r, q.T @ (y[keep] * w))
        row = np.linalg.solve(r.T, a[i])  # Cov(x) = (R^T R)^-1: row^T row = a C a^T
        g = _shape(form, np.array([a[i, :curve_columns] @ x[:curve_columns]]))[0]
        sds[i] = math.sqrt(se[i] ** 2 + tau2 * g)
        z[i] = (y[i] - float(a[i] @ x)) / math.sqrt(sds[i] ** 2 + float(row @ row))
    return z, sds


def _dof(sd: np.ndarray, se: np.ndarray, tested: np.ndarray, params: int) -> float:
    """Degrees of freedom of the scatter behind a leave-one-out z: each plateau informs
    tau^2 by its share (tau^2 g_i / sd_i^2)^2 (1 where the rig's spread dominates, 0 where
    its own se does, as a plateau at zero thrust in the proportional form), less the
    parameters and the plateau left out; at least 1."""
    share = np.clip(1.0 - (se[tested] / sd[tested]) ** 2, 0.0, 1.0) ** 2
    return max(float(np.sum(share)) - params - 1.0, 1.0)


def _side_design(cal: Calibration, side: CurveFit) -> np.ndarray:
    opts = cal.options
    a, _ = design_matrix(side.points.pwm, opts.neutral_pwm_us, cal.deadband,
                         opts.deadband_form, QUADRATIC, opts.offset)
    return a


def _pass(design: np.ndarray, y: np.ndarray, se: np.ndarray, tested: np.ndarray,
          given: np.ndarray | None, m: int, alpha: float
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float,
                     tuple[str, float] | None]:
    """One pass of the test on the rows of a fit: (r, sd, h, z, threshold, the fallback's
    (form, tau^2) or None when the sd are given)."""
    if given is None:
        form, sd, tau2 = choose_form(design, y, se, tested)
    else:
        sd = given
    sd = np.where(tested, sd, se)  # the tare's observation: its own se
    sd = np.maximum(sd, 1e-12 * max(float(np.max(np.abs(y))), 1.0))
    r, h, _ = wls_leverage(design, y, sd)
    if given is None:  # leave-one-out: one point and its dof fewer
        z, sd_i = deleted_z(design, y, se, tested, form, start=tau2)
        sd = np.where(tested, sd_i, sd)
        return r, sd, h, z, bonferroni_threshold(m, alpha, _dof(sd, se, tested,
                                                                design.shape[1])), (form, tau2)
    z = r / (sd * np.sqrt(np.maximum(1.0 - h, 1e-12)))
    return r, sd, h, z, bonferroni_threshold(m, alpha), None


def outlier_test(cal: Calibration, total_sd: TotalSd | np.ndarray | None = None,
                 alpha: float = ALPHA) -> OutlierTest:
    """Test every plateau of the calibration (see the module docstring).

    Args:
        cal: the calibration; its curves' points carry the plateaus' se.
        total_sd: the per-plateau total standard deviation sqrt(se_i^2 + tau_i^2), N (the
            rig's variance component goes in here): an array aligned with ``cal.points``
            (the plateaus as given to the fit, labels = plateau indices), or a callable
            taking one curve's points (``side.points``: the tare's observation, label
            :data:`~pipeline.thrust.fit.TARE_LABEL`, among them; its value is replaced by
            its own se) and returning one value per point; None: estimated from the fit's
            own scatter (:func:`scatter_sd`, the fallback).
        alpha: family-wise level per curve.
    """
    sides = [cal.forward] + ([cal.reverse] if cal.reverse is not None else [])
    by_label: dict[int, float] = {}
    if total_sd is not None and not callable(total_sd):
        values = np.asarray(total_sd, dtype=float)
        if values.shape != (len(cal.points),):
            raise ValueError(f"total_sd has {values.size} values for {len(cal.points)} points")
        by_label = {int(lab): float(v) for lab, v in zip(cal.points.labels, values,
                                                         strict=True)}
    out: list[PlateauResidual] = []
    thresholds: dict[str, float] = {}
    scatter: dict[str, tuple[str, float]] = {}
    for side in sides:
        pts = side.points
        labels = np.asarray(pts.labels)
        se = (np.maximum(np.asarray(pts.se, dtype=float), 0.0) if pts.se is not None
              else np.zeros(len(pts)))
        tested = labels != TARE_LABEL
        design = _side_design(cal, side)
        given = None
        if callable(total_sd):
            given = np.asarray(total_sd(pts), dtype=float)
        elif total_sd is not None:
            given = np.array([by_label.get(int(lab), se[i]) for i, lab in enumerate(labels)])
        m = int(tested.sum())
        rows = np.ones(len(pts), dtype=bool)  # in the fit of this pass
        found: dict[int, tuple[float, ...]] = {}  # row -> (r, sd, h, z, threshold)
        while True:
            r, sd, h, z, crit, fallback = _pass(design[rows], pts.force[rows], se[rows],
                                                tested[rows], given if given is None
                                                else given[rows], m, alpha)
            idx = np.flatnonzero(rows)
            last = {int(i): (r[k], sd[k], h[k], z[k], crit) for k, i in enumerate(idx)}
            if fallback is not None and not found:
                scatter[side.side] = fallback
            cand = [k for k, i in enumerate(idx) if tested[i] and math.isfinite(z[k])]
            worst = max(cand, key=lambda k: abs(z[k]), default=None)
            # flag the worst and test the rest without it (no room left: stop)
            if worst is None or abs(z[worst]) <= crit or rows.sum() - 1 <= design.shape[1] + 1:
                break
            found[int(idx[worst])] = last[int(idx[worst])]
            rows[idx[worst]] = False
        thresholds[side.side] = crit
        for i in np.flatnonzero(tested):
            ri, sdi, hi, zi, ci = found.get(int(i)) or last[int(i)]
            out.append(PlateauResidual(
                index=int(labels[i]), curve=side.side, pwm=float(pts.pwm[i]),
                residual=float(ri), se=float(se[i]), sd=float(sdi), leverage=float(hi),
                z=float(zi), threshold=float(ci), outlier=int(i) in found))
    sd_given = total_sd is not None
    return OutlierTest(
        alpha=alpha, plateaus=tuple(sorted(out, key=lambda p: (p.index, p.curve))),
        thresholds=thresholds, reference="normal" if sd_given else "student-t",
        sd_source=("the rig's plateau-to-plateau variance component, given" if sd_given else
                   "tau^2 g_i from the fit's own scatter, g = 1 or f^2 (the form of larger "
                   "clipped likelihood), tau^2 by the MAD then a winsorized mean of the "
                   "squared residuals, each plateau's z leave-one-out"),
        scatter=scatter)
