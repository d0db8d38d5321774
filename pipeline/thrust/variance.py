"""The rig's plateau-to-plateau variance component beside each plateau's sensor noise.

A plateau mean is y_i = x_i^T beta + u_i + e_i: e_i the sensor noise of its own mean
(var se_i^2, :mod:`pipeline.thrust.plateaus`) and u_i the rig's drift between plateaus
(voltage sag, temperature), var tau^2 g_i, in one of three forms:

- ``"none"``: tau = 0 (the plateaus scatter as their own noise says);
- ``"constant"``: g_i = 1 (tau in N);
- ``"proportional"``: g_i = f_i^2, f_i the fitted curve at the plateau without the offset
  (tau a fraction of the force; no rig spread at zero thrust).

Points that are not plateaus (the tare's observation of the offset) have g_i = 0. With
V(tau^2) = diag(se_i^2 + tau^2 g_i) (+ c 1 1^T when the tare's error is shared), beta is the
GLS estimate (X^T V^-1 X)^-1 X^T V^-1 y; it is *not* rescaled by a chi-square: the rig's
scatter is in V. tau^2 maximises the restricted (REML) log-likelihood

    l_R(tau^2) = -1/2 [ log|V| + log|X^T V^-1 X| + r^T V^-1 r ],  r = y - X beta(tau^2),

over tau^2 >= 0 (a grid in log tau^2 with 0, refined by bounded Brent). For the
proportional form g depends on beta: beta -> g -> tau^2 -> beta is iterated to a fixed
point. Each form's covariance is Kenward and Roger's (1997): the plug-in (X^T V^-1 X)^-1
plus the term for tau^2 being estimated, 2 W C (Q - P C P) C with W = Var(tau^2) the
inverse REML information I = 1/2 tr(P G P G) (P the REML projection, G = diag g).

The form chosen by the data: the proportional form (what voltage sag and temperature do to
a rig: they scale the force) unless the constant form's maximised l_R exceeds it by more
than :data:`CONSTANT_MARGIN` = 1 (both forms have one parameter, so this is AIC with a
margin of 2); "none" when the chosen form's REML estimate is tau^2 = 0 (the boundary).
With 8 or 9 plateaus the two forms' likelihoods often differ by less than one unit, and
the wrong form costs: on plateau sets drawn with a proportional spread of 1 and 3 % (300
per setting, spread_synth.spread_points, one level held out), the larger likelihood
(margin 0) took the constant form for 9-16 % of them and left the MC sd of K_L, K_Q over
their mean se at 1.18-1.20; margin 1: 1.06-1.12, margin 2: 1.03-1.09. On sets with a
constant spread of 0.1 and 0.3 N (150 each), margin 0 covered K_L, K_Q in 95-98 %, margin 1
in 89-95 % (sd ratios 0.97-1.07), margin 2 in 82-93 % (sd ratios up to 1.3). Averaging the
forms by Akaike weights instead made K_L's interval too wide (sd ratio 0.81). Margin 1 is
the compromise; the full-size run is benchmarks/bench_thrust_coverage.py --spread
(benchmarks/README.md). The reported
``form`` comes with its tau and its 95 % profile interval (l_R within
chi2_1(0.95) / 2 = 1.92 of its maximum, g held at the fit).

Small-sample intervals: a variance phi = l^T C l (+ tau^2 g_0 + se_0^2 for a prediction)
uses Student's t with Satterthwaite's degrees of freedom of the chosen form,
df = 2 phi^2 / ((d phi / d tau^2)^2 W), d(l^T C l)/d tau^2 = l^T C X^T V^-1 G V^-1 X C l.
When the rig dominates every point this is n - p; where the sensor noise dominates (a
spread proportional to the force leaves the low plateaus to the sensor) it grows towards
the normal quantile, which is right for "none" (the sensor se comes from a noise model of
thousands of samples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, stats

FORMS = ("none", "constant", "proportional")
DF_MAX = 1e6  #: Satterthwaite df is capped here (the normal quantile)
PROFILE_DROP = 0.5 * 3.841458820694124  #: chi2_1(0.95) / 2, the 95 % profile interval
CONSTANT_MARGIN = 1.0  #: l_R units by which the constant form must beat the proportional


def _cov(diag: np.ndarray, shared_var: float) -> np.ndarray:
    result: np.ndarray = np.diag(diag) + shared_var
    return result


def _satterthwaite(phi: np.ndarray, dphi: np.ndarray, tau2_var: float) -> np.ndarray:
    den = dphi ** 2 * tau2_var
    with np.errstate(divide="ignore", invalid="ignore"):
        df = np.where(den > 0, 2.0 * phi ** 2 / np.where(den > 0, den, 1.0), DF_MAX)
    return np.clip(df, 1.0, DF_MAX)


@dataclass(frozen=True)
class _Gls:
    beta: np.ndarray
    cov: np.ndarray
    resid: np.ndarray
    vinv: np.ndarray
    loglik: float


def _gls(x: np.ndarray, y: np.ndarray, var: np.ndarray, shared_var: float) -> _Gls:
    v = _cov(var, shared_var)
    chol = np.linalg.cholesky(v)
    xw = np.linalg.solve(chol, x)
    yw = np.linalg.solve(chol, y)
    m = xw.T @ xw
    cov = np.linalg.inv(m)
    beta = cov @ (xw.T @ yw)
    rw = yw - xw @ beta
    sign, logdet_m = np.linalg.slogdet(m)
    loglik = -0.5 * (2.0 * float(np.sum(np.log(np.diag(chol)))) + logdet_m + float(rw @ rw))
    vinv = np.linalg.inv(v)
    return _Gls(beta, cov, y - x @ beta, vinv, loglik if sign > 0 else -math.inf)


def _reml_tau2(x: np.ndarray, y: np.ndarray, s2: np.ndarray, g: np.ndarray,
               shared_var: float) -> tuple[float, float]:
    """(tau^2, maximised l_R) for a fixed shape g."""
    base = _gls(x, y, s2, shared_var)
    pos = g > 0
    if not np.any(pos):
        return 0.0, base.loglik
    top = max(float(np.max(base.resid[pos] ** 2 / g[pos])) * 10.0,
              float(np.max(s2[pos] / g[pos])) * 1e-6, 1e-300)

    def nll(log_t: float) -> float:
        return -_gls(x, y, s2 + math.exp(log_t) * g, shared_var).loglik

    grid = np.linspace(math.log(top) - 25.0, math.log(top), 26)
    values = np.array([nll(v) for v in grid])
    best = int(np.argmin(values))
    zero = -base.loglik
    if zero <= values[best] and best == 0:
        return 0.0, base.loglik
    lo, hi = grid[max(best - 1, 0)], grid[min(best + 1, grid.size - 1)]
    res = optimize.minimize_scalar(nll, bounds=(lo, hi), method="bounded",
                                   options={"xatol": 1e-6})
    cand = [(0.0, zero), (math.exp(grid[best]), values[best]), (math.exp(res.x), res.fun)]
    tau2, f = min(cand, key=lambda c: c[1])
    return tau2, -f


def _profile(x: np.ndarray, y: np.ndarray, s2: np.ndarray, g: np.ndarray, shared_var: float,
             tau2: float, loglik: float) -> tuple[float, float]:
    """95 % profile-REML interval of tau^2 (g fixed): l_R within 1.92 of its maximum."""
    if not np.any(g > 0):
        return 0.0, 0.0

    def gap(t2: float) -> float:
        return _gls(x, y, s2 + t2 * g, shared_var).loglik - (loglik - PROFILE_DROP)

    scale = max(tau2, float(np.median(s2[g > 0] / g[g > 0])))
    lo = 0.0
    if tau2 > 0 and gap(0.0) < 0:
        lo = optimize.brentq(gap, 0.0, tau2, xtol=1e-12 * scale)
    hi_b = 2.0 * scale
    for _ in range(60):
        if gap(hi_b) < 0:
            break
        hi_b *= 2.0
    else:
        return lo, math.inf
    hi = optimize.brentq(gap, tau2, hi_b, xtol=1e-12 * scale)
    return lo, hi


def _shape(form: str, curve: np.ndarray, plateau: np.ndarray) -> np.ndarray:
    if form == "none":
        return np.zeros_like(curve)
    g = curve ** 2 if form == "proportional" else np.ones_like(curve)
    return np.where(plateau, g, 0.0)


@dataclass(frozen=True, eq=False)
class FormFit:
    """The GLS fit with one form of the rig's component (see the module docstring).

    Attributes:
        form: ``"none"``, ``"constant"`` or ``"proportional"``.
        tau2: the component's variance factor (N^2 constant, a squared fraction
            proportional; 0 for none).
        tau2_ci95: its 95 % profile-REML interval.
        tau2_var: W = Var(tau^2), the inverse REML information (0 for none).
        loglik: maximised REML log-likelihood.
        aic: -2 loglik + 2 (number of variance parameters).
        values: beta, shape (p,).
        cov: Kenward-Roger covariance, shape (p, p).
        df: Satterthwaite degrees of freedom of each parameter.
        g: the variance shape of each point.
        residuals: y - X beta, N.
        design, se_points, shared_var, curve_columns: the inputs (for predictions).
    """

    form: str
    tau2: float
    tau2_ci95: tuple[float, float]
    tau2_var: float
    loglik: float
    aic: float
    values: np.ndarray
    cov: np.ndarray
    df: np.ndarray
    g: np.ndarray
    residuals: np.ndarray
    design: np.ndarray
    se_points: np.ndarray
    shared_var: float
    curve_columns: int

    @property
    def component_var(self) -> np.ndarray:
        """tau^2 g_i of each point, N^2."""
        result: np.ndarray = self.tau2 * self.g
        return result

    def _xgx(self) -> np.ndarray:
        v = _cov(self.se_points ** 2 + self.component_var, self.shared_var)
        xv = self.design.T @ np.linalg.inv(v)
        result: np.ndarray = (xv * self.g[None, :]) @ xv.T
        return result

    def predict(self, rows: np.ndarray, se_new: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(mean, variance, Satterthwaite df) of a new plateau's mean at design rows."""
        curve = rows[:, :self.curve_columns] @ self.values[:self.curve_columns]
        g0 = np.zeros_like(curve) if self.form == "none" else (
            curve ** 2 if self.form == "proportional" else np.ones_like(curve))
        lc = rows @ self.cov
        phi = np.einsum("ij,ij->i", lc, rows) + self.tau2 * g0 + se_new ** 2
        dphi = np.einsum("ij,jk,ik->i", lc, self._xgx(), lc) + g0
        return rows @ self.values, phi, _satterthwaite(phi, dphi, self.tau2_var)


