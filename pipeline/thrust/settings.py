"""A thrust fit's settings (:class:`~pipeline.core.manifest.ThrustFitSettings`: the run's
``[fit]`` or the built-in defaults, with the command's options over them) as the stages'
own settings: the plateau detector's and the fit's."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import Any

from pipeline.core.errors import PipelineError, ThrustFitError
from pipeline.core.manifest import ThrustFitSettings
from pipeline.thrust.fit import FitOptions
from pipeline.thrust.plateaus import PlateauSettings


def with_overrides(base: ThrustFitSettings, given: Mapping[str, Any]) -> ThrustFitSettings:
    """``base`` with the settings ``given`` (ThrustFitSettings field -> value), checked by
    the manifest's rules; a bad value is a ThrustFitError by its key (named by the
    caller's ``located``, with the option or manifest key that set it)."""
    try:
        return replace(base, **given)
    except PipelineError as err:
        raise ThrustFitError(None, err.message, key=err.key) from err


def plateau_settings(fit: ThrustFitSettings, min_trim_s: float) -> PlateauSettings:
    """The plateau detector's settings (``min_trim_s``: the filter's settling time, s)."""
    start, end = fit.trim_s if fit.trim_s is not None else (None, None)
    return PlateauSettings(pwm_tolerance_us=fit.pwm_tolerance_us, min_duration_s=fit.min_dwell_s,
                           trim_start_s=start, trim_end_s=end, min_trim_s=min_trim_s)


def fit_options(fit: ThrustFitSettings, neutral: float, is_log: bool) -> FitOptions:
    """The curve fit's options; ``offset = "auto"`` fits a force offset for load-cell
    records (``is_log``), not for tables of points."""
    offset = {"auto": is_log, "fit": True, "none": False}[fit.offset]
    return FitOptions(neutral_pwm_us=neutral, pwm_range_us=fit.pwm_range_us,
                      reverse=fit.reverse, deadband_us=fit.deadband_us,
                      deadband_form=fit.deadband_form, weighted=fit.weighted, offset=offset,
                      holdout_pwm_us=fit.holdout_pwm_us)


def options_record(opts: FitOptions) -> dict[str, Any]:
    """The fit options as the provenance records them (tuples as lists)."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(opts).items()}
