"""The identification JSON (docs/formats.md, "Identification JSON"): written here, read back
by the report (:func:`read_identification` checks the keys the readers use)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pipeline.core.errors import CompareError
from pipeline.core.io import read_json
from pipeline.identify.adequacy import Adequacy
from pipeline.identify.campaign import Identification
from pipeline.identify.covariance import Z95
from pipeline.identify.fit import CostTerms, FitResult
from pipeline.identify.intervals import PROFILE, ParameterInterval
from pipeline.identify.noise import ArNoise
from pipeline.identify.validation import validation_document

METHOD = ("bounded nonlinear least squares (scipy.optimize.least_squares, trf) over the "
          "run-matched simulations of all training runs at once; residual: measured minus "
          "simulated primary channels of each comparison (same window and frame alignment), "
          "each over its noise level, plus (x - prior) / prior_sd rows; covariance: "
          "sandwich with a HAC middle from each run's score series (Parzen kernel, "
          "bandwidth twice the lag of Geyer's sequence), the held parameters' spreads "
          "propagated (G Sigma_h G^T), a Hartung-Knapp random-effects interval for a "
          "shared parameter the runs disagree on, profile intervals near a bound or for a "
          "non-quadratic cost; 95 % interval estimate +- t_{0.975, nu} sd with "
          "Satterthwaite's nu (docs/identify.md, Intervals); a parameter not excited or "
          "moving with another at |r| above the limit is held at its prior (else start) "
          "value")


def _terms(t: CostTerms) -> dict[str, Any]:
    """The cost's terms per row (docs/formats.md, identification JSON)."""
    return {"residuals": t.residuals, "residual_rms": t.residual_rms,
            "priors": t.priors, "prior_rms": t.prior_rms, "rms": t.rms}


def _mse(c: Any) -> dict[str, Any]:
    return {"primary": c.mse.primary, "unit": c.mse.primary_unit,
            "position_m2": c.mse.position_m2, "angle_rad2": c.mse.angle_rad2}


AT_BOUND = 1e-6
"""An estimate within this fraction of its bounds' width of a bound is at it (the trust
region reflective method keeps iterates strictly inside, about 1e-8 of the width on the demo)."""
PRIOR_CONFLICT_SD = 4.0
"""An estimate more prior sds than this from its prior mean conflicts with it (a correct model
puts it there with probability 6e-5)."""


def estimate_notes(estimate: float, bounds: tuple[float, float],
                   prior: tuple[float, float] | None, unit: str) -> list[str]:
    """What a fitted estimate's interval does not say: at a bound (the Gaussian interval is not
    a reliable summary there), or far from its prior (the runs pull it off what was measured
    before the fit: an effect the model lacks may be absorbed by it)."""
    notes = []
    lo, hi = bounds
    if min(estimate - lo, hi - estimate) <= AT_BOUND * (hi - lo):
        notes.append("at a bound: the interval is not a reliable summary")
    z = prior_z(estimate, prior)
    if prior is not None and z is not None and abs(z) > PRIOR_CONFLICT_SD:
        mean, sd = prior
        notes.append(f"{abs(z):.0f} prior sd from its prior {mean:.4g} +- {sd:.3g} {unit}: "
                     "may absorb an effect the model lacks")
    return notes


def prior_z(estimate: float, prior: tuple[float, float] | None) -> float | None:
    """(estimate - prior mean) / prior sd; None without a prior."""
    return None if prior is None or not prior[1] > 0 else (estimate - prior[0]) / prior[1]


def far_from_prior(entry: Mapping[str, Any]) -> bool:
    """Whether a document's parameter entry is more than :data:`PRIOR_CONFLICT_SD` prior sd
    from its prior."""
    return abs(entry.get("prior_z") or 0.0) > PRIOR_CONFLICT_SD


def identification_document(ident: Identification, vehicle_files: Mapping[str, str],
                            correlation_limit: float) -> dict[str, Any]:
    """The document of an identification."""
    fit = ident.fit
    sd = fit.covariance.sd
    order = {j: k for k, j in enumerate(fit.fitted)}
    parameters = []
    for j, p in enumerate(fit.parameters):
        entry: dict[str, Any] = {
            "name": p.name, "unit": p.unit, "start": p.start, "nominal": p.nominal,
            "estimate": float(fit.x[j]), "bounds": list(p.bounds),
            "prior": None if p.prior is None else {"mean": p.prior[0], "sd": p.prior[1]},
            "scope": "run" if p.run else "vehicle",
        }
        if j in order and fit.intervals is not None:
            pi = fit.intervals.parameters[order[j]]
            entry.update(interval_entry(pi), status="fitted")
            entry["prior_z"] = prior_z(float(fit.x[j]), p.prior)
            notes = estimate_notes(float(fit.x[j]), p.bounds, p.prior, p.unit)
            if pi.method == PROFILE:  # the profile interval is the summary at a bound
                notes = [n if not n.startswith("at a bound") else
                         "at a bound: profile-likelihood interval" for n in notes]
            if notes:
                entry["note"] = "; ".join(notes)
        elif j in order:
            s = float(sd[order[j]])
            entry.update(sd=s, ci95=[float(fit.x[j]) - Z95 * s, float(fit.x[j]) + Z95 * s],
                         status="fitted")
            entry["prior_z"] = prior_z(float(fit.x[j]), p.prior)
            notes = estimate_notes(float(fit.x[j]), p.bounds, p.prior, p.unit)
            if notes:
                entry["note"] = "; ".join(notes)
        else:
            entry.update(sd=None, ci95=None, status=f"held: {fit.held[j]}")
        parameters.append(entry)
    C = fit.covariance.matrix
    roles = {r: "training" for r in ident.split.training} | \
        {r: "validation" for r in ident.split.validation}
    return {
        "method": METHOD,
        "parameters": parameters,
        "names": [fit.parameters[j].name for j in fit.fitted],
        "covariance": C.tolist(),
        "covariance_white": fit.covariance.naive.tolist(),
        "correlation": fit.covariance.correlation.tolist(),
        "correlation_limit": correlation_limit,
        "singular_values": fit.singular_values.tolist(),
        "cost": fit.cost,
        "start_cost": fit.start_cost,
        "whitened_residuals": {"start": _terms(fit.start_terms), "final": _terms(fit.terms)},
        "iterations": fit.evaluations,
        "jacobians": fit.jacobians,
        "simulations": fit.simulations,
        "optimizer_message": fit.message,
        "training_runs": list(ident.split.training),
        "validation_runs": list(ident.split.validation),
        "channels": [{"run": pr.run, "channel": c, "unit": u, "noise_level": float(s),
                      "noise_method": pr.noise_method}
                     for pr in ident.problems
                     for c, u, s in zip(pr.channels, pr.units, pr.sigma, strict=True)],
        "residuals": [{"name": n.name, "samples": n.samples, "rms_over_noise": n.rms,
                       "autocorrelation_time_samples": n.tau,
                       "effective_samples": n.effective_samples,
                       "geyer_lag_samples": n.lag}
                      for n in fit.covariance.channels],
        "mse_before": {r: {**_mse(c), "role": roles[r]} for r, c in ident.before.items()},
        "mse_after": {r: {**_mse(d.comparison), "role": roles[r]}
                      for r, d in ident.after.items()},
        "validation": validation_document(ident.validation, ident.calibration,
                                          {r: d.record for r, d in ident.after.items()}),
        "vehicle_files": dict(vehicle_files),
        **({} if fit.intervals is None else intervals_document(fit)),
        **({} if ident.adequacy is None else {"adequacy": adequacy_document(ident.adequacy)}),
    }


