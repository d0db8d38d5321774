"""Load-cell records as (t, PWM, filtered thrust) series ready for plateau detection.

Two routes:

- :func:`series_from_table`: a load-cell table (DESIGN.md: ``t`` s, ``pwm`` us,
  ``cell_1..cell_k`` N, ``thrust`` N tared sum) that the filter stage has already
  filtered: checked and used as it is.
- :func:`series_from_log`: a raw log (time, PWM, cells) that still needs the ingest and
  filter stages: it goes through exactly the functions make runs,
  :func:`pipeline.ingest.loadcell.loadcell_table` (calibration, tare on the initial
  neutral segment, sum) and :func:`pipeline.filter.filtering.filter_loadcell_table` (uniform
  time base, short gaps bridged, long gaps split, 6th-order zero-phase Butterworth then
  the moving mean of ``mean_window_s`` seconds, 2.5 s by default: the paper's 500 samples
  at 200 Hz); their errors become :class:`ThrustFitError`.

Both check what the fit needs first: time strictly increasing, the command plausible in
its unit (us: 800..2200 us; counts, percent, rpm: :mod:`pipeline.core.command`), cells with
numbers. When the record has no command channel the command comes from the manifest's
schedule. :func:`check_mean_window` then refuses a mean filter longer than the shortest
plateau of the command.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from pipeline.core.command import CommandUnit
from pipeline.core.errors import FilterError, IngestError, ThrustFitError
from pipeline.core.manifest import LoadCellCalibration, PwmSchedule
from pipeline.filter.filtering import butter_lowpass, filter_loadcell_table, moving_mean
from pipeline.ingest.loadcell import loadcell_table, pwm_from_schedule
from pipeline.thrust.plateaus import check_pwm_steps
from pipeline.thrust.points import check_pwm_plausible


def step_settle_s(fs: float, cutoff_hz: float, order: int, mean_window: int,
                  tol: float = 1e-3) -> float:
    """Half-width of the load-cell filter's step response, s: beyond it (on both sides of
    a step) the filtered step is within ``tol`` of the unfiltered one."""
    half = mean_window + int(20 * fs / cutoff_hz) + 10
    x = np.zeros(2 * half + 1)
    x[half:] = 1.0
    y = moving_mean(butter_lowpass(x, fs, cutoff_hz, order), mean_window)
    off = np.flatnonzero(np.abs(y - x) > tol)
    if off.size == 0:
        return 0.0
    return float(max(half - off[0], off[-1] - half + 1)) / fs


def settle_from_metadata(metadata: Mapping[str, Any], fs: float) -> float:
    """:func:`step_settle_s` of the filter recorded in a filtered table's metadata
    (``metadata["filter"]["parameters"]``), or 0 when none is recorded."""
    params = (metadata.get("filter") or {}).get("parameters") if metadata else None
    if not isinstance(params, Mapping):
        return 0.0
    try:
        return step_settle_s(fs, float(params["cutoff_hz"]), int(params["order"]),
                             int(params.get("mean_window", 1)))
    except (KeyError, TypeError, ValueError, FilterError):
        return 0.0


@dataclass(frozen=True, eq=False)
class ForceSeries:
    """A filtered thrust record.

    Attributes:
        t: time, s (strictly increasing).
        pwm: PWM command, us (NaN where unknown).
        force: filtered thrust, N (NaN where missing).
        sample_rate_hz: nominal rate, Hz.
        settle_s: the filter's step-response half-width, s (0 when unknown).
        metadata: the table's metadata (calibration, tare, filter report).
        notes: what was done, for the provenance.
        command: the unit of ``pwm`` (us unless stated).
    """

    t: np.ndarray
    pwm: np.ndarray
    force: np.ndarray
    sample_rate_hz: float
    settle_s: float = 0.0
    metadata: Mapping[str, Any] | None = None
    notes: tuple[str, ...] = ()
    command: CommandUnit = field(default_factory=CommandUnit)


def _numeric(df: pd.DataFrame, column: str, source: str) -> np.ndarray:
    if column not in df.columns:
        raise ThrustFitError(source, f"no column {column!r} (columns: "
                                     f"{', '.join(map(str, df.columns))})")
    return pd.to_numeric(df[column], errors="coerce").to_numpy(float)


def check_time(t: np.ndarray, source: str) -> None:
    """Time must be finite and strictly increasing."""
    if t.size < 2:
        raise ThrustFitError(source, f"{t.size} sample(s); a load-cell log needs a time series")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ThrustFitError(source, f"time is missing or not a number on row {bad[0] + 1}")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        i = int(back[0])
        raise ThrustFitError(source, f"time goes backwards (or repeats) at row {i + 2}: "
                                     f"{t[i]:.6g} s then {t[i + 1]:.6g} s; sort the log or "
                                     f"split it into records")


def _pwm(df: pd.DataFrame, t: np.ndarray, pwm_column: str | None,
         schedule: PwmSchedule | None, neutral_pwm_us: float, source: str,
         command: CommandUnit | None = None) -> tuple[np.ndarray, str]:
    command = command or CommandUnit()
    if pwm_column is not None and pwm_column in df.columns:
        pwm = _numeric(df, pwm_column, source)
        if np.isfinite(pwm).any():
            check_pwm_plausible(pwm, source, command)
            what = "PWM" if command.unit == "us" else f"command in {command.describe()}"
            return pwm, f"{what} from column {pwm_column!r}"
        if schedule is None:
            raise ThrustFitError(source, f"column {pwm_column!r} has no PWM values; fix it or "
                                         f"give a pwm_schedule in the manifest")
    if schedule is None:
        raise ThrustFitError(source, f"no PWM column {pwm_column!r} and no pwm_schedule; give "
                                     f"--pwm-column or a [runs.X.pwm_schedule] in the manifest")
    pwm = pwm_from_schedule(t - t[0], schedule, neutral_pwm_us)
    check_pwm_plausible(pwm, source, command)
    return pwm, (f"PWM from the manifest schedule (start {schedule.start_s:g} s, "
                 f"{len(schedule.levels_pwm_us)} levels, dwell {schedule.dwell_s:g} s)")


def cell_columns(columns: Sequence[str]) -> list[str]:
    """Columns named like ``cell_1``, ``cell2``, ``Cell 3``, in natural order."""
    hits = [(int(m.group(1)), c) for c in map(str, columns)
            if (m := re.fullmatch(r"(?i)cell[ _]?(\d+)", c))]
    return [c for _, c in sorted(hits)]


def _check_force(df: pd.DataFrame, columns: list[str], source: str) -> None:
    for c in columns:
        if not np.isfinite(_numeric(df, c, source)).any():
            raise ThrustFitError(source, f"column {c!r} is all NaN or empty: the load cell "
                                         f"recorded nothing usable; check the log or the cells")


def series_from_table(df: pd.DataFrame, *, source: str, neutral_pwm_us: float = 1500.0,
                      thrust_column: str = "thrust", pwm_column: str | None = "pwm",
                      schedule: PwmSchedule | None = None,
                      settle_s: float | None = None,
                      command: CommandUnit | None = None) -> ForceSeries:
    """A series from an already filtered load-cell table (see the module docstring).

    Args:
        df: the table (``t``, ``pwm``, ``thrust``, ...); ``df.attrs["metadata"]`` may hold
            the filter report of the filter stage.
        source: file name for error messages.
        neutral_pwm_us: neutral PWM, us (used by a schedule outside its levels).
        thrust_column: the filtered thrust, N.
        pwm_column: the PWM column, or None to use ``schedule``.
        schedule: PWM schedule when the table has no PWM values.
        settle_s: step-response half-width of the applied filter, s (None: from the
            metadata's filter report, else 0).
        command: the command's unit (None: the metadata's ``command``, else us).
    """
    meta = dict(df.attrs.get("metadata") or {})
    command = command or command_from_metadata(meta)
    df = df.copy(deep=False)
    df.attrs = {}  # pandas deep-copies attrs on every column access
    t = _numeric(df, "t", source)
    check_time(t, source)
    _check_force(df, [thrust_column], source)
    force = _numeric(df, thrust_column, source)
    pwm, note = _pwm(df, t, pwm_column, schedule, neutral_pwm_us, source, command)
    fs = 1.0 / float(np.median(np.diff(t)))
    settle = settle_from_metadata(meta, fs) if settle_s is None else settle_s
    return ForceSeries(t, pwm, force, fs, settle, meta, (note, "filtered upstream"), command)


def command_from_metadata(meta: Mapping[str, Any]) -> CommandUnit:
    """The command unit a load-cell table's metadata records (``command``), else us."""
    c = meta.get("command") if meta else None
    if isinstance(c, Mapping) and c.get("unit"):
        return CommandUnit(str(c["unit"]), c.get("full_scale"))
    return CommandUnit()


