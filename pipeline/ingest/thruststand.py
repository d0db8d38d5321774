"""Thrust-stand exports (Tyto Robotics / RCbenchmark 1520, 1580/1585 series) as thrust data.

The stand's software writes a CSV file whose header states each column's unit:
``Time (s)``, ``ESC signal (µs)``, ``Servo 1 (µs)`` .. ``Servo 3 (µs)``, ``AccX (g)`` ..,
``Torque (N·m)``, ``Thrust (gf)`` (or ``(kgf)``, ``(N)``, ``(lbf)``, ``(ozf)``, as set in
the software), ``Voltage (V)``, ``Current (A)``, ``Motor Electrical Speed (RPM)``,
``Motor Optical Speed (RPM)``, powers, efficiencies, ``Vibration (g)``, ``App message``
(often followed by an empty column from a trailing comma; the first header may carry a
UTF-8 byte-order mark).

Two shapes are read:

- **one row per command** (the stand's "steps" and "ramp" scripts write one averaged sample
  per ESC level; their times need not increase): a table of (command, thrust) points,
  fitted as points (:func:`read_stand_export` -> ``kind = "points"``);
- **a time series** (continuous recording: time strictly increasing and each command held
  for several rows): a load-cell log with one force channel, ingested and filtered like any
  log (``kind = "log"``).

The command is the ``ESC signal`` in microseconds; the thrust is converted to N from the
unit in its header (:mod:`pipeline.core.forceunits`); a header without a unit is refused.
Torque in N·m and the speeds in rpm are kept beside it as stated.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.core.errors import IngestError
from pipeline.core.forceunits import FORCE_UNITS, force_unit_from_name

#: the ESC's zero throttle, us: stands drive one-way hobby ESCs (1000..2000 us)
STAND_NEUTRAL_US = 1000.0
LOG_MIN_RUN = 3  # rows per command (median) from which an export is a time series


def _norm(name: str) -> str:
    return re.sub(r"\s+", " ", str(name).replace("\ufeff", "").strip().lower())


def _find(columns: Sequence[str], pattern: str) -> str | None:
    hits = [c for c in columns if re.fullmatch(pattern, _norm(c))]
    return hits[0] if hits else None


def esc_column(columns: Sequence[str]) -> str | None:
    """The ``ESC signal (µs)`` column (also spelled ``(us)``, ``(μs)``), or None."""
    return _find(columns, r"esc signal \((µs|μs|us)\)")


def thrust_column(columns: Sequence[str]) -> str | None:
    """The ``Thrust (<unit>)`` column, or None."""
    return _find(columns, r"thrust( \(.*\))?")


def is_stand_export(columns: Sequence[str]) -> bool:
    """True when the header is a Tyto / RCbenchmark export (an ESC-signal and a thrust
    column)."""
    cols = [str(c) for c in columns]
    return esc_column(cols) is not None and thrust_column(cols) is not None


@dataclass(frozen=True, eq=False)
class StandExport:
    """A thrust-stand export read into the pipeline's units.

    Attributes:
        kind: ``"points"`` (one row per command) or ``"log"`` (a time series).
        table: ``pwm`` (us), ``thrust`` (N), and when present ``t`` (s from the first row),
            ``torque_nm`` (N·m), ``rpm_electrical``, ``rpm_optical`` (rpm), ``voltage_v``,
            ``current_a``.
        columns: pipeline column -> the export's header.
        force_unit: the thrust header's unit (converted to N).
        notes: how the export was read, for the fit document.
    """

    kind: str
    table: pd.DataFrame
    columns: dict[str, str]
    force_unit: str
    notes: tuple[str, ...] = field(default=())


_EXTRA = {  # pipeline column -> header pattern (units as the stand writes them)
    "torque_nm": r"torque \(n·m\)|torque \(n\.m\)|torque \(nm\)|torque \(n m\)",
    "rpm_electrical": r"motor electrical speed \(rpm\)",
    "rpm_optical": r"motor optical speed \(rpm\)",
    "voltage_v": r"voltage \(v\)",
    "current_a": r"current \(a\)",
}


def _numbers(df: pd.DataFrame, column: str, path: str | Path) -> np.ndarray:
    raw = df[column]
    v = pd.to_numeric(raw, errors="coerce").to_numpy(float)
    bad = np.isnan(v) & raw.notna().to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise IngestError(path, f"column {column!r} has non-numeric value "
                                f"{str(raw.iloc[i])[:40]!r} on line {i + 2}; expected numbers")
    return v


def read_stand_export(df: pd.DataFrame, path: str | Path) -> StandExport:
    """Read a Tyto / RCbenchmark export (see the module docstring).

    Raises:
        IngestError: not an export (no ESC signal or thrust column), a thrust header without
            a unit, non-numeric cells, no rows with both a command and a thrust.
    """
    cols = [str(c) for c in df.columns]
    esc, thrust = esc_column(cols), thrust_column(cols)
    if esc is None or thrust is None:
        raise IngestError(path, "not a Tyto / RCbenchmark export: expected the columns "
                                "'ESC signal (µs)' and 'Thrust (<unit>)' (docs/formats.md)")
    unit = force_unit_from_name(thrust)
    if unit is None:
        raise IngestError(path, f"column {thrust!r} states no force unit; expected "
                                f"'Thrust (<unit>)' with one of {', '.join(FORCE_UNITS)}")
    pwm = _numbers(df, esc, path)
    force = _numbers(df, thrust, path) * FORCE_UNITS[unit]
    keep = np.isfinite(pwm) & np.isfinite(force)
    if not keep.any():
        raise IngestError(path, f"no row has both {esc!r} and {thrust!r}")
    columns = {"pwm": esc, "thrust": thrust}
    out: dict[str, np.ndarray] = {"pwm": pwm[keep], "thrust": force[keep]}
    for name, pattern in _EXTRA.items():
        c = _find(cols, pattern)
        if c is not None:
            out[name] = _numbers(df, c, path)[keep]
            columns[name] = c
    notes = [f"Tyto / RCbenchmark export: command {esc!r} (us), thrust {thrust!r} "
             f"({unit}, converted to N)"]
    tcol = _find(cols, r"time \(s\)")
    kind = "points"
    if tcol is not None:
        t = _numbers(df, tcol, path)[keep]
        runs = np.diff(np.flatnonzero(np.r_[True, np.diff(out["pwm"]) != 0, True]))
        increasing = bool(np.all(np.isfinite(t)) and np.all(np.diff(t) > 0))
        if increasing and len(runs) and float(np.median(runs)) >= LOG_MIN_RUN:
            kind = "log"
            out = {"t": t - t[0], **out}
            columns["t"] = tcol
            notes.append(f"a time series: each command held for {float(np.median(runs)):g} "
                         f"rows (median); ingested and filtered as a load-cell log")
    if kind == "points":
        notes.append("one row per command (the stand's own averaged samples): fitted as "
                     "points, unweighted")
    return StandExport(kind, pd.DataFrame(out), columns, unit, tuple(notes))