def fit_form(design: np.ndarray, y: np.ndarray, se: np.ndarray, plateau: np.ndarray,
             form: str, curve_columns: int = 2, shared_var: float = 0.0,
             iterations: int = 20) -> FormFit:
    """The GLS fit with one form of the rig's component (arguments: :func:`fit_component`)."""
    x = np.asarray(design, dtype=float)
    y = np.asarray(y, dtype=float)
    s2 = np.asarray(se, dtype=float) ** 2
    plateau = np.asarray(plateau, dtype=bool)
    if form not in FORMS:
        raise ValueError(f"form must be one of {FORMS}, got {form!r}")
    fit = _gls(x, y, s2, shared_var)
    tau2, ll, g = 0.0, fit.loglik, np.zeros(y.size)
    for _ in range(iterations if form == "proportional" else 1 if form == "constant" else 0):
        g = _shape(form, x[:, :curve_columns] @ fit.beta[:curve_columns], plateau)
        tau2, ll = _reml_tau2(x, y, s2, g, shared_var)
        new = _gls(x, y, s2 + tau2 * g, shared_var)
        done = np.allclose(new.beta, fit.beta, rtol=1e-7, atol=0.0)
        fit = new
        if done:
            break
    xv = x.T @ fit.vinv
    proj = fit.vinv - xv.T @ fit.cov @ xv
    pg = proj * g[None, :]
    info = 0.5 * float(np.trace(pg @ pg))
    tau2_var = 1.0 / info if info > 0 and tau2 > 0 else 0.0
    cov = fit.cov
    xg = xv * g[None, :]
    pmat = xg @ xv.T
    if tau2_var > 0:  # Kenward-Roger: the plug-in C(tau^2) is too small by 2 W C (Q - P C P) C
        qmat = xg @ fit.vinv @ xg.T
        cov = fit.cov + 2.0 * tau2_var * fit.cov @ (qmat - pmat @ fit.cov @ pmat) @ fit.cov
    dphi = np.einsum("ij,jk,ik->i", fit.cov, pmat, fit.cov)
    df = _satterthwaite(np.diag(cov), dphi, tau2_var)
    ci = _profile(x, y, s2, g, shared_var, tau2, ll) if tau2 > 0 else (0.0, 0.0)
    k = 0 if form == "none" else 1
    return FormFit(form=form, tau2=tau2, tau2_ci95=ci, tau2_var=tau2_var, loglik=ll,
                   aic=-2.0 * ll + 2.0 * k, values=fit.beta, cov=cov, df=df, g=g,
                   residuals=fit.resid, design=x, se_points=np.sqrt(s2),
                   shared_var=shared_var, curve_columns=curve_columns)