def mean_window_s(metadata: Mapping[str, Any] | None) -> tuple[float, int, float] | None:
    """(window s, window samples, rate Hz) of the moving mean recorded in a filtered
    table's metadata, or None when no filter report is recorded."""
    rep = (metadata or {}).get("filter") if metadata else None
    if not isinstance(rep, Mapping):
        return None
    params = rep.get("parameters") or {}
    fs = rep.get("filter_fs_hz") or rep.get("fs_hz")
    if fs is None:
        return None
    try:
        n = int(params.get("mean_window", 1))
        fs = float(fs)
    except (TypeError, ValueError):
        return None
    return (n / fs, n, fs) if fs > 0 else None


def command_dwells(t: np.ndarray, pwm: np.ndarray, tol: float) -> list[tuple[float, float]]:
    """(command, dwell s) of each run of a constant command (within ``tol``), in order."""
    ok = np.isfinite(pwm)
    if not ok.any():
        return []
    tt, pp = t[ok], pwm[ok]
    cut = np.flatnonzero(np.abs(np.diff(pp)) > tol) + 1
    starts = np.r_[0, cut]
    ends = np.r_[cut, len(pp)]
    dt = float(np.median(np.diff(tt))) if len(tt) > 1 else 0.0
    return [(float(pp[a]), float(tt[b - 1] - tt[a] + dt)) for a, b in zip(starts, ends,
                                                                         strict=True)]


