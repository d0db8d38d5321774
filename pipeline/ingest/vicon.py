"""Vicon CSV exports of rigid objects (Nexus segments / model outputs, Tracker objects).

The layout (comma-separated; one or more sections, each ended by a blank line)::

    Objects                                    <- section name line
    100                                        <- frame rate, Hz
    ,,Box,,,,,,Arm,,,,,                        <- object names, each over its first column
    Frame,Sub Frame,RX,RY,RZ,TX,TY,TZ,RX,...   <- columns
    ,,deg,deg,deg,mm,mm,mm,deg,...             <- units
    1,0,12.5,0,0,1000,0,500,...

Section names read: ``Objects`` (Tracker), ``Segments``, ``Model Outputs``, ``Joints``
(Nexus); the first section whose blocks hold ``RX RY RZ`` and ``TX TY TZ`` is read, other
blocks (marker ``X Y Z`` trajectories, angles) are skipped. Names may carry Tracker's
``Global Angle`` prefix (dropped) and a ``Subject:`` prefix (a body may be named by the part
after the last ``:`` when that is unique). Units: ``mm`` or ``m`` for T, ``deg`` or ``rad`` for R.

Rotation: three columns ``RX RY RZ`` are the helical (rotation) vector, axis times angle
(``rotation = "helical"``, as Vicon documents its segment and object exports; not checked
on a real file), or Euler angles ``rotation = "euler_xyz"`` (R = Rx(RX) Ry(RY) Rz(RZ),
rotations about the rotated axes) when the export was set to Euler;
four columns ``RX RY RZ RW`` are a quaternion (scalar last). Both are body -> global.
Time: t = (Frame - first Frame) / rate + Sub Frame / (rate * sub-frames per frame).

Empty cells (the object was not seen) are lost samples; frozen repeats are detected as for
bags. No sample file under a license that allows shipping it was found; the reader follows
Vicon's documented layout (tests/data/vicon/README.md).
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.core.errors import IngestError
from pipeline.ingest.exports import (
    check_body_name,
    numeric_block,
    quat_from_intrinsic_euler,
    quat_from_rotvec,
    scalar_first,
    see,
)
from pipeline.ingest.held import held_rule
from pipeline.ingest.pose import pose_table, track_from_stamps

SECTION = "Vicon CSV"
SECTIONS = ("Objects", "Segments", "Model Outputs", "Joints", "Trajectories", "Devices")
POSE_SECTIONS = ("Objects", "Segments", "Model Outputs", "Joints")
ROTATIONS = ("helical", "euler_xyz")
LENGTH_UNITS = {"mm": 1e-3, "m": 1.0}
ANGLE_UNITS = {"deg": np.pi / 180.0, "rad": 1.0}


def is_vicon(first_line: str) -> bool:
    """True for the first line of a Vicon CSV export (a section name alone)."""
    return first_line.lstrip("\ufeff").strip().strip(",").strip() in SECTIONS


def _fail(path: Path, message: str) -> IngestError:
    return IngestError(path, f"{message}; {see(SECTION)}")


def _scan(path: Path) -> list[dict[str, Any]]:
    """The file's sections: name, first line index, header rows and the data line range."""
    try:
        with open(path, encoding="utf-8-sig", errors="strict", newline="") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise IngestError(path, "file not found") from None
    except UnicodeDecodeError:
        raise _fail(path, "not a text file") from None
    if not "".join(lines).strip():
        raise _fail(path, "empty file")
    starts = [i for i, line in enumerate(lines) if line.strip().strip(",").strip() in SECTIONS
              and (i == 0 or not lines[i - 1].strip().strip(","))]
    if not starts or starts[0] != next(i for i, s in enumerate(lines) if s.strip()):
        shown = lines[0][:40]
        raise _fail(path, f"line 1 is {shown!r}, not a section name ({', '.join(SECTIONS)}); "
                          "is this a Vicon CSV export?")
    sections = []
    for k, i in enumerate(starts):
        end = starts[k + 1] if k + 1 < len(starts) else len(lines)
        block = lines[i:end]
        stop = next((j for j in range(5, len(block)) if not block[j].strip().strip(",")),
                    len(block))
        rows = [[c.strip() for c in r] for r in csv.reader(block[:5])]
        sections.append({"name": block[0].strip().strip(","), "line": i, "rows": rows,
                         "data": (i + 5, i + stop)})
    return sections


