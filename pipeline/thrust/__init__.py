"""Thruster calibration: PWM plateaus of load-cell logs and the eq. 34 thrust fit.

Stages (pure functions): :mod:`series` (a load-cell table or raw log as a filtered
thrust series), :mod:`plateaus` (PWM plateaus and their statistics), :mod:`fit`
(weighted least squares, deadband, model comparison), :mod:`checks` (outlying plateaus
by :mod:`outliers`, the up/down difference by :mod:`updown`, the stated minimums by
:mod:`minimums`), :mod:`document` (the thrust-fit JSON contract of docs/formats.md) and
:mod:`figure` (the Fig.-7-style comparison).

What the two commands run: :mod:`from_file` (``reconflab thrust``: one input, told by
:mod:`reading`, its rig by :mod:`rig`, its command by :mod:`neutral`, a table that is a log
without time by :mod:`repeats`) and :mod:`from_run` (``reconflab thrust-run``: a campaign's
thrust run); both turn the settings into the stages' (:mod:`settings`), fit a series by
:mod:`calibrate` and hand back an :mod:`output` checked for plausibility.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the names are loaded on first use (see __getattr__)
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

#: public name -> submodule; the submodules (scipy.signal and scipy.stats among their
#: imports) load on first use, so that ``pipeline.thrust.figure`` and ``.document`` stay
#: light for the report.
_SUBMODULE = {
    **dict.fromkeys(("CLASSIC", "QUADRATIC", "Calibration", "CurveFit", "DeadbandEstimate",
                     "FitOptions", "LinearFit", "estimate_deadband", "fit_calibration",
                     "weighted_lstsq"), "fit"),
    **dict.fromkeys(("Plateau", "PlateauSet", "PlateauSettings", "detect_plateaus",
                     "group_levels", "hysteresis"), "plateaus"),
    **dict.fromkeys(("FORCE_UNITS", "G0", "ThrustPoints", "points_from_table"), "points"),
    **dict.fromkeys(("ForceSeries", "series_from_log", "series_from_table",
                     "step_settle_s"), "series"),
}


def __getattr__(name: str) -> object:
    module = _SUBMODULE.get(name)
    if module is None:
        raise AttributeError(f"module 'pipeline.thrust' has no attribute {name!r}")

    value = getattr(importlib.import_module(f"pipeline.thrust.{module}"), name)
    globals()[name] = value
    return value
