"""One thrust calibration from a force series: plateaus, the fit, the outlier review.

The order is the stage's: detect the PWM plateaus (trimmed by the filter's settling), fit
eq. 34 to their means against the tare, then review the fit (outlying plateaus kept or
excluded and refitted, the up/down difference, the stated minimums; :mod:`checks`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pipeline.core.manifest import ThrustFitSettings
from pipeline.thrust.checks import review_fit
from pipeline.thrust.fit import Calibration, fit_calibration
from pipeline.thrust.plateaus import PlateauSet, detect_plateaus, tare_reference
from pipeline.thrust.series import ForceSeries, check_mean_window
from pipeline.thrust.settings import fit_options, options_record, plateau_settings


@dataclass(frozen=True)
class SeriesFit:
    """A series' calibration.

    Attributes:
        calibration: the fit after the review (refitted without excluded outliers).
        plateaus: the detected plateaus.
        parameters: what the provenance records of the plateau detection and the fit.
        checks: the review's keys of the thrust-fit document (``warnings`` among them).
    """

    calibration: Calibration
    plateaus: PlateauSet
    parameters: dict[str, Any]
    checks: dict[str, Any]


def fit_series(series: ForceSeries, fit: ThrustFitSettings, neutral: float, source: str,
               symbol: str = "us") -> SeriesFit:
    """Fit the plateaus of ``series`` (``neutral`` and ``symbol``: the command's neutral and
    unit symbol; ``source``: the file errors name)."""
    settings = plateau_settings(fit, series.settle_s)
    window = check_mean_window(series, fit.min_dwell_s, fit.pwm_tolerance_us, source)
    plateaus = detect_plateaus(series.t, series.pwm, series.force, settings, source)
    tare = tare_reference(plateaus, series.metadata)
    options = fit_options(fit, neutral, True)
    cal = fit_calibration(plateaus.points(), options, source, tare)
    cal, review = review_fit(cal, lambda pts: fit_calibration(pts, options, source, tare),
                             plateaus, action=fit.outliers, tare=tare, rows=len(series.t),
                             unit=symbol)
    params = {"plateaus": vars(settings), "fit": options_record(cal.options),
              "filter_settle_s": series.settle_s, "outliers": fit.outliers}
    if window is not None:
        params["mean_window"] = window
    return SeriesFit(cal, plateaus, params, review.document())


def table_checks(cal: Calibration, symbol: str) -> dict[str, Any]:
    """The checks of a table of points: its minimums only (no plateaus to test)."""
    _, review = review_fit(cal, lambda pts: cal, None, unit=symbol)
    return review.document()


def with_checks(extra: Mapping[str, Any], checks: Mapping[str, Any]) -> dict[str, Any]:
    """``extra`` with the checks' keys; their warnings after any already there (the key
    is left out when there is none)."""
    warnings = [*extra.get("warnings", ()), *checks.get("warnings", ())]
    out = {**extra, **{k: v for k, v in checks.items() if k != "warnings"}}
    if warnings:
        out["warnings"] = warnings
    return out
