"""Load-cell logs (thrust runs): CSV in, the load-cell table of DESIGN.md out.

The log is a CSV file with a header line. Its columns (named by the manifest's
``[loadcell]`` table, :class:`pipeline.core.manifest.LoadCellCalibration`):

- time, s (``time_column``), or none: then ``t = i / sample_rate_hz``;
- the thrust command (``pwm_column``) in ``command_unit`` (us by default; raw counts of
  ``command_full_scale``, duty cycle percent or rpm: :mod:`pipeline.core.command`), or none:
  then the run's ``[runs.X.pwm_schedule]`` gives it (:func:`pwm_from_schedule`);
- k cell channels (``cells``), in raw counts (``units = "counts"``), N, or a force unit
  (``mN``, ``kgf``, ``gf``, ``lbf``, ``ozf``: converted to N). A cell whose name states
  another force unit than ``units`` (``weight[g]`` with ``units = "N"``) is refused
  (:func:`check_cell_units`); raw counts are scaled by the user's own factor and never are.

Calibration, per cell i: ``F_i = (raw_i - offset_i) * scale_i`` for counts,
``F_i = (raw_i - offset_i) * u`` otherwise (u: N per unit, 1 for N). Tare: the mean of each
cell over the no-thrust segment, ``tare_i``, is subtracted: ``cell_i = F_i - tare_i``. The
segment is the first ``tare_s`` seconds when given (its command must be neutral), otherwise
detected as the initial samples at the neutral command (within the unit's neutral
tolerance: 0.5 us, 0.5 counts, 0.05 %, 0.5 rpm) before the first step.
``thrust = sum_i cell_i``.

Output columns: ``t`` (s from the first sample), ``pwm`` (the command, in the unit the
metadata's ``command`` states), ``cell_1 .. cell_k`` (N, tared), ``thrust`` (N, tared sum).
``attrs["metadata"]`` records the calibration, the cells' rating and resolution, the command
unit and neutral, the tare segment and values, and how time and command were obtained.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from model.params import G_STANDARD
from pipeline.core.errors import IngestError
from pipeline.core.forceunits import FORCE_UNITS, unit_contradiction
from pipeline.core.manifest import LoadCellCalibration, PwmSchedule

NEUTRAL_TOLERANCE_US = 0.5
#: N per unit of a cell channel (``units``); counts are scaled by ``scale`` instead
CELL_UNIT_N = FORCE_UNITS


def pwm_from_schedule(t: np.ndarray, schedule: PwmSchedule, neutral_pwm_us: float
                      ) -> np.ndarray:
    """PWM command, us, at times ``t`` (s from the log's start) from a manifest staircase.

    Level i holds for ``start_s + i dwell_s <= t < start_s + (i + 1) dwell_s``; before the
    first step and after the last level the command is ``neutral_pwm_us``.
    """
    levels = np.asarray(schedule.levels_pwm_us, dtype=float)
    k = np.floor((np.asarray(t, dtype=float) - schedule.start_s) / schedule.dwell_s)
    inside = (k >= 0) & (k < len(levels))
    out = np.full(np.shape(t), float(neutral_pwm_us))
    out[inside] = levels[k[inside].astype(int)]
    return out


def read_csv_frame(path: str | Path, sep: str = ",") -> pd.DataFrame:
    """Read a CSV file with a header line (cells separated by ``sep``), as strings-or-numbers;
    IngestError when unreadable."""
    p = Path(path)
    try:
        df = pd.read_csv(p, sep=sep, skipinitialspace=True)
    except FileNotFoundError:
        raise IngestError(p, "file not found") from None
    except pd.errors.EmptyDataError:
        raise IngestError(p, "empty file; expected a CSV file with a header line") from None
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise IngestError(p, f"not a readable CSV file ({first})") from err
    if df.empty:
        raise IngestError(p, "no data rows after the header line")
    _check_last_row(p, sep, df.shape[1])
    df.columns = [str(c).strip() for c in df.columns]
    return df


def _check_last_row(p: Path, sep: str, ncols: int) -> None:
    """IngestError when the file ends in the middle of a row (a truncated copy): its last
    line has no newline and fewer cells than the header (pandas would pad it with NaN)."""
    try:
        with open(p, "rb") as fh:
            fh.seek(0, 2)
            size = fh.tell()
            fh.seek(max(0, size - 65536))
            tail = fh.read()
    except OSError:  # a pipe (/dev/stdin) has been read already and cannot be looked at
        return
    if tail.endswith((b"\n", b"\r")):
        return
    last = tail.rsplit(b"\n", 1)[-1].decode("utf-8", errors="replace")
    cells = last.count(sep) + 1
    if cells < ncols:
        raise IngestError(p, f"the last line has {cells} of the header's {ncols} cells and no "
                             "line end: the file ends mid-row (a truncated copy?); re-copy "
                             "or re-export it")


def time_column(df: pd.DataFrame, column: str, path: str | Path) -> np.ndarray:
    """The time column as float64, every cell a finite number (IngestError naming the line)."""
    t = numeric_column(df, column, path, allow_blank=False)
    if not np.all(np.isfinite(t)):
        i = int(np.flatnonzero(~np.isfinite(t))[0])
        raise IngestError(path, f"column {column!r} has a non-finite time on line {i + 2}")
    return t


def numeric_column(df: pd.DataFrame, column: str, path: str | Path, *,
                   allow_blank: bool = True) -> np.ndarray:
    """A column as float64; IngestError naming the first non-numeric cell and its line.

    Blank cells become NaN when ``allow_blank``; line numbers count the header as line 1.
    """
    raw = df[column]
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    bad = np.isnan(values) & raw.notna().to_numpy()
    if not allow_blank:
        bad |= raw.isna().to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        cell = raw.iloc[i]
        what = "a blank cell" if pd.isna(cell) else f"non-numeric value {str(cell)[:40]!r}"
        raise IngestError(path, f"column {column!r} has {what} on line {i + 2}; "
                                "expected numbers")
    return values


def require_columns(df: pd.DataFrame, columns: Sequence[str], path: str | Path,
                    hint: str) -> None:
    """IngestError listing the missing columns and the ones the file has."""
    missing = [c for c in columns if c not in df.columns]
    if missing:
        have = ", ".join(map(str, df.columns[:20])) + (" ..." if len(df.columns) > 20 else "")
        raise IngestError(path, f"missing column(s) {', '.join(missing)} (the file has: "
                                f"{have}); {hint}")


def tare_segment(t: np.ndarray, pwm: np.ndarray, neutral_pwm_us: float,
                 tare_s: float | None, path: str | Path | None, *,
                 tolerance: float = NEUTRAL_TOLERANCE_US, symbol: str = "us"
                 ) -> tuple[np.ndarray, str]:
    """Mask of the no-thrust samples used to tare, and how it was found (the command and
    its neutral in the unit ``symbol``, within ``tolerance`` of neutral)."""
    neutral = np.abs(pwm - neutral_pwm_us) <= tolerance
    word = "pwm" if symbol == "us" else "command"
    if tare_s is not None:  # > 0: LoadCellCalibration checks it
        mask = t < tare_s
        if not mask.any():
            raise IngestError(path, f"no samples in the first tare_s={tare_s:g} s")
        off = mask & ~neutral
        if off.any():
            i = int(np.flatnonzero(off)[0])
            raise IngestError(path, f"tare_s={tare_s:g} s reaches into commanded thrust "
                                    f"({word} {pwm[i]:g} {symbol} at t={t[i]:g} s); shorten "
                                    "tare_s")
        return mask, "tare_s"
    if not neutral[0]:
        raise IngestError(path, f"the log starts at {word} {pwm[0]:g} {symbol}, not at "
                                f"neutral {neutral_pwm_us:g} {symbol}: no no-thrust segment "
                                "to tare from; record one or set tare_s")
    first_step = np.flatnonzero(~neutral)
    end = int(first_step[0]) if len(first_step) else len(t)
    mask = np.zeros(len(t), dtype=bool)
    mask[:end] = True
    return mask, "detected"


CELL_UNITS_REMEDY = 'set units = "{unit}" or rename the column'


def check_cell_units(cal: LoadCellCalibration, path: str | Path | None,
                     declared_by: str | None = None, remedy: str = CELL_UNITS_REMEDY) -> None:
    """IngestError when a cell's name states a force unit other than ``cal.units``
    (``weight[g]`` read in N would be 102 times too large).

    Args:
        cal: the rig (its cells and units).
        path: the log, for the message.
        declared_by: what set ``units``, as the user wrote it (``loadcell.units = "N"``,
            ``--units N``); default ``units = "<units>"``.
        remedy: what to do, ``{unit}`` the unit the name states.
    """
    message = unit_contradiction(cal.cells, cal.units,
                                 declared_by or f'units = "{cal.units}"', remedy)
    if message is not None:
        raise IngestError(path, message)


def loadcell_table(t: np.ndarray, pwm: np.ndarray, raw: np.ndarray,
                   cal: LoadCellCalibration, path: str | Path | None = None,
                   metadata: dict[str, Any] | None = None) -> pd.DataFrame:
    """Calibrate, tare and sum k cell channels: the load-cell table.

    Args:
        t: (n,) s from the log's start.
        pwm: (n,) the command, in ``cal.command_unit``.
        raw: (k, n) cell readings in ``cal.units``.
        cal: the rig calibration.
        path: the log, for error messages.
        metadata: extra metadata to record (time and PWM sources, absolute start).
    """
    check_cell_units(cal, path)
    k = raw.shape[0]
    offset = np.asarray(cal.offset or (0.0,) * k, dtype=float)[:, None]
    if cal.units == "counts":
        forces = (raw - offset) * np.asarray(cal.scale, dtype=float)[:, None]
    else:
        forces = (raw - offset) * CELL_UNIT_N[cal.units]
    dead = [cal.cells[i] for i in range(k) if not np.isfinite(forces[i]).any()]
    if dead:
        raise IngestError(path, f"cell column(s) {', '.join(dead)} hold no numbers (all "
                                "blank or NaN); check the [loadcell] cells")
    command = cal.command
    command.check(pwm, path, error=IngestError)
    mask, source = tare_segment(t, pwm, cal.neutral, cal.tare_s, path,
                                tolerance=command.neutral_tolerance, symbol=command.symbol)
    with np.errstate(invalid="ignore"):
        tare = np.nanmean(np.where(mask[None, :], forces, np.nan), axis=1)
    if not np.all(np.isfinite(tare)):
        bad = [cal.cells[i] for i in range(k) if not np.isfinite(tare[i])]
        raise IngestError(path, f"cell(s) {', '.join(bad)} have no readings in the tare "
                                "segment")
    cells = forces - tare[:, None]
    columns: dict[str, np.ndarray] = {"t": t, "pwm": pwm}
    for i in range(k):
        columns[f"cell_{i + 1}"] = cells[i]
    columns["thrust"] = cells.sum(axis=0)
    table = pd.DataFrame(columns)
    rating_n = cal.rating_kg * G_STANDARD if cal.rating_kg is not None else None
    over = None
    if rating_n is not None:
        with np.errstate(invalid="ignore"):
            over = int((np.abs(forces) > rating_n).any(axis=0).sum())
    idx = np.flatnonzero(mask)
    table.attrs["metadata"] = {
        **(metadata or {}),
        "stream": "loadcell",
        "rows": len(table),
        "cells": {f"cell_{i + 1}": cal.cells[i] for i in range(k)},
        "units": cal.units,
        "scale": list(cal.scale) if cal.units == "counts" else None,
        "offset": offset[:, 0].tolist(),
        "rating_kg": cal.rating_kg,
        "rating_n": rating_n,
        "resolution_n": cal.resolution_n,
        "count_resolution_n": list(cal.scale) if cal.units == "counts" else None,
        "over_rating_samples": over,
        "neutral_pwm": cal.neutral,
        "command": command.as_dict(cal.neutral),
        "tare": {"source": source, "tare_s": cal.tare_s, "t_start": float(t[idx[0]]),
                 "t_end": float(t[idx[-1]]), "samples": len(idx),
                 "values_n": tare.tolist()},
    }
    return table


def read_loadcell(path: str | Path, cal: LoadCellCalibration,
                  schedule: PwmSchedule | None = None) -> pd.DataFrame:
    """Read a load-cell CSV log into the load-cell table (see the module docstring).

    Raises:
        IngestError: unreadable or empty file, missing columns, non-numeric cells, no time
            or PWM source, no no-thrust segment, all-blank channels.
    """
    p = Path(path)
    df = read_csv_frame(p)
    hint = "name the columns in the manifest's [loadcell] table (cells, time_column, pwm_column)"
    needed = list(cal.cells)
    if cal.time_column:
        needed.insert(0, cal.time_column)
    if cal.pwm_column:
        needed.insert(1 if cal.time_column else 0, cal.pwm_column)
    require_columns(df, needed, p, hint)
    meta: dict[str, Any] = {}
    if cal.time_column:
        t_raw = time_column(df, cal.time_column, p)
        t = t_raw - t_raw[0]
        meta["absolute_start"] = float(t_raw[0])
        meta["time"] = {"source": "column", "column": cal.time_column}
    else:
        t = np.arange(len(df), dtype=float) / cal.sample_rate_hz
        meta["absolute_start"] = None
        meta["time"] = {"source": "sample_rate", "sample_rate_hz": cal.sample_rate_hz}
    if cal.pwm_column:
        pwm = numeric_column(df, cal.pwm_column, p, allow_blank=False)
        meta["pwm"] = {"source": "column", "column": cal.pwm_column}
    elif schedule is not None:
        pwm = pwm_from_schedule(t, schedule, cal.neutral)
        meta["pwm"] = {"source": "schedule", "start_s": schedule.start_s,
                       "levels_us": list(schedule.levels_pwm_us), "dwell_s": schedule.dwell_s}
    else:
        raise IngestError(p, "no PWM: the [loadcell] table sets no pwm_column and the run "
                             "has no [runs.X.pwm_schedule]; give one of them")
    raw = np.vstack([numeric_column(df, c, p) for c in cal.cells])
    return loadcell_table(t, pwm, raw, cal, p, meta)
