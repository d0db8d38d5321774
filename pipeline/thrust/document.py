"""The thrust-fit JSON document (docs/formats.md "Thrust fit JSON").

Top-level keys are the forward curve (or the single curve of both directions):
``K_L``, ``K_Q``, ``K_L_se``, ``K_Q_se``, ``K_L_ci95``, ``K_Q_ci95``, ``R2``, ``rmse``,
``neutral_pwm``, ``deadband``, ``pwm_range``, ``weighted``, ``reverse`` (same keys for n < 0,
or null), ``plateaus``, ``residuals``, ``hysteresis``, ``alternatives``, ``preferred``.
Additions beyond the minimal contract: ``deadband_form``, ``deadband_range``, ``offset``
(the fitted residual tare, N, not part of the curve), ``chi2_red``, ``dof``,
``covariance`` (for the 95 % band), ``levels`` (plateaus grouped by PWM), ``points``,
``uncertainty`` (how the standard errors were obtained), ``tare`` (the zero reference of a
load-cell log and its part in the fit: ``role`` plateau / observation / exact, ``se_n``, the
segment, the overlapping plateaus; null for a table of points), ``variance_component`` (the
rig's plateau-to-plateau spread beside the sensor noise, per branch; null when unweighted),
``prediction_band`` (95 % band of a new plateau per branch), ``holdout`` (a level left out
and predicted, or null) and ``notes``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from model.params import ThrustCurve
from pipeline.thrust.fit import (
    CLASSIC,
    QUADRATIC,
    TARE_LABEL,
    Calibration,
    CurveFit,
    LinearFit,
    design_matrix,
    prediction,
)
from pipeline.thrust.plateaus import PlateauSet, group_levels, hysteresis

TARE_MODEL = {
    "plateau": "plateau means y_i = f(n_i) + b + e_i, b = -(the tare's error); the plateaus "
               "overlapping the tare segment observe b with their own errors",
    "observation": "plateau means y_i = f(n_i) + b + e_i and the tare 0 = b + e_t, "
                   "var(e_t) = se_n^2 (the shared tare error, GLS with D + se_n^2 1 1^T)",
    "shared": "no offset fitted: plateau means y_i = f(n_i) + e_i - e_t, GLS with "
              "Cov = D + se_n^2 1 1^T; the plateaus overlapping the tare segment are not "
              "fitted (their tared mean is the tare itself)",
    "exact": "unweighted: the tare taken as exact (its error not propagated)",
}

COEFFICIENTS_WEIGHTED = (
    "GLS with var_i = se_i^2 + the rig's plateau-to-plateau variance component "
    "(variance_component; REML), Kenward-Roger covariance, not scaled by chi2_red; 95 % "
    "intervals from Student's t with Satterthwaite's degrees of freedom")
COEFFICIENTS_UNWEIGHTED = (
    "covariance scaled by the residual variance (chi2_red); 95 % intervals from Student's t "
    "with dof = points - parameters")

MODEL_TEXT = {
    "shifted": "f = K_L m + K_Q |m| m, m = sign(n) max(|n| - deadband, 0), n = PWM - neutral",
    "zeroed": "f = K_L n + K_Q |n| n for |n| > deadband, 0 inside, n = PWM - neutral",
}


FORM_TEXT = {
    "none": "none: the plateaus scatter as their own noise says (tau = 0)",
    "constant": "constant: var_i = se_i^2 + tau^2, tau in N",
    "proportional": "proportional to the force: var_i = se_i^2 + (tau f_i)^2, tau a "
                    "fraction of the force",
}


def variance_component(fit: LinearFit) -> dict[str, Any] | None:
    """The rig's plateau-to-plateau variance component of a fit (docs/formats.md), or None
    for an unweighted fit."""
    comp = fit.component
    if comp is None:
        return None
    lo, hi = comp.tau_ci95
    return {
        "form": comp.form, "description": FORM_TEXT[comp.form],
        "tau": comp.tau, "tau_ci95": [lo, hi if np.isfinite(hi) else None],
        "tau_unit": "N" if comp.form == "constant" else "fraction of the force"
                    if comp.form == "proportional" else None,
        "rig_share": comp.rig_share,
        "reml_loglik": {k: f.loglik for k, f in comp.fits.items()},
        "tau_by_form": {k: float(np.sqrt(f.tau2)) for k, f in comp.fits.items()},
        "df": {n: float(d) for n, d in zip(comp.names, comp.df, strict=True)},
        "chi2": comp.chi2,
        "method": "REML of tau^2 per form (constant, proportional to the force); the "
                  "proportional form unless the constant one's REML log-likelihood is "
                  "higher by more than 1; none when tau^2 = 0; GLS with Kenward-Roger "
                  "covariance, Student's t on Satterthwaite's df; tau_ci95 from the "
                  "profile REML likelihood",
    }


def prediction_band(side: CurveFit, cal: Calibration, pwm: np.ndarray) -> dict[str, Any]:
    """The 95 % prediction band of a new plateau (offset-corrected like the drawn points)
    of one branch on a PWM grid: the curve's uncertainty, the rig's component and the
    sensor se of a new plateau (the median of the fitted plateaus')."""
    opts = cal.options
    pts = side.points
    plateau = np.asarray(pts.labels) != TARE_LABEL
    se_new = (float(np.median(pts.se[plateau])) if pts.se is not None and plateau.any()
              else 0.0)
    rows, _ = design_matrix(pwm, opts.neutral_pwm_us, cal.deadband, opts.deadband_form,
                            QUADRATIC, opts.offset)
    _, half, df = prediction(side.quadratic, rows, se_new)
    return {"pwm": [float(v) for v in pwm], "half95": [float(v) for v in half],
            "df": [float(v) for v in df], "se_new_n": se_new}


def _bands(cal: Calibration) -> dict[str, Any]:
    """{"both" | "forward" | "reverse": band} over each branch's fitted PWM range."""
    out = {}
    for side in (cal.forward, cal.reverse):
        if side is None or len(side.points) == 0:
            continue
        lo, hi = float(side.points.pwm.min()), float(side.points.pwm.max())
        held = cal.holdout.points if cal.holdout is not None else ()
        lo = min([lo, *(h.pwm for h in held)])
        hi = max([hi, *(h.pwm for h in held)])
        if cal.reverse is not None:
            neutral = cal.options.neutral_pwm_us
            lo, hi = (max(lo, neutral), hi) if side is cal.forward else (lo, min(hi, neutral))
        out[side.side] = prediction_band(side, cal, np.linspace(lo, hi, 41))
    return out


def _holdout(cal: Calibration) -> dict[str, Any] | None:
    if cal.holdout is None:
        return None
    return {"pwm": cal.holdout.pwm_us, "points": [
        {"point": h.label, "pwm": h.pwm, "measured": h.measured, "se": h.se,
         "predicted": h.predicted, "pi95": [h.predicted - h.half95, h.predicted + h.half95],
         "df": h.df, "inside": h.inside} for h in cal.holdout.points],
        "method": "the level's plateaus left out of the fit; predicted mean (offset "
                  "included) with the 95 % prediction interval: curve + rig component + "
                  "the plateau's own se"}


def _coefficients(fit: LinearFit) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in ("K_L", "K_Q"):
        out[name] = fit[name]
        out[f"{name}_se"] = fit.se_of(name)
        out[f"{name}_ci95"] = list(fit.ci_of(name))
    has_offset = "offset" in fit.names
    out["offset"] = fit["offset"] if has_offset else None
    out["offset_se"] = fit.se_of("offset") if has_offset else None
    out.update({"R2": fit.r2, "rmse": fit.rmse, "chi2_red": fit.chi2_red, "dof": fit.dof,
                "aic": fit.aic,
                "covariance": {"params": list(fit.names), "matrix": fit.cov.tolist()},
                "variance_component": variance_component(fit)})
    return out


def _alternatives(side: CurveFit) -> dict[str, Any]:
    q, c = side.quadratic, side.classic
    return {
        QUADRATIC: {"K_L": q["K_L"], "K_Q": q["K_Q"], "aic": q.aic, "R2": q.r2,
                    "rmse": q.rmse},
        CLASSIC: {"K": c["K"], "K_se": c.se_of("K"), "K_ci95": list(c.ci_of("K")),
                  "aic": c.aic, "R2": c.r2, "rmse": c.rmse},
    }


def _side(side: CurveFit) -> dict[str, Any]:
    return {**_coefficients(side.quadratic), "points": len(side.points),
            "alternatives": _alternatives(side), "preferred": side.preferred}


def _residuals(side: CurveFit) -> list[dict[str, Any]]:
    return [{"pwm": float(p), "residual": float(r), "point": int(lab), "curve": side.side}
            for p, r, lab in zip(side.points.pwm, side.quadratic.residuals, side.points.labels,
                                 strict=True) if lab != TARE_LABEL]


def _tare(cal: Calibration) -> dict[str, Any] | None:
    """The tare block: the zero reference of a load-cell log and its part in the fit."""
    if cal.tare is None:
        return None
    ref = cal.tare.reference
    residual = None
    if cal.tare.role == "observation":
        labels = list(cal.forward.points.labels)
        residual = float(cal.forward.quadratic.residuals[labels.index(TARE_LABEL)])
    return {"role": cal.tare.role, "se_n": ref.se_n, "t_start": ref.t_start,
            "t_end": ref.t_end, "samples": ref.samples, "plateaus": list(cal.tare.plateaus),
            "residual": residual, "noise_plateau": ref.noise_plateau, "se_method": ref.method,
            "model": TARE_MODEL[cal.tare.role]}


def fit_document(
    cal: Calibration,
    *,
    plateaus: PlateauSet | None = None,
    run: str | None = None,
    vehicle: str | None = None,
    source: str | None = None,
    source_sha256: str | None = None,
    notes: Sequence[str] = (),
    extra: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The thrust-fit document of a calibration (see the module docstring).

    Args:
        cal: the fitted calibration.
        plateaus: the plateaus the points came from (None for a table of points).
        run: the manifest run name, when fitted from a campaign.
        vehicle: the vehicle measured.
        source: the input file.
        source_sha256: its SHA-256.
        notes: processing notes (tare, gaps, schedule, dropped plateaus).
        extra: more top-level keys (e.g. the input columns and unit).
    """
    opts = cal.options
    fwd = cal.forward
    doc: dict[str, Any] = {
        "run": run, "vehicle": vehicle, "source": source, "source_sha256": source_sha256,
        "model": MODEL_TEXT[opts.deadband_form],
        "deadband_form": opts.deadband_form,
        **_coefficients(fwd.quadratic),
        "neutral_pwm": opts.neutral_pwm_us,
        "deadband": cal.deadband,
        "deadband_range": (None if cal.deadband_estimate is None else
                           [cal.deadband_estimate.lo, cal.deadband_estimate.hi]),
        "deadband_method": ("given" if cal.deadband_estimate is None
                            else cal.deadband_estimate.method),
        "pwm_range": [float(cal.points.pwm[cal.used].min()), float(cal.points.pwm[cal.used].max())],
        "pwm_range_requested": None if opts.pwm_range_us is None else list(opts.pwm_range_us),
        "weighted": fwd.weighted,
        "separate_reverse": cal.reverse is not None,
        "reverse_mode": opts.reverse,
        "reverse_test": None if cal.reverse_test is None else {
            "F": cal.reverse_test.F, "p": cal.reverse_test.p, "dof": cal.reverse_test.dof,
            "chi2_joint": cal.reverse_test.chi2_joint,
            "chi2_separate": cal.reverse_test.chi2_separate,
            "alpha": opts.reverse_alpha,
            "method": "F-test of one common curve against separate forward/reverse K_L, K_Q"},
        "reverse": None if cal.reverse is None else _side(cal.reverse),
        "points": int(cal.used.sum()),
        "tare": _tare(cal),
        "alternatives": _alternatives(fwd),
        "preferred": fwd.preferred,
        "prediction_band": _bands(cal),
        "holdout": _holdout(cal),
    }
    residuals = _residuals(fwd)
    if cal.reverse is not None:
        seen = {r["point"] for r in residuals}
        residuals += [r for r in _residuals(cal.reverse) if r["point"] not in seen]
    doc["residuals"] = sorted(residuals, key=lambda r: r["point"])
    used = {lab for lab, u in zip(cal.points.labels, cal.used, strict=True) if u}
    held = {h.label for h in cal.holdout.points} if cal.holdout is not None else set()
    if plateaus is not None:
        doc["plateaus"] = [
            {"pwm": p.pwm, "mean": p.mean, "std": p.std, "se": p.se, "samples": p.samples,
             "n_eff": p.n_eff, "t_step": p.t_step, "t_start": p.t_start, "t_end": p.t_end,
             "t_stop": p.t_stop, "direction": p.direction, "index": p.index,
             "used": p.index in used, "held_out": p.index in held}
            for p in plateaus.plateaus]
        doc["levels"] = [vars(level) for level in group_levels(plateaus.plateaus)]
        doc["hysteresis"] = [vars(h) for h in hysteresis(plateaus.plateaus)]
        doc["uncertainty"] = {
            "se_method": "se^2 = s^2 tau / (N - tau), tau the pooled integrated "
                         "autocorrelation time (mean-removal bias corrected), s^2 smoothed "
                         "across plateaus by a + b f^2",
            "tau_int_samples": plateaus.tau_samples,
            "tau_estimated": plateaus.tau_estimated,
            "sample_rate_hz": plateaus.sample_rate_hz,
            "coefficients": COEFFICIENTS_WEIGHTED if fwd.quadratic.component is not None
                            else COEFFICIENTS_UNWEIGHTED,
        }
        notes = [*notes, *(f"plateau dropped: {d}" for d in plateaus.dropped)]
    else:
        pts = cal.points
        doc["plateaus"] = [
            {"pwm": float(p), "mean": float(f), "std": None,
             "se": None if pts.se is None else float(pts.se[i]), "samples": None,
             "index": int(lab), "used": bool(u), "held_out": int(lab) in held}
            for i, (p, f, lab, u) in enumerate(zip(pts.pwm, pts.force, pts.labels, cal.used,
                                                   strict=True))]
        doc["levels"] = None
        doc["hysteresis"] = []
        doc["uncertainty"] = {
            "se_method": "none given: unweighted",
            "coefficients": COEFFICIENTS_WEIGHTED if fwd.quadratic.component is not None
                            else COEFFICIENTS_UNWEIGHTED,
        }
    doc["notes"] = list(notes)
    if extra:
        doc.update(extra)
    return doc


def curve_from_document(doc: Mapping[str, Any], pwm: np.ndarray,
                        branch: Mapping[str, Any] | None = None) -> np.ndarray:
    """Evaluate a document's curve (no offset) at PWM commands, N: the model's
    :class:`~model.params.ThrustCurve` of the document, so the reverse branch is used for
    n < 0 when present (or only ``branch`` when given)."""
    src = branch or doc
    one = {**doc, "K_L": src["K_L"], "K_Q": src["K_Q"],
           "reverse": doc.get("reverse") if branch is None else None}
    return np.asarray(ThrustCurve.from_fit(one).thrust(np.asarray(pwm, dtype=float)))
