"""The load-cell rig of a raw log given to ``reconflab thrust``: its cells, their unit and
calibration, from the request and the column names."""

from __future__ import annotations

import re

import pandas as pd

from pipeline.core.command import CommandUnit
from pipeline.core.errors import PipelineError, ThrustFitError
from pipeline.core.forceunits import unit_contradiction
from pipeline.core.manifest import LoadCellCalibration
from pipeline.thrust.points import unit_from_name
from pipeline.thrust.request import FileRequest
from pipeline.thrust.series import cell_columns


def per_cell(values: tuple[float, ...], k: int, key: str) -> tuple[float, ...]:
    """One value per cell of ``k``: a single value is every cell's (``key``: the setting
    an error names)."""
    if not values:
        return ()
    if len(values) == 1:
        values *= k
    if len(values) != k:
        raise ThrustFitError(None, f"give one value or one per cell ({k}), got {len(values)}",
                             key=key)
    return values


def check_force_unit(columns: list[str], unit: str, source: str) -> None:
    """ThrustFitError when a force column's name states another unit than --force-unit."""
    message = unit_contradiction(columns, unit, f"--force-unit {unit}",
                                 "give --force-unit {unit}, or leave it out to read the unit "
                                 "the name states")
    if message is not None:
        raise ThrustFitError(source, message)


def _cells(request: FileRequest, df: pd.DataFrame, source: str) -> list[str]:
    """The cell columns; a log without any is read from its one force column."""
    cells = (list(request.cells) if request.cells is not None
             else cell_columns([str(c) for c in df.columns]))
    if cells:
        return cells
    force = request.force_column
    if force is None:
        named = [c for c in map(str, df.columns)
                 if re.search(r"(?i)thrust|force|weight|load", c)]
        force = named[0] if len(named) == 1 else None
    if force is None:
        raise ThrustFitError(source, "no cell_1..cell_k columns and no single thrust, "
                                     "force or weight column; name them with --cells or "
                                     "--force-column")
    return [force]


def log_calibration(request: FileRequest, df: pd.DataFrame, source: str, neutral: float,
                    command: CommandUnit) -> LoadCellCalibration:
    """The rig of a raw log: the cells are counts with a scale, else in the unit requested,
    else in the one unit their names state, else in N."""
    cells = _cells(request, df, source)
    scale = per_cell(request.cell_scale, len(cells), "scale")
    offset = per_cell(request.cell_offset, len(cells), "offset_counts")
    if offset and not scale:
        raise ThrustFitError(None, "applies to raw counts; give --cell-scale too",
                             key="offset_counts")
    stated = {unit_from_name(c) for c in cells}
    if scale:
        units = "counts"
    elif request.force_unit is not None:
        units = request.force_unit
        check_force_unit(cells, units, source)
    elif len(stated) == 1 and None not in stated:
        units = next(u for u in stated if u is not None)  # as named (weight[g] -> gf)
    elif stated - {None}:
        raise ThrustFitError(source, f"the cells {', '.join(cells)} state different units "
                                     f"or none; give --force-unit")
    else:
        units = "N"
    time_column = request.time_column if request.time_column in df.columns else None
    if time_column is None and request.sample_rate_hz is None:
        raise ThrustFitError(source, f"no time column {request.time_column!r}; give it with "
                                     f"--time-column, or the log's rate with --sample-rate-hz")
    try:
        return LoadCellCalibration(
            cells=tuple(cells), units=units, scale=scale, offset=offset,
            time_column=time_column, sample_rate_hz=request.sample_rate_hz or 200.0,
            pwm_column=request.pwm_column or "pwm", neutral_pwm_us=neutral,
            command_unit=command.unit, command_full_scale=command.full_scale,
            neutral_command=neutral)
    except PipelineError as err:
        raise ThrustFitError(None, err.message, key=err.key) from err
