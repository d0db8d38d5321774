"""TUM RGB-D trajectory text files, as evo reads them (``evo_traj tum``).

One pose per line, separated by spaces (any run of blanks here), ``#`` starts a comment
line::

    # timestamp tx ty tz qx qy qz qw
    1311868163.8697 -0.1357 -1.4217 1.4764 0.6453 -0.5498 0.3363 -0.4101

timestamp in s (usually since the epoch), position in m, the quaternion scalar last
``qx qy qz qw`` (body -> world; reordered to ``[w, x, y, z]`` and normalised). Exactly 8
numbers a line. The file is one body: the run's single ``bodies`` entry names it (its value
is not used); without one it is ``body``. t counts from the first stamp, which is
``absolute_start``. NaN poses are lost samples; frozen repeats are detected as for bags.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.core.errors import IngestError
from pipeline.ingest.exports import check_body_name, scalar_first, see
from pipeline.ingest.held import held_rule
from pipeline.ingest.pose import pose_table, track_from_stamps

SECTION = "TUM trajectory text"
SUFFIXES = (".tum", ".txt")
DEFAULT_BODY = "body"


def one_body(path: Path, bodies: Mapping[str, str] | None, section: str) -> str:
    """The body name of a one-body trajectory file (the single ``bodies`` key)."""
    if not bodies:
        return DEFAULT_BODY
    if len(bodies) != 1:
        raise IngestError(path, f"a trajectory file holds one body, but {len(bodies)} are "
                                f"named ({', '.join(bodies)}); name one; {see(section)}")
    name = next(iter(bodies))
    check_body_name(path, name, section)
    return name


def _rows(path: Path) -> tuple[np.ndarray, list[int]]:
    """(n, 8) values and the 1-based line of each row; IngestError naming the bad line."""
    try:
        with open(path, encoding="utf-8-sig", errors="strict") as fh:
            text = fh.read().splitlines()
    except FileNotFoundError:
        raise IngestError(path, "file not found") from None
    except UnicodeDecodeError:
        raise IngestError(path, f"not a text file; {see(SECTION)}") from None
    values: list[list[float]] = []
    lines: list[int] = []
    for i, line in enumerate(text):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        cells = s.split()
        if len(cells) != 8:
            raise IngestError(path, f"line {i + 1}: {len(cells)} values, expected 8 "
                                    f"(timestamp tx ty tz qx qy qz qw); {see(SECTION)}")
        try:
            values.append([float(c) for c in cells])
        except ValueError:
            bad = next(k for k, c in enumerate(cells) if not _is_float(c))
            raise IngestError(path, f"line {i + 1}, column {bad + 1}: non-numeric value "
                                    f"{cells[bad][:40]!r}; {see(SECTION)}") from None
        lines.append(i + 1)
    if not values:
        raise IngestError(path, f"no pose lines (only comments or blanks); {see(SECTION)}")
    return np.array(values, dtype=float), lines


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_tum(path: str | Path, bodies: Mapping[str, str] | None = None, min_repeats: int = 3,
             frozen: str | Mapping[str, str] | None = None,
             frozen_where: str = "frozen_repeats") -> pd.DataFrame:
    """Read a TUM trajectory file into the pose table (one body).

    Raises:
        IngestError: a line without 8 numbers, a missing timestamp, no pose at all.
    """
    p = Path(path)
    name = one_body(p, bodies, SECTION)
    values, lines = _rows(p)
    stamps = values[:, 0]
    if not np.all(np.isfinite(stamps)):
        i = int(np.flatnonzero(~np.isfinite(stamps))[0])
        raise IngestError(p, f"line {lines[i]}: the timestamp is not finite; {see(SECTION)}")
    t0 = float(stamps[0])
    stamps_ns = np.round((stamps - t0) * 1e9).astype(np.int64)
    track = track_from_stamps(name, stamps_ns, values[:, 1:4], scalar_first(values[:, 4:8]),
                              0, min_repeats, held=held_rule(frozen, name, "tum", frozen_where))
    if not track.valid.any():
        raise IngestError(p, f"no valid pose (all NaN or zero quaternions); {see(SECTION)}")
    meta = {
        "source": str(p),
        "format": "tum",
        "time_source": "timestamp column (s)",
        "absolute_start": t0,
        "units_in_file": {"position": "m", "quaternion": "qx qy qz qw"},
        "bodies": {name: {"rotation_source": "qx qy qz qw (scalar last)"}},
    }
    return pose_table([track], meta)
