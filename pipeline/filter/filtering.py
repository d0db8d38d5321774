"""Filtering stage: the paper's 6th-order Butterworth low-pass and mean filter (sec. VI-C).

Signal primitives (:func:`butter_lowpass`, :func:`moving_mean`) are pure functions over
numpy arrays; the stage functions :func:`filter_pose_table` and
:func:`filter_loadcell_table` build on them and work on the table contracts of DESIGN.md.

What the stage does, in order, for one table:

1. **Time stamps.** Non-finite stamps are dropped; a stamp that is not strictly later than
   every stamp before it is dropped as a *duplicate* (equal to the latest so far) or as
   *out of order* (earlier). All three are counted in the report.
2. **Invalid samples** become gaps. Motion capture, per body: any NaN, a position of exactly
   (0, 0, 0) or a quaternion of exactly zero (lost frames written as zeros), and frozen
   repeats of the last pose (:func:`frozen_repeats`, the channels-first twin of
   :func:`pipeline.core.posetable.detect_frozen_repeats`), counted as *held* samples, except
   for a body whose ingest metadata keeps its repeats (``frozen_repeats.policy = "keep"``:
   Odometry, tf, or the manifest's choice; pipeline/ingest/held.py). Load
   cells: any NaN in a cell (zeros are real readings there).
3. **Uniform time base** at the stream's nominal rate (1/median step, rounded to a whole
   Hz when within 0.1 %; for a pose table the fastest body's), from the first kept stamp
   to the last; the filters run there. Each body's own rate is in the report (``rate_hz``). With
   ``resample_hz`` the filtered segments are then interpolated linearly onto that rate
   (filtering first, so that downsampling does not alias; the cutoff must be below half of
   both rates).
4. **Gaps.** The missing time of a gap between two valid samples is
   ``t_next - t_prev - 1/f_group`` (f_group: the channel group's own nominal rate). Gaps
   with missing time <= max(``max_gap_s``, 2/f_group) (the group's ``bridge_limit_s``: a
   slow body is bridged over two of its own periods, not more) are interpolated linearly;
   longer gaps split the record into *segments* that are filtered separately and listed in
   the report; the grid rows inside a long gap are NaN.
5. **Quaternions** are made sign-continuous before interpolation and filtering and
   re-normalised after; roll, pitch, yaw (ZYX) are recomputed from the filtered quaternion.
6. **Filters**, per segment: Butterworth low-pass of ``order`` applied forward and backward
   as second-order sections (zero phase; the pair is -6 dB at the cutoff), with odd
   extension over three settling lengths at both ends, then a centred moving mean of
   ``mean_window`` samples (load cells: ``mean_window_s`` seconds, the window in samples
   being ``round(mean_window_s * rate)`` at the stream's nominal rate, recorded in the
   report; the paper's 500 samples at 200 Hz are 2.5 s). A body too slow to carry the
   cutoff (cutoff >= f_group / 2) is filtered at ``LOWERED_CUTOFF_FRACTION`` x f_group
   instead, with a ``cutoff_note`` in its report, as ``cutoff_origin`` allows: the built-in
   default cutoff is lowered for any such body, a campaign-wide one for a body slower than
   the grid (the fastest body failing it is an error), a cutoff set for the run itself or on
   the command line never.
7. **Edges.** The filters' start-up transients reach ``settle_samples`` into each segment
   from either end: the half-width of the forward-backward impulse response holding 99 % of
   its absolute sum, plus half the mean window. ``edge = "report"`` (the default) keeps those
   samples and lists each segment's settled interval in the report; ``edge = "trim"`` sets
   them to NaN (segments with nothing settled are dropped) and removes leading and trailing
   rows that are NaN everywhere.

Load-cell tables keep ``pwm`` unfiltered (a command, resampled as a zero-order hold) and
recompute ``thrust`` as the sum of the filtered cells.

The output table carries ``attrs["metadata"]``: the input's metadata plus ``"filter"``, the
report (parameters, rate, counts, segments, gaps, edge settling).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy import signal

from model.rotation import continuous_sign, rpy_from_quat
from pipeline.core.errors import FilterError, Origin
from pipeline.core.manifest import check_filter_values
from pipeline.core.posetable import EULER_AXES, POSE_CHANNELS, mark_repeat_runs
from pipeline.core.threads import ordered_map

STREAMS = ("mocap", "loadcell")
EDGE_MODES = ("report", "trim")
CUTOFF_ORIGINS = ("default", "campaign", "run")  # who set the cutoff (FilterParams)
CHECKED = ("cutoff_hz", "order", "mean_window", "mean_window_s", "max_gap_s",
           "resample_hz")  # manifest rules
SETTLE_FRACTION = 0.99
PAD_SETTLE_FACTOR = 3  # odd-extension length at each segment end, in settling lengths
MAX_LISTED = 100  # gap and segment lists are cut at this length (counts stay exact)
LOWERED_CUTOFF_FRACTION = 0.4  # x a slow body's rate (0.8 of its Nyquist frequency)
BRIDGE_PERIODS = 2  # a gap of up to this many of the group's own periods is bridged


def butter_lowpass(x: np.ndarray, fs: float, cutoff_hz: float, order: int = 6,
                   axis: int = 0, padlen: int | None = None) -> np.ndarray:
    """Zero-phase Butterworth low-pass, designed and applied as second-order sections.

    Args:
        x: samples (uniformly spaced along ``axis``), any unit.
        fs: sample rate, Hz.
        cutoff_hz: -3 dB cutoff of the single pass, Hz (0 < cutoff_hz < fs/2).
        order: filter order of the single pass (the forward-backward pass doubles it).
        axis: time axis.
        padlen: samples of odd extension at each end (cut to n - 1); default scipy's
            ``3 (2 n_sections + 1)``.
    """
    if not 0.0 < cutoff_hz < fs / 2.0:
        raise FilterError(None, nyquist_message(cutoff_hz, fs), key="cutoff_hz")
    sos = signal.butter(order, cutoff_hz, btype="low", fs=fs, output="sos")
    n = np.asarray(x).shape[axis]
    pad = 3 * (2 * len(sos) + 1) if padlen is None else padlen
    return signal.sosfiltfilt(sos, x, axis=axis, padlen=max(min(pad, n - 1), 0))


def moving_mean(x: np.ndarray, window: int, axis: int = 0) -> np.ndarray:
    """Centred moving mean over ``window`` samples; the ends average what is available.

    Args:
        x: samples along ``axis``.
        window: window length, samples (>= 1).
        axis: time axis.
    """
    if window < 1:
        raise FilterError(None, f"must be at least 1 sample, got {window}", key="mean_window")
    a = np.moveaxis(np.asarray(x, dtype=float), axis, -1)
    if window == 1:
        return np.moveaxis(a.copy(), -1, axis)
    n = a.shape[-1]
    c = np.zeros((*a.shape[:-1], n + 1))  # c[..., k] = sum of the first k samples
    np.cumsum(a, axis=-1, out=c[..., 1:])
    half_lo = (window - 1) // 2
    half_hi = window - 1 - half_lo
    out = np.empty((*c.shape[:-1], n))
    full = n - window + 1  # windows that fit entirely: centred at half_lo .. half_lo+full-1
    if full > 0:
        out[..., half_lo:half_lo + full] = (c[..., window:] - c[..., :full]) / window
    edge = np.arange(n) if full <= 0 else np.r_[0:half_lo, half_lo + full:n]
    if len(edge):
        lo = np.clip(edge - half_lo, 0, n)
        hi = np.clip(edge + half_hi + 1, 0, n)
        out[..., edge] = (c[..., hi] - c[..., lo]) / (hi - lo)
    return np.moveaxis(out, -1, axis)


# --- parameters ------------------------------------------------------------------------


@dataclass(frozen=True)
class FilterParams:
    """Settings of the filter stage for one stream.

    Attributes:
        stream: ``"mocap"`` or ``"loadcell"``.
        cutoff_hz: Butterworth -3 dB cutoff of one pass, Hz.
        order: Butterworth order of one pass (1..12).
        mean_window: moving-mean window, samples (1 = off).
        mean_window_s: moving-mean window, s; when set it replaces ``mean_window`` by
            ``round(mean_window_s * rate)`` samples at the stream's nominal rate
            (:func:`resolve_mean_window`).
        max_gap_s: longest missing time that is interpolated, s (> 0); longer gaps split
            the record.
        resample_hz: uniform output rate, Hz; None: the stream's nominal rate.
        edge: ``"report"`` (keep edge samples, report the settled interval) or ``"trim"``.
        frozen_min_repeats: motion capture: a pose followed by this many (or more) exact
            copies has its copies marked as held samples (0 = do not detect; a body whose
            ingest metadata keeps its repeats is not searched).
        cutoff_origin: who chose ``cutoff_hz``, and so what happens to a body slower than
            2 x ``cutoff_hz``: ``"default"`` (built in): filtered at
            ``LOWERED_CUTOFF_FRACTION`` x its rate, with a note; ``"campaign"`` (the
            manifest's ``[filter]``): the same for a body slower than the grid, an error for
            the fastest; ``"run"`` (the run's own table, a command-line option): an error.
    """

    stream: str
    cutoff_hz: float
    order: int = 6
    mean_window: int = 1
    max_gap_s: float = 0.2
    resample_hz: float | None = None
    edge: str = "report"
    frozen_min_repeats: int = 3
    cutoff_origin: str = "default"
    mean_window_s: float | None = None

    def __post_init__(self) -> None:
        if self.stream not in STREAMS:
            raise FilterError(None, f"must be one of {', '.join(STREAMS)}, got {self.stream!r}",
                              key="stream")
        check_filter_values({k: getattr(self, k) for k in CHECKED}, FilterError)
        if self.edge not in EDGE_MODES:
            raise FilterError(None, f"must be one of {', '.join(EDGE_MODES)}, got {self.edge!r}",
                              key="edge")
        if self.cutoff_origin not in CUTOFF_ORIGINS:
            raise FilterError(None, f"must be one of {', '.join(CUTOFF_ORIGINS)}, got "
                                    f"{self.cutoff_origin!r}", key="cutoff_origin")
        if self.frozen_min_repeats < 0:
            raise FilterError(None, f"must be >= 0 (0 = off), got {self.frozen_min_repeats}",
                              key="frozen_min_repeats")

    @classmethod
    def from_settings(cls, settings: Any, stream: str, **overrides: Any) -> FilterParams:
        """The parameters of ``stream`` from manifest settings
        (:class:`pipeline.core.manifest.FilterSettings`), with keyword overrides (None = keep)."""
        base: dict[str, Any] = {"stream": stream}
        base.update({k: getattr(settings, name) for k, name in setting_names(stream).items()})
        base.update({k: v for k, v in overrides.items() if v is not None})
        return cls(**base)

    def as_dict(self) -> dict[str, Any]:
        """The parameters as a JSON-ready mapping (for provenance)."""
        return asdict(self)


def setting_names(stream: str) -> dict[str, str]:
    """:class:`FilterParams` field -> the manifest setting
    (:class:`pipeline.core.manifest.FilterSettings` field) it is taken from, for ``stream``."""
    if stream not in STREAMS:
        raise FilterError(None, f"must be one of {', '.join(STREAMS)}, got {stream!r}",
                          key="stream")
    mocap = stream == "mocap"
    return {"cutoff_hz": "mocap_cutoff_hz" if mocap else "loadcell_cutoff_hz",
            "order": "order",
            **({"mean_window": "mocap_mean_window"} if mocap
               else {"mean_window_s": "mean_window_s"}),
            "max_gap_s": "max_gap_s",
            "resample_hz": "resample_hz"}


def param_origins(origins: Mapping[str, Origin], stream: str) -> dict[str, Origin]:
    """The manifest origins of a run's filter settings
    (:meth:`pipeline.core.manifest.Campaign.origins`) by :class:`FilterParams` field, for
    :func:`pipeline.core.errors.located`."""
    return {k: origins[name] for k, name in setting_names(stream).items() if name in origins}


def resolve_mean_window(params: FilterParams, fs: float) -> FilterParams:
    """``params`` with ``mean_window`` in samples from ``mean_window_s`` at the rate ``fs``, Hz
    (unchanged when ``mean_window_s`` is None); FilterError (key ``mean_window_s``) when the
    window is shorter than one sample, with the computed values."""
    if params.mean_window_s is None:
        return params
    n = round(params.mean_window_s * fs)
    if n < 1:
        raise FilterError(None, f"{params.mean_window_s:g} s is {params.mean_window_s * fs:.3g} "
                                f"samples at the {fs:g} Hz stream; give at least one sample "
                                f"({1.0 / fs:g} s)", key="mean_window_s")
    return replace(params, mean_window=n)


def nyquist_message(cutoff_hz: float, fs: float) -> str:
    """What is wrong with a cutoff at or above half the rate ``fs``, Hz (or not positive)."""
    if not cutoff_hz > 0:
        return f"must be positive, got {cutoff_hz:g} Hz"
    return (f"above the Nyquist frequency ({fs / 2:g} Hz) of the {fs:g} Hz stream; "
            f"choose less than {fs / 2:g}")


# --- building blocks -------------------------------------------------------------------


@dataclass(frozen=True)
class TimeCleaning:
    """Which stamps survive: ``keep`` mask and the counts of what was dropped."""

    keep: np.ndarray
    nonfinite: int
    duplicates: int
    out_of_order: int


def clean_time(t: np.ndarray) -> TimeCleaning:
    """Drop non-finite, duplicate and out-of-order stamps.

    A stamp is kept when it is finite and strictly later than every kept stamp before it;
    a dropped finite stamp equal to that running maximum is a duplicate, an earlier one is
    out of order.
    """
    t = np.asarray(t, dtype=float)
    finite = np.isfinite(t)
    tf = np.where(finite, t, -np.inf)
    prev_max = np.empty_like(tf)
    if len(tf):
        prev_max[0] = -np.inf
        np.maximum.accumulate(tf[:-1], out=prev_max[1:])
    keep = finite & (tf > prev_max)
    dup = finite & (tf == prev_max)
    ooo = finite & (tf < prev_max)
    return TimeCleaning(keep, int((~finite).sum()), int(dup.sum()), int(ooo.sum()))


def nominal_rate(t: np.ndarray) -> float:
    """The stream's nominal rate, Hz: 1/median step, rounded to a whole Hz within 0.1 %."""
    dt = np.diff(t)
    dt = dt[dt > 0]
    if not len(dt):
        raise FilterError(None, "cannot find the sample rate: fewer than two distinct "
                                "time stamps")
    fs = 1.0 / float(np.median(dt))
    return float(round(fs)) if round(fs) > 0 and abs(fs - round(fs)) <= 1e-3 * fs else fs


def uniform_grid(t0: float, t1: float, fs: float) -> np.ndarray:
    """``t0 + k/fs`` for k = 0 .. floor((t1 - t0) fs), s."""
    n = int(np.floor((t1 - t0) * fs + 1e-6)) + 1
    return t0 + np.arange(max(n, 0)) / fs


@functools.lru_cache(maxsize=64)
def butterworth_settle_samples(fs: float, cutoff_hz: float, order: int) -> int:
    """Half-width, samples, of the forward-backward Butterworth impulse response that holds
    ``SETTLE_FRACTION`` of its absolute sum: how far an edge transient reaches in."""
    n = int(max(40 * fs / cutoff_hz, 400))
    imp = np.zeros(2 * n + 1)
    imp[n] = 1.0
    sos = signal.butter(order, cutoff_hz, btype="low", fs=fs, output="sos")
    h = np.abs(signal.sosfiltfilt(sos, imp, padlen=0))
    total = h.sum()
    c = np.cumsum(h[n:]) * 2 - h[n]  # |h| summed over [-L, L], L = 0, 1, ...
    return int(np.searchsorted(c, SETTLE_FRACTION * total))


def settle_samples(params: FilterParams, fs: float) -> int:
    """How many samples at each segment edge the filters' transients reach."""
    return butterworth_settle_samples(float(fs), float(params.cutoff_hz), int(params.order)) \
        + (params.mean_window - 1) // 2


def min_segment_samples(order: int) -> int:
    """Shortest segment that is filtered: the forward-backward padding plus one sample."""
    return 3 * (2 * ((order + 1) // 2) + 1) + 1


def _apply_filters(x: np.ndarray, fs: float, params: FilterParams) -> np.ndarray:
    """Butterworth (zero phase, SOS) then moving mean along the last axis of ``x``.

    The odd extension at each end is ``PAD_SETTLE_FACTOR`` times the Butterworth settling
    length (:func:`butterworth_settle_samples`), so that the start-up transient is spent in
    the padding: a straight line passes end to end (to ~1e-7 of its slope x 1 s).
    """
    pad = PAD_SETTLE_FACTOR * butterworth_settle_samples(float(fs), float(params.cutoff_hz),
                                                         int(params.order))
    y = butter_lowpass(x, fs, params.cutoff_hz, params.order, axis=-1, padlen=pad)
    return moving_mean(y, params.mean_window, axis=-1) if params.mean_window > 1 else y


def _intervals(t: np.ndarray, idx: np.ndarray, missing: np.ndarray) -> list[dict[str, float]]:
    return [{"start": float(t[i]), "end": float(t[i + 1]), "missing_s": float(missing[i])}
            for i in idx[:MAX_LISTED]]


def _resample(tg: np.ndarray, ts: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """Linear interpolation of (c, m) samples ``xs`` at stamps ``ts`` onto the uniform grid
    ``tg`` (inside [ts[0], ts[-1]]), all channels at once; a copy when the stamps already
    are the grid.

    The bracketing sample of each grid point, i(k) = #{j: ts_j <= tg_k} - 1, is found by
    counting samples per grid cell (O(n), the grid being uniform) instead of a search.
    """
    if len(ts) == len(tg) and np.abs(ts - tg).max() <= 1e-9:
        return xs.copy()
    m = len(tg)
    step = (tg[-1] - tg[0]) / (m - 1) if m > 1 else 1.0
    cell = np.ceil((ts - tg[0]) / step - 1e-9).astype(np.int64)
    counts = np.bincount(np.clip(cell, 0, m), minlength=m + 1)[:m]
    i = np.clip(np.cumsum(counts) - 1, 0, len(ts) - 2)
    w = (tg - ts[i]) / (ts[i + 1] - ts[i])
    if i[-1] - i[0] == m - 1 and (np.diff(i) == 1).all():  # one sample per cell: slices
        lo, out = xs[:, i[0]:i[0] + m], xs[:, i[0] + 1:i[0] + m + 1].copy()
    else:
        lo = np.take(xs, i, axis=1)
        out = np.take(xs, i + 1, axis=1)
    out -= lo
    out *= w
    out += lo
    return out


def _filter_group(t: np.ndarray, x: np.ndarray, valid: np.ndarray, tb: TimeBase,
                  params: FilterParams, quaternion: slice | None = None,
                  group_rate: float | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """Resample, interpolate short gaps, split at long gaps and filter one channel group.

    The filters run on the uniform grid at the nominal rate; with another output rate the
    filtered segment is then interpolated onto the output grid (filter first, so that
    downsampling does not alias).

    Args:
        t: kept stamps (strictly increasing), s.
        x: (c, n) samples at ``t``, channels first.
        valid: (n,) samples usable for interpolation.
        tb: the time base.
        quaternion: the rows of ``x`` holding a quaternion [w, x, y, z], if any.
        group_rate: the group's nominal rate, Hz, when already known.

    Returns:
        (c, len(tb.grid_out)) filtered samples (NaN outside segments) and the group's report.
    """
    fs, grid = tb.fs_work, tb.grid_work
    settle = settle_samples(params, fs)  # the group's own cutoff (lowered for a slow body)
    settle_s = settle / fs
    out = np.full((x.shape[0], len(tb.grid_out)), np.nan)
    if valid.all():
        tv, xv = t, x.copy()
    else:
        tv, xv = t[valid], x[:, valid]
    if quaternion is not None:
        continuous_sign(xv[quaternion].T, inplace=True, finite=np.ones(len(tv), dtype=bool))
    # gaps are measured against the group's own rate (a 50 Hz body in a 200 Hz table has
    # no gaps between its samples)
    if group_rate is None and len(tv) > 1 and np.any(np.diff(tv) > 0):
        group_rate = nominal_rate(tv)
    period = 1.0 / (group_rate or fs)
    missing = np.diff(tv) - period
    bridge_limit_s = max(params.max_gap_s, BRIDGE_PERIODS * period)
    long_gap = missing > bridge_limit_s + 1e-9
    short_gap = (missing > 0.5 * period) & ~long_gap
    cut = np.flatnonzero(long_gap)
    seg_first = np.concatenate([[0], cut + 1])
    seg_last = np.concatenate([cut, [len(tv) - 1]])
    g0 = grid[0]
    need = min_segment_samples(params.order)
    segments: list[dict[str, Any]] = []
    dropped: list[dict[str, Any]] = []
    for a, b in zip(seg_first, seg_last, strict=True):
        i0 = int(np.ceil((tv[a] - g0) * fs - 1e-6))
        i1 = int(np.floor((tv[b] - g0) * fs + 1e-6))
        n = i1 - i0 + 1
        info: dict[str, Any] = {
            "start": float(grid[i0]) if 0 <= i0 < len(grid) else float(tv[a]),
            "end": float(grid[i1]) if 0 <= i1 < len(grid) else float(tv[b]),
            "samples": max(n, 0)}
        if n < need or (params.edge == "trim" and n <= 2 * settle):
            info["reason"] = (f"shorter than {need} samples" if n < need
                              else f"nothing settled (edge transients {settle} samples)")
            dropped.append(info)
            continue
        tg = grid[i0:i1 + 1]
        y = _apply_filters(_resample(tg, tv[a:b + 1], xv[:, a:b + 1]), fs, params)
        if tb.same:
            j0, to = i0, tg
        else:
            j0 = int(np.ceil((tg[0] - g0) * tb.fs_out - 1e-6))
            j1 = int(np.floor((tg[-1] - g0) * tb.fs_out + 1e-6))
            to = tb.grid_out[j0:j1 + 1]
            y = _resample(to, tg, y) if len(to) else y[:, :0]
        if quaternion is not None and y.shape[1]:
            q = y[quaternion]
            y[quaternion] = q / np.sqrt(np.einsum("ij,ij->j", q, q))
        if params.edge == "trim":
            y[:, (to < tg[0] + settle_s - 1e-9) | (to > tg[-1] - settle_s + 1e-9)] = np.nan
        out[:, j0:j0 + y.shape[1]] = y
        s_lo, s_hi = min(settle, n - 1), max(n - 1 - settle, 0)
        info["settled_start"] = float(tg[s_lo])
        info["settled_end"] = float(tg[s_hi])
        info["settled"] = n > 2 * settle
        segments.append(info)
    lg = np.flatnonzero(long_gap)
    sg = np.flatnonzero(short_gap)
    report = {
        "rate_hz": float(1.0 / period),
        "bridge_limit_s": float(bridge_limit_s),
        "cutoff_hz": float(params.cutoff_hz),
        "settle_samples": int(settle),
        "valid_samples": int(valid.sum()),
        "invalid_samples": int((~valid).sum()),
        "segments": len(segments),
        "segment_list": segments[:MAX_LISTED],
        "dropped_segments": dropped[:MAX_LISTED],
        "dropped_segment_count": len(dropped),
        "long_gaps": len(lg),
        "long_gap_list": _intervals(tv, lg, missing),
        "long_gap_total_s": float(missing[long_gap].sum()) if len(lg) else 0.0,
        "interpolated_gaps": len(sg),
        "interpolated_gap_list": _intervals(tv, sg, missing),
        "interpolated_total_s": float(missing[short_gap].sum()) if len(sg) else 0.0,
    }
    return out, report


def _clean_stamps(table: pd.DataFrame) -> tuple[np.ndarray, TimeCleaning]:
    if "t" not in table.columns:
        raise FilterError(None, "the table has no 't' column; filter a pose or load-cell table")
    t_raw = pd.to_numeric(table["t"], errors="coerce").to_numpy(dtype=float)
    tc = clean_time(t_raw)
    t = t_raw[tc.keep]
    if len(t) < 2:
        raise FilterError(None, f"only {len(t)} usable time stamp(s); nothing to filter")
    return t, tc


@dataclass(frozen=True)
class TimeBase:
    """Where a table is filtered and where it is written.

    Attributes:
        fs_work: the rate the filters run at, Hz: the stream's nominal rate (the highest of
            its channel groups, each from its own valid stamps, so interleaved bodies do not
            double it).
        grid_work: uniform stamps at ``fs_work`` from the first kept stamp, s.
        fs_out: the output rate, Hz (``resample_hz``, default ``fs_work``).
        grid_out: uniform output stamps at ``fs_out`` from the same first stamp, s.
        settle: edge-transient reach, samples at ``fs_work``.
    """

    fs_work: float
    grid_work: np.ndarray
    fs_out: float
    grid_out: np.ndarray
    settle: int
    group_rates: tuple[float | None, ...] = ()

    @property
    def same(self) -> bool:
        return self.fs_out == self.fs_work


def check_output_rate(cutoff_hz: float, fs_out: float) -> None:
    """FilterError on ``resample_hz`` when the output rate ``fs_out`` (Hz) cannot carry the
    cutoff ``cutoff_hz`` (Hz): interpolating the filtered signal onto it would alias."""
    if not cutoff_hz < fs_out / 2.0:
        raise FilterError(None, f"the {fs_out:g} Hz output rate has a Nyquist frequency "
                                f"({fs_out / 2:g} Hz) below the cutoff "
                                f"({cutoff_hz:g} Hz); choose more than "
                                f"{2 * cutoff_hz:g}", key="resample_hz")


def _time_base(params: FilterParams, t: np.ndarray, stamp_sets: Sequence[np.ndarray],
               check_cutoff: bool = True) -> TimeBase:
    group_rates = tuple(nominal_rate(ts) if len(ts) > 1 and np.any(np.diff(ts) > 0) else None
                        for ts in stamp_sets)
    rates = [r for r in group_rates if r is not None]
    if not rates:
        raise FilterError(None, "cannot find the sample rate: fewer than two valid samples")
    fs = max(rates)
    fs_out = float(params.resample_hz) if params.resample_hz else fs
    if check_cutoff:
        if not params.cutoff_hz < fs / 2.0:
            raise FilterError(None, nyquist_message(params.cutoff_hz, fs), key="cutoff_hz")
        check_output_rate(params.cutoff_hz, fs_out)
    t0, t1 = float(t[0]), float(t[-1])
    grid = uniform_grid(t0, t1, fs)
    return TimeBase(fs, grid, fs_out, grid if fs_out == fs else uniform_grid(t0, t1, fs_out),
                    settle_samples(params, fs) if 0 < params.cutoff_hz < fs / 2 else 0,
                    group_rates)


def group_cutoff(params: FilterParams, name: str, rate_hz: float | None,
                 grid_hz: float | None = None) -> tuple[FilterParams, str | None]:
    """The parameters of one body at its native rate ``rate_hz`` (Hz) and a note when its
    cutoff was lowered: a body that cannot carry ``cutoff_hz`` (>= half its rate) is filtered
    at ``LOWERED_CUTOFF_FRACTION`` x its rate where ``params.cutoff_origin`` allows it (see
    :class:`FilterParams`; ``grid_hz``: the fastest body's rate), else it is a FilterError on
    ``cutoff_hz`` (naming the body when it is slower than the grid)."""
    if rate_hz is None or params.cutoff_hz < rate_hz / 2.0:
        return params, None
    slower = grid_hz is not None and rate_hz < grid_hz * (1 - 1e-3)
    lower = params.cutoff_origin == "default" or (params.cutoff_origin == "campaign" and slower)
    if not lower or not params.cutoff_hz > 0:
        who = f"body {name} ({rate_hz:g} Hz, slower than the {grid_hz:g} Hz grid): " \
            if slower else ""
        raise FilterError(None, who + nyquist_message(params.cutoff_hz, rate_hz),
                          key="cutoff_hz")
    lowered = float(LOWERED_CUTOFF_FRACTION * rate_hz)
    whose = "campaign-wide" if params.cutoff_origin == "campaign" else "default"
    note = (f"the {whose} cutoff {params.cutoff_hz:g} Hz is at or above the Nyquist "
            f"frequency ({rate_hz / 2:.4g} Hz) of this {rate_hz:.4g} Hz body; filtered at "
            f"{lowered:.4g} Hz ({LOWERED_CUTOFF_FRACTION:g} x its rate) instead")
    return replace(params, cutoff_hz=lowered), note


def grid_source(params: FilterParams, names: Sequence[str],
                rates: Sequence[float | None]) -> str:
    """Where the output grid's rate comes from, said in words for the report."""
    if params.resample_hz:
        return f"resample_hz ({params.resample_hz:g} Hz)"
    known = [(r, n) for r, n in zip(rates, names, strict=True) if r is not None]
    if len(known) == 1 or len({round(r, 9) for r, _ in known}) == 1:
        return "the stream's nominal rate" if len(known) == 1 else \
            "the bodies' common nominal rate"
    return f"the fastest body's nominal rate ({max(known)[1]})"


def _numeric(table: pd.DataFrame, columns: Sequence[str], keep: np.ndarray) -> np.ndarray:
    """The kept rows of ``columns`` as a (len(columns), n) float array, channels first."""
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise FilterError(None, f"missing column(s) {', '.join(missing)}")
    every = bool(keep.all())
    x = np.empty((len(columns), len(keep) if every else int(keep.sum())))
    for i, c in enumerate(columns):
        try:
            v = table[c].to_numpy(dtype=float)
            x[i] = v if every else v[keep]
        except (TypeError, ValueError) as err:
            raise FilterError(None, f"non-numeric values in column {c} ({err})") from err
    return x


def _report_head(params: FilterParams, tb: TimeBase, tc: TimeCleaning, n_in: int,
                 n_out: int) -> dict[str, Any]:
    return {
        "parameters": params.as_dict(),
        "method": "Butterworth low-pass as second-order sections, forward-backward "
                  "(scipy.signal.sosfiltfilt), then centred moving mean, at the nominal "
                  "rate; then linear interpolation onto the output rate",
        "fs_hz": tb.fs_out,
        "filter_fs_hz": tb.fs_work,
        "input_rows": n_in,
        "output_rows": n_out,
        "dropped_nonfinite_time": tc.nonfinite,
        "dropped_duplicates": tc.duplicates,
        "dropped_out_of_order": tc.out_of_order,
        "edge": {"mode": params.edge, "settle_samples": tb.settle,
                 "settle_s": tb.settle / tb.fs_work, "settle_fraction": SETTLE_FRACTION},
    }


def _trim_rows(out: pd.DataFrame, params: FilterParams) -> pd.DataFrame:
    if params.edge != "trim" or out.shape[1] < 2:
        return out
    any_value = out.drop(columns="t").notna().any(axis=1).to_numpy()
    idx = np.flatnonzero(any_value)
    if not len(idx):
        return out.iloc[0:0].reset_index(drop=True)
    return out.iloc[idx[0]:idx[-1] + 1].reset_index(drop=True)


def _without_attrs(table: pd.DataFrame) -> tuple[dict[str, Any], pd.DataFrame]:
    """The table's metadata, and a shallow copy without attrs (pandas deep-copies attrs on
    every column access, which costs more than the filtering for large metadata)."""
    meta = dict(table.attrs.get("metadata", {}) or {})
    view = table.copy(deep=False)
    view.attrs = {}
    return meta, view


def body_min_repeats(metadata: Mapping[str, Any], body: str, default: int) -> int:
    """The frozen-repeat threshold the filter uses for ``body``: 0 when the ingest kept its
    repeats as measurements (``bodies.NAME.frozen_repeats.policy = "keep"``), the ingest's
    own threshold when it dropped them, ``default`` for a table without that record."""
    rule = repeat_rule(metadata, body)
    if rule is None:
        return default
    if rule.get("policy") == "keep":
        return 0
    found = rule.get("min_repeats")
    return found if isinstance(found, int) and not isinstance(found, bool) and found >= 0 \
        else default


def repeat_rule(metadata: Mapping[str, Any], body: str) -> Mapping[str, Any] | None:
    """The ingest's ``bodies.NAME.frozen_repeats`` record of ``body`` (None: none)."""
    entry = dict(metadata.get("bodies", {}) or {}).get(body, {}) or {}
    rule = entry.get("frozen_repeats") if isinstance(entry, Mapping) else None
    return rule if isinstance(rule, Mapping) else None


def pose_bodies(table: pd.DataFrame) -> list[str]:
    """The body names of a pose table (each ``NAME.qw`` column), in column order."""
    return [c[:-3] for c in table.columns if isinstance(c, str) and c.endswith(".qw")]


def frozen_repeats(x: np.ndarray, min_repeats: int) -> np.ndarray:
    """Channels-first twin of :func:`pipeline.core.posetable.detect_frozen_repeats`.

    ``x`` is (c, n) finite samples; a sample equal in every channel to the one before it
    is a copy, and a run of ``min_repeats`` or more copies marks the copies (not the
    original). Equality is numeric (0.0 == -0.0), else identical to the bit comparison.
    """
    n = x.shape[1]
    frozen = np.zeros(n, dtype=bool)
    if n < 2 or not min_repeats:
        return frozen
    return mark_repeat_runs((x[:, 1:] == x[:, :-1]).all(axis=0), min_repeats)


def invalid_pose_samples(x: np.ndarray, frozen_min_repeats: int) -> dict[str, np.ndarray]:
    """Masks of invalid motion-capture samples by cause: ``nan``, ``zeros``, ``held``
    (frozen repeats).

    Args:
        x: (7, n) channels first: x, y, z, qw, qx, qy, qz.
        frozen_min_repeats: see :func:`frozen_repeats` (0 = off).

    Frozen repeats are looked for among the body's finite samples only, so rows that belong
    to other bodies (NaN for this one) do not break a run of repeats.
    """
    nan = ~np.isfinite(x).all(axis=0)
    zeros = ~nan & ((x[:3] == 0).all(axis=0) | (x[3:] == 0).all(axis=0))
    frozen = np.zeros(x.shape[1], dtype=bool)
    ok = ~nan & ~zeros
    if frozen_min_repeats:
        if ok.all():
            frozen = frozen_repeats(x, frozen_min_repeats)
        else:
            idx = np.flatnonzero(ok)
            frozen[idx] = frozen_repeats(x[:, idx], frozen_min_repeats)
    return {"nan": nan, "zeros": zeros, "held": frozen}


# --- stage functions -------------------------------------------------------------------


def filter_pose_table(table: pd.DataFrame, params: FilterParams,
                      bodies: Sequence[str] | None = None) -> pd.DataFrame:
    """Filter a pose table (DESIGN.md) onto a uniform time base.

    Args:
        table: ``t`` and per body ``NAME.x .. NAME.qz`` (roll, pitch, yaw are recomputed).
        params: the stage's settings (``stream = "mocap"``).
        bodies: the bodies to filter; default every ``NAME.qw`` column's body.

    Returns:
        The filtered pose table; ``attrs["metadata"]`` holds the input's metadata plus the
        filter report under ``"filter"``.
    """
    meta_in, table = _without_attrs(table)
    names = list(bodies) if bodies is not None else pose_bodies(table)
    if not names:
        raise FilterError(None, "no bodies (no NAME.qw columns); is this a pose table?")
    t, tc = _clean_stamps(table)
    repeats = {n: body_min_repeats(meta_in, n, params.frozen_min_repeats) for n in names}
    kept = {n for n in names if (repeat_rule(meta_in, n) or {}).get("policy") == "keep"}

    def samples(name: str) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        x = _numeric(table, [f"{name}.{c}" for c in POSE_CHANNELS], tc.keep)
        causes = invalid_pose_samples(x, repeats[name])
        valid = ~(causes["nan"] | causes["zeros"] | causes["held"])
        if not valid.any():
            raise FilterError(None, f"body {name} has no valid samples (all NaN, zeros or "
                                     "frozen repeats); check the body's topic or column mapping")
        return x, valid, causes

    # the bodies side by side (scipy's filters and numpy's loops release the GIL)
    data = dict(zip(names, ordered_map(samples, names), strict=True))
    tb = _time_base(params, t, [t[v] for _, v, _ in data.values()], check_cutoff=False)
    own = [group_cutoff(params, n, r, tb.fs_work)
           for n, r in zip(names, tb.group_rates, strict=True)]
    check_output_rate(max(p.cutoff_hz for p, _ in own), tb.fs_out)

    def filtered(k: int) -> tuple[np.ndarray, dict[str, Any], np.ndarray]:
        x, valid, causes = data[names[k]]
        group_params, note = own[k]
        y, rep = _filter_group(t, x, valid, tb, group_params, quaternion=slice(3, 7),
                               group_rate=tb.group_rates[k])
        rep["invalid_by_cause"] = {c: int(v.sum()) for c, v in causes.items()}
        rep["frozen_repeats"] = "kept (ingest policy)" if names[k] in kept else "dropped as held"
        if note:
            rep["cutoff_note"] = note
        return y, rep, rpy_from_quat(y[3:].T, unit=True)  # NaN rows stay NaN

    columns: dict[str, np.ndarray] = {"t": tb.grid_out}
    groups: dict[str, Any] = {}
    for name, (y, rep, euler) in zip(names, ordered_map(filtered, range(len(names))),
                                     strict=True):
        groups[name] = rep
        for i, c in enumerate(POSE_CHANNELS):
            columns[f"{name}.{c}"] = y[i]
        for i, c in enumerate(EULER_AXES):
            columns[f"{name}.{c}"] = np.ascontiguousarray(euler[:, i])
    out = _trim_rows(pd.DataFrame(columns), params)
    report = _report_head(params, tb, tc, len(table), len(out))
    report["grid"] = {"rate_hz": tb.fs_out, "source": grid_source(params, names, tb.group_rates),
                      "upsampled_bodies": [n for n, r in zip(names, tb.group_rates, strict=True)
                                           if r is not None and r < tb.fs_out * (1 - 1e-3)]}
    report["groups"] = groups
    out.attrs["metadata"] = {**meta_in, "filter": report}
    return out


def loadcell_cells(table: pd.DataFrame) -> list[str]:
    """The cell columns of a load-cell table (``cell_1 .. cell_k``), in column order."""
    return [c for c in table.columns if isinstance(c, str) and c.startswith("cell_")]


def _hold(t: np.ndarray, v: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Zero-order hold of samples ``v`` at ``t`` onto ``grid`` (NaN samples skipped)."""
    ok = np.isfinite(v)
    t, v = t[ok], v[ok]
    if not len(t):
        return np.full(len(grid), np.nan)
    i = np.searchsorted(t, grid + 1e-9, side="right") - 1
    result: np.ndarray = v[np.clip(i, 0, len(v) - 1)]
    return result


def filter_loadcell_table(table: pd.DataFrame, params: FilterParams) -> pd.DataFrame:
    """Filter a load-cell table (``t, pwm, cell_1..cell_k, thrust``) onto a uniform time base.

    The cells are filtered; ``pwm`` is resampled as a zero-order hold (not filtered);
    ``thrust`` is the sum of the filtered cells, N.
    """
    meta_in, table = _without_attrs(table)
    cells = loadcell_cells(table)
    if not cells:
        raise FilterError(None, "no cell_1 .. cell_k columns; is this a load-cell table?")
    t, tc = _clean_stamps(table)
    x = _numeric(table, cells, tc.keep)
    dead = [c for i, c in enumerate(cells) if not np.isfinite(x[i]).any()]
    if dead:
        raise FilterError(None, f"channel(s) {', '.join(dead)} have no finite samples")
    valid = np.isfinite(x).all(axis=0)
    if valid.sum() > 1 and np.any(np.diff(t[valid]) > 0):
        params = resolve_mean_window(params, nominal_rate(t[valid]))
    tb = _time_base(params, t, [t[valid]])
    grid = tb.grid_out
    y, rep = _filter_group(t, x, valid, tb, params, group_rate=tb.group_rates[0])
    columns: dict[str, np.ndarray] = {"t": grid}
    if "pwm" in table.columns:
        columns["pwm"] = _hold(t, _numeric(table, ["pwm"], tc.keep)[0], grid)
    for i, c in enumerate(cells):
        columns[c] = y[i]
    columns["thrust"] = y.sum(axis=0)
    out = _trim_rows(pd.DataFrame(columns), params)
    report = _report_head(params, tb, tc, len(table), len(out))
    report["groups"] = {"cells": rep}
    out.attrs["metadata"] = {**meta_in, "filter": report}
    return out


def filter_table(table: pd.DataFrame, params: FilterParams) -> pd.DataFrame:
    """Filter a pose or load-cell table according to ``params.stream``.

    Errors are :class:`FilterError` with ``path=None`` (the caller names the file with
    :func:`pipeline.core.errors.located`) and, for a setting at fault, ``key=`` its
    :class:`FilterParams` field."""
    if params.stream == "mocap":
        return filter_pose_table(table, params)
    return filter_loadcell_table(table, params)


def guess_stream(table: pd.DataFrame | Mapping[str, Any]) -> str:
    """``"loadcell"`` when the table has cell columns, else ``"mocap"``."""
    cols = list(table.columns) if isinstance(table, pd.DataFrame) else list(table)
    return "loadcell" if any(isinstance(c, str) and c.startswith("cell_") for c in cols) \
        else "mocap"
