"""``reconflab thrust``'s stage: one input file (a filtered or ingested load-cell table, a
raw log, a table of points or a thrust-stand export) to its thrust fit.

Points (a table, a stand's steady-state rows) are fitted as they are; a record in time
goes through the filter (a raw log, an ingested table) and the plateau detection first
(:func:`pipeline.thrust.calibrate.fit_series`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline.core.command import CommandUnit
from pipeline.core.errors import IngestError, PipelineError, ThrustFitError
from pipeline.core.forceunits import unit_note
from pipeline.core.io import sha256_file
from pipeline.core.manifest import LoadCellCalibration, ThrustFitSettings
from pipeline.filter.filtering import FilterParams
from pipeline.ingest.thruststand import STAND_NEUTRAL_US, read_stand_export
from pipeline.thrust.calibrate import fit_series, table_checks, with_checks
from pipeline.thrust.document import fit_document
from pipeline.thrust.fit import fit_calibration
from pipeline.thrust.neutral import command_unit, neutral_command
from pipeline.thrust.output import FitOutput, fit_output
from pipeline.thrust.points import ThrustPoints, points_from_table
from pipeline.thrust.reading import read_input
from pipeline.thrust.repeats import repeats_warning
from pipeline.thrust.request import FileRequest
from pipeline.thrust.rig import check_force_unit, log_calibration
from pipeline.thrust.series import ForceSeries, series_from_log, series_from_table
from pipeline.thrust.settings import fit_options, options_record, with_overrides


def fit_file(path: Path, request: FileRequest, given: Mapping[str, Any]) -> FitOutput:
    """The thrust fit of the file at ``path`` (``given``: the fit settings the caller set,
    ThrustFitSettings field -> value, over the built-in defaults)."""
    source = str(path)
    mass = request.vehicle_mass_kg
    if mass is not None and not mass > 0:
        raise ThrustFitError(None, f"must be positive, got {mass:g} kg", key="vehicle_mass_kg")
    kind, df = read_input(path, request.kind, request.time_column, request.sample_rate_hz)
    meta = df.attrs.get("metadata") or {}
    command = command_unit(request, meta)
    fit = with_overrides(ThrustFitSettings(), given)
    if "pwm_tolerance_us" not in given:
        fit = replace(fit, pwm_tolerance_us=command.tolerance)
    neutral = neutral_command(request, meta, command, kind)
    extra: dict[str, Any] = {"input_kind": kind, "command": command.as_dict(neutral)}
    notes: list[str] = []
    rig = None
    if kind == "stand":
        if command.unit != "us":
            raise ThrustFitError(None, "a Tyto / RCbenchmark export's ESC signal is in us",
                                 key="command_unit")
        try:
            stand = read_stand_export(df, path)
        except IngestError as err:
            raise ThrustFitError(path, err.message) from err
        notes += list(stand.notes)
        if request.force_unit is not None:
            check_force_unit([stand.columns["thrust"]], request.force_unit, source)
        if request.neutral is None:
            notes.append(f"neutral {STAND_NEUTRAL_US:g} us: the zero throttle of a one-way "
                         f"hobby ESC; give --neutral-pwm-us for another")
        extra["columns"] = stand.columns
        if stand.kind == "points":
            pts = ThrustPoints(stand.table["pwm"].to_numpy(), stand.table["thrust"].to_numpy())
            command.check(pts.pwm, source)
            cal = fit_calibration(pts, fit_options(fit, neutral, False), source)
            doc = fit_document(cal, vehicle=request.vehicle, source=source,
                               source_sha256=sha256_file(path), notes=tuple(notes),
                               extra=with_checks(extra, table_checks(cal, command.symbol)))
            return fit_output(doc, [source], {"kind": "stand", "columns": stand.columns,
                                              "fit": options_record(cal.options)}, mass)
        df = stand.table  # a time series: one force channel in N
        rig = LoadCellCalibration(cells=("thrust",), units="N", time_column="t",
                                  pwm_column="pwm", neutral_pwm_us=neutral)
    if kind == "table":
        return _fit_points(path, df, request, fit, neutral, command, extra, notes)
    series, filt = _series(df, kind, rig, request, fit, neutral, command, source, notes)
    result = fit_series(series, fit, neutral, source, command.symbol)
    params = {"kind": kind, **result.parameters}
    if kind != "filtered":  # as applied: the window in seconds resolved at the log's rate
        params["filter"] = (((series.metadata or {}).get("filter") or {}).get("parameters")
                            or filt.as_dict())
    doc = fit_document(result.calibration, plateaus=result.plateaus, vehicle=request.vehicle,
                       source=source, source_sha256=sha256_file(path),
                       notes=(*series.notes, *notes), extra=with_checks(extra, result.checks))
    return fit_output(doc, [source], params, mass)


def _fit_points(path: Path, df: pd.DataFrame, request: FileRequest, fit: ThrustFitSettings,
                neutral: float, command: CommandUnit, extra: dict[str, Any],
                notes: list[str]) -> FitOutput:
    """A table of (command, thrust) points, every row a point."""
    source = str(path)
    pts, cols = points_from_table(df, pwm_column=request.pwm_column,
                                  force_column=request.force_column,
                                  force_unit=request.force_unit, source=source,
                                  command=command)
    warning = repeats_warning(pts, request.kind == "auto", request.time_column, source)
    cal = fit_calibration(pts, fit_options(fit, neutral, False), source)
    extra["columns"] = cols
    if warning:
        extra["warnings"] = [warning]
    if request.force_unit is None:
        notes += [n for n in (unit_note([cols["force_column"]], cols["force_unit"],
                                        "--force-unit"),) if n]
    extra = with_checks(extra, table_checks(cal, command.symbol))
    doc = fit_document(cal, vehicle=request.vehicle, source=source,
                       source_sha256=sha256_file(path), notes=tuple(notes), extra=extra)
    params = {"kind": "table", "columns": cols, "fit": options_record(cal.options)}
    return fit_output(doc, [source], params, request.vehicle_mass_kg)


def _filter_params(request: FileRequest) -> FilterParams:
    """The low-pass and moving mean applied to a raw log (the window once: in s, or in
    samples by its old spelling)."""
    if request.mean_window is not None and request.mean_window_s is not None:
        raise ThrustFitError(None, "give the window once: --mean-window-s (s) or the old "
                                   "--mean-window (samples)", key="mean_window_s")
    window_s = (None if request.mean_window is not None else
                request.mean_window_s if request.mean_window_s is not None else 2.5)
    try:
        return FilterParams(stream="loadcell", cutoff_hz=request.cutoff_hz, order=request.order,
                            mean_window=request.mean_window or 1, mean_window_s=window_s)
    except PipelineError as err:
        raise ThrustFitError(None, err.message, key=err.key) from err


def _series(df: pd.DataFrame, kind: str, rig: LoadCellCalibration | None,
            request: FileRequest, fit: ThrustFitSettings, neutral: float,
            command: CommandUnit, source: str, notes: list[str]
            ) -> tuple[ForceSeries, FilterParams]:
    """The filtered force series of a record in time (a filtered table as it is; ``notes``
    gets the unit a raw log's cells were read in) and the filter applied."""
    filt = _filter_params(request)
    units_given = request.force_unit
    if kind == "filtered":
        if units_given not in (None, "N"):
            raise ThrustFitError(source, "a filtered load-cell table is in N; --force-unit "
                                         "applies to raw logs and tables of points")
        series = series_from_table(df, source=source, neutral_pwm_us=neutral,
                                   thrust_column=request.force_column or "thrust",
                                   pwm_column=request.pwm_column or "pwm", command=command)
        return series, filt
    if kind == "loadcell":
        if units_given not in (None, "N"):
            raise ThrustFitError(source, "an ingested load-cell table is in N; --force-unit "
                                         "applies to raw logs and tables of points")
        cells = [c for c in df.columns if str(c).startswith("cell_")]
        rig = LoadCellCalibration(cells=tuple(cells), units="N", time_column="t",
                                  pwm_column=request.pwm_column or "pwm",
                                  neutral_pwm_us=neutral, command_unit=command.unit,
                                  command_full_scale=command.full_scale,
                                  neutral_command=neutral)
    elif rig is None:  # a raw log
        rig = log_calibration(request, df, source, neutral, command)
        if request.force_unit is None and rig.units != "counts":
            notes += [n for n in (unit_note(rig.cells, rig.units, "--force-unit"),) if n]
    series = series_from_log(df, source=source, calibration=rig, filter_params=filt,
                             pwm_tolerance_us=fit.pwm_tolerance_us)
    return series, filt
