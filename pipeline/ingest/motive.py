"""OptiTrack Motive CSV exports (format versions 1.2x): the pose table of its rigid bodies.

The layout (comma-separated, as Motive's File > Export Tracking Data > CSV writes it)::

    Format Version,1.24,Take Name,V4_throw_003,...,Capture Frame Rate,120.000000,
        Export Frame Rate,120.000000,Capture Start Time,2024-04-22 08.22.47.673 PM,...,
        Rotation Type,Quaternion,Length Units,Millimeters,Coordinate Space,Global
    (blank line)
    ,Type,Rigid Body,Rigid Body,...,Marker,...
    ,Name,V4Glider,V4Glider,...,V4Glider:Marker 001,...
    ,ID,9373EBC6...,...
    ,,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,...
    Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,...
    0,0.000000,0.000000,0.000000,0.000000,1.000000,0.000000,0.000000,0.000000,,,
    ...

Line 1 holds ``key,value`` pairs; ``Format Version``, ``Rotation Type`` and ``Length Units``
are required. The rows labelled ``Type``, ``Name`` (and ``ID``, ``Parent``) and the
category row (``Rotation``/``Position``/``Mean Marker Error``...) stand above the column row
starting with ``Frame``; a rigid body's columns are those of Type ``Rigid Body`` under its
Name. Rotation Type ``Quaternion``: Rotation X, Y, Z, W (scalar last, body -> global);
``XYZ``, ``XZY``, ``YXZ``, ``YZX``, ``ZXY``, ``ZYX``: Euler angles in degrees, rotations about the
body's rotated axes in the order named (``XYZ``: R = Rx(X) Ry(Y) Rz(Z); checked on a real
export against its marker positions, tests/data/motive/README.md). Length Units
``Meters``, ``Centimeters`` or ``Millimeters``; converted to m. Time: the ``Time (Seconds)``
column from its first value. The frame is Motive's global frame as measured (Y up by
default); the comparison stage aligns frames.

Lost samples: an empty or NaN cell (occluded body), or a body that was never acquired,
which Motive writes as position 0 with the identity rotation; frozen repeats are detected
as for bags. ``absolute_start`` is ``Capture Start Time`` (local time without a zone, read
as UTC, noted) plus the first time.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.core.errors import IngestError
from pipeline.ingest.exports import (
    check_body_name,
    head_rows,
    local_time_as_utc,
    numeric_block,
    quat_from_intrinsic_euler,
    scalar_first,
    see,
)
from pipeline.ingest.held import held_rule
from pipeline.ingest.pose import pose_table, track_from_stamps

SECTION = "OptiTrack Motive CSV"
LENGTH_UNITS = {"Meters": 1.0, "Centimeters": 0.01, "Millimeters": 0.001}
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")
ROTATION_TYPES = ("Quaternion", *EULER_ORDERS)
REQUIRED = ("Format Version", "Rotation Type", "Length Units")
TIME_COLUMN = "Time (Seconds)"
MAX_HEADER_ROWS = 12
_START_FORMATS = ("%Y-%m-%d %I.%M.%S.%f %p", "%Y-%m-%d %H.%M.%S.%f", "%Y-%m-%d %I.%M.%S %p")


def is_motive(first_line: str) -> bool:
    """True for the first line of a Motive CSV export."""
    return first_line.lstrip("\ufeff").startswith("Format Version,")


def _fail(path: Path, message: str) -> IngestError:
    return IngestError(path, f"{message}; {see(SECTION)}")


def read_header(path: Path) -> dict[str, Any]:
    """The export's settings, its rigid bodies (name -> (category, axis) -> column) and the
    index of the ``Frame`` row. IngestError naming the line otherwise."""
    rows = head_rows(path, MAX_HEADER_ROWS, SECTION)
    first = rows[0] if rows else []
    if not first or first[0] != "Format Version":
        shown = ",".join(first)[:40]
        raise _fail(path, f"line 1 is {shown!r}, not 'Format Version,...'; is this a Motive "
                          "CSV export?")
    info = dict(zip(first[0::2], first[1::2], strict=False))
    missing = [k for k in REQUIRED if not info.get(k)]
    if missing:
        raise _fail(path, f"line 1 lacks {', '.join(missing)}")
    rotation = info["Rotation Type"]
    if rotation not in ROTATION_TYPES:
        raise _fail(path, f"line 1: Rotation Type {rotation!r} is not one of "
                          f"{', '.join(ROTATION_TYPES)}")
    if info["Length Units"] not in LENGTH_UNITS:
        raise _fail(path, f"line 1: Length Units {info['Length Units']!r} is not one of "
                          f"{', '.join(LENGTH_UNITS)}")
    frame_row = next((i for i, r in enumerate(rows) if r and r[0] == "Frame"), None)
    if frame_row is None or frame_row < 2:
        raise _fail(path, "no column row starting with 'Frame' in the first "
                          f"{MAX_HEADER_ROWS} lines; export with the header information on")
    labelled: dict[str, list[str]] = {}
    for r in rows[1:frame_row]:
        label = (r[0] or (r[1] if len(r) > 1 else "")) if r else ""
        if label in ("Type", "Name", "ID", "Parent"):
            labelled[label] = r
    columns = rows[frame_row]
    category = rows[frame_row - 1]
    for need in ("Type", "Name"):
        if need not in labelled:
            raise _fail(path, f"no '{need}' row above the column row (line {frame_row + 1})")
    if TIME_COLUMN not in columns:
        raise _fail(path, f"line {frame_row + 1}: no {TIME_COLUMN!r} column")

    def cell(row: list[str], j: int) -> str:
        return row[j] if j < len(row) else ""

    bodies: dict[str, dict[tuple[str, str], int]] = {}
    for j in range(len(columns)):
        if cell(labelled["Type"], j) == "Rigid Body":
            name = cell(labelled["Name"], j)
            bodies.setdefault(name, {})[(cell(category, j), columns[j])] = j
    return {"info": info, "bodies": bodies, "frame_row": frame_row, "columns": columns}


def _body_columns(path: Path, name: str, cols: Mapping[tuple[str, str], int],
                  rotation: str, line: int) -> tuple[list[int], list[int]]:
    rot_axes = ("X", "Y", "Z", "W") if rotation == "Quaternion" else ("X", "Y", "Z")
    want = [("Rotation", a) for a in rot_axes] + [("Position", a) for a in "XYZ"]
    missing = [f"{c} {a}" for c, a in want if (c, a) not in cols]
    if missing:
        raise _fail(path, f"line {line}: rigid body {name!r} lacks the column(s) "
                          f"{', '.join(missing)} (Rotation Type {rotation})")
    return ([cols[("Rotation", a)] for a in rot_axes], [cols[("Position", a)] for a in "XYZ"])


def read_motive(path: str | Path, bodies: Mapping[str, str] | None = None,
                min_repeats: int = 3, frozen: str | Mapping[str, str] | None = None,
                frozen_where: str = "frozen_repeats") -> pd.DataFrame:
    """Read a Motive CSV export into the pose table.

    Args:
        path: the ``.csv`` export.
        bodies: pose-table body name -> Motive rigid-body name; default every rigid body
            under its own name.
        min_repeats: frozen-repeat threshold (0 = off).
        frozen, frozen_where: held-sample policy (:func:`pipeline.ingest.held.held_rule`;
            default for exports: drop) and how it is named.

    Raises:
        IngestError: not a Motive export, unknown settings, unknown body, bad cells.
    """
    p = Path(path)
    head = read_header(p)
    info, found, frame_row = head["info"], head["bodies"], head["frame_row"]
    if not found:
        raise _fail(p, "the export holds no rigid body (no 'Rigid Body' columns); export "
                       "with Rigid Bodies on")
    wanted = dict(bodies) if bodies else {n: n for n in found}
    unknown = [m for m in wanted.values() if m not in found]
    if unknown:
        raise _fail(p, f"no rigid body {unknown[0]!r} in the export (rigid bodies: "
                       f"{', '.join(found)}); fix --body or the run's bodies")
    rotation = info["Rotation Type"]
    scale = LENGTH_UNITS[info["Length Units"]]
    ncols = len(head["columns"])
    values = numeric_block(p, frame_row + 1, ncols, SECTION)
    time = values[:, head["columns"].index(TIME_COLUMN)]
    if not np.all(np.isfinite(time)):
        i = int(np.flatnonzero(~np.isfinite(time))[0])
        raise _fail(p, f"line {frame_row + 2 + i}: no time in {TIME_COLUMN!r}")
    t0 = float(time[0])
    stamps_ns = np.round((time - t0) * 1e9).astype(np.int64)
    tracks = []
    bodies_meta: dict[str, Any] = {}
    for name, mname in wanted.items():
        check_body_name(p, name, SECTION)
        rcols, pcols = _body_columns(p, mname, found[mname], rotation, frame_row + 1)
        pos = values[:, pcols] * scale
        rot = values[:, rcols]
        if rotation == "Quaternion":
            quat = scalar_first(rot)
            identity = np.all(rot[:, :3] == 0, axis=1) & (np.abs(rot[:, 3]) == 1)
            source = "Rotation X, Y, Z, W (quaternion, scalar last)"
        else:
            quat = quat_from_intrinsic_euler(rotation, np.deg2rad(rot))
            identity = np.all(rot == 0, axis=1)
            source = (f"Rotation {rotation} (deg, intrinsic: R = "
                      + " ".join(f"R{a.lower()}" for a in rotation) + ")")
        lost = ~np.all(np.isfinite(pos), axis=1) | ~np.all(np.isfinite(rot), axis=1)
        lost |= identity & np.all(pos == 0, axis=1)
        pos[lost] = np.nan
        quat[lost] = np.nan
        tracks.append(track_from_stamps(name, stamps_ns, pos, quat, 0, min_repeats,
                                        held=held_rule(frozen, name, "motive", frozen_where)))
        bodies_meta[name] = {"motive_body": mname, "rotation_source": source}
    if not any(tr.valid.any() for tr in tracks):
        raise _fail(p, "no valid rigid-body samples for the selected bodies (all empty, "
                       "NaN or never acquired)")
    start_text = info.get("Capture Start Time", "")
    start = local_time_as_utc(start_text, _START_FORMATS) if start_text else None
    rate = info.get("Export Frame Rate") or info.get("Capture Frame Rate")
    meta: dict[str, Any] = {
        "source": str(p),
        "format": "motive-csv",
        "format_version": info["Format Version"],
        "time_source": f"{TIME_COLUMN} column",
        "absolute_start": None if start is None else start + t0,
        "absolute_start_note": "Motive's Capture Start Time is local time without a zone; "
                               "read as UTC",
        "capture_start_time": start_text or None,
        "frequency_hz": float(rate) if rate else None,
        "frames": int(values.shape[0]),
        "header": dict(info),
        "units_in_file": {"position": info["Length Units"],
                          "rotation": "quaternion" if rotation == "Quaternion" else "deg"},
        "frame": f"Motive {info.get('Coordinate Space', 'Global')} frame as measured "
                 "(Y up by default)",
        "bodies": bodies_meta,
    }
    total = info.get("Total Exported Frames")
    if total and total.isdigit() and int(total) != values.shape[0]:
        meta["frames_note"] = (f"Total Exported Frames is {total}, the file has "
                               f"{values.shape[0]} data lines")
    return pose_table(tracks, meta)
