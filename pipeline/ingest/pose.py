"""Pose-table assembly shared by every motion-capture reader (bags, QTM, CSV).

A reader turns its file into one :class:`BodyTrack` per rigid body (time from the run's
start, position in m, unit quaternion [w, x, y, z], a validity mask); :func:`pose_table`
outer-joins the tracks into the pose table of DESIGN.md::

    t, NAME.x NAME.y NAME.z NAME.qw NAME.qx NAME.qy NAME.qz NAME.roll NAME.pitch NAME.yaw, ...

:func:`track_from_stamps` is the common path from raw stamped samples (integer ns, in
arrival order) to a track: duplicate and out-of-order stamps dropped and counted, frozen
repeats found and, where the body's :class:`pipeline.ingest.held.HeldRule` drops them, marked
invalid and counted as ``held`` (not ``lost``), quaternions normalised and made
sign-continuous. Each body's native rate (1 / median step of its valid samples) is recorded.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np
import pandas as pd

from model.rotation import continuous_sign, rpy_from_quat, rpy_into
from pipeline.core.posetable import BODY_COLUMNS, detect_frozen_repeats, finite_rows
from pipeline.core.threads import ordered_map
from pipeline.core.timeline import Timeline, own_timeline
from pipeline.ingest.held import HeldRule

UNIT_TOL = 1e-9
"""Quaternions within this of unit norm are kept bit-exact, others are normalised."""


@dataclass(frozen=True)
class BodyTrack:
    """One rigid body as measured.

    Attributes:
        name: body name (column prefix in the pose table).
        t: (n,) float64 s from the run's start, strictly increasing.
        position: (n, 3) m; NaN where ``valid`` is False.
        quaternion: (n, 4) [w, x, y, z], unit, sign-continuous; NaN where ``valid`` is False.
        valid: (n,) bool, False for lost frames and held samples (frozen repeats dropped).
        frozen: (n,) bool, the invalid samples that are held (frozen repeats dropped; None:
            none).
        duplicates: samples dropped before this track was built because their stamp
            repeated the previous one.
        out_of_order: samples dropped because their stamp went backwards.
        held_rule: the body's frozen-repeat policy and its reason.
        repeats_found: frozen repeats found (dropped as held or kept by the policy).
        min_repeats: the detection threshold (0: off).
    """

    name: str
    t: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    valid: np.ndarray
    frozen: np.ndarray | None = field(default=None, compare=False)
    duplicates: int = 0
    out_of_order: int = 0
    held_rule: HeldRule = field(default_factory=HeldRule, compare=False)
    repeats_found: int | None = None
    min_repeats: int = 3

    def __post_init__(self) -> None:
        n = self.t.shape[0] if self.t.ndim == 1 else -1
        if n < 0:
            msg = f"body {self.name!r}: t must be one-dimensional, got shape {self.t.shape}"
            raise ValueError(msg)
        shapes = {
            "position": (self.position.shape, (n, 3)),
            "quaternion": (self.quaternion.shape, (n, 4)),
            "valid": (self.valid.shape, (n,)),
        }
        if self.frozen is not None:
            shapes["frozen"] = (self.frozen.shape, (n,))
        for key, (have, want) in shapes.items():
            if have != want:
                msg = f"body {self.name!r}: {key} has shape {have}, expected {want}"
                raise ValueError(msg)
        if n > 1 and not np.all(np.diff(self.t) > 0):
            msg = f"body {self.name!r}: t must be strictly increasing"
            raise ValueError(msg)
        if self.valid.dtype != np.bool_:
            msg = f"body {self.name!r}: valid must be a bool array, got {self.valid.dtype}"
            raise ValueError(msg)

    @property
    def counts(self) -> dict[str, int]:
        """Sample counts (and the held-sample rule, the native rate, the body's own
        timeline) recorded in the pose table's metadata. ``lost`` counts the samples lost
        in the body's own timeline (pipeline/core/timeline.py): ``lost_invalid`` recorded
        without a pose plus ``lost_missing`` missing between its stamps; ``held`` samples
        repeat the last update and are not ``lost``."""
        held = int(self.frozen.sum()) if self.frozen is not None else 0
        invalid = int((~self.valid).sum())
        found = held if self.repeats_found is None else int(self.repeats_found)
        lost = ~self.valid if self.frozen is None else ~self.valid & ~self.frozen
        own = own_timeline(self.t, lost)
        return {
            "samples": int(self.t.shape[0]),
            "valid": int(self.t.shape[0]) - invalid,
            "lost": own.lost,
            "lost_invalid": own.invalid,
            "lost_missing": own.missing,
            "held": held,
            "duplicates_dropped": int(self.duplicates),
            "out_of_order_dropped": int(self.out_of_order),
            "frozen_repeats": {"policy": self.held_rule.policy, "reason": self.held_rule.reason,
                               "min_repeats": int(self.min_repeats), "found": found,
                               "dropped_as_held": held, "kept": found - held},
            "rate_hz": native_rate_hz(self.t[self.valid]),
            **timeline_record(own),
        }


def timeline_record(own: Timeline) -> dict[str, Any]:
    """The body's own timeline as recorded in the pose table's metadata: its first and last
    recorded sample (s), its nominal period (s), its runs of lost samples and the longest of
    them (``{start_s, end_s, samples}``, pipeline/core/timeline.py)."""
    return {"start_s": own.start_s, "end_s": own.end_s, "period_s": own.period_s,
            "lost_runs": own.runs,
            "lost_intervals": [{"start_s": r.start_s, "end_s": r.end_s, "samples": r.samples}
                               for r in own.longest]}


def native_rate_hz(t: np.ndarray) -> float | None:
    """A body's native rate, Hz: 1 / median step of its (valid) stamps ``t``, s; None with
    fewer than two."""
    if t.shape[0] < 2:
        return None
    step = float(np.median(np.diff(t)))
    return 1.0 / step if step > 0 else None


def drop_unordered(stamps: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Keep the samples whose stamp exceeds every earlier one (in arrival order).

    Returns (keep mask, duplicates, out_of_order): a dropped sample is a duplicate when its
    stamp equals the running maximum, out of order when it is below it.
    """
    stamps = np.asarray(stamps)
    keep = np.ones(stamps.shape[0], dtype=bool)
    if stamps.shape[0] < 2 or np.all(stamps[1:] > stamps[:-1]):  # the usual: all advance
        return keep, 0, 0
    runmax = np.maximum.accumulate(stamps)[:-1]
    later = stamps[1:]
    keep[1:] = later > runmax
    return keep, int(np.sum(later == runmax)), int(np.sum(later < runmax))


