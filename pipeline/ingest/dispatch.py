"""Pick the reader for a raw file, and the per-run ingest from the manifest.

Formats by file (:func:`mocap_format`): a ROS1 ``.bag``; a ROS2 bag folder (holding
``metadata.yaml``), ``.mcap`` or ``.db3`` file; a QTM 6D ``.tsv`` export; a TUM trajectory
``.txt`` / ``.tum``; a ``.csv`` by its first line: an OptiTrack Motive export (``Format
Version,...``), a Vicon export (a section name such as ``Objects``), a EuRoC ground truth
(``#timestamp...``), else a plain CSV. The run's ``format`` key (``--format`` on the
command line) names the format instead (:data:`FORMATS`).

Which file of a run feeds which stream (:func:`run_file`):

- ``mocap``: the run's first file (``files[0]``);
- ``pwm``: the first bag among the run's files (its ``pwm_topic``);
- ``loadcell``: the first ``.csv`` among the run's files.

The PWM table's ``t`` is put on the mocap table's clock when the run's mocap is the same
bag (``t = t_pwm + absolute_start_pwm - absolute_start_mocap``), so that both tables share
the run's zero; otherwise it starts at its own first stamp. Both starts are in its metadata.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.core.errors import IngestError, ManifestError
from pipeline.core.manifest import Campaign, Run
from pipeline.core.settings_csv import CsvPoseSpec
from pipeline.core.stages import THRUST
from pipeline.ingest.csvpose import read_csv_pose
from pipeline.ingest.euroc import is_euroc, read_euroc
from pipeline.ingest.loadcell import check_cell_units, read_loadcell
from pipeline.ingest.motive import is_motive, read_motive
from pipeline.ingest.qtm import read_qtm
from pipeline.ingest.tum import read_tum
from pipeline.ingest.vicon import is_vicon, read_vicon

BAG_SUFFIXES = (".bag", ".mcap", ".db3")
STREAMS = ("mocap", "pwm", "loadcell")
FORMATS = ("ros1", "ros2", "qtm", "motive", "vicon", "vicon_euler_xyz", "tum", "euroc", "csv")
"""Motion-capture formats a run's ``format`` key may name (``vicon`` reads rotations as
helical vectors, ``vicon_euler_xyz`` as Euler XYZ angles)."""


def mocap_format(path: str | Path, fmt: str | None = None) -> str:
    """One of :data:`FORMATS`: ``fmt`` when given (checked), else by the file's suffix
    (or a ROS2 folder) and, for ``.csv``, its first line."""
    p = Path(path)
    if fmt is not None:
        if fmt not in FORMATS:
            raise IngestError(p, f"unknown format {fmt!r}; use one of {', '.join(FORMATS)} "
                                 "(see docs/formats.md)")
        return fmt
    if p.is_dir():
        if (p / "metadata.yaml").exists() or any(p.glob("*.db3")) or any(p.glob("*.mcap")):
            return "ros2"
        raise IngestError(p, "a folder that is not a ROS2 bag (no metadata.yaml, .db3 or "
                             ".mcap inside)")
    suffix = p.suffix.lower()
    if suffix == ".bag":
        return "ros1"
    if suffix in (".mcap", ".db3"):
        return "ros2"
    if suffix == ".tsv":
        return "qtm"
    if suffix in (".txt", ".tum"):
        return "tum"
    if suffix == ".csv":
        return _csv_format(p)
    raise IngestError(p, f"unknown motion-capture format {suffix or '(no suffix)'!r}; use a "
                         "ROS1 .bag, a ROS2 bag folder, .mcap or .db3, a QTM .tsv, a TUM .txt "
                         "or a .csv (Motive, Vicon, EuRoC or plain), or name it with format")


def _csv_format(p: Path) -> str:
    """``motive``, ``vicon``, ``euroc`` or ``csv`` by the first non-blank line."""
    try:
        with open(p, encoding="utf-8", errors="replace") as fh:
            first = next((line for _, line in zip(range(50), fh, strict=False)
                          if line.strip()), "")
    except OSError:
        return "csv"  # the reader reports it
    if is_motive(first):
        return "motive"
    if is_vicon(first):
        return "vicon"
    if is_euroc(first):
        return "euroc"
    return "csv"


def is_bag(path: str | Path) -> bool:
    """True for ROS1 and ROS2 bags."""
    try:
        return mocap_format(path) in ("ros1", "ros2")
    except IngestError:
        return False


def read_mocap(path: str | Path, bodies: Mapping[str, str], time_source: str = "header",
               csv: CsvPoseSpec | None = None, *, csv_where: str = "csv",
               manifest: str | Path = "manifest",
               frozen: str | Mapping[str, str] | None = None,
               frozen_where: str = "frozen_repeats", fmt: str | None = None) -> pd.DataFrame:
    """The pose table of a mocap file, whatever its format.

    Args:
        path: the raw file (or ROS2 bag folder).
        bodies: body name -> topic (bags), QTM body name (.tsv; empty: all bodies) or column
            prefix (.csv).
        time_source: bags only, ``"header"`` or ``"record"``.
        csv: how to read a .csv file, checked (:class:`~pipeline.core.settings_csv.CsvPoseSpec`:
            the manifest's ``[runs.X.csv]`` or the command line's ``--csv``); None:
            ``time_column = "t"`` and the bodies' prefix columns.
        csv_where, manifest: where ``csv`` came from, for the errors.
        frozen, frozen_where: the held-sample policy (one, or body -> policy; None: by
            source kind, pipeline/ingest/held.py) and how it is named in the metadata.
        fmt: the format (one of :data:`FORMATS`); None: by the file.
    """
    p = Path(path)
    if not p.exists():
        raise IngestError(p, "file not found")
    fmt = mocap_format(p, fmt)
    if fmt not in ("ros1", "ros2") and time_source != "header":
        raise IngestError(p, f"time_source {time_source!r} applies to bags only; a {fmt} file "
                             "has one time column")
    if fmt in ("ros1", "ros2"):
        from pipeline.ingest.bags import read_poses

        return read_poses(p, dict(bodies), time_source=time_source, frozen=frozen,
                          frozen_where=frozen_where)
    if fmt == "qtm":
        return read_qtm(p, dict(bodies) or None, frozen=frozen, frozen_where=frozen_where)
    if fmt == "motive":
        return read_motive(p, dict(bodies) or None, frozen=frozen, frozen_where=frozen_where)
    if fmt in ("vicon", "vicon_euler_xyz"):
        rotation = "helical" if fmt == "vicon" else "euler_xyz"
        return read_vicon(p, dict(bodies) or None, rotation, frozen=frozen,
                          frozen_where=frozen_where)
    if fmt == "tum":
        return read_tum(p, dict(bodies) or None, frozen=frozen, frozen_where=frozen_where)
    if fmt == "euroc":
        return read_euroc(p, dict(bodies) or None, frozen=frozen, frozen_where=frozen_where)
    spec = csv or CsvPoseSpec.from_mapping({"time_column": "t"}, bodies, csv_where, manifest)
    hint = ("name them with --body NAME=PREFIX or --csv columns.NAME.x=COLUMN"
            if csv_where.startswith("--") else f"map them in the manifest's [{csv_where}.columns]")
    return read_csv_pose(p, spec, frozen=frozen, frozen_where=frozen_where,
                         columns_hint=f"{hint} (keys: docs/formats.md, plain-CSV motion capture)")


def run_file(run: Run, stream: str, manifest: str | Path) -> Path:
    """The raw file of ``run`` that feeds ``stream`` (see the module docstring)."""
    where = f"runs.{run.name}.files"
    if stream == "mocap":
        return Path(run.files[0])
    if stream == "pwm":
        bags = [f for f in run.files if is_bag(f)]
        if not bags:
            raise ManifestError(manifest, f"{where}: the pwm stream needs a bag holding "
                                          f"pwm_topic, and none of the run's files is one")
        return Path(bags[0])
    if stream == "loadcell":
        logs = [f for f in run.files if Path(f).suffix.lower() == ".csv"]
        if not logs:
            raise ManifestError(manifest, f"{where}: the loadcell stream needs a .csv log")
        return Path(logs[0])
    raise ManifestError(manifest, f"unknown stream {stream!r}; use one of {', '.join(STREAMS)}")


@dataclass(frozen=True)
class RunIngest:
    """An ingested stream of a run: the table, its metadata, and its provenance parts."""

    table: pd.DataFrame
    metadata: dict[str, Any]
    inputs: tuple[str, ...]
    parameters: dict[str, Any]


def _pwm_table(run: Run, bag: Path, manifest: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    from pipeline.ingest.bags import read_array_topic

    if not run.pwm_topic:
        raise ManifestError(manifest, f"runs.{run.name}.pwm_topic: not set; the pwm stream "
                                      "reads the thruster commands from it")
    t, values, start = read_array_topic(bag, run.pwm_topic, run.time_source)
    k = values.shape[1]
    if not run.pwm_channels:
        raise ManifestError(manifest, f"runs.{run.name}.pwm_channels: not set; name the "
                                      f"thruster (MODULE.THRUSTER) of each of the {k} elements")
    if len(run.pwm_channels) != k:
        raise IngestError(bag, f"topic {run.pwm_topic} has {k} elements per message but "
                               f"runs.{run.name}.pwm_channels names {len(run.pwm_channels)}")
    meta: dict[str, Any] = {"source": str(bag), "stream": "pwm", "topic": run.pwm_topic,
                            "time_source": run.time_source, "pwm_absolute_start": start,
                            "unit": "us", "channels": list(run.pwm_channels)}
    mocap = Path(run.files[0])
    if is_bag(mocap) and mocap.resolve() == bag.resolve():
        from pipeline.ingest.bags import read_poses

        poses = read_poses(bag, dict(run.bodies), time_source=run.time_source)
        ref = float(poses.attrs["metadata"]["absolute_start"])
        t = t + (start - ref)
        meta["absolute_start"] = ref
        meta["time_reference"] = "the mocap table's absolute_start (same bag)"
    else:
        meta["absolute_start"] = start
        meta["time_reference"] = "the topic's first stamp"
    columns: dict[str, np.ndarray] = {"t": t}
    for i, name in enumerate(run.pwm_channels):
        columns[name] = values[:, i]
    return pd.DataFrame(columns), meta


def ingest_run(campaign: Campaign, run_name: str, stream: str) -> RunIngest:
    """Ingest one stream of one run of a parsed campaign
    (:func:`pipeline.core.manifest.load_campaign`).

    Raises:
        ManifestError: unknown run or stream, missing manifest keys for the stream.
        IngestError: the raw file cannot be read.
    """
    run = campaign.run(run_name)
    manifest = campaign.manifest
    if stream not in STREAMS:
        raise ManifestError(manifest, f"unknown stream {stream!r}; use one of "
                                      f"{', '.join(STREAMS)}")
    if stream == "loadcell" and run.kind != THRUST:
        raise ManifestError(manifest, f"runs.{run.name}: a {run.kind} run has no loadcell "
                                      "stream (only thrust runs do)")
    if stream in ("mocap", "pwm") and run.kind == THRUST:
        raise ManifestError(manifest, f"runs.{run.name}: a thrust run has no {stream} stream")
    path = run_file(run, stream, manifest)
    params: dict[str, Any] = {"run": run.name, "stream": stream, "file": str(path)}
    if stream == "mocap":
        fmt = getattr(run, "format", None)
        if fmt is not None and fmt not in FORMATS:
            raise ManifestError(manifest, f"runs.{run.name}.format: unknown format {fmt!r}; "
                                          f"use one of {', '.join(FORMATS)} (see docs/formats.md)")
        try:
            table = read_mocap(path, run.bodies, run.time_source, run.csv,
                               csv_where=f"runs.{run.name}.csv", manifest=manifest,
                               frozen=run.frozen_repeats,
                               frozen_where=f"runs.{run.name}.frozen_repeats", fmt=fmt)
        except IngestError as err:  # a body's source: name the key that chose it
            if err.key != "bodies":
                raise
            raise IngestError(err.path, f"{err.message} (set by runs.{run.name}.bodies in "
                                        f"{manifest})") from err
        meta = dict(table.attrs.get("metadata", {}))
        params.update({"bodies": dict(run.bodies), "time_source": run.time_source,
                       "format": mocap_format(path, fmt)})
        if run.csv is not None:  # as the manifest wrote it
            params["csv"] = dict(run.csv.table)
        if run.frozen_repeats is not None:
            params["frozen_repeats"] = run.frozen_repeats
    elif stream == "pwm":
        table, meta = _pwm_table(run, path, manifest)
        params.update({"pwm_topic": run.pwm_topic, "pwm_channels": list(run.pwm_channels),
                       "time_source": run.time_source})
    else:
        units = campaign.origins(run.name, "loadcell").get("units")
        key = units.key if units is not None else "loadcell.units"
        check_cell_units(run.loadcell, path,
                         units.describe() if units is not None else
                         f'the default units = "{run.loadcell.units}" ({key} not set)',
                         f'set {key} = "{{unit}}" or rename the column')
        table = read_loadcell(path, run.loadcell, run.pwm_schedule)
        meta = dict(table.attrs.get("metadata", {}))
        params["loadcell"] = asdict(run.loadcell)
        params["pwm_schedule"] = asdict(run.pwm_schedule) if run.pwm_schedule else None
    meta["run"] = run.name
    return RunIngest(table, meta, (str(path), str(manifest)), params)
