"""Weighted least-squares fits of the thrust curve (paper eq. 34) and the classic law.

Model (eq. 34, with an optional deadband d around neutral):

    m = sign(n) max(|n| - d, 0),   n = PWM - neutral           ("shifted" deadband form)
    f = K_L m + K_Q |m| m  (+ b)

i.e. outside the deadband, n is measured from the deadband edge; inside it the thrust is
zero. The "zeroed" form keeps m = n outside and zero inside; on BlueRobotics' T200 data
(16 V, 1500-1700 us, d = 28 us) the shifted form fits with RMSE 0.099 N against 0.331 N
for the zeroed form, so it is the default. The classic propeller law (eq. 33 with rps
proportional to PWM) is f = K |m| m (+ b). ``b`` is an optional nuisance offset (the
residual tare of a load-cell log, common to all plateaus); it is reported, never part
of the thruster's curve. A tare error shifts every plateau alike, so the plateau errors
are correlated; without b the 95 % intervals covered the truth in only 80-88 % of the
generated logs' trials, with b in 95-96 %.

Uncertainty: weighted fits carry the rig's plateau-to-plateau variance component beside
each plateau's own standard error (:mod:`pipeline.thrust.variance`: var_i = se_i^2 + tau^2
or se_i^2 + (tau f_i)^2, tau by REML, GLS with the Kenward-Roger covariance, Student's t on
Satterthwaite's df). Before, the covariance was scaled by the reduced chi-square; but a
spread that grows with the force is no constant factor: on 400 generated logs whose
plateaus sit off the curve by 1 + N(0, 3 %), K_Q's 95 % interval covered the truth in 87 %.
Unweighted fits (tables of points without standard errors) keep the scaling: with no
sensor noise the residual variance is all there is. ``FitOptions.holdout_pwm_us`` leaves
a level out of the fit and predicts it (:func:`prediction`).

Tare: a load-cell log is tared by subtracting the mean of its no-thrust
segment, T_hat = T + e_t, from every sample. A plateau mean is then
y_i = f(n_i) + e_i - e_t, with e_i its own error (var s_i^2, the autocorrelation-corrected
se of :mod:`pipeline.thrust.plateaus`) and e_t the tare's error, shared by every plateau:
Cov(y) = D + s_t^2 1 1^T. Two exact ways to fit that, and how they are used here:

1. The offset as the tare's error: b = -e_t is a parameter, y_i = f(n_i) + b + e_i with
   independent e_i. The estimate's error (A^T W A)^-1 A^T W e depends on the e_i only,
   whatever b is, so its covariance (A^T W A)^-1 is exact: the shared error is not
   "ignored", it is b. The information about b comes from the zero-force plateaus: a
   plateau at neutral has y_0 = b + e_0. Its error is its own e_0 (var s_0^2), *not*
   e_0 - e_t, and is independent of the other plateaus' e_i (disjoint windows, more than
   the filter's length apart), even when its window lies inside the tare segment and e_0
   is nearly e_t: e_t is in b, not in the residual. So the tare plateau as a zero-force
   point of variance s_0^2 beside a fitted offset is correct, and is not the tare counted
   twice. (Its tared mean scatters far less than s_0, by sqrt(s_0^2 - s_t^2), because it
   nearly equals the tare; that is the scatter of y_0 about 0, not about b.)
2. The tare as an observation of b: 0 = b + e_t, a point at neutral with force 0 and
   variance s_t^2 (equivalently, GLS without b and Cov = D + s_t^2 1 1^T: for
   V = D + c 1 1^T, eliminating b gives the same K_L, K_Q and covariance). It adds what
   the tare knows about b, and is the zero reference when no plateau lies at neutral
   (a tare shorter than a plateau, a range cut). It must not be added beside a plateau
   that overlaps the tare segment: both would be means of the same samples, two
   observations of b with correlated errors counted as independent.

So :func:`fit_calibration` with a :class:`~pipeline.thrust.plateaus.TareReference` fits b
(the default for logs) and adds the tare as observation 2 only when no fitted plateau
overlaps the tare segment (``Calibration.tare.role``: ``"plateau"`` or
``"observation"``). Without b (``offset = False``, role ``"shared"``) the plateaus
overlapping the tare are left out (their tared mean is the tare minus itself, ~0 by
construction, not a measurement of zero thrust) and the others are fitted by GLS with
D + s_t^2 1 1^T. Before, such a fit took the tare as exact and the tare plateau as an
independent zero point: its intervals covered in 65.5 % (K_L) and 81.3 % (K_Q) of the
benchmark's 600 logs (95.2 / 95.0 % now).
s_t^2 = sigma_lr^2 / N_t (the tare is a plain mean of N_t raw samples; the filter keeps
the long-run variance sigma_lr^2), from the plateau se's noise model like the plateaus'
own se (it carries no rig component: the tare is no plateau of the staircase), and it
adds one point and one degree of freedom.

Measured before the variance component (the numbers below are of the chi2-scaled fit;
benchmarks/bench_thrust_coverage.py, 600 logs of six shapes from
tests/thrust/tare_synth.py; benchmarks/README.md): with b fitted the coverage of the 95 %
intervals was 95.5 / 95.2 % (K_L / K_Q) before this change and is 95.2 / 95.2 % after; the
tare-first shape alone drew 91 / 92 % of 100 logs (92.5 / 94 % of seeds 0-199, where the
oracle fit with the true plateau variances and the normal quantile had 94 / 94.5 % on the
same logs), the same structure with other seeds (drift, partial tare, down staircase)
95-97 %: the low tare-first figures are draws, not the
covariance (binomial sd 2.2 % at 100 logs). The
plateau se of :mod:`pipeline.thrust.plateaus` is 0.96 +- 0.11 of the true one (batch means
of 10 batches: 0.78, biased low by the filter's correlation), and chi2_red averages
0.9-1.1, so the chi2 / dof scaling does not double the variance. What changes: a short tare
(no plateau) now observes b, K_L's interval 12 % narrower at 94-96 % coverage, and the fit
without b covers 95.2 / 95.0 % instead of 65.5 / 81.3 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from pipeline.core.errors import ThrustFitError
from pipeline.core.manifest import fit_value_problems
from pipeline.thrust.plateaus import TareReference
from pipeline.thrust.points import ThrustPoints

if TYPE_CHECKING:  # scipy at run time only where the variance model is fitted
    from pipeline.thrust.variance import VarianceModel

QUADRATIC = "K_L n + K_Q |n| n"
CLASSIC = "K |n| n"
TARE_LABEL = -1  #: the label of the tare's observation of the offset among the fit points
HOLDOUT_TOLERANCE = 2.0  #: a plateau within this of holdout_pwm_us is held out (command unit)


@dataclass(frozen=True)
class FitOptions:
    """How to fit.

    Attributes:
        neutral_pwm_us: PWM of zero thrust, us.
        pwm_range_us: (lo, hi) PWM window of the points fitted, us (None: all).
        reverse: ``"joint"`` (one curve for both directions), ``"separate"`` (n >= 0 and
            n <= 0 as two curves; points inside the deadband go into both) or ``"auto"``
            (separate when both directions have enough levels and an F-test rejects one
            common curve at ``reverse_alpha``, see :func:`reverse_test`).
        reverse_alpha: significance level of that test.
        deadband_us: half-width around neutral, us, or ``"auto"`` (estimated from the
            points' zero-force range, see :func:`estimate_deadband`).
        deadband_form: ``"shifted"`` (n from the deadband edge) or ``"zeroed"``.
        weighted: weight by 1/se^2 when the points have standard errors.
        offset: fit a nuisance offset b (the residual tare of a log).
        zero_sigma: a level counts as zero thrust when within this many standard errors
            of the neutral level (deadband estimate).
        zero_tolerance_n: ... or within this absolute tolerance, N (for charts).
        holdout_pwm_us: a PWM level left out of the fit and predicted with its 95 %
            prediction interval (the plateaus within :data:`HOLDOUT_TOLERANCE` of it), or
            None.
    """

    neutral_pwm_us: float = 1500.0
    pwm_range_us: tuple[float, float] | None = None
    reverse: str = "joint"
    reverse_alpha: float = 0.01
    deadband_us: float | str = 0.0
    deadband_form: str = "shifted"
    weighted: bool = True
    offset: bool = False
    zero_sigma: float = 3.0
    zero_tolerance_n: float = 1e-9
    holdout_pwm_us: float | None = None

    def __post_init__(self) -> None:
        shared = ("neutral_pwm_us", "pwm_range_us", "reverse", "deadband_us", "deadband_form")
        for name, message in fit_value_problems({k: getattr(self, k) for k in shared}).items():
            raise ThrustFitError(None, message, key=name)
        if not 0 < self.reverse_alpha < 1:
            raise ThrustFitError(None, f"must be in (0, 1), got {self.reverse_alpha}",
                                 key="reverse_alpha")
        if not self.zero_sigma > 0:
            raise ThrustFitError(None, f"must be > 0, got {self.zero_sigma}", key="zero_sigma")
        if self.holdout_pwm_us is not None and not math.isfinite(self.holdout_pwm_us):
            raise ThrustFitError(None, f"must be finite, got {self.holdout_pwm_us}",
                                 key="holdout_pwm_us")
        if not self.zero_tolerance_n >= 0:
            raise ThrustFitError(None, f"must be >= 0 N, got {self.zero_tolerance_n}",
                                 key="zero_tolerance_n")


@dataclass(frozen=True, eq=False)
class LinearFit:
    """A (weighted) linear least-squares fit y = A x with named parameters.

    Attributes:
        names: parameter names, in column order.
        values: estimates.
        cov: covariance of the estimates (scaled by the reduced chi-square).
        se: standard errors, sqrt(diag(cov)).
        ci95: 95 % intervals (Student's t, ``dof`` degrees of freedom), shape (p, 2).
        dof: points - parameters.
        chi2: weighted residual sum of squares (unweighted: the residual sum of squares).
        chi2_red: chi2 / dof (unweighted fits: the residual variance, N^2).
        r2: coefficient of determination (weighted when the fit is), 1 - chi2 / SST.
        rmse: root mean square of the (unweighted) residuals, N.
        aic: Akaike criterion m ln(chi2/m) + 2 (p + 1) (Gaussian errors, scale unknown).
        residuals: y - A x, N.
        weights: the weights used.
        component: the rig's variance component
            (:class:`pipeline.thrust.variance.VarianceModel`) of a weighted fit: then
            values, cov, se, ci95, chi2 and residuals are its GLS fit's (covariance not
            scaled by chi2); None for an unweighted fit.
    """

    names: tuple[str, ...]
    values: np.ndarray
    cov: np.ndarray
    se: np.ndarray
    ci95: np.ndarray
    dof: int
    chi2: float
    chi2_red: float
    r2: float
    rmse: float
    aic: float
    residuals: np.ndarray
    weights: np.ndarray
    component: VarianceModel | None = None

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def se_of(self, name: str) -> float:
        return float(self.se[self.names.index(name)])

    def ci_of(self, name: str) -> tuple[float, float]:
        lo, hi = self.ci95[self.names.index(name)]
        return float(lo), float(hi)


def weighted_lstsq(design: np.ndarray, y: np.ndarray, weights: np.ndarray,
                   names: tuple[str, ...], source: str | None = None,
                   shared_var: float = 0.0) -> LinearFit:
    """Solve min sum w (y - A x)^2 and give scaled standard errors and 95 % intervals.

    With ``shared_var`` = c > 0 the errors share one common term (the tare's error): the
    fit is generalised least squares with Cov(y) = diag(1/w) + c 1 1^T, whitened by its
    Cholesky factor L (min |L^-1 (y - A x)|^2); chi2 is r^T Cov^-1 r.

    Raises:
        ThrustFitError: when the design is rank deficient or leaves no degree of freedom.
    """
    a = np.asarray(design, dtype=float)
    m, p = a.shape
    if m <= p:
        raise ThrustFitError(source, f"{m} point(s) for {p} parameter(s); the fit needs at "
                                     f"least {p + 1} points (add PWM levels or widen --range)")
    if shared_var > 0:
        chol = np.linalg.cholesky(np.diag(1.0 / np.asarray(weights, dtype=float)) + shared_var)
        aw = np.linalg.solve(chol, a)
        yw = np.linalg.solve(chol, np.asarray(y, dtype=float))
    else:
        sw = np.sqrt(weights)
        aw = a * sw[:, None]
        yw = y * sw
    # column scaling keeps the normal matrix well conditioned (n ~ 1e2, n^2 ~ 1e4)
    scale = np.linalg.norm(aw, axis=0)
    if np.any(scale == 0):
        raise ThrustFitError(source, f"parameter {names[int(np.argmin(scale))]} is not "
                                     f"determined by these points (all its regressors are zero); "
                                     f"add points outside the deadband")
    q, r = np.linalg.qr(aw / scale)
    diag = np.abs(np.diag(r))
    if diag.min() < 1e-10 * diag.max():
        raise ThrustFitError(source, "the points cannot separate the parameters (too few "
                                     "distinct PWM levels); add levels or widen --range")
    xs = np.linalg.solve(r, q.T @ yw)
    x = xs / scale
    resid = y - a @ x
    chi2 = (float(np.sum((yw - aw @ x) ** 2)) if shared_var > 0
            else float(np.sum(weights * resid**2)))
    dof = m - p
    chi2_red = chi2 / dof
    rinv = np.linalg.inv(r)
    cov_unscaled = (rinv @ rinv.T) / np.outer(scale, scale)
    cov = cov_unscaled * chi2_red
    se = np.sqrt(np.diag(cov))
    from scipy import stats  # here, not at import: scipy.stats costs ~1 s to load

    tq = float(stats.t.ppf(0.975, dof))
    ybar = float(np.sum(weights * y) / np.sum(weights))
    sst = float(np.sum(weights * (y - ybar) ** 2))
    r2 = 1.0 - chi2 / sst if sst > 0 else float("nan")
    rmse = float(np.sqrt(np.mean(resid**2)))
    aic = m * math.log(max(chi2, 1e-300) / m) + 2 * (p + 1)
    return LinearFit(
        names=names, values=x, cov=cov, se=se, ci95=np.c_[x - tq * se, x + tq * se],
        dof=dof, chi2=chi2, chi2_red=chi2_red, r2=r2, rmse=rmse, aic=aic,
        residuals=resid, weights=np.asarray(weights, dtype=float),
    )


def effective_n(pwm: np.ndarray, neutral: float, deadband: float,
                form: str = "shifted") -> np.ndarray:
    """The regressor m of the model: n = PWM - neutral with the deadband applied, us."""
    n = np.asarray(pwm, dtype=float) - neutral
    inside = np.abs(n) <= deadband
    m = np.sign(n) * np.maximum(np.abs(n) - deadband, 0.0) if form == "shifted" else n.copy()
    return np.where(inside, 0.0, m)


def design_matrix(pwm: np.ndarray, neutral: float, deadband: float, form: str, model: str,
                  offset: bool) -> tuple[np.ndarray, tuple[str, ...]]:
    """Columns [m, |m| m] (eq. 34) or [|m| m] (classic), plus a column of ones for b."""
    m = effective_n(pwm, neutral, deadband, form)
    names: tuple[str, ...]
    if model == QUADRATIC:
        cols, names = [m, np.abs(m) * m], ("K_L", "K_Q")
    elif model == CLASSIC:
        cols, names = [np.abs(m) * m], ("K",)
    else:
        raise ThrustFitError(None, f"unknown model {model!r}", key="model")
    if offset:
        cols.append(np.ones_like(m))
        names = (*names, "offset")
    return np.column_stack(cols), names


@dataclass(frozen=True)
class DeadbandEstimate:
    """The zero-force range around neutral.

    Attributes:
        lo: lowest PWM level of the contiguous zero-force range, us.
        hi: highest PWM level of it, us.
        half_width: (hi - lo) / 2, us; the deadband used with the given neutral.
        method: how it was found.
    """

    lo: float
    hi: float
    half_width: float
    method: str


def _levels(points: ThrustPoints, tol_us: float = 0.5) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray | None]:
    """Combine points at the same PWM (within tol_us): inverse-variance mean (or plain mean)."""
    order = np.argsort(points.pwm, kind="stable")
    pwm, f = points.pwm[order], points.force[order]
    se = None if points.se is None else points.se[order]
    groups: list[list[int]] = []
    for i in range(pwm.size):
        if groups and pwm[i] - pwm[groups[-1][0]] <= tol_us:
            groups[-1].append(i)
        else:
            groups.append([i])
    lp = np.array([pwm[g].mean() for g in groups])
    if se is None:
        return lp, np.array([f[g].mean() for g in groups]), None
    lf, ls = [], []
    for g in groups:
        w = 1.0 / np.maximum(se[g], 1e-300) ** 2
        lf.append(float(np.sum(w * f[g]) / np.sum(w)))
        ls.append(float(1.0 / math.sqrt(np.sum(w))))
    return lp, np.array(lf), np.array(ls)


def estimate_deadband(points: ThrustPoints, neutral: float, zero_sigma: float = 3.0,
                      zero_tolerance_n: float = 1e-9, source: str | None = None
                      ) -> DeadbandEstimate:
    """The contiguous range of PWM levels around neutral whose thrust is zero.

    Starting at the level at neutral (within 2 us; needed as the zero reference), walk
    outwards while a level's force equals the neutral level's within
    max(zero_sigma * sqrt(se^2 + se_0^2), zero_tolerance_n). The edges are the last
    zero-force levels on each side (so the estimate is one PWM step or less inside the
    true edge).
    """
    lp, lf, ls = _levels(points)
    i0 = int(np.argmin(np.abs(lp - neutral)))
    if abs(lp[i0] - neutral) > 2.0:
        raise ThrustFitError(source, f"deadband 'auto' needs a point at neutral "
                                     f"({neutral:g} us); the nearest is at {lp[i0]:g} us; "
                                     f"give --deadband US")
    ref = lf[i0]

    def is_zero(i: int) -> bool:
        tol = zero_tolerance_n
        if ls is not None:
            tol = max(tol, zero_sigma * math.hypot(ls[i], ls[i0]))
        return bool(abs(lf[i] - ref) <= tol)

    lo = hi = i0
    while lo - 1 >= 0 and is_zero(lo - 1):
        lo -= 1
    while hi + 1 < lp.size and is_zero(hi + 1):
        hi += 1
    if lo == i0 or hi == i0:  # one-sided (e.g. forward points only): its own width
        half = max(neutral - lp[lo], lp[hi] - neutral, 0.0)
    else:
        half = (lp[hi] - lp[lo]) / 2.0
    method = (f"zero-force levels within max({zero_sigma:g} se, {zero_tolerance_n:g} N) of "
              f"the neutral level")
    return DeadbandEstimate(lo=float(lp[lo]), hi=float(lp[hi]), half_width=float(half),
                            method=method)


@dataclass(frozen=True, eq=False)
class CurveFit:
    """One branch (both directions, forward or reverse) of the calibration.

    Attributes:
        side: ``"both"``, ``"forward"`` or ``"reverse"``.
        points: the points fitted.
        quadratic: the eq. 34 fit (parameters K_L, K_Q [, offset]).
        classic: the K |n| n fit (parameters K [, offset]).
        weighted: whether weights 1/se^2 were used.
    """

    side: str
    points: ThrustPoints
    quadratic: LinearFit
    classic: LinearFit
    weighted: bool

    @property
    def preferred(self) -> str:
        """The model with the lower AIC."""
        return QUADRATIC if self.quadratic.aic <= self.classic.aic else CLASSIC


@dataclass(frozen=True)
class TareUse:
    """The tare's part in a fit (see "Tare" in the module docstring).

    Attributes:
        reference: the tare segment and its standard error.
        role: ``"plateau"`` (fitted plateaus overlapping the tare segment observe the
            offset; the tare is not added), ``"observation"`` (the tare added as the point
            offset = 0 +- se_t, label :data:`TARE_LABEL`), ``"shared"`` (no offset fitted:
            the plateaus overlapping the tare are left out, the others fitted by GLS with
            Cov = D + se_t^2 1 1^T) or ``"exact"`` (unweighted: the tare taken as exact).
        plateaus: indices of the fitted plateaus overlapping the tare segment.
    """

    reference: TareReference
    role: str
    plateaus: tuple[int, ...]


def with_tare(points: ThrustPoints, options: FitOptions, tare: TareReference | None
              ) -> tuple[ThrustPoints, TareUse | None]:
    """The fit points with the tare's observation of the offset added where it belongs."""
    if tare is None:
        return points, None
    inside = tuple(int(lab) for lab in points.labels if lab in tare.plateaus)
    if not (options.weighted and points.se is not None):
        return points, TareUse(tare, "exact", inside)
    if not options.offset:
        keep = ~np.isin(np.asarray(points.labels), np.asarray(inside, dtype=int))
        return points.select(keep), TareUse(tare, "shared", inside)
    if inside:
        return points, TareUse(tare, "plateau", inside)
    added = ThrustPoints(np.r_[points.pwm, options.neutral_pwm_us], np.r_[points.force, 0.0],
                         np.r_[points.se, tare.se_n], (*points.labels, TARE_LABEL))
    return added, TareUse(tare, "observation", ())


@dataclass(frozen=True, eq=False)
class Calibration:
    """A thruster calibration: the fitted curve(s) and how they were obtained.

    Attributes:
        options: the fit options (deadband resolved to a number in ``deadband``).
        deadband: the deadband half-width used, us.
        deadband_estimate: the estimate when ``options.deadband_us == "auto"``.
        forward: the fit of n >= 0 (or of all points when fitted as one curve).
        reverse: the fit of n <= 0 when fitted separately, else None.
        points: all points given (before the range cut).
        used: mask of the points inside the PWM range.
        reverse_test: the one-curve-or-two F-test (None when not both directions have
            enough levels).
        tare: how the tare of a load-cell log entered the fit (None: no tare known, e.g.
            a table of points); see "Tare" in the module docstring.
        holdout: the held-out level and its prediction (None: none held out).
    """

    options: FitOptions
    deadband: float
    deadband_estimate: DeadbandEstimate | None
    forward: CurveFit
    reverse: CurveFit | None
    points: ThrustPoints
    used: np.ndarray = field(repr=False)
    reverse_test: ReverseTest | None = None
    tare: TareUse | None = None
    holdout: HoldOut | None = None

    def thrust(self, pwm: np.ndarray) -> np.ndarray:
        """The fitted curve (no offset), N, at PWM commands (us)."""
        return curve_values(self.forward.quadratic, pwm, self.options.neutral_pwm_us,
                            self.deadband, self.options.deadband_form,
                            None if self.reverse is None else self.reverse.quadratic)


@dataclass(frozen=True)
class HeldOutPoint:
    """A plateau left out of the fit and predicted.

    Attributes:
        label: its point label (plateau index).
        pwm: its PWM, us (command unit).
        measured: its mean, N (offset included, as measured).
        se: its sensor standard error, N (None: unknown).
        predicted: the fit's prediction of it, N (offset included).
        half95: half-width of the 95 % prediction interval, N.
        df: the interval's Student-t degrees of freedom.
    """

    label: int
    pwm: float
    measured: float
    se: float | None
    predicted: float
    half95: float
    df: float

    @property
    def inside(self) -> bool:
        return abs(self.measured - self.predicted) <= self.half95


@dataclass(frozen=True)
class HoldOut:
    """The level held out (``FitOptions.holdout_pwm_us``) and its plateaus' predictions."""

    pwm_us: float
    points: tuple[HeldOutPoint, ...]


def prediction(fit: LinearFit, rows: np.ndarray, se_new: np.ndarray | float = 0.0,
               level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(value, half-width, df) of the prediction interval of a new point's mean at design
    rows: with the rig's component when the fit has one
    (:meth:`pipeline.thrust.variance.VarianceModel.prediction`), else (unweighted) the
    curve's variance plus the residual variance, Student's t on the fit's dof."""
    rows = np.atleast_2d(np.asarray(rows, dtype=float))
    if fit.component is not None:
        return fit.component.prediction(rows, se_new, level)
    from scipy.special import stdtrit

    var = np.einsum("ij,jk,ik->i", rows, fit.cov, rows) + fit.chi2_red
    df = np.full(rows.shape[0], float(fit.dof))
    return rows @ fit.values, stdtrit(fit.dof, 0.5 + level / 2.0) * np.sqrt(var), df


def _predict_held(cal: Calibration, level: float, held: ThrustPoints) -> HoldOut:
    opts = cal.options
    m = effective_n(held.pwm, opts.neutral_pwm_us, cal.deadband, opts.deadband_form)
    out = []
    for i in range(len(held)):
        side = cal.reverse if cal.reverse is not None and m[i] < 0 else cal.forward
        rows, _ = design_matrix(held.pwm[i:i + 1], opts.neutral_pwm_us, cal.deadband,
                                opts.deadband_form, QUADRATIC, opts.offset)
        se = None if held.se is None else float(held.se[i])
        mean, half, df = prediction(side.quadratic, rows, se or 0.0)
        out.append(HeldOutPoint(int(held.labels[i]), float(held.pwm[i]),
                                float(held.force[i]), se, float(mean[0]), float(half[0]),
                                float(df[0])))
    return HoldOut(float(level), tuple(out))


def curve_values(fit: LinearFit, pwm: np.ndarray, neutral: float, deadband: float,
                 form: str, reverse: LinearFit | None = None) -> np.ndarray:
    """Evaluate eq. 34 (without the offset) at PWM commands, N."""
    m = effective_n(pwm, neutral, deadband, form)
    kl: float | np.ndarray = fit["K_L"]
    kq: float | np.ndarray = fit["K_Q"]
    if reverse is not None:
        kl = np.where(m < 0, reverse["K_L"], kl)
        kq = np.where(m < 0, reverse["K_Q"], kq)
    result: np.ndarray = kl * m + kq * np.abs(m) * m
    return result


def _check_levels(side: str, pts: ThrustPoints, opts: FitOptions, source: str | None) -> None:
    """Eq. 34 (+ offset) needs more distinct PWM levels than parameters."""
    levels = np.unique(np.round(pts.pwm, 1))
    need = 2 + int(opts.offset) + 1
    if levels.size < need:
        where = "" if side == "both" else f" on the {side} side"
        found = ", ".join(f"{v:g}" for v in levels[:5]) or "none"
        params = "K_L, K_Q" + (" and the offset" if opts.offset else "")
        raise ThrustFitError(source, f"{len(pts)} point(s) at {levels.size} distinct PWM "
                                     f"level(s){where} ({found} us); fitting {params} needs at "
                                     f"least {need} levels: record more plateaus (or widen "
                                     f"--range)")


def _weights(pts: ThrustPoints, opts: FitOptions, source: str | None
             ) -> tuple[np.ndarray, bool]:
    """1/se^2 (se floored at 0.1 x the median se) when weighted, else ones."""
    if not (opts.weighted and pts.se is not None):
        return np.ones(len(pts)), False
    pos = pts.se[pts.se > 0]
    if pos.size == 0:
        raise ThrustFitError(source, "every point has zero standard error; fit unweighted")
    # a plateau of constant (quantised) readings has se = 0; floor it so that one point
    # cannot take infinite weight
    floor = 0.1 * float(np.median(pos))
    return 1.0 / np.maximum(pts.se, floor) ** 2, True


def with_component(fit: LinearFit, design: np.ndarray, pts: ThrustPoints, weights: np.ndarray,
                   curve_columns: int, shared_var: float) -> LinearFit:
    """The weighted fit redone with the rig's plateau-to-plateau variance component
    (:mod:`pipeline.thrust.variance`): GLS with var_i = se_i^2 + tau^2 g_i, intervals from
    Student's t on Satterthwaite's df; R^2 and AIC stay those of the weighted fit (the
    model comparison), the RMSE is of the new residuals."""
    from pipeline.thrust.variance import fit_component

    plateau = np.asarray(pts.labels) != TARE_LABEL
    comp = fit_component(design, pts.force, 1.0 / np.sqrt(weights), fit.names, plateau,
                         curve_columns, shared_var)
    chi2 = comp.chi2
    return replace(fit, values=comp.values, cov=comp.cov, se=comp.se, ci95=comp.ci95,
                   chi2=chi2, chi2_red=chi2 / fit.dof, residuals=comp.residuals,
                   rmse=float(np.sqrt(np.mean(comp.residuals ** 2))), component=comp)


def _fit_side(side: str, pts: ThrustPoints, opts: FitOptions, deadband: float,
              source: str | None, shared_var: float = 0.0) -> CurveFit:
    _check_levels(side, pts, opts, source)
    w, weighted = _weights(pts, opts, source)
    fits = {}
    for model in (QUADRATIC, CLASSIC):
        a, names = design_matrix(pts.pwm, opts.neutral_pwm_us, deadband, opts.deadband_form,
                                 model, opts.offset)
        where = f"{source} ({side} curve, {model})"
        fit = weighted_lstsq(a, pts.force, w, names, where, shared_var if weighted else 0.0)
        if weighted:
            fit = with_component(fit, a, pts, w, 2 if model == QUADRATIC else 1, shared_var)
        fits[model] = fit
    return CurveFit(side=side, points=pts, quadratic=fits[QUADRATIC], classic=fits[CLASSIC],
                    weighted=weighted)


def fit_calibration(points: ThrustPoints, options: FitOptions,
                    source: str | None = None, tare: TareReference | None = None
                    ) -> Calibration:
    """Fit eq. 34 and the classic law to the points (see the module docstring).

    ``tare``: the zero reference of a load-cell log
    (:func:`pipeline.thrust.plateaus.tare_reference`); see :func:`with_tare`.

    Raises:
        ThrustFitError: too few points or levels in the range, or an unidentifiable fit.
    """
    estimate = None
    if options.deadband_us == "auto":
        estimate = estimate_deadband(points, options.neutral_pwm_us, options.zero_sigma,
                                     options.zero_tolerance_n, source)
        deadband = estimate.half_width
    else:
        deadband = float(options.deadband_us)
    used = np.ones(len(points), dtype=bool)
    if options.pwm_range_us is not None:
        lo, hi = options.pwm_range_us
        used = (points.pwm >= lo) & (points.pwm <= hi)
    held: tuple[float, ThrustPoints] | None = None  # (level, its points)
    if options.holdout_pwm_us is not None:
        near = used & (np.abs(points.pwm - options.holdout_pwm_us) <= HOLDOUT_TOLERANCE)
        if not near.any():
            levels = ", ".join(f"{v:g}" for v in np.unique(np.round(points.pwm[used], 1)))
            raise ThrustFitError(source, f"no plateau within {HOLDOUT_TOLERANCE:g} of "
                                         f"{options.holdout_pwm_us:g} to hold out (levels: "
                                         f"{levels})", key="holdout_pwm_us")
        held = (options.holdout_pwm_us, points.select(near))
        used = used & ~near
    pts = points.select(used)
    if len(pts) == 0:
        inside = ("" if options.pwm_range_us is None else
                  f" inside --range {options.pwm_range_us[0]:g}:{options.pwm_range_us[1]:g} us")
        raise ThrustFitError(source, f"no points{inside} but the held-out level (points span "
                                     f"{points.pwm.min():g}..{points.pwm.max():g} us)"
                             if held is not None and options.pwm_range_us is None else
                             f"no points{inside} (points span "
                             f"{points.pwm.min():g}..{points.pwm.max():g} us)")
    pts, tare_use = with_tare(pts, options, tare)
    if tare_use is not None and tare_use.role == "shared":
        used &= ~np.isin(np.asarray(points.labels), np.asarray(tare_use.plateaus, dtype=int))
    shared = (tare.se_n ** 2 if tare is not None and tare_use is not None
              and tare_use.role == "shared" else 0.0)
    test = reverse_test(pts, options, deadband, source, shared)
    separate = options.reverse == "separate" or (
        options.reverse == "auto" and test is not None and test.p < options.reverse_alpha)
    if not separate:
        fwd, rev = _fit_side("both", pts, options, deadband, source, shared), None
    else:
        m = effective_n(pts.pwm, options.neutral_pwm_us, deadband, options.deadband_form)
        fwd = _fit_side("forward", pts.select(m >= 0), options, deadband, source, shared)
        rev = _fit_side("reverse", pts.select(m <= 0), options, deadband, source, shared)
    cal = Calibration(options, deadband, estimate, fwd, rev, points, used, test, tare_use)
    if held is not None:
        cal = replace(cal, holdout=_predict_held(cal, *held))
    return cal


@dataclass(frozen=True)
class ReverseTest:
    """F-test of one common curve against separate forward and reverse coefficients.

    Both models share the offset (when fitted); the separate one has K_L, K_Q for n > 0
    and for n < 0: F = ((chi2_joint - chi2_sep) / 2) / (chi2_sep / dof), p from F(2, dof).

    Attributes:
        F: the statistic.
        p: its p-value.
        dof: residual degrees of freedom of the separate model.
        chi2_joint: weighted residual sum of squares of the common curve.
        chi2_separate: ... of the separate curves.
    """

    F: float
    p: float
    dof: int
    chi2_joint: float
    chi2_separate: float


def reverse_test(pts: ThrustPoints, opts: FitOptions, deadband: float,
                 source: str | None = None, shared_var: float = 0.0) -> ReverseTest | None:
    """:class:`ReverseTest` of the points, or None when either direction has fewer than
    2 distinct levels outside the deadband (or no degree of freedom is left)."""
    m = effective_n(pts.pwm, opts.neutral_pwm_us, deadband, opts.deadband_form)
    for side in (m > 0, m < 0):
        if np.unique(np.round(pts.pwm[side], 1)).size < 2:
            return None
    w, weighted = _weights(pts, opts, source)
    shared_var = shared_var if weighted else 0.0
    ones = [np.ones_like(m)] if opts.offset else []
    joint = np.column_stack([m, np.abs(m) * m, *ones])
    mp, mn = np.maximum(m, 0.0), np.minimum(m, 0.0)
    sep = np.column_stack([mp, mp * mp, mn, -mn * mn, *ones])
    dof = len(pts) - sep.shape[1]
    if dof < 1:
        return None
    extra = ("offset",) if opts.offset else ()
    names_j = ("K_L", "K_Q", *extra)
    names_s = ("K_L_forward", "K_Q_forward", "K_L_reverse", "K_Q_reverse", *extra)
    cj = weighted_lstsq(joint, pts.force, w, names_j, source, shared_var).chi2
    cs = weighted_lstsq(sep, pts.force, w, names_s, source, shared_var).chi2
    f = ((cj - cs) / 2.0) / (cs / dof) if cs > 0 else math.inf
    from scipy import stats

    p = float(stats.f.sf(f, 2, dof)) if math.isfinite(f) else 0.0
    return ReverseTest(F=float(f), p=p, dof=dof, chi2_joint=cj, chi2_separate=cs)