def track_from_stamps(
    name: str,
    stamps_ns: np.ndarray,
    position: np.ndarray,
    quaternion: np.ndarray,
    start_ns: int,
    min_repeats: int = 3,
    copy: bool = True,
    held: HeldRule | None = None,
) -> BodyTrack:
    """Build a track from raw samples in arrival order.

    Args:
        name: body name.
        stamps_ns: (n,) int64 stamps, ns since the epoch.
        position: (n, 3) m.
        quaternion: (n, 4) [w, x, y, z]; rows whose norm differs from 1 by more than
            ``UNIT_TOL`` are normalised, zero or non-finite rows count as lost.
        start_ns: the run's absolute start, ns; t = (stamp - start_ns) / 1e9 s.
        min_repeats: see :func:`detect_frozen_repeats`; 0 turns the detection off.
        held: the body's policy (default: drop the repeats as held samples); ``keep``
            still finds and counts them, but leaves them in the signal.
        copy: False lets the track take float64 C-contiguous ``position`` and
            ``quaternion`` as they are and modify them (the caller's own fresh arrays).
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    keep, dups, ooo = drop_unordered(stamps_ns)
    if dups or ooo:
        stamps = stamps_ns[keep]
        pos = np.asarray(position, dtype=np.float64)[keep]
        quat = np.asarray(quaternion, dtype=np.float64)[keep]
    else:
        stamps = stamps_ns
        pos = np.array(position, dtype=np.float64, copy=True if copy else None, order="C")
        quat = np.array(quaternion, dtype=np.float64, copy=True if copy else None, order="C")
    held = held or HeldRule()
    if min_repeats:
        frozen = detect_frozen_repeats(pos, quat, min_repeats)
    else:
        frozen = np.zeros(stamps.shape[0], dtype=bool)
    found = int(frozen.sum())
    if not held.drop:
        frozen = np.zeros(stamps.shape[0], dtype=bool)
    norm = np.sqrt(np.einsum("ij,ij->i", quat, quat))
    valid = finite_rows(pos) & np.isfinite(norm) & (norm > 0)
    valid &= ~frozen
    # re-normalise only what is not unit already, so exact input values pass through
    off = valid & (np.abs(norm - 1.0) > UNIT_TOL)
    if off.any():
        quat[off] /= norm[off, None]
    if not valid.all():
        pos[~valid] = np.nan
        quat[~valid] = np.nan
    quat = continuous_sign(quat, inplace=True, finite=valid)  # valid rows: the finite
    t = (stamps - np.int64(start_ns)).astype(np.float64) / 1e9
    return BodyTrack(name, t, pos, quat, valid, frozen, dups, ooo, held, found, min_repeats)


def _nominal_period(tracks: Sequence[BodyTrack]) -> float:
    """Smallest median sample interval of the tracks (s); inf when no track has two samples."""
    periods = [float(np.median(np.diff(tr.t))) for tr in tracks if tr.t.shape[0] > 1]
    return min(periods) if periods else float("inf")


def _join_rows(
    tracks: Sequence[BodyTrack], tol: float | None
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Group stamps of all tracks into rows: stamps closer than ``tol`` share a row.

    Returns the row times (earliest stamp of each row) and, per track, the row index of
    each of its samples. A row never holds two samples of the same track. ``tol`` None:
    a quarter of the smallest nominal period.
    """
    first = tracks[0].t
    if all(tr.t.shape == first.shape and np.array_equal(tr.t, first) for tr in tracks[1:]):
        rows = np.arange(first.shape[0])
        return first, [rows] * len(tracks)
    if tol is None:
        period = _nominal_period(tracks)
        tol = 0.25 * period if np.isfinite(period) else 0.0
    t_all = np.concatenate([tr.t for tr in tracks])
    body = np.concatenate([np.full(tr.t.shape[0], i) for i, tr in enumerate(tracks)])
    order = np.argsort(t_all, kind="stable")
    ts, bs = t_all[order], body[order]
    breaks = np.ones(ts.shape[0], dtype=bool)
    breaks[1:] = np.diff(ts) > tol
    while True:
        row = np.cumsum(breaks) - 1
        conflict = np.zeros(ts.shape[0], dtype=bool)
        for i in range(len(tracks)):
            idx = np.flatnonzero(bs == i)
            rows_i = row[idx]
            conflict[idx[1:][rows_i[1:] == rows_i[:-1]]] = True
        if not conflict.any():
            break
        breaks |= conflict
    row_t = ts[breaks]
    rows_sorted = np.cumsum(breaks) - 1
    row_of = np.empty_like(rows_sorted)
    row_of[order] = rows_sorted
    bounds = np.cumsum([0] + [tr.t.shape[0] for tr in tracks])
    return row_t, [row_of[bounds[i] : bounds[i + 1]] for i in range(len(tracks))]