def check_mean_window(series: ForceSeries, min_dwell_s: float, tol: float, source: str
                      ) -> dict[str, float] | None:
    """Refuse a moving mean longer than the shortest command plateau (of at least
    ``min_dwell_s``): it would average neighbouring levels. Returns the window and the
    shortest dwell (for the provenance), or None when the filter is not recorded.

    Raises:
        ThrustFitError: key ``mean_window_s``, with the window (s and samples at the rate)
            and the shortest plateau (s, its command).
    """
    win = mean_window_s(series.metadata)
    if win is None:
        return None
    window_s, n, fs = win
    plateaus = [(c, d) for c, d in command_dwells(series.t, series.pwm, tol) if d >= min_dwell_s]
    if not plateaus:
        return {"mean_window_s": window_s, "mean_window_samples": n, "filter_fs_hz": fs}
    cmd, dwell = min(plateaus, key=lambda p: p[1])
    if window_s > dwell:
        raise ThrustFitError(
            source, f"the mean filter spans {window_s:g} s ({n} samples at {fs:g} Hz), longer "
                    f"than the shortest command plateau ({dwell:g} s at {cmd:g} "
                    f"{series.command.symbol}): it would average neighbouring levels; shorten "
                    f"it below {dwell:g} s", key="mean_window_s")
    return {"mean_window_s": window_s, "mean_window_samples": n, "filter_fs_hz": fs,
            "shortest_plateau_s": dwell}


def series_from_log(df: pd.DataFrame, *, source: str, calibration: LoadCellCalibration,
                    filter_params: Any, schedule: PwmSchedule | None = None,
                    pwm_tolerance_us: float = 2.0) -> ForceSeries:
    """Ingest and filter a raw load-cell log with the pipeline's own stages.

    Args:
        df: the raw log (columns named by ``calibration``).
        source: file name for error messages.
        calibration: the rig (cells, units, scale, time and PWM columns, neutral, tare).
        filter_params: :class:`pipeline.filter.filtering.FilterParams` of the load-cell stream.
        schedule: PWM schedule when the log has no PWM column.
        pwm_tolerance_us: PWM jitter that is not a step, us (constant-PWM check).
    """
    cal = calibration
    if cal.time_column is not None:
        t = _numeric(df, cal.time_column, source)
        check_time(t, source)
    else:
        t = np.arange(len(df), dtype=float) / cal.sample_rate_hz
    missing = [c for c in cal.cells if c not in df.columns]
    if missing:
        raise ThrustFitError(source, f"no cell column(s) {', '.join(missing)} (columns: "
                                     f"{', '.join(map(str, df.columns))}); name them with --cells")
    _check_force(df, list(cal.cells), source)
    pwm, note = _pwm(df, t, cal.pwm_column, schedule, cal.neutral, source, cal.command)
    check_pwm_steps(pwm, pwm_tolerance_us, source)
    raw = np.vstack([_numeric(df, c, source) for c in cal.cells])
    try:
        table = loadcell_table(t - t[0], pwm, raw, cal, source,
                               {"absolute_start": float(t[0]), "pwm": {"source": note}})
        out = filter_loadcell_table(table, filter_params)
    except (IngestError, FilterError) as err:  # a setting's error is the caller's to place
        raise ThrustFitError(err.path or (None if err.key else source), err.message,
                             key=err.key) from err
    meta = dict(out.attrs.get("metadata") or {})
    out.attrs = {}  # pandas deep-copies attrs on every column access
    tt = out["t"].to_numpy(float)
    fs = 1.0 / float(np.median(np.diff(tt)))
    applied = (meta.get("filter") or {}).get("parameters") or {}
    settle = step_settle_s(fs, filter_params.cutoff_hz, filter_params.order,
                           int(applied.get("mean_window", filter_params.mean_window)))
    return ForceSeries(tt, out["pwm"].to_numpy(float), out["thrust"].to_numpy(float), fs,
                       settle, meta,
                       (note, "ingested and filtered by pipeline.ingest.loadcell and "
                              "pipeline.filter.filtering"), cal.command)