def _noise(n: ArNoise) -> dict[str, Any]:
    return {"source": n.source, "order": n.order, "coefficients": list(n.coefficients),
            "innovation_sd": n.innovation_sd, "level_sd": n.level_sd, "samples": n.samples,
            "dof": n.dof, "bic": n.bic, "stride": n.stride}


def adequacy_document(a: Adequacy) -> dict[str, Any]:
    """The ``adequacy`` block (docs/formats.md, identification JSON)."""
    return {
        "method": a.method, "alpha": a.alpha, "tests": a.tests, "adequate": a.adequate,
        "sentence": a.sentence,
        "runs": [{"run": r.run, "kind": r.kind, "adequate": r.adequate,
                  "ratio": r.ratio, "widening": r.widening, "sentence": r.sentence,
                  "channels": [{"channel": c.channel, "unit": c.unit, "noise": _noise(c.noise),
                                "samples": c.samples, "ratio": c.ratio,
                                "whitened_ratio": c.whitened_ratio, "level_p": c.level_p,
                                "level_rejected": c.level_rejected, "lags": c.lags,
                                "ljung_box": c.ljung_box, "whiteness_p": c.whiteness_p,
                                "whiteness_rejected": c.whiteness_rejected}
                               for c in r.channels]}
                 for r in a.runs],
    }


def interval_entry(pi: ParameterInterval) -> dict[str, Any]:
    """A fitted parameter's interval keys (docs/formats.md, identification JSON)."""
    return {"sd": pi.sd, "ci95": [pi.lower, pi.upper], "interval_method": pi.method,
            "dof": pi.dof, "quantile": pi.quantile, "sd_conditional": pi.conditional_sd,
            "sd_held": pi.held_sd}


def intervals_document(fit: FitResult) -> dict[str, Any]:
    """What the intervals rest on: each run's score bandwidth and degrees of freedom, the
    held parameters' spreads and the fitted values' sensitivity to them, the per-run
    estimates with the heterogeneity test, the profiles."""
    iv = fit.intervals
    assert iv is not None
    names = [fit.parameters[j].name for j in fit.fitted]
    return {
        "covariance_conditional": iv.conditional.tolist(),
        "score_runs": [{"run": r.run, "samples": r.samples, "bandwidth_samples": r.bandwidth,
                        "dof": r.dof} for r in iv.runs],
        "held_spreads": [{"name": h.name, "value": h.value, "sd": h.sd, "source": h.source,
                          "sensitivity": {n: float(g) for n, g in
                                          zip(names, iv.sensitivity[:, i], strict=True)
                                          if abs(g) * h.sd > 0}}
                         for i, h in enumerate(iv.held)],
        "heterogeneity": [{"name": names[h.index], "runs": [{"run": r.run,
                                                             "estimate": r.estimate,
                                                             "sd": r.sd} for r in h.runs],
                           "q": h.q, "dof": h.dof, "p": h.p, "i2": h.i2, "tau": h.tau,
                           "random_mean": h.random_mean, "hk_sd": h.hk_sd,
                           "heterogeneous": h.heterogeneous} for h in iv.heterogeneity],
        "profiles": [{"name": names[pf.index], "reason": pf.reason, "lower": pf.lower,
                      "upper": pf.upper, "at_bound": pf.at_bound,
                      "points": [list(x) for x in pf.points]} for pf in iv.profiles],
        "profile_tested": iv.tested,
    }


REQUIRED = ("parameters", "names", "covariance", "correlation", "training_runs",
            "validation_runs", "mse_before", "mse_after")


def read_identification(path: str | Path) -> dict[str, Any]:
    """The identification document, its required keys checked."""
    doc = read_json(path, "identification")
    missing = [k for k in REQUIRED if k not in doc]
    if missing:
        raise CompareError(path, f"not an identification document (no {missing[0]!r}); "
                                 "rebuild it with reconflab identify")
    return doc
