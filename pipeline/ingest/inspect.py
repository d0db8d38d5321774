"""What a raw file holds, before it is ingested: ``reconflab inspect FILE``.

For a bag (ROS1, ROS2 sqlite3 / mcap): every topic with its message type, message count,
rate and span of its record times (no message is decoded). For a QTM, Motive, Vicon, TUM
or EuRoC export: every body with its samples, valid / lost / held counts (held: frozen
repeats dropped), rate and time span (read with the format's reader). For a plain CSV: its
columns, rows and the body
prefixes found (``A.x ... A.qz``). Each ends with the ``--body`` options and the manifest
lines (TOML) that select what was found.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.core.errors import IngestError
from pipeline.core.timeline import own_timeline


@dataclass(frozen=True)
class Stream:
    """One topic or body of a file.

    Attributes:
        name: topic (bags) or body name (exports).
        kind: message type (bags) or the rotation it is read from (exports).
        count: messages or samples.
        rate_hz: median rate of the stamps (exports), mean rate of the record times
            (bags); None: fewer than two samples.
        start_s, end_s: first and last time, s (bags: record time since the epoch;
            exports: from the file's first sample).
        valid, lost, held: sample counts (exports only; held: frozen repeats dropped).
        body: the ``NAME=SOURCE`` that selects it (None: not a pose stream).
    """

    name: str
    kind: str
    count: int
    rate_hz: float | None
    start_s: float | None
    end_s: float | None
    valid: int | None = None
    lost: int | None = None
    held: int | None = None
    body: str | None = None


@dataclass(frozen=True)
class Inspection:
    """What :func:`inspect_file` found."""

    path: Path
    format: str
    streams: tuple[Stream, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)
    csv_lines: tuple[str, ...] = field(default_factory=tuple)
    format_given: bool = False

    def body_options(self) -> list[str]:
        """The ``--body`` options of every pose stream (quoted for a POSIX shell)."""
        return [f"--body {shlex.quote(s.body)}" for s in self.streams if s.body is not None]

    def manifest_lines(self, run: str = "RUN") -> list[str]:
        """A ``[runs.RUN]`` table (TOML) reading this file's pose streams: a measurement run
        (a model run needs a scenario besides)."""
        bodies = [s.body.split("=", 1) for s in self.streams if s.body is not None]
        # a file alone has no model to compare with: a measurement run (data quality) reads
        # it as it stands, the model runs need a scenario the user writes
        out = [f"[runs.{run}]",
               'kind = "measurement"   # or "hydrostatic" / "hydrodynamic" with a scenario',
               f"files = [{_toml(self.path.name)}]"]
        if self.format_given:
            out.append(f"format = {_toml(self.format)}")
        if bodies:
            inner = ", ".join(f"{_key(n)} = {_toml(v)}" for n, v in bodies)
            out.append(f"bodies = {{ {inner} }}")
        return out + list(self.csv_lines)

    def lines(self) -> list[str]:
        """The report ``reconflab inspect`` prints."""
        out = [f"{self.path}: {self.format}, {len(self.streams)} "
               f"{'topics' if self.format in ('ros1', 'ros2') else 'bodies'}"]
        for s in self.streams:
            rate = f"{s.rate_hz:.4g} Hz" if s.rate_hz else "-"
            span = ("-" if s.start_s is None or s.end_s is None
                    else f"{s.end_s - s.start_s:.3f} s")
            extra = ""
            if s.valid is not None:
                extra = f", valid {s.valid}, lost {s.lost}, held {s.held}"
            out.append(f"  {s.name}  {s.kind}  {s.count} samples, {rate}, span {span}{extra}")
            if self.format in ("ros1", "ros2") and s.start_s is not None:
                out.append(f"      record time {s.start_s:.6f} .. {s.end_s:.6f} s")
        out.extend(f"  note: {n}" for n in self.notes)
        opts = self.body_options()
        if opts:
            out.append("options: " + " ".join(opts))
        out.append("manifest:")
        out.extend("  " + line for line in self.manifest_lines())
        return out


def _toml(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _key(name: str) -> str:
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else _toml(name)


def _rate(t: np.ndarray) -> float | None:
    if t.shape[0] < 2:
        return None
    dt = np.diff(t)
    dt = dt[dt > 0]
    return float(1.0 / np.median(dt)) if dt.size else None


def body_name(topic: str) -> str:
    """A body name from a topic: its last part that is not a generic word."""
    generic = {"pose", "odom", "odometry", "transform", "tf", "vrpn_client_node", "ground_truth",
               "qualisys", "vicon", "mocap", "natnet"}
    parts = [p for p in topic.split("/") if p]
    for part in reversed(parts):
        if part.lower() not in generic:
            return re.sub(r"[^A-Za-z0-9_-]", "_", part)
    return re.sub(r"[^A-Za-z0-9_-]", "_", parts[-1]) if parts else "body"


def _inspect_bag(path: Path, fmt: str) -> Inspection:
    from pipeline.ingest.bag_open import Bag
    from pipeline.ingest.bags import POSE_TYPES

    with Bag(path) as bag:
        topics = dict(bag.topics)
        stamps: dict[str, list[np.ndarray]] = {t: [] for t in topics}
        for piece in bag.pieces(list(topics)):
            stamps[piece.topic].append(np.asarray(piece.record_ns, dtype=np.int64))
    streams = []
    used: set[str] = set()
    notes = []
    for name in sorted(topics):
        msgtype = topics[name].msgtype
        ns = np.sort(np.concatenate(stamps[name])) if stamps[name] else np.zeros(0, np.int64)
        t = ns.astype(np.float64) / 1e9
        body = None
        if msgtype in POSE_TYPES:
            if msgtype == "tf2_msgs/msg/TFMessage":
                if not name.endswith("tf_static"):
                    notes.append(f"{name} carries tf: name a body as NAME={name}#CHILD_FRAME")
            else:
                base = body_name(name)
                b, k = base, 2
                while b in used:
                    b, k = f"{base}_{k}", k + 1
                used.add(b)
                body = f"{b}={name}"
        mean_rate = (float((t.size - 1) / (t[-1] - t[0])) if t.size > 1 and t[-1] > t[0]
                     else None)  # record times arrive in bursts: no median
        streams.append(Stream(name, msgtype, int(ns.shape[0]), mean_rate,
                              float(t[0]) if t.size else None,
                              float(t[-1]) if t.size else None, body=body))
        if ns.shape[0] == 0:
            notes.append(f"{name} has no messages")
    return Inspection(path, fmt, tuple(streams), tuple(notes))


def _inspect_export(path: Path, fmt: str, given: bool) -> Inspection:
    from pipeline.ingest.dispatch import read_mocap

    table = read_mocap(path, {}, fmt=fmt)
    meta = table.attrs.get("metadata", {})
    streams = []
    t_all = table["t"].to_numpy(dtype=float)
    for name, info in meta.get("bodies", {}).items():
        ok = np.isfinite(table[f"{name}.x"].to_numpy(dtype=float))
        t = t_all[ok]
        source = (info.get("qtm_body") or info.get("motive_body") or info.get("vicon_object")
                  or "")
        streams.append(Stream(
            name, str(info.get("rotation_source", "")), int(info.get("samples", len(t_all))),
            _rate(t_all), float(t[0]) if t.size else None, float(t[-1]) if t.size else None,
            valid=int(info.get("valid", ok.sum())), lost=int(info.get("lost", 0)),
            held=int(info.get("held", 0)), body=f"{name}={source}"))
    notes = []
    if meta.get("frequency_hz"):
        notes.append(f"header rate {meta['frequency_hz']:g} Hz")
    if meta.get("absolute_start") is not None:
        notes.append(f"absolute start {meta['absolute_start']:.6f} s since the epoch")
    return Inspection(path, fmt, tuple(streams), tuple(notes), format_given=given)


def _inspect_csv(path: Path) -> Inspection:
    from pipeline.ingest.loadcell import read_csv_frame

    df = read_csv_frame(path, sep=",")
    cols = [str(c) for c in df.columns]
    time_col = next((c for c in cols if c.lower() in ("t", "time", "time_s", "timestamp")), None)
    column = df[time_col] if time_col is not None else None
    t = (column.to_numpy(dtype=float) if column is not None
         and isinstance(column.dtype, np.dtype)
         and np.issubdtype(column.dtype, np.number) else np.zeros(0))
    prefixes = []
    for c in cols:
        prefix, _, chan = c.rpartition(".")
        if chan == "x" and all(f"{prefix}.{a}" in cols for a in ("y", "z")):
            prefixes.append(prefix)
    streams = []
    for prefix in prefixes:
        rot = ("quaternion" if all(f"{prefix}.{a}" in cols for a in ("qw", "qx", "qy", "qz"))
               else "euler_zyx" if all(f"{prefix}.{a}" in cols for a in ("roll", "pitch", "yaw"))
               else "no rotation columns")
        ok = np.isfinite(df[f"{prefix}.x"].to_numpy(dtype=float, na_value=np.nan))
        # lost on the prefix's own timeline: a blank row is a sample missing from its
        # stamps, none at all where a faster body's rows lie between its samples
        lost = own_timeline(t[ok], np.zeros(int(ok.sum()), dtype=bool)).lost if t.size \
            else int((~ok).sum())
        streams.append(Stream(prefix, rot, len(df), _rate(t) if t.size else None,
                              float(t[0]) if t.size else None, float(t[-1]) if t.size else None,
                              valid=int(ok.sum()), lost=lost, held=0,
                              body=f"{body_name(prefix)}={prefix}"))
    notes = [f"{len(df)} rows; columns: {', '.join(cols[:30])}" + (" ..." if len(cols) > 30
                                                                  else "")]
    lines: list[str] = []
    if time_col is not None and time_col != "t":
        lines = ["[runs.RUN.csv]", f"time_column = {_toml(time_col)}"]
    if time_col is None:
        notes.append("no time column found (t, time, time_s, timestamp); set "
                     "[runs.RUN.csv] time_column")
    if not prefixes:
        notes.append("no PREFIX.x/.y/.z columns: map the columns under [runs.RUN.csv.columns] "
                     "(docs/formats.md), or is this a load-cell log (reconflab ingest loadcell)?")
    return Inspection(path, "csv", tuple(streams), tuple(notes), tuple(lines))


def inspect_file(path: str | Path, fmt: str | None = None) -> Inspection:
    """What ``path`` holds (see the module docstring).

    Raises:
        IngestError: missing file, unknown format, or a file its reader refuses.
    """
    from pipeline.ingest.dispatch import mocap_format

    p = Path(path)
    if not p.exists():
        raise IngestError(p, "file not found")
    kind = mocap_format(p, fmt)
    if kind in ("ros1", "ros2"):
        return _inspect_bag(p, kind)
    if kind == "csv":
        return _inspect_csv(p)
    return _inspect_export(p, kind, fmt is not None)
