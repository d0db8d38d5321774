"""Thruster calibration: PWM plateaus of load-cell logs and the eq. 34 thrust fit.

Stages (pure functions): :mod:`series` (a load-cell table or raw log as a filtered
thrust series), :mod:`plateaus` (PWM plateaus and their statistics), :mod:`fit`
(weighted least squares, deadband, model comparison), :mod:`document` (the thrust-fit
JSON contract of docs/formats.md) and :mod:`figure` (the Fig.-7-style comparison).
"""

from __future__ import annotations

from pipeline.thrust.fit import (
    CLASSIC,
    QUADRATIC,
    Calibration,
    CurveFit,
    DeadbandEstimate,
    FitOptions,
    LinearFit,
    estimate_deadband,
    fit_calibration,
    weighted_lstsq,
)
from pipeline.thrust.plateaus import (
    Plateau,
    PlateauSet,
    PlateauSettings,
    detect_plateaus,
    group_levels,
    hysteresis,
)
from pipeline.thrust.points import FORCE_UNITS, G0, ThrustPoints, points_from_table
from pipeline.thrust.series import (
    ForceSeries,
    series_from_log,
    series_from_table,
    step_settle_s,
)

__all__ = [
    "CLASSIC",
    "FORCE_UNITS",
    "G0",
    "QUADRATIC",
    "Calibration",
    "CurveFit",
    "DeadbandEstimate",
    "FitOptions",
    "ForceSeries",
    "LinearFit",
    "Plateau",
    "PlateauSet",
    "PlateauSettings",
    "ThrustPoints",
    "detect_plateaus",
    "estimate_deadband",
    "fit_calibration",
    "group_levels",
    "hysteresis",
    "points_from_table",
    "series_from_log",
    "series_from_table",
    "step_settle_s",
    "weighted_lstsq",
]
