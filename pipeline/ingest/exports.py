"""Shared parts of the export readers (Motive, Vicon, TUM, EuRoC): the first lines of a
text file, a numeric data block with the line of its first bad cell, and rotation
conversions into the pose table's ``[w, x, y, z]`` quaternion (body -> tracking frame).

Every reader's errors name the file, the line (and column where it helps) and the section
of docs/formats.md that lists the format's keys.
"""

from __future__ import annotations

import csv
import datetime as dt
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.core.errors import IngestError

DOCS = "docs/formats.md"


def see(section: str) -> str:
    """The pointer appended to a reader's errors: ``see docs/formats.md, "<section>"``."""
    return f'see {DOCS}, "{section}"'


def head_rows(path: Path, n: int, section: str, delimiter: str = ",") -> list[list[str]]:
    """The first ``n`` lines of a text file as CSV rows (cells stripped).

    Raises:
        IngestError: missing, binary or empty file.
    """
    try:
        with open(path, encoding="utf-8-sig", errors="strict", newline="") as fh:
            lines = [line for _, line in zip(range(n), fh, strict=False)]
    except FileNotFoundError:
        raise IngestError(path, "file not found") from None
    except UnicodeDecodeError:
        raise IngestError(path, f"not a text file; {see(section)}") from None
    except IsADirectoryError:
        raise IngestError(path, f"a folder, not a file; {see(section)}") from None
    if not "".join(lines).strip():
        raise IngestError(path, f"empty file; {see(section)}")
    rows = list(csv.reader(lines, delimiter=delimiter))
    return [[c.strip() for c in r] for r in rows]


def numeric_block(path: Path, skiprows: int, ncols: int, section: str, *,
                  sep: str = ",", nrows: int | None = None, comment: str | None = None
                  ) -> np.ndarray:
    """The data lines after ``skiprows`` lines as an (n, ncols) float array; empty cells
    are NaN. IngestError naming the line (and column) of the first line whose number of
    fields differs from ``ncols`` (a truncated or malformed line) or non-numeric cell."""
    _check_fields(path, skiprows, ncols, section, sep, nrows, comment)
    opts: dict[str, Any] = {"sep": sep, "header": None, "skiprows": skiprows, "nrows": nrows,
                            "names": range(ncols), "usecols": range(ncols),
                            "encoding": "utf-8-sig", "comment": comment,
                            "skip_blank_lines": True, "index_col": False}
    try:
        try:
            values: np.ndarray = pd.read_csv(path, dtype=float, engine="c",
                                             **opts).to_numpy(dtype=float)
        except ValueError:
            text = pd.read_csv(path, dtype=str, keep_default_na=False, na_values=[""],
                               engine="c", **opts)
        else:
            text = None
    except pd.errors.EmptyDataError:
        raise IngestError(path, f"no data lines after the header; {see(section)}") from None
    except pd.errors.ParserError as err:
        first = str(err).strip().splitlines()[0]
        raise IngestError(path, f"malformed data ({first}); {see(section)}") from None
    if text is None:
        if values.shape[0] == 0:
            raise IngestError(path, f"no data lines after the header; {see(section)}")
        return values
    numbers: np.ndarray = text.apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float)
    nan_text = text.isin(["NaN", "nan", "NAN", "-nan", "-NaN"]).to_numpy()
    bad = np.isnan(numbers) & text.notna().to_numpy() & ~nan_text
    if bad.any():
        r, c = np.argwhere(bad)[0]
        line = _data_line(path, skiprows, int(r), comment)
        raise IngestError(path, f"line {line}, column {c + 1}: non-numeric value "
                                f"{str(text.iat[r, c])[:40]!r}; {see(section)}")
    return numbers


def _check_fields(path: Path, skiprows: int, ncols: int, section: str, sep: str,
                  nrows: int | None, comment: str | None) -> None:
    """Every data line has ``ncols`` fields (quotes are not used in these exports)."""
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        seen = 0
        for i, line in enumerate(fh):
            if i < skiprows:
                continue
            s = line.rstrip("\r\n")
            if not s.strip() or (comment and s.lstrip().startswith(comment)):
                continue
            if nrows is not None and seen >= nrows:
                break
            seen += 1
            n = s.count(sep) + 1
            if n != ncols:
                raise IngestError(path, f"line {i + 1}: {n} fields, the header has {ncols} "
                                        f"(a truncated or malformed line); {see(section)}")


def _data_line(path: Path, skiprows: int, row: int, comment: str | None) -> int:
    """The 1-based line number of data row ``row`` (blank and comment lines skipped)."""
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        k = -1
        for i, line in enumerate(fh):
            if i < skiprows:
                continue
            s = line.strip()
            if not s or (comment and s.startswith(comment)):
                continue
            k += 1
            if k == row:
                return i + 1
    return skiprows + row + 1  # pragma: no cover - the row exists


def scalar_first(q: np.ndarray) -> np.ndarray:
    """Scalar-last quaternions (n, 4) -> scalar-first ``[w, x, y, z]``."""
    q = np.asarray(q, dtype=float)
    return np.ascontiguousarray(q[:, [3, 0, 1, 2]])


def quat_from_intrinsic_euler(order: str, angles_rad: np.ndarray) -> np.ndarray:
    """``[w, x, y, z]`` of intrinsic Euler angles (rotations about the body's rotated axes
    in ``order``, e.g. ``"XYZ"``: R = Rx(a) Ry(b) Rz(c)); NaN rows stay NaN."""
    from scipy.spatial.transform import Rotation

    a = np.asarray(angles_rad, dtype=float)
    out = np.full((a.shape[0], 4), np.nan)
    ok = np.all(np.isfinite(a), axis=1)
    if ok.any():
        out[ok] = scalar_first(Rotation.from_euler(order.upper(), a[ok]).as_quat())
    return out


def quat_from_rotvec(v_rad: np.ndarray) -> np.ndarray:
    """``[w, x, y, z]`` of rotation vectors (helical axis times angle, rad); NaN stays NaN."""
    from scipy.spatial.transform import Rotation

    v = np.asarray(v_rad, dtype=float)
    out = np.full((v.shape[0], 4), np.nan)
    ok = np.all(np.isfinite(v), axis=1)
    if ok.any():
        out[ok] = scalar_first(Rotation.from_rotvec(v[ok]).as_quat())
    return out


def local_time_as_utc(text: str, formats: tuple[str, ...]) -> float | None:
    """A zone-less local date-time read as UTC, s since the epoch (None if unparsed)."""
    for fmt in formats:
        try:
            stamp = dt.datetime.strptime(text.strip(), fmt).replace(tzinfo=dt.UTC)
        except ValueError:
            continue
        return stamp.timestamp()
    return None


def check_body_name(path: Path, name: str, section: str) -> None:
    """Pose-table body names are column prefixes: no '.'; one line naming the fix."""
    if not name or "." in name:
        raise IngestError(path, f"body name {name!r} cannot be a pose-table prefix (empty or "
                                f"holding '.'); map it with --body NAME=... or the run's "
                                f"bodies; {see(section)}")
