"""Qualisys QTM 6DOF TSV exports: the pose table of DESIGN.md.

The layout (tab-separated, as QTM writes it)::

    NO_OF_FRAMES    22245
    NO_OF_CAMERAS   4
    NO_OF_BODIES    1
    FREQUENCY       100
    NO_OF_ANALOG    0
    ANALOG_FREQUENCY        0
    DESCRIPTION     --
    TIME_STAMP      2020-01-22, 17:47:17    22107.99179716
    DATA_INCLUDED   6D
    BODY_NAMES      PSVH
    Frame   Time    PSVH X  Y  Z  Roll  Pitch  Yaw  Residual  Rot[0] ... Rot[8]
    1       0.00000 -194.91974  2.24150 ...

Header lines are ``KEY<TAB>value...`` with an upper-case key; NO_OF_FRAMES, NO_OF_BODIES,
FREQUENCY, DATA_INCLUDED (= 6D) and BODY_NAMES are required, other keys are kept in the
metadata. The column header line starts with ``Frame`` (or ``Time``); each body's block
starts at the column ``<name> X`` and holds X, Y, Z (mm), and Roll, Pitch, Yaw (deg) and/or
Rot[0] .. Rot[8], and Residual (mm). Columns may also all carry the body prefix
(``<name> Y``...). Without a Time column, t = (Frame - first frame) / FREQUENCY.

Rotation. ``Rot[0..8]`` hold the body -> global rotation matrix column by column
(R = [[Rot0, Rot3, Rot6], [Rot1, Rot4, Rot7], [Rot2, Rot5, Rot8]]; checked against the
Euler columns of a real export). The matrix is used when present, as it does not depend on
QTM's Euler-angle settings; otherwise the Euler columns are read in QTM's default
"Qualisys standard" convention: rotations about the body's rotated axes in the order roll
(X), pitch (Y), yaw (Z), i.e. R = Rx(roll) Ry(pitch) Rz(yaw) (QTM manual, "Rotation angles
in QTM"). Exports made with another Euler definition must include the matrix.

Lost frames (NaN, or all-zero pose) are invalid; frozen repeats are detected as for bags
(:func:`pipeline.core.posetable.detect_frozen_repeats`). Positions are converted to m. The
frame is QTM's global frame, as measured (the comparison stage aligns frames).
``attrs["metadata"]`` holds the header values, ``absolute_start`` (TIME_STAMP as UTC plus
the first frame's time; QTM writes local time without a zone, noted in
``absolute_start_note``), per-body counts and residual statistics.
"""

from __future__ import annotations

import datetime as dt
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from model.rotation import quat_from_matrix, quat_multiply
from pipeline.core.errors import IngestError
from pipeline.ingest.held import held_rule
from pipeline.ingest.pose import pose_table, track_from_stamps

REQUIRED_KEYS = ("NO_OF_FRAMES", "NO_OF_BODIES", "FREQUENCY", "DATA_INCLUDED", "BODY_NAMES")
INT_KEYS = ("NO_OF_FRAMES", "NO_OF_CAMERAS", "NO_OF_BODIES", "NO_OF_ANALOG")
FLOAT_KEYS = ("FREQUENCY", "ANALOG_FREQUENCY")
ROT_COLUMNS = tuple(f"Rot[{i}]" for i in range(9))
EULER_COLUMNS = ("Roll", "Pitch", "Yaw")
MAX_HEADER_LINES = 200
_KEY_LINE = re.compile(r"^([A-Z][A-Z0-9_]*)(\t.*)?$")


def _header(lines: list[str], path: Path) -> tuple[dict[str, list[str]], int]:
    """The header block as key -> values, and the index of the column header line."""
    header: dict[str, list[str]] = {}
    for i, raw in enumerate(lines):
        line = raw.rstrip("\r\n")
        first = line.split("\t", 1)[0].strip()
        if first in ("Frame", "Time"):
            return header, i
        m = _KEY_LINE.match(line)
        if m is None:
            shown = line[:40] + ("..." if len(line) > 40 else "")
            raise IngestError(
                path,
                f"malformed header at line {i + 1} ({shown!r}): expected "
                "KEY<TAB>value, or the column line starting with Frame; "
                "is this a QTM 6D TSV export?",
            )
        key = m.group(1)
        if key in header:
            raise IngestError(path, f"malformed header at line {i + 1}: {key} appears twice")
        header[key] = [v.strip() for v in line.split("\t")[1:]]
        while header[key] and header[key][-1] == "":
            header[key].pop()
        header[key + "#line"] = [str(i + 1)]
    raise IngestError(
        path,
        "no column header line (Frame, Time, <body> X, ...) after the "
        "header block; export the 6D data with column headers",
    )