def _blocks(path: Path, sec: dict[str, Any]) -> dict[str, dict[str, tuple[int, str]]]:
    """Object name -> column name -> (index, unit) for one section."""
    rows = sec["rows"]
    line = sec["line"]
    if len(rows) < 5:
        raise _fail(path, f"line {line + 1}: section {sec['name']!r} lacks its frame-rate, "
                          "names, columns and units lines")
    names, columns, units = rows[2], rows[3], rows[4]
    if columns[:2] != ["Frame", "Sub Frame"]:
        raise _fail(path, f"line {line + 4}: the columns line starts with "
                          f"{','.join(columns[:2])!r}, not 'Frame,Sub Frame'")
    blocks: dict[str, dict[str, tuple[int, str]]] = {}
    current = None
    for j in range(2, len(columns)):
        name = names[j] if j < len(names) else ""
        if name:
            current = name.removeprefix("Global Angle ").strip()
            blocks[current] = {}
        if current is not None and columns[j]:
            blocks[current][columns[j]] = (j, units[j] if j < len(units) else "")
    return blocks


def _is_pose(block: Mapping[str, Any]) -> bool:
    return all(c in block for c in ("RX", "RY", "RZ", "TX", "TY", "TZ"))


def _match(found: Mapping[str, Any], wanted: str) -> str | None:
    if wanted in found:
        return wanted
    short = [n for n in found if n.rsplit(":", 1)[-1] == wanted]
    return short[0] if len(short) == 1 else None


