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
(the rig's component treated as known), Student's t with the fit's dof = points -
parameters when they come from the fit's own scatter (:func:`scatter_sd`).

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
        residual: mean minus the curve refitted with weights 1/sd^2, N.
        se: its own standard error, N.
        sd: its total standard deviation sqrt(se^2 + tau^2), N.
        leverage: h_ii of that fit.
        z: studentized residual r / (sd sqrt(1 - h)).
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
        scatter: curve -> (a, b) of the fallback component tau^2 = a + b f^2 (N^2, 1), or
            empty when the standard deviations were given.
    """

    alpha: float
    plateaus: tuple[PlateauResidual, ...]
    thresholds: dict[str, float]
    reference: str
    sd_source: str
    scatter: dict[str, tuple[float, float]]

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
    """(residuals y - A x, leverages h_ii, fitted A x) of min sum ((y - A x) / sd)^2."""
    a = np.asarray(design, dtype=float)
    w = 1.0 / np.asarray(sd, dtype=float)
    aw = a * w[:, None]
    scale = np.linalg.norm(aw, axis=0)
    scale[scale == 0] = 1.0
    q, r = np.linalg.qr(aw / scale)
    x = np.linalg.solve(r, q.T @ (y * w)) / scale
    fitted = a @ x
    return y - fitted, np.sum(q * q, axis=1), fitted


def bonferroni_threshold(m: int, alpha: float = ALPHA, dof: int | None = None) -> float:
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


def _median_level(u: np.ndarray, se2: np.ndarray, shape: np.ndarray) -> float:
    """s with median(u / (se^2 + s shape)) = the chi-square(1) median (the MAD condition)."""
    hi = float(np.max(u / np.maximum(shape, 1e-300)))
    return _solve_level(lambda s: float(np.median(u / (se2 + s * shape))) - CHI2_1_MEDIAN, hi)


def _clipped_level(u: np.ndarray, se2: np.ndarray, shape: np.ndarray) -> float:
    """s with mean(min(u / v, c)) = E min(chi2_1, c), v = se^2 + s shape, c = :data:`CLIP`:
    a winsorized mean, nearly as efficient as the plain mean on clean data and moved by an
    outlier at most as much as by a residual at c."""
    hi = float(np.max(u / np.maximum(shape, 1e-300)))
    return _solve_level(
        lambda s: float(np.mean(np.minimum(u / (se2 + s * shape), CLIP))) - CLIPPED_MEAN, hi)


def scatter_sd(design: np.ndarray, y: np.ndarray, se: np.ndarray, tested: np.ndarray,
               iterations: int = 8) -> tuple[np.ndarray, tuple[float, float]]:
    """The total standard deviations from the fit's own scatter (fallback for the rig's
    variance component): sd_i^2 = se_i^2 + a + b f_i^2, f_i the fitted thrust.

    u_i = r_i^2 / (1 - h_ii) has expectation sd_i^2 in the fit weighted by 1/sd^2. Start:
    a constant component from the median (MAD) condition median(u_i / sd_i^2) = 0.4549
    (the chi-square(1) median), which no minority of outliers can move. Then, iterated with
    the weights 1/sd^2: the shape (a, b) >= 0 by non-negative least squares of
    min(u_i, c sd_i^2) - se_i^2 on [1, f_i^2] (relative residuals), c = 6.63 the
    chi-square(1) 0.99 quantile, and its level by the winsorized mean
    mean(min(u_i / sd_i^2, c)) = E min(chi2_1, c) = 0.9819. Only the ``tested`` rows
    (plateaus) enter; the others keep sd = se.

    Returns:
        (sd per row, N; (a, b) in N^2 and 1).
    """
    from scipy.optimize import nnls

    se2 = np.asarray(se, dtype=float) ** 2
    sd = np.sqrt(se2)
    t = np.asarray(tested, dtype=bool)
    a = b = 0.0
    for it in range(iterations):
        r, h, fitted = wls_leverage(design, y, sd)
        u = (r**2 / np.maximum(1.0 - h, 1e-12))[t]
        f2 = fitted[t] ** 2
        s2 = se2[t]
        if it == 0:
            a, b = _median_level(u, s2, np.ones_like(u)), 0.0
        else:
            cur = s2 + a + b * f2
            target = np.minimum(u, CLIP * cur) - s2
            cols = np.column_stack([np.ones_like(f2), f2]) / cur[:, None]
            (a, b), _ = nnls(cols, target / cur)
            shape = a + b * f2
            if np.all(shape <= 0):
                a = b = 0.0
            else:
                k = _clipped_level(u, s2, np.maximum(shape, 0.0))
                a, b = a * k, b * k
        new = np.sqrt(se2)
        new[t] = np.sqrt(s2 + a + b * f2)
        sd = new
    return sd, (float(a), float(b))


def _side_design(cal: Calibration, side: CurveFit) -> np.ndarray:
    opts = cal.options
    a, _ = design_matrix(side.points.pwm, opts.neutral_pwm_us, cal.deadband,
                         opts.deadband_form, QUADRATIC, opts.offset)
    return a


def outlier_test(cal: Calibration, total_sd: TotalSd | np.ndarray | None = None,
                 alpha: float = ALPHA) -> OutlierTest:
    """Test every plateau of the calibration (see the module docstring).

    Args:
        cal: the calibration; its curves' points carry the plateaus' se.
        total_sd: the per-plateau total standard deviation sqrt(se_i^2 + tau_i^2), N: an
            array aligned with ``cal.points`` (the plateaus as given to the fit), or a
            callable taking one curve's points and returning one value per point; None:
            estimated from the fit's own scatter (:func:`scatter_sd`).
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
    scatter: dict[str, tuple[float, float]] = {}
    for side in sides:
        pts = side.points
        labels = np.asarray(pts.labels)
        se = (np.asarray(pts.se, dtype=float) if pts.se is not None
              else np.zeros(len(pts)))
        tested = labels != TARE_LABEL
        design = _side_design(cal, side)
        if total_sd is None:
            if pts.se is None:  # no se at all: the unweighted scatter is the sd
                se = np.zeros(len(pts))
            sd, scatter[side.side] = scatter_sd(design, pts.force, np.maximum(se, 0.0), tested)
        elif callable(total_sd):
            sd = np.asarray(total_sd(pts), dtype=float)
        else:
            sd = np.array([by_label.get(int(lab), se[i]) for i, lab in enumerate(labels)])
        sd = np.where(tested, sd, se)  # the tare's observation: its own se
        sd = np.maximum(sd, 1e-12 * max(float(np.max(np.abs(pts.force))), 1.0))
        r, h, _ = wls_leverage(design, pts.force, sd)
        m = int(tested.sum())
        dof = len(pts) - design.shape[1]
        crit = bonferroni_threshold(m, alpha, None if total_sd is not None else max(dof, 1))
        thresholds[side.side] = crit
        z = r / (sd * np.sqrt(np.maximum(1.0 - h, 1e-12)))
        for i in np.flatnonzero(tested):
            out.append(PlateauResidual(
                index=int(labels[i]), curve=side.side, pwm=float(pts.pwm[i]),
                residual=float(r[i]), se=float(se[i]), sd=float(sd[i]),
                leverage=float(h[i]), z=float(z[i]),
                outlier=bool(math.isfinite(z[i]) and abs(z[i]) > crit)))
    given = total_sd is not None
    return OutlierTest(
        alpha=alpha, plateaus=tuple(sorted(out, key=lambda p: (p.index, p.curve))),
        thresholds=thresholds, reference="normal" if given else "student-t",
        sd_source=("the rig's plateau-to-plateau variance component, given" if given else
                   "tau^2 = a + b f^2 from the fit's own scatter: MAD start, "
                   "winsorized (clipped) squared residuals"),
        scatter=scatter)