def _check_frame_count(path: Path, header: dict[str, list[str]], rows: int) -> None:
    """IngestError when the export holds fewer data lines than its NO_OF_FRAMES says (a
    truncated copy); more lines, or no readable count, pass."""
    declared = header.get("NO_OF_FRAMES", [""])
    if declared and declared[0].isdigit() and rows < int(declared[0]):
        raise IngestError(path, f"{rows} data lines, but NO_OF_FRAMES (line "
                                f"{header['NO_OF_FRAMES#line'][0]}) says {declared[0]}: the "
                                "export is truncated; re-copy or re-export it")


def _parse_header(header: dict[str, list[str]], path: Path) -> dict[str, Any]:
    missing = [k for k in REQUIRED_KEYS if k not in header]
    if missing:
        raise IngestError(
            path,
            f"header lacks {', '.join(missing)}; is this a QTM 6D TSV "
            "export (File > Export > To TSV, 6D data)?",
        )
    info: dict[str, Any] = {}
    for key, values in header.items():
        if key.endswith("#line"):
            continue
        line = header[key + "#line"][0]
        if key in INT_KEYS or key in FLOAT_KEYS:
            try:
                value = int(values[0]) if key in INT_KEYS else float(values[0])
            except (IndexError, ValueError):
                shown = values[0] if values else ""
                kind = "an integer" if key in INT_KEYS else "a number"
                raise IngestError(
                    path, f"malformed header at line {line}: {key} must be {kind}, got {shown!r}"
                ) from None
            info[key] = value
        elif key == "BODY_NAMES":
            info[key] = values
        else:
            info[key] = values[0] if len(values) == 1 else values
    if info["FREQUENCY"] <= 0:
        raise IngestError(
            path,
            f"malformed header at line {header['FREQUENCY#line'][0]}: "
            f"FREQUENCY must be positive, got {info['FREQUENCY']:g}",
        )
    included = info["DATA_INCLUDED"]
    if (included if isinstance(included, str) else " ".join(included)) != "6D":
        raise IngestError(
            path,
            f"DATA_INCLUDED is {included!r}, not 6D; export the 6DOF "
            "(rigid body) data, not 3D markers",
        )
    if len(info["BODY_NAMES"]) != info["NO_OF_BODIES"]:
        raise IngestError(
            path,
            f"malformed header at line {header['BODY_NAMES#line'][0]}: "
            f"BODY_NAMES lists {len(info['BODY_NAMES'])} bodies but "
            f"NO_OF_BODIES is {info['NO_OF_BODIES']}",
        )
    return info


def _time_stamp(info: Mapping[str, Any]) -> tuple[float | None, str | None]:
    """TIME_STAMP's date and time as s since the epoch, read as UTC (QTM gives no zone)."""
    value = info.get("TIME_STAMP")
    text = value if isinstance(value, str) else (value[0] if value else None)
    if not text:
        return None, None
    for fmt in (
        "%Y-%m-%d, %H:%M:%S.%f",
        "%Y-%m-%d, %H:%M:%S",
        "%Y-%m-%d %H:%M:%S.%f",
        "%Y-%m-%d %H:%M:%S",
    ):
        try:
            stamp = dt.datetime.strptime(text.strip(), fmt).replace(tzinfo=dt.UTC)
        except ValueError:
            continue
        return stamp.timestamp(), stamp.replace(tzinfo=None).isoformat()
    return None, text


def _body_blocks(
    columns: list[str], names: list[str], path: Path, line: int
) -> dict[str, dict[str, int]]:
    """Per QTM body, its column names (without the body prefix) -> column index."""
    starts = []
    for name in names:
        key = f"{name} X"
        if key not in columns:
            raise IngestError(
                path,
                f"malformed column header at line {line}: no column "
                f"{key!r} for body {name!r} of BODY_NAMES",
            )
        starts.append(columns.index(key))
    if starts != sorted(starts):
        raise IngestError(
            path,
            f"malformed column header at line {line}: body columns are not in BODY_NAMES order",
        )
    blocks: dict[str, dict[str, int]] = {}
    for k, name in enumerate(names):
        end = starts[k + 1] if k + 1 < len(names) else len(columns)
        block: dict[str, int] = {}
        for j in range(starts[k], end):
            col = columns[j]
            short = col[len(name) + 1 :] if col.startswith(f"{name} ") else col
            if short:
                block[short] = j
        need = ["X", "Y", "Z"]
        missing = [c for c in need if c not in block]
        has_rot = all(c in block for c in ROT_COLUMNS)
        has_euler = all(c in block for c in EULER_COLUMNS)
        if missing or not (has_rot or has_euler):
            what = ", ".join(missing) if missing else "Rot[0..8] or Roll, Pitch, Yaw"
            raise IngestError(
                path, f"malformed column header at line {line}: body {name!r} lacks {what}"
            )
        blocks[name] = block
    return blocks


