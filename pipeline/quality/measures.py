"""Data quality of one tracked body: rate and jitter, lost intervals, gaps, noise floor.

What a lab checks before it trusts a motion-capture stream, computed from the ingested
table (every sample as recorded) and the filtered one (what the later stages use):

- **rate and jitter**: the rate is 1 / the median spacing of the body's valid samples (Hz);
  the jitter is the standard deviation and the 99th percentile of |spacing − median| over
  the spacings shorter than 1.5 median (longer ones are gaps, counted apart), ms;
- **lost intervals**: on the body's own timeline (:mod:`pipeline.core.timeline`), not the
  table's rows (a faster body's rows are none of a slower body's samples): the samples it
  recorded without a valid pose (NaN or zeros) and those its own stamps imply missing (a
  spacing over 1.5 of its nominal period), as runs with their start, end (s) and length
  (samples). Before its first and after its last sample nothing is lost: the recording
  starts later or ends earlier than the run (``start_s``, ``end_s``);
- **gaps**: as the filter treated them (interpolated when at most max_gap_s, else the track
  was split there), from the filter's report;
- **noise floor**: in the stillest window of the filtered track (the window of
  :data:`STILL_WINDOW_S` where the filtered position moves least), the RMS of the ingested
  minus the filtered position (mm, over the three axes) and attitude (deg, the angle of the
  relative rotation): the high-frequency noise the low-pass removed. The window's motion
  (the range of the filtered position, mm) says how still it was;
- **extent**: the range of each position axis (m) and of each Euler angle (deg), wrapped.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from pipeline.core.posetable import POSITION_AXES, QUAT_AXES, positions, quaternions
from pipeline.core.timeline import own_timeline

STILL_WINDOW_S = 2.0
"""Length of the window searched for the noise floor, s."""


@dataclass(frozen=True)
class Interval:
    """A stretch of a track: start and end (s, the run's time base) and its samples."""

    start_s: float
    end_s: float
    samples: int


@dataclass(frozen=True)
class NoiseFloor:
    """The noise of a still stretch (module docstring).

    Attributes:
        start_s, end_s: the window, s.
        motion_mm: range of the filtered position in the window (largest axis), mm.
        position_rms_mm: RMS of ingested − filtered position over the three axes, mm.
        attitude_rms_deg: RMS angle of the ingested attitude relative to the filtered, deg.
        samples: valid ingested samples in the window.
    """

    start_s: float
    end_s: float
    motion_mm: float
    position_rms_mm: float
    attitude_rms_deg: float
    samples: int


@dataclass(frozen=True)
class BodyQuality:
    """The data quality of one body (module docstring).

    Attributes:
        body: the body's name.
        samples: the body's recorded samples; valid: those with a valid pose.
        start_s, end_s: the body's first and last recorded sample, s (its recording).
        rate_hz: 1 / median spacing of the valid samples.
        jitter_std_ms, jitter_p99_ms: spread of the spacings around the median, ms.
        lost: samples lost on the body's own timeline (recorded without a valid pose, or
            missing between its stamps; held repeats are not lost); lost_intervals: the
            runs of them (the longest, pipeline.core.timeline.MAX_INTERVALS),
            lost_interval_count: how many runs.
        counts: the reader's own counts (lost, held, duplicates ...), as recorded.
        interpolated_gaps, interpolated_s: gaps the filter bridged, and their total, s.
        split_gaps, split_s: gaps too long to bridge (the track was split), total s.
        noise: the noise floor, None when no window of valid samples was found.
        extent_m: range of x, y, z (m); extent_deg: range of roll, pitch, yaw (deg).
    """

    body: str
    samples: int
    valid: int
    start_s: float
    end_s: float
    rate_hz: float
    jitter_std_ms: float
    jitter_p99_ms: float
    lost: int
    lost_interval_count: int
    lost_intervals: tuple[Interval, ...]
    counts: Mapping[str, Any]
    interpolated_gaps: int
    interpolated_s: float
    split_gaps: int
    split_s: float
    noise: NoiseFloor | None
    extent_m: tuple[float, float, float]
    extent_deg: tuple[float, float, float]


def _valid(table: pd.DataFrame, body: str) -> np.ndarray:
    cols = [f"{body}.{a}" for a in (*POSITION_AXES, *QUAT_AXES)]
    x = table[cols].to_numpy(dtype=float)
    finite = np.isfinite(x).all(axis=1)
    zero = (x[:, :3] == 0).all(axis=1) | (x[:, 3:] == 0).all(axis=1)
    result: np.ndarray = finite & ~zero
    return result


def spacing_stats(t: np.ndarray) -> tuple[float, float, float]:
    """(rate Hz, jitter std ms, jitter p99 ms) of sample times ``t`` (s, increasing)."""
    dt = np.diff(t)
    dt = dt[dt > 0]
    if dt.size == 0:
        return float("nan"), float("nan"), float("nan")
    med = float(np.median(dt))
    regular = dt[dt < 1.5 * med]
    dev = np.abs(regular - med)
    return (1.0 / med, float(np.std(regular) * 1e3) if regular.size else float("nan"),
            float(np.percentile(dev, 99) * 1e3) if regular.size else float("nan"))


def _angle_between_deg(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    dot = np.abs(np.sum(q1 * q2, axis=1))
    result: np.ndarray = np.degrees(2.0 * np.arccos(np.clip(dot, 0.0, 1.0)))
    return result


def noise_floor(raw: pd.DataFrame, filtered: pd.DataFrame, body: str,
                window_s: float = STILL_WINDOW_S) -> NoiseFloor | None:
    """The noise floor of ``body`` in its stillest window (module docstring)."""
    ok_f = _valid(filtered, body)
    tf = filtered["t"].to_numpy(dtype=float)[ok_f]
    if tf.size < 10:
        return None
    span = tf[-1] - tf[0]
    window_s = min(window_s, span / 5) if span > 0 else window_s
    pf = positions(filtered, body)[ok_f]
    # the window [t_i, t_i + w] with the least motion, over starts on a coarse grid
    starts = np.searchsorted(tf, np.arange(tf[0], tf[-1] - window_s, window_s / 4))
    best, best_motion = None, np.inf
    for i in np.unique(starts):
        j = int(np.searchsorted(tf, tf[i] + window_s))
        if j - i < 5:
            continue
        seg = pf[i:j]
        motion = float(np.max(seg.max(axis=0) - seg.min(axis=0)))
        if motion < best_motion:
            best, best_motion = (tf[i], tf[min(j, tf.size - 1)]), motion
    if best is None:
        return None
    ok_r = _valid(raw, body)
    tr = raw["t"].to_numpy(dtype=float)
    inside = ok_r & (tr >= best[0]) & (tr <= best[1])
    n = int(inside.sum())
    if n < 5:
        return None
    t_in = tr[inside]
    p_raw = positions(raw, body)[inside]
    p_f = np.column_stack([np.interp(t_in, tf, pf[:, k]) for k in range(3)])
    pos_rms = float(np.sqrt(np.mean(np.sum((p_raw - p_f) ** 2, axis=1) / 3.0)) * 1e3)
    qf = quaternions(filtered, body)[ok_f]
    q_f = np.column_stack([np.interp(t_in, tf, qf[:, k]) for k in range(4)])
    q_f /= np.linalg.norm(q_f, axis=1, keepdims=True)
    q_raw = quaternions(raw.loc[inside].reset_index(drop=True), body)
    att_rms = float(np.sqrt(np.mean(_angle_between_deg(q_raw, q_f) ** 2)))
    return NoiseFloor(float(best[0]), float(best[1]), best_motion * 1e3, pos_rms, att_rms, n)


def _wrapped_range_deg(angle_rad: np.ndarray) -> float:
    """The range of an angle (deg) on the circle: 360 minus the largest empty arc."""
    a = np.sort(np.mod(np.degrees(angle_rad), 360.0))
    if a.size < 2:
        return 0.0
    arcs = np.diff(np.concatenate([a, [a[0] + 360.0]]))
    return float(360.0 - arcs.max())


@dataclass(frozen=True)
class OwnLosses:
    """What a body lost on its own timeline (module docstring): its recorded samples, its
    first and last (s), its lost samples, their runs and the longest of them."""

    samples: int
    start_s: float
    end_s: float
    lost: int
    runs: int
    intervals: tuple[Interval, ...]


def own_losses(valid_t: np.ndarray, counts: Mapping[str, Any]) -> OwnLosses:
    """The body's losses as the reader recorded them from its own stamps (``counts`` with
    its timeline: ``period_s``, ``lost_runs``, ``lost_intervals``, pipeline/ingest/pose.py),
    else from the stamps ``valid_t`` (s) of its valid rows alone: a sample recorded
    without a pose is then a gap in them, its samples missing."""
    if "period_s" in counts and "lost_runs" in counts:
        nan = float("nan")
        return OwnLosses(
            int(counts["samples"]), _num(counts.get("start_s"), nan),
            _num(counts.get("end_s"), nan), int(counts["lost"]), int(counts["lost_runs"]),
            tuple(Interval(float(iv["start_s"]), float(iv["end_s"]), int(iv["samples"]))
                  for iv in counts.get("lost_intervals") or ()))
    own = own_timeline(valid_t, np.zeros(valid_t.shape[0], dtype=bool))
    return OwnLosses(own.samples, own.start_s, own.end_s, own.lost, own.runs,
                     tuple(Interval(r.start_s, r.end_s, r.samples) for r in own.longest))


def _num(value: Any, default: float) -> float:
    return default if value is None else float(value)


def body_quality(raw: pd.DataFrame, filtered: pd.DataFrame, body: str,
                 ingest_counts: Mapping[str, Any] | None = None,
                 filter_group: Mapping[str, Any] | None = None) -> BodyQuality:
    """The data quality of ``body`` (module docstring).

    Args:
        raw: the ingested pose table; filtered: the filtered one (same time base).
        ingest_counts: the reader's per-body counts (``metadata["bodies"][body]``).
        filter_group: the filter's report of the body (``metadata["filter"]["groups"]``).
    """
    ok = _valid(raw, body)
    tv = raw["t"].to_numpy(dtype=float)[ok]
    rate, jit_std, jit_p99 = spacing_stats(tv)
    own = own_losses(tv, ingest_counts or {})
    g = filter_group or {}
    okf = _valid(filtered, body)
    pf = positions(filtered, body)[okf]
    euler = filtered[[f"{body}.{a}" for a in ("roll", "pitch", "yaw")]].to_numpy(float)[okf]
    extent_m = tuple(float(pf[:, k].max() - pf[:, k].min()) if pf.size else float("nan")
                     for k in range(3))
    extent_deg = tuple(_wrapped_range_deg(euler[:, k]) for k in range(3))
    return BodyQuality(
        body=body, samples=own.samples, valid=int(ok.sum()),
        start_s=own.start_s, end_s=own.end_s,
        rate_hz=rate, jitter_std_ms=jit_std, jitter_p99_ms=jit_p99,
        lost=own.lost, lost_interval_count=own.runs, lost_intervals=own.intervals,
        counts=dict(ingest_counts or {}),
        interpolated_gaps=int(g.get("interpolated_gaps", 0)),
        interpolated_s=float(g.get("interpolated_total_s", 0.0)),
        split_gaps=int(g.get("long_gaps", 0)), split_s=float(g.get("long_gap_total_s", 0.0)),
        noise=noise_floor(raw, filtered, body),
        extent_m=extent_m, extent_deg=extent_deg)  # type: ignore[arg-type]