EULER_CHUNK = 16384
"""Samples per step of the table's Euler angles (the 7 arrays of a step fit in cache)."""


def _fill_body(block: np.ndarray, body: tuple[int, BodyTrack, np.ndarray]) -> None:
    """Write one body's columns (from row ``c0`` of the column-major ``block``): position,
    quaternion, Euler angles; NaN where its sample is invalid."""
    c0, tr, row = body
    rows: np.ndarray | slice = row
    if row.shape[0] == block.shape[1] and np.all(row[1:] > row[:-1]):
        rows = slice(None)  # every row, in order: plain slices instead of fancy indexing
    if isinstance(rows, slice):  # the block's own quaternion rows are contiguous
        block[c0 : c0 + 3] = tr.position.T
        block[c0 + 3 : c0 + 7] = tr.quaternion.T
        w, x, y, z = block[c0 + 3 : c0 + 7]
        tmp = np.empty((3, min(EULER_CHUNK, block.shape[1])))
        for a in range(0, block.shape[1], EULER_CHUNK):  # in pieces that stay in cache
            b = min(a + EULER_CHUNK, block.shape[1])
            rpy_into(w[a:b], x[a:b], y[a:b], z[a:b], block[c0 + 7 : c0 + 10, a:b],
                     tmp[:, : b - a])  # fmt: skip
    else:
        euler = rpy_from_quat(tr.quaternion, unit=True)
        for j in range(3):
            block[c0 + j, rows] = tr.position[:, j]
            block[c0 + 7 + j, rows] = euler[:, j]
        for j in range(4):
            block[c0 + 3 + j, rows] = tr.quaternion[:, j]
    if not tr.valid.all():
        block[c0 : c0 + len(BODY_COLUMNS), row[~tr.valid]] = np.nan