def _numeric_block(data: pd.DataFrame, path: Path, first_line: int) -> np.ndarray:
    values: np.ndarray = data.apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    text_nan = data.isin(["NaN", "nan", "NAN", "-NaN", "-nan"]).to_numpy()
    bad = np.isnan(values) & data.notna().to_numpy() & ~text_nan
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise IngestError(
            path,
            f"non-numeric value {str(data.iat[r, c])[:40]!r} on line "
            f"{first_line + r} (column {c + 1}); expected numbers",
        )
    return values


def _read_values(p: Path, col_line: int, ncols: int) -> np.ndarray:
    """The data lines as floats (NaN for NaN cells); IngestError naming the first bad cell.

    Parsed as numbers directly (fast); only when that fails is the block read as text to
    find the offending cell and its line.
    """
    opts: dict[str, Any] = {"sep": "\t", "header": None, "skiprows": col_line + 1,
                            "engine": "c", "encoding": "utf-8-sig"}
    try:
        try:
            data = pd.read_csv(p, dtype=float, **opts)
            text = None
        except ValueError:
            data = text = pd.read_csv(p, dtype=str, keep_default_na=False, na_values=[""],
                                      **opts)
    except pd.errors.EmptyDataError:
        raise IngestError(p, "no data lines after the column header") from None
    except pd.errors.ParserError as err:
        first = str(err).strip().splitlines()[0]
        raise IngestError(p, f"malformed data ({first})") from err
    data = data.iloc[:, :ncols]
    if data.empty:
        raise IngestError(p, "no data lines after the column header")
    if data.shape[1] < ncols:
        raise IngestError(p, f"data lines have {data.shape[1]} columns, the column header "
                             f"{ncols}")
    if text is not None:
        return _numeric_block(data, p, col_line + 2)
    block: np.ndarray = data.to_numpy(dtype=float)
    return block


