"""EuRoC MAV ground-truth CSV, as evo reads it (``evo_traj euroc``).

``mav0/state_groundtruth_estimate0/data.csv`` (17 columns) or ``mav0/vicon0/data.csv``
(8 columns)::

    #timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [],
        q_RS_z [], v_RS_R_x [m s^-1], ...                                  (one line)
    1403715524907143168,0.515356,1.996773,0.971104,0.161996,0.789985,-0.205376,0.554528,...

Lines starting with ``#`` are comments (the header is one); at least 8 comma-separated
values a line, no trailing comma: timestamp (integer ns since the epoch, kept exact), the
position of the body (sensor frame S) in the reference frame R, m, and the quaternion
``q_RS`` scalar first ``w x y z`` (body -> reference). Further columns (velocity, biases)
are ignored. A header that names the quaternion columns in another order is refused. The
file is one body, named as for TUM files; t counts from the first stamp
(``absolute_start``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.core.errors import IngestError
from pipeline.ingest.exports import numeric_block, see
from pipeline.ingest.held import held_rule
from pipeline.ingest.pose import pose_table, track_from_stamps
from pipeline.ingest.tum import one_body

SECTION = "EuRoC ground-truth CSV"
_QUAT_NAME = re.compile(r"^q_\w*?_([wxyz])\b")


def is_euroc(first_line: str) -> bool:
    """True for the header line of a EuRoC CSV."""
    s = first_line.lstrip("\ufeff").strip()
    return s.startswith("#timestamp") or (s.startswith("#") and "p_RS_R_x" in s)


def _header(path: Path) -> tuple[list[str], int]:
    """The names of the header line (if any) and the number of lines before the data."""
    try:
        with open(path, encoding="utf-8-sig", errors="strict") as fh:
            first = fh.readline()
    except FileNotFoundError:
        raise IngestError(path, "file not found") from None
    except UnicodeDecodeError:
        raise IngestError(path, f"not a text file; {see(SECTION)}") from None
    if not first.strip():
        raise IngestError(path, f"empty first line; expected the #timestamp header or data; "
                                f"{see(SECTION)}")
    if first.startswith("#"):
        return [c.strip() for c in first[1:].split(",")], 1
    return [], 0


def read_euroc(path: str | Path, bodies: Mapping[str, str] | None = None, min_repeats: int = 3,
               frozen: str | Mapping[str, str] | None = None,
               frozen_where: str = "frozen_repeats") -> pd.DataFrame:
    """Read a EuRoC ground-truth CSV into the pose table (one body).

    Raises:
        IngestError: fewer than 8 columns, a trailing comma, quaternion columns in another
            order, non-numeric cells, no pose at all.
    """
    p = Path(path)
    name = one_body(p, bodies, SECTION)
    names, skip = _header(p)
    if names:
        if len(names) < 8:
            raise IngestError(p, f"line 1: the header names {len(names)} columns, expected at "
                                 f"least 8 (#timestamp, p_RS_R_x..z, q_RS_w..z); {see(SECTION)}")
        order = [m.group(1) if (m := _QUAT_NAME.match(n)) else "" for n in names[4:8]]
        if all(order) and order != ["w", "x", "y", "z"]:
            raise IngestError(p, f"line 1: quaternion columns 5-8 are {', '.join(names[4:8])}; "
                                 f"EuRoC's order is q_w, q_x, q_y, q_z; {see(SECTION)}")
    with open(p, encoding="utf-8-sig") as fh:
        for i, line in enumerate(fh):
            if line.strip() and not line.startswith("#"):
                cells = line.rstrip("\r\n").split(",")
                if cells[-1].strip() == "":
                    raise IngestError(p, f"line {i + 1}: trailing comma; evo and this reader "
                                         f"take none; {see(SECTION)}")
                if len(cells) < 8:
                    raise IngestError(p, f"line {i + 1}: {len(cells)} values, expected at "
                                         f"least 8; {see(SECTION)}")
                ncols = len(cells)
                break
        else:
            raise IngestError(p, f"no data lines after the header; {see(SECTION)}")
    values = numeric_block(p, skip, ncols, SECTION, comment="#")
    try:
        stamps = pd.read_csv(p, header=None, comment="#", usecols=[0], dtype=str,
                             skiprows=skip).iloc[:, 0].str.strip()
        stamps_ns = stamps.astype(np.int64).to_numpy()
    except (ValueError, OverflowError):
        raise IngestError(p, f"column 1: timestamps must be integer ns; {see(SECTION)}") from None
    if stamps_ns.shape[0] != values.shape[0]:  # pragma: no cover - same lines read twice
        raise IngestError(p, "inconsistent data lines")
    t0 = int(stamps_ns[0])
    track = track_from_stamps(name, stamps_ns, values[:, 1:4], values[:, 4:8], t0, min_repeats,
                               held=held_rule(frozen, name, "euroc", frozen_where))
    if not track.valid.any():
        raise IngestError(p, f"no valid pose (all NaN or zero quaternions); {see(SECTION)}")
    meta = {
        "source": str(p),
        "format": "euroc",
        "time_source": "#timestamp column (ns)",
        "absolute_start": t0 / 1e9,
        "absolute_start_ns": t0,
        "units_in_file": {"position": "m", "quaternion": "q_RS_w q_RS_x q_RS_y q_RS_z"},
        "columns": names[:8] if names else None,
        "bodies": {name: {"rotation_source": "q_RS_w..z (scalar first)"}},
    }
    return pose_table([track], meta)