def time_column_note(tracks: Sequence[BodyTrack]) -> dict[str, Any]:
    """What the table's one ``t`` column is: the union of the bodies' stamps (stamps closer
    than a quarter of the fastest body's period share a row), with the fastest body's rate
    and the bodies slower than it (their rows between samples are NaN until filtered)."""
    rates = {tr.name: native_rate_hz(tr.t) for tr in tracks}
    known = {k: v for k, v in rates.items() if v}
    fastest = max(known, key=known.__getitem__) if known else None
    slower = sorted(k for k, v in known.items()
                    if fastest and v < known[fastest] * (1 - 1e-3))
    return {"rows": "union of the bodies' stamps", "fastest_body": fastest,
            "fastest_rate_hz": known.get(fastest) if fastest else None,
            "slower_bodies": slower}


def pose_table(
    tracks: Sequence[BodyTrack], metadata: Mapping[str, Any], tolerance: float | None = None
) -> pd.DataFrame:
    """Outer-join body tracks into the pose table.

    Stamps of different bodies closer than ``tolerance`` (s; default a quarter of the
    smallest nominal period) share a row whose ``t`` is the earliest of them; a body
    without a valid sample in a row is NaN there. ``df.attrs["metadata"]`` is ``metadata``
    plus ``bodies`` (per body: samples, valid, lost (lost_invalid + lost_missing), held,
    duplicates_dropped, out_of_order_dropped, frozen_repeats (policy, reason, counts),
    rate_hz (native) and its own timeline (:func:`timeline_record`),
    merged with any per-body entries already in ``metadata``) and ``time_column`` (what the
    one ``t`` column holds when the bodies' rates differ).
    Readers put ``absolute_start`` (s since the epoch) and ``time_source`` in ``metadata``.
    """
    names = [tr.name for tr in tracks]
    if len(set(names)) != len(names):
        msg = f"body names must be unique, got {names}"
        raise ValueError(msg)
    columns = ["t"] + [f"{tr.name}.{f}" for tr in tracks for f in BODY_COLUMNS]
    meta = dict(metadata)
    bodies_meta = {k: dict(v) for k, v in dict(meta.get("bodies", {})).items()}
    for tr in tracks:
        bodies_meta.setdefault(tr.name, {}).update(tr.counts)
    meta["bodies"] = bodies_meta
    meta["time_column"] = time_column_note(tracks)
    if not tracks or sum(tr.t.shape[0] for tr in tracks) == 0:
        df = pd.DataFrame({c: np.zeros(0) for c in columns})
        df.attrs["metadata"] = meta
        return df
    row_t, rows = _join_rows(tracks, tolerance)
    # column-major block (pandas' own layout): each column written contiguously
    full = all(r.shape[0] == row_t.shape[0] for r in rows)  # every body in every row
    shape = (len(columns), row_t.shape[0])
    block = np.empty(shape) if full else np.full(shape, np.nan)
    block[0] = row_t
    first_columns = [1 + i * len(BODY_COLUMNS) for i in range(len(tracks))]
    bodies = zip(first_columns, tracks, rows, strict=True)
    for _ in ordered_map(partial(_fill_body, block), bodies):
        pass  # the bodies' columns are disjoint: filled side by side
    df = pd.DataFrame(block.T, columns=columns, copy=False)  # takes the block as it is
    df.attrs["metadata"] = meta
    return df