def read_qtm(
    path: str | Path,
    bodies: Mapping[str, str] | None = None,
    rotation: str = "auto",
    min_repeats: int = 3,
    frozen: str | Mapping[str, str] | None = None,
    frozen_where: str = "frozen_repeats",
) -> pd.DataFrame:
    """Read a QTM 6DOF TSV export into the pose table.

    Args:
        path: the ``.tsv`` file.
        bodies: pose-table body name -> QTM body name (BODY_NAMES); default every body
            under its own name.
        rotation: ``"auto"`` (matrix if exported, else Euler), ``"matrix"`` or ``"euler"``.
        min_repeats: frozen-repeat threshold (see ``detect_frozen_repeats``).
        frozen, frozen_where: held-sample policy (:func:`pipeline.ingest.held.held_rule`;
            default for a QTM export: drop, the rows QTM writes again at its fixed rate).

    Raises:
        IngestError: empty or malformed file (naming the line), unknown body, bad values.
    """
    p = Path(path)
    if rotation not in ("auto", "matrix", "euler"):
        raise IngestError(p, f"rotation must be auto, matrix or euler, got {rotation!r}")
    try:
        with open(p, encoding="utf-8-sig", errors="strict") as fh:
            head = [line for _, line in zip(range(MAX_HEADER_LINES), fh, strict=False)]
    except FileNotFoundError:
        raise IngestError(p, "file not found") from None
    except UnicodeDecodeError:
        raise IngestError(p, "not a text file; expected a QTM 6D TSV export") from None
    if not head or not "".join(head).strip():
        raise IngestError(p, "empty file; expected a QTM 6D TSV export")
    header, col_line = _header(head, p)
    info = _parse_header(header, p)
    columns = [c.strip() for c in head[col_line].rstrip("\r\n").split("\t")]
    while columns and columns[-1] == "":
        columns.pop()
    names = list(info["BODY_NAMES"])
    blocks = _body_blocks(columns, names, p, col_line + 1)
    wanted = dict(bodies) if bodies else {n: n for n in names}
    unknown = [q for q in wanted.values() if q not in names]
    if unknown:
        raise IngestError(
            p,
            f"no body {', '.join(map(repr, unknown))} in BODY_NAMES "
            f"({', '.join(names)}); fix the run's bodies mapping",
            key="bodies",
        )
    values = _read_values(p, col_line, len(columns))
    _check_frame_count(p, header, values.shape[0])
    fs = float(info["FREQUENCY"])
    if "Time" in columns:
        time = values[:, columns.index("Time")]
    elif "Frame" in columns:
        frame = values[:, columns.index("Frame")]
        time = (frame - frame[0]) / fs
    else:  # pragma: no cover - _header only stops at Frame or Time
        raise IngestError(p, "no Frame or Time column")
    if not np.all(np.isfinite(time)):
        i = int(np.flatnonzero(~np.isfinite(time))[0])
        raise IngestError(p, f"no time on line {col_line + 2 + i}")
    t0 = float(time[0])
    stamps_ns = np.round((time - t0) * 1e9).astype(np.int64)
    use_matrix = rotation == "matrix" or (
        rotation == "auto" and all(c in blocks[q] for q in wanted.values() for c in ROT_COLUMNS)
    )
    tracks = []
    bodies_meta: dict[str, Any] = {}
    for name, qname in wanted.items():
        block = blocks[qname]
        pos = values[:, [block["X"], block["Y"], block["Z"]]] / 1000.0
        if use_matrix:
            if not all(c in block for c in ROT_COLUMNS):
                raise IngestError(
                    p, f"body {qname!r} has no Rot[0..8] columns; use rotation='euler'"
                )
            rot = values[:, [block[c] for c in ROT_COLUMNS]]
            lost = np.all(rot == 0, axis=1) | ~np.all(np.isfinite(rot), axis=1)
            mats = rot.reshape(-1, 3, 3).transpose(0, 2, 1)  # column-major -> R[row, col]
            det = np.linalg.det(np.where(lost[:, None, None], np.eye(3), mats))
            lost |= np.abs(det - 1.0) > 0.05
            quat = np.full((len(rot), 4), np.nan)
            quat[~lost] = quat_from_matrix(mats[~lost])
            source = "Rot[0..8] (column-major body -> global matrix)"
        else:
            if not all(c in block for c in EULER_COLUMNS):
                raise IngestError(
                    p, f"body {qname!r} has no Roll, Pitch, Yaw columns; use rotation='matrix'"
                )
            ang = np.deg2rad(values[:, [block[c] for c in EULER_COLUMNS]])
            lost = np.all(ang == 0, axis=1) & np.all(pos == 0, axis=1)
            quat = quat_from_euler_xyz_intrinsic(ang[:, 0], ang[:, 1], ang[:, 2])
            source = "Roll, Pitch, Yaw (deg, Qualisys standard: R = Rx Ry Rz)"
        lost |= np.all(pos == 0, axis=1) | ~np.all(np.isfinite(pos), axis=1)
        pos = pos.copy()
        pos[lost] = np.nan
        quat[lost] = np.nan
        rule = held_rule(frozen, name, "qtm", frozen_where)
        tracks.append(track_from_stamps(name, stamps_ns, pos, quat, 0, min_repeats, held=rule))
        residual = values[:, block["Residual"]] if "Residual" in block else None
        res_ok = residual[~lost & np.isfinite(residual)] if residual is not None else None
        bodies_meta[name] = {
            "qtm_body": qname,
            "rotation_source": source,
            "residual_mm": None
            if res_ok is None or not len(res_ok)
            else {"mean": float(res_ok.mean()), "max": float(res_ok.max())},
        }
    if not any(tr.valid.any() for tr in tracks):
        raise IngestError(p, "no valid 6DOF frames for the selected bodies (all NaN or zeros)")
    stamp, stamp_text = _time_stamp(info)
    meta: dict[str, Any] = {
        "source": str(p),
        "format": "qtm-6d-tsv",
        "time_source": "Time column" if "Time" in columns else "Frame / FREQUENCY",
        "absolute_start": None if stamp is None else stamp + t0,
        "absolute_start_note": "QTM TIME_STAMP is local time without a zone; read as UTC",
        "time_stamp": stamp_text,
        "frequency_hz": fs,
        "frames": len(values),
        "header": {k: v for k, v in info.items()},
        "units_in_file": {"position": "mm", "angles": "deg"},
        "bodies": bodies_meta,
    }
    if info["NO_OF_FRAMES"] != len(values):
        meta["frames_note"] = (
            f"NO_OF_FRAMES is {info['NO_OF_FRAMES']}, the file has {len(values)} data lines"
        )
    return pose_table(tracks, meta)


def quat_from_euler_xyz_intrinsic(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray
                                  ) -> np.ndarray:
    """Quaternions [w, x, y, z] of QTM's "Qualisys standard" angles (rad): q = q_x(roll) (x)
    q_y(pitch) (x) q_z(yaw), R = Rx(roll) Ry(pitch) Rz(yaw), rotations about the body's
    rotated axes in the order roll, pitch, yaw (not the ZYX angles of the pose table)."""
    def axis_quat(angle: np.ndarray, axis: int) -> np.ndarray:
        half = 0.5 * np.asarray(angle, dtype=float)
        q = np.zeros((*half.shape, 4))
        q[..., 0] = np.cos(half)
        q[..., 1 + axis] = np.sin(half)
        return q

    return quat_multiply(quat_multiply(axis_quat(roll, 0), axis_quat(pitch, 1)),
                         axis_quat(yaw, 2))
