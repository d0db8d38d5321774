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
segment, the overlapping plateaus; null for a table of points) and ``notes``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.thrust.fit import (
    CLASSIC,
    QUADRATIC,
    TARE_LABEL,
    Calibration,
    CurveFit,
    LinearFit,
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

MODEL_TEXT = {
    "shifted": "f = K_L m + K_Q |m| m, m = sign(n) max(|n| - deadband, 0), n = PWM - neutral",
    "zeroed": "f = K_L n + K_Q |n| n for |n| > deadband, 0 inside, n = PWM - neutral",
}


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
                "covariance": {"params": list(fit.names), "matrix": fit.cov.tolist()}})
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
    }
    residuals = _residuals(fwd)
    if cal.reverse is not None:
        seen = {r["point"] for r in residuals}
        residuals += [r for r in _residuals(cal.reverse) if r["point"] not in seen]
    doc["residuals"] = sorted(residuals, key=lambda r: r["point"])
    used = {lab for lab, u in zip(cal.points.labels, cal.used, strict=True) if u}
    if plateaus is not None:
        doc["plateaus"] = [
            {"pwm": p.pwm, "mean": p.mean, "std": p.std, "se": p.se, "samples": p.samples,
             "n_eff": p.n_eff, "t_step": p.t_step, "t_start": p.t_start, "t_end": p.t_end,
             "t_stop": p.t_stop, "direction": p.direction, "index": p.index,
             "used": p.index in used}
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
            "coefficients": "covariance scaled by chi2_red; 95 % intervals from Student's t "
                            "with dof = points - parameters",
        }
        notes = [*notes, *(f"plateau dropped: {d}" for d in plateaus.dropped)]
    else:
        pts = cal.points
        doc["plateaus"] = [
            {"pwm": float(p), "mean": float(f), "std": None,
             "se": None if pts.se is None else float(pts.se[i]), "samples": None,
             "index": int(lab), "used": bool(u)}
            for i, (p, f, lab, u) in enumerate(zip(pts.pwm, pts.force, pts.labels, cal.used,
                                                   strict=True))]
        doc["levels"] = None
        doc["hysteresis"] = []
        doc["uncertainty"] = {
            "se_method": "none given: unweighted",
            "coefficients": "covariance scaled by the residual variance (chi2_red); 95 % "
                            "intervals from Student's t with dof = points - parameters",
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
    from model.params import ThrustCurve

    src = branch or doc
    one = {**doc, "K_L": src["K_L"], "K_Q": src["K_Q"],
           "reverse": doc.get("reverse") if branch is None else None}
    return np.asarray(ThrustCurve.from_fit(one).thrust(np.asarray(pwm, dtype=float)))
