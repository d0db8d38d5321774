"""The ``[runs.X.csv]`` table of a plain-CSV mocap run: its column mapping and units, parsed
and checked when the manifest is loaded (:func:`pipeline.core.manifest.load_campaign`; the
table's keys: :mod:`pipeline.ingest.csvpose`, docs/formats.md). Whether the named columns exist
is the file's business (the ingest stage).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.core.errors import ManifestError
from pipeline.core.keys import CSV_KEYS
from pipeline.core.settings_table import Written

TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}
POSITION_UNITS = {"m": 1.0, "mm": 1e-3}
ANGLE_UNITS = ("rad", "deg")
ROTATIONS = {"quaternion": ("qw", "qx", "qy", "qz"), "euler_zyx": ("roll", "pitch", "yaw")}
KEYS = CSV_KEYS


@dataclass(frozen=True)
class CsvPoseSpec(Written):
    """How to read one plain-CSV mocap file (:mod:`pipeline.ingest.csvpose`).

    Attributes:
        time_column: the time column; its unit ``time_unit`` (s, ms, us or ns).
        columns: ``BODY.channel`` -> CSV column, complete for every body and channel.
        bodies: the run's bodies, in order.
        position_unit: m or mm. angle_unit: rad or deg (euler_zyx only).
        rotation: quaternion or euler_zyx. delimiter: one character.
        min_repeats: frozen-repeat threshold, samples (0 = off).
        table: the table as written (:class:`Written`).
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
        return cls(columns=columns, bodies=tuple(bodies), min_repeats=repeats, **spec,
                   table=dict(table))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready settings (for provenance)."""
        return {"time_column": self.time_column, "time_unit": self.time_unit,
                "position_unit": self.position_unit, "angle_unit": self.angle_unit,
                "rotation": self.rotation, "delimiter": self.delimiter,
                "min_repeats": self.min_repeats, "columns": dict(self.columns)}