def read_vicon(path: str | Path, bodies: Mapping[str, str] | None = None,
               rotation: str = "helical", min_repeats: int = 3,
               frozen: str | Mapping[str, str] | None = None,
               frozen_where: str = "frozen_repeats") -> pd.DataFrame:
    """Read a Vicon CSV export into the pose table.

    Args:
        path: the ``.csv`` export.
        bodies: pose-table body name -> Vicon object / segment name; default every object
            (named by the part after its last ``:``).
        rotation: ``"helical"`` or ``"euler_xyz"`` for three rotation columns.
        min_repeats: frozen-repeat threshold (0 = off).
        frozen, frozen_where: held-sample policy (:func:`pipeline.ingest.held.held_rule`;
            default for exports: drop) and how it is named.

    Raises:
        IngestError: not a Vicon export, no rigid objects, unknown body, bad units or cells.
    """
    p = Path(path)
    if rotation not in ROTATIONS:
        raise _fail(p, f"rotation must be one of {', '.join(ROTATIONS)}, got {rotation!r}")
    sections = _scan(p)
    chosen = None
    for sec in sections:
        if sec["name"] not in POSE_SECTIONS:
            continue
        blocks = {n: b for n, b in _blocks(p, sec).items() if _is_pose(b)}
        if blocks:
            chosen = sec
            break
    if chosen is None:
        names = ", ".join(s["name"] for s in sections)
        raise _fail(p, f"no section holds rigid objects (RX RY RZ TX TY TZ columns); "
                       f"sections: {names}; export Objects (Tracker) or Segments (Nexus)")
    line = chosen["line"]
    rate_row = chosen["rows"][1]
    try:
        rate_hz = float(rate_row[0])
    except (IndexError, ValueError):
        raise _fail(p, f"line {line + 2}: the frame rate is {','.join(rate_row)[:20]!r}, "
                       "not a number") from None
    if not rate_hz > 0:
        raise _fail(p, f"line {line + 2}: the frame rate must be positive, got {rate_hz:g}")
    if bodies:
        wanted = {}
        for name, vname in bodies.items():
            got = _match(blocks, vname)
            if got is None:
                raise _fail(p, f"no object {vname!r} in section {chosen['name']!r} (objects: "
                               f"{', '.join(blocks)}); fix --body or the run's bodies")
            wanted[name] = got
    else:
        shorts = [n.rsplit(":", 1)[-1] for n in blocks]
        use = shorts if len(set(shorts)) == len(shorts) else list(blocks)
        wanted = dict(zip(use, blocks, strict=True))
    first, stop = chosen["data"]
    ncols = len(chosen["rows"][3])
    values = numeric_block(p, first, ncols, SECTION, nrows=stop - first)
    frame, sub = values[:, 0], values[:, 1]
    if not (np.all(np.isfinite(frame)) and np.all(np.isfinite(sub))):
        i = int(np.flatnonzero(~(np.isfinite(frame) & np.isfinite(sub)))[0])
        raise _fail(p, f"line {first + 1 + i}: no Frame or Sub Frame")
    per_frame = float(sub.max()) + 1.0
    time = (frame - frame[0]) / rate_hz + sub / (rate_hz * per_frame)
    stamps_ns = np.round(time * 1e9).astype(np.int64)
    tracks = []
    bodies_meta: dict[str, Any] = {}
    for name, vname in wanted.items():
        check_body_name(p, name, SECTION)
        block = blocks[vname]
        scales = []
        for axis in ("TX", "TY", "TZ"):
            unit = block[axis][1]
            if unit not in LENGTH_UNITS:
                raise _fail(p, f"line {line + 5}, column {block[axis][0] + 1}: unit {unit!r} "
                               f"of {vname} {axis} is not one of {', '.join(LENGTH_UNITS)}")
            scales.append(LENGTH_UNITS[unit])
        pos = values[:, [block[a][0] for a in ("TX", "TY", "TZ")]] * np.array(scales)
        if "RW" in block:
            rot = values[:, [block[a][0] for a in ("RX", "RY", "RZ", "RW")]]
            quat = scalar_first(rot)
            source = "RX RY RZ RW (quaternion, scalar last)"
        else:
            unit = block["RX"][1]
            if unit not in ANGLE_UNITS or any(block[a][1] != unit for a in ("RY", "RZ")):
                raise _fail(p, f"line {line + 5}, column {block['RX'][0] + 1}: units of "
                               f"{vname} RX RY RZ must be one of {', '.join(ANGLE_UNITS)}, "
                               "all the same")
            rot = values[:, [block[a][0] for a in ("RX", "RY", "RZ")]] * ANGLE_UNITS[unit]
            if rotation == "helical":
                quat = quat_from_rotvec(rot)
                source = f"RX RY RZ (helical vector, {unit})"
            else:
                quat = quat_from_intrinsic_euler("XYZ", rot)
                source = f"RX RY RZ (Euler XYZ, {unit}: R = Rx Ry Rz)"
        lost = ~np.all(np.isfinite(pos), axis=1) | ~np.all(np.isfinite(rot), axis=1)
        pos[lost] = np.nan
        quat[lost] = np.nan
        tracks.append(track_from_stamps(name, stamps_ns, pos, quat, 0, min_repeats,
                                        held=held_rule(frozen, name, "vicon", frozen_where)))
        bodies_meta[name] = {"vicon_object": vname, "rotation_source": source}
    if not any(tr.valid.any() for tr in tracks):
        raise _fail(p, "no valid samples for the selected objects (all cells empty)")
    meta: dict[str, Any] = {
        "source": str(p),
        "format": "vicon-csv",
        "section": chosen["name"],
        "time_source": "Frame / frame rate (+ Sub Frame)",
        "absolute_start": None,
        "absolute_start_note": "a Vicon CSV export holds no wall-clock time",
        "frequency_hz": rate_hz,
        "first_frame": int(frame[0]),
        "frames": int(values.shape[0]),
        "rotation": rotation,
        "frame": "Vicon global frame as measured (Z up by default)",
        "bodies": bodies_meta,
    }
    return pose_table(tracks, meta)
