"""Plain-CSV motion capture: a column mapping and units from the manifest, the pose table out.

The run's ``[runs.X.csv]`` table (all keys optional except where said)::

    [runs.free_decay.csv]
    time_column = "time"          # required: the time column
    time_unit = "s"               # s | ms | us | ns
    position_unit = "mm"          # m | mm
    rotation = "quaternion"       # quaternion | euler_zyx
    angle_unit = "deg"            # rad | deg (euler_zyx only)
    delimiter = ","               # one character
    min_repeats = 3               # frozen-repeat threshold (0 = off)
    [runs.free_decay.csv.columns] # BODY.channel -> CSV column; default: the prefix form
    "A.x" = "a_px"
    "A.qw" = "a_qw"

Bodies are the run's ``bodies`` (body name -> column prefix). A channel not named under
``columns`` is read from the column ``<prefix>.<channel>``. Channels: ``x y z`` and
``qw qx qy qz`` (rotation = quaternion, [w, x, y, z], normalised on reading) or
``roll pitch yaw`` (rotation = euler_zyx: R = Rz(yaw) Ry(pitch) Rx(roll)). Unknown keys,
unknown bodies or channels and bad values are errors naming the key.

Time: t = time - first time, in s; ``absolute_start`` is the first time in s (meaningful
when the column holds epoch time). A row whose cells of a body are all blank is no sample of
that body (a CSV of bodies at different rates leaves a slower body's cells blank between its
samples): what it lost is read from its own stamps (pipeline/core/timeline.py), where a blank
row of a single-rate file is a missing sample. Samples with some cells blank or NaN, or an
all-zero pose, are recorded and invalid (lost); frozen repeats are dropped as held samples
(``runs.X.frozen_repeats``: drop | keep).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from model.rotation import quat_from_rpy
from pipeline.core.errors import IngestError, ManifestError
from pipeline.core.keys import CSV_KEYS
from pipeline.ingest.held import held_rule
from pipeline.ingest.loadcell import numeric_column, read_csv_frame, require_columns, time_column
from pipeline.ingest.pose import pose_table, track_from_stamps

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
POSITION_UNITS = {"m": 1.0, "mm": 1e-3}
ANGLE_UNITS = ("rad", "deg")
ROTATIONS = {"quaternion": ("qw", "qx", "qy", "qz"), "euler_zyx": ("roll", "pitch", "yaw")}
KEYS = CSV_KEYS


@dataclass(frozen=True)
class CsvPoseSpec:
    """How to read one plain-CSV mocap file (see the module docstring).

    Attributes:
        columns: ``BODY.channel`` -> CSV column, complete for every body and channel.
    """

    time_column: str
    columns: Mapping[str, str] = field(default_factory=dict)
    bodies: tuple[str, ...] = ()
    time_unit: str = "s"
    position_unit: str = "m"
    angle_unit: str = "rad"
    rotation: str = "quaternion"
    delimiter: str = ","
    min_repeats: int = 3

    @classmethod
    def from_mapping(cls, table: Mapping[str, Any], bodies: Mapping[str, str],
                     where: str = "csv", manifest: str | Path | None = None) -> CsvPoseSpec:
        """Validate a ``[runs.X.csv]`` table; ManifestError naming ``where.KEY`` otherwise.

        Args:
            table: the TOML table.
            bodies: body name -> column prefix (the run's ``bodies``).
            where: the table's key path, e.g. ``runs.free_decay.csv``.
            manifest: the manifest file, for the error (None: the caller names it).
        """
        def fail(key: str, message: str) -> ManifestError:
            return ManifestError(manifest, f"{where}.{key}: {message}")

        unknown = sorted(set(table) - set(KEYS))
        if unknown:
            raise ManifestError(manifest, f"unknown key {where}.{unknown[0]}; the csv keys "
                                          f"are {', '.join(KEYS)} (docs/formats.md, "
                                          "plain-CSV motion capture)")
        if "time_column" not in table:
            raise ManifestError(manifest, f"missing key {where}.time_column")

        def text(key: str, default: str, choices: Any = None) -> str:
            value = table.get(key, default)
            if not isinstance(value, str):
                raise fail(key, f"expected a string, got {type(value).__name__}")
            if choices is not None and value not in choices:
                raise fail(key, f"must be one of {', '.join(choices)}, got {value!r}")
            return value

        spec = {
            "time_column": text("time_column", ""),
            "time_unit": text("time_unit", "s", TIME_UNITS),
            "position_unit": text("position_unit", "m", POSITION_UNITS),
            "angle_unit": text("angle_unit", "rad", ANGLE_UNITS),
            "rotation": text("rotation", "quaternion", ROTATIONS),
            "delimiter": text("delimiter", ","),
        }
        if len(spec["delimiter"]) != 1:
            raise fail("delimiter", f"must be one character, got {spec['delimiter']!r}")
        repeats = table.get("min_repeats", 3)
        if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 0:
            raise fail("min_repeats", f"must be an integer >= 0, got {repeats!r}")
        given = table.get("columns", {})
        if not isinstance(given, Mapping):
            raise fail("columns", f"expected a table, got {type(given).__name__}")
        if not bodies:
            raise ManifestError(manifest, f"{where}: the run names no bodies; set bodies = "
                                          "{ A = 'prefix' }")
        channels = ("x", "y", "z", *ROTATIONS[spec["rotation"]])
        columns: dict[str, str] = {}
        for key, col in given.items():
            body, _, chan = str(key).rpartition(".")
            if body not in bodies:
                raise fail(f"columns.{key}", f"no body {body!r} in the run's bodies "
                                             f"({', '.join(bodies)})")
            if chan not in channels:
                raise fail(f"columns.{key}", f"unknown channel {chan!r} for rotation = "
                                             f"{spec['rotation']!r}; use {', '.join(channels)}")
            if not isinstance(col, str):
                raise fail(f"columns.{key}", f"expected a column name, got {type(col).__name__}")
            columns[key] = col
        for body, prefix in bodies.items():
            for chan in channels:
                columns.setdefault(f"{body}.{chan}", f"{prefix}.{chan}")
        return cls(columns=columns, bodies=tuple(bodies), min_repeats=repeats, **spec)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready settings (for provenance)."""
        return {"time_column": self.time_column, "time_unit": self.time_unit,
                "position_unit": self.position_unit, "angle_unit": self.angle_unit,
                "rotation": self.rotation, "delimiter": self.delimiter,
                "min_repeats": self.min_repeats, "columns": dict(self.columns)}


def read_csv_pose(path: str | Path, spec: CsvPoseSpec,
                  frozen: str | Mapping[str, str] | None = None,
                  frozen_where: str = "frozen_repeats",
                  columns_hint: str = "map them in the manifest's [runs.NAME.csv.columns] "
                  "(keys: docs/formats.md, plain-CSV motion capture)") -> pd.DataFrame:
    """Read a plain-CSV mocap file into the pose table (``frozen``: the held-sample policy,
    :func:`pipeline.ingest.held.held_rule`; default for CSV: drop).

    Raises:
        IngestError: unreadable or empty file, missing columns, non-numeric cells, no valid
            samples.
    """
    p = Path(path)
    df = read_csv_frame(p, sep=spec.delimiter)
    require_columns(df, [spec.time_column, *spec.columns.values()], p, columns_hint)
    t_raw = time_column(df, spec.time_column, p)
    t_s = t_raw * TIME_UNITS[spec.time_unit]
    stamps_ns = np.round((t_s - t_s[0]) * 1e9).astype(np.int64)
    pscale = POSITION_UNITS[spec.position_unit]
    tracks = []
    for body in spec.bodies:
        def col(chan: str, body: str = body) -> np.ndarray:
            return numeric_column(df, spec.columns[f"{body}.{chan}"], p)

        pos = np.column_stack([col(c) for c in ("x", "y", "z")]) * pscale
        if spec.rotation == "quaternion":
            quat = np.column_stack([col(c) for c in ROTATIONS["quaternion"]])
            zero_rot = np.all(quat == 0, axis=1)
        else:
            ang = np.column_stack([col(c) for c in ROTATIONS["euler_zyx"]])
            if spec.angle_unit == "deg":
                ang = np.deg2rad(ang)
            quat = quat_from_rpy(ang[:, 0], ang[:, 1], ang[:, 2])
            zero_rot = np.all(ang == 0, axis=1)
        mine = np.isfinite(pos).any(axis=1) | np.isfinite(quat).any(axis=1)
        lost = np.all(pos == 0, axis=1) & zero_rot
        pos[lost] = np.nan
        quat[lost] = np.nan
        rule = held_rule(frozen, body, "csv", frozen_where)
        if not mine.any():
            raise IngestError(p, f"body {body} has no valid samples (all blank, NaN or zeros) "
                                 "in its columns")
        tracks.append(track_from_stamps(body, stamps_ns[mine], pos[mine], quat[mine], 0,
                                        spec.min_repeats, held=rule))
        if not tracks[-1].valid.any():
            raise IngestError(p, f"body {body} has no valid samples (all blank, NaN or zeros) "
                                 "in its columns")
    meta = {
        "source": str(p),
        "format": "csv",
        "time_source": f"column {spec.time_column} ({spec.time_unit})",
        "absolute_start": float(t_s[0]),
        "csv": spec.as_dict(),
    }
    return pose_table(tracks, meta)