@dataclass(frozen=True, eq=False)
class VarianceModel:
    """The curve's fit with the rig's variance component in the form the data chose.

    Attributes:
        names: parameter names, in column order.
        form: ``"none"``, ``"constant"`` or ``"proportional"`` (module docstring).
        fits: form -> :class:`FormFit` (all three, for the record and the likelihoods).
        se_points: each point's sensor standard error, N.
        plateau: True for the points that carry the rig's spread.
    """

    names: tuple[str, ...]
    form: str
    fits: dict[str, FormFit]
    se_points: np.ndarray
    plateau: np.ndarray

    @property
    def chosen(self) -> FormFit:
        return self.fits[self.form]

    @property
    def values(self) -> np.ndarray:
        return self.chosen.values

    @property
    def cov(self) -> np.ndarray:
        return self.chosen.cov

    @property
    def se(self) -> np.ndarray:
        result: np.ndarray = np.sqrt(np.diag(self.chosen.cov))
        return result

    @property
    def df(self) -> np.ndarray:
        return self.chosen.df

    @property
    def ci95(self) -> np.ndarray:
        """95 % intervals of the parameters (Student's t on ``df``), shape (p, 2)."""
        half = stats.t.ppf(0.975, self.df) * self.se
        return np.column_stack([self.values - half, self.values + half])

    @property
    def residuals(self) -> np.ndarray:
        return self.chosen.residuals

    @property
    def component_var(self) -> np.ndarray:
        """The rig's variance at each point, tau^2 g_i, N^2 (0 off the plateaus)."""
        return self.chosen.component_var

    @property
    def tau(self) -> float:
        """tau: N (constant) or a fraction of the force (proportional); 0 for none."""
        return math.sqrt(self.chosen.tau2)

    @property
    def tau_ci95(self) -> tuple[float, float]:
        """95 % profile-REML interval of tau, in the unit of ``tau``."""
        lo, hi = self.chosen.tau2_ci95
        return math.sqrt(lo), math.sqrt(hi)

    @property
    def chi2(self) -> float:
        """r^T V^-1 r (about ``dof`` when the variances are right)."""
        v = _cov(self.se_points ** 2 + self.component_var, self.chosen.shared_var)
        rw = np.linalg.solve(np.linalg.cholesky(v), self.residuals)
        return float(rw @ rw)

    @property
    def dof(self) -> int:
        return int(self.chosen.design.shape[0] - self.chosen.design.shape[1])

    @property
    def rig_share(self) -> float:
        """Mean over the plateaus of tau^2 g_i / (se_i^2 + tau^2 g_i): the share of a
        plateau's scatter that is the rig rather than the sensor (0..1)."""
        total = self.se_points ** 2 + self.component_var
        ok = self.plateau & (total > 0)
        return float(np.mean(self.component_var[ok] / total[ok])) if ok.any() else 0.0

    def prediction(self, rows: np.ndarray, se_new: np.ndarray | float = 0.0,
                   level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(value, half-width, df) of the ``level`` prediction interval of a new plateau's
        mean at design rows ``rows`` (offset column included when fitted) with sensor
        standard error ``se_new`` (N): the fit's variance + tau^2 g_0 + se_new^2."""
        rows = np.atleast_2d(np.asarray(rows, dtype=float))
        se_new = np.broadcast_to(np.asarray(se_new, dtype=float), (rows.shape[0],))
        mean, var, df = self.chosen.predict(rows, se_new)
        return mean, stats.t.ppf(0.5 + level / 2.0, df) * np.sqrt(var), df


def choose_form(fits: dict[str, FormFit]) -> str:
    """The form the data chose (module docstring): proportional unless constant is better
    by more than :data:`CONSTANT_MARGIN`; none when that form's tau^2 is 0."""
    prop, const = fits["proportional"], fits["constant"]
    form = "constant" if const.loglik > prop.loglik + CONSTANT_MARGIN else "proportional"
    return form if fits[form].tau2 > 0 else "none"


def fit_component(design: np.ndarray, y: np.ndarray, se: np.ndarray, names: tuple[str, ...],
                  plateau: np.ndarray, curve_columns: int = 2, shared_var: float = 0.0
                  ) -> VarianceModel:
    """The GLS fit with the rig's variance component (see the module docstring).

    Args:
        design: X, shape (n, p); the first ``curve_columns`` columns are the curve (their
            product with beta is f_i), the rest nuisance (the offset).
        y: plateau means (and the tare's observation), N.
        se: their sensor standard errors, N (> 0).
        names: parameter names.
        plateau: True for the points that carry the rig's spread.
        curve_columns: see ``design``.
        shared_var: the tare's variance shared by all points (offset not fitted), N^2.
    """
    fits = {form: fit_form(design, y, se, plateau, form, curve_columns, shared_var)
            for form in FORMS}
    return VarianceModel(names=tuple(names), form=choose_form(fits), fits=fits,
                         se_points=np.asarray(se, dtype=float),
                         plateau=np.asarray(plateau, dtype=bool))


def standardized_residuals(model: VarianceModel) -> np.ndarray:
    """Each point's residual over sqrt(se_i^2 + component_i^2), dimensionless.

    ``component_i^2`` is the rig's variance at the point (``model.component_var``; 0 for
    the tare's observation); a plateau that the rig's drift and its own noise explain is
    within about +-2. The values are in the order of the fitted points: for a thrust fit,
    ``cal.forward.quadratic.component`` (and ``cal.reverse``'s) with the labels of
    ``cal.forward.points`` (:data:`pipeline.thrust.fit.TARE_LABEL` for the tare's
    observation). The residual is against the fit that includes the point, so the
    statistic is shrunk towards 0 at high-leverage points, and an outlier also inflates
    tau; a leave-one-out test refits without the point (:func:`fit_component` on the rest).
    """
    result: np.ndarray = model.residuals / np.sqrt(model.se_points ** 2 + model.component_var)
    return result
