"""The M4 envelope that decimates dense series for drawing (pipeline.report.decimate)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from pipeline.report.decimate import envelope, union

values = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
with_gaps = st.one_of(values, st.just(math.nan))


def _columns(x: np.ndarray, buckets: int, drawn: np.ndarray | None = None) -> np.ndarray:
    """The column of each sample (x finite): the columns split the span of the samples
    drawn (``drawn``: a mask, default all), as a plot's axis spans its line's finite
    points."""
    span_of = x if drawn is None or not drawn.any() else x[drawn]
    lo, span = span_of.min(), span_of.max() - span_of.min()
    if span == 0:
        return np.zeros(x.size, int)
    return np.minimum(((x - lo) * (buckets / span)).astype(int), buckets - 1)


def _stretches(y: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of finite samples."""
    out, start = [], None
    for i, v in enumerate(np.append(y, np.nan)):
        if np.isfinite(v) and start is None:
            start = i
        elif not np.isfinite(v) and start is not None:
            out.append((start, i))
            start = None
    return out


def _gap_runs(y: np.ndarray) -> int:
    bad = ~np.isfinite(y)
    return int(np.sum(bad & ~np.r_[False, bad[:-1]]))


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(float, st.integers(0, 600), elements=with_gaps), st.integers(1, 40),
       st.booleans())
def test_every_column_keeps_its_extremes_and_the_gaps_stay_gaps(y, buckets, by_time):
    x = np.cumsum(np.full(y.size, 0.004)) if by_time else None
    idx = envelope(y, buckets, x)
    assert np.all(np.diff(idx) > 0)                       # ascending, no repeats
    assert len(idx) <= max(4 * buckets + 5 * _gap_runs(y), min(y.size, 4 * buckets))
    if y.size <= 4 * buckets:
        assert np.array_equal(idx, np.arange(y.size))
        return
    kept = np.zeros(y.size, bool)
    kept[idx] = True
    col = _columns(np.arange(y.size, dtype=float) if x is None else x, buckets,
                   np.isfinite(y))
    for start, stop in _stretches(y):
        # within a stretch between gaps, each column: the same min and max, first and last
        for c in np.unique(col[start:stop]):
            members = np.arange(start, stop)[col[start:stop] == c]
            drawn = members[kept[members]]
            assert drawn[0] == members[0] and drawn[-1] == members[-1]
            assert y[drawn].min() == y[members].min()
            assert y[drawn].max() == y[members].max()
    # a gap is kept as a gap: the first non-finite sample of every run of them
    bad = ~np.isfinite(y)
    starts = np.flatnonzero(bad & ~np.r_[False, bad[:-1]])
    assert np.all(kept[starts])
    # and no two stretches are joined: between kept finite samples of different
    # stretches there is a kept gap
    sub = y[idx]
    stretch_of = np.cumsum(bad)[idx]
    for a, b in zip(range(len(idx) - 1), range(1, len(idx)), strict=True):
        if np.isfinite(sub[a]) and np.isfinite(sub[b]):
            assert stretch_of[a] == stretch_of[b]


def test_a_dense_oscillation_keeps_its_peaks_at_a_few_vertices_per_column():
    t = np.arange(0, 60, 1 / 250)                         # 250 Hz over a minute
    y = np.sin(2 * np.pi * 3.0 * t) * np.exp(-t / 30)
    y[7777] = 5.0                                         # one spike
    idx = envelope(y, 200, t)
    assert len(y) == 15000 and len(idx) <= 800
    assert 7777 in idx and idx[0] == 0 and idx[-1] == len(y) - 1
    assert y[idx].max() == y.max() and y[idx].min() == y.min()


def test_a_smooth_series_keeps_about_two_vertices_per_column():
    # monotone within each column: first = smallest, last = largest
    y = np.linspace(0, 1, 10_000)
    assert len(envelope(y, 100)) == 200


def test_gaps_stay_breaks_and_all_gap_series_keep_one_sample_per_gap():
    y = np.sin(np.linspace(0, 20, 5000))
    y[1000:1300] = np.nan
    y[4000] = np.inf
    idx = envelope(y, 50)
    assert 1000 in idx and 4000 in idx
    assert not np.isnan(y[idx][np.searchsorted(idx, 1300)])    # the line resumes after it
    assert list(envelope(np.full(1000, np.nan), 10)) == [0]


def test_the_abscissa_sets_the_columns():
    # two bursts of samples far apart in time: columns split time, not the sample count
    t = np.r_[np.linspace(0, 1, 1000), np.linspace(99, 100, 1000)]
    y = np.r_[np.linspace(0, 1, 1000), np.linspace(1, 0, 1000)]
    idx = envelope(y, 10, t)
    # every sample of a burst falls in the first or the last of 10 columns
    assert set(np.unique(_columns(t, 10)[idx])) == {0, 9}
    assert len(idx) <= 8
    with pytest.raises(ValueError, match="x has 3 samples and y 2000"):
        envelope(y, 10, [0, 1, 2])


def test_union_draws_every_series():
    a = np.sin(np.linspace(0, 30, 3000))
    b = np.cos(np.linspace(0, 30, 3000))
    idx = union((a, b), 20)
    assert set(envelope(a, 20)) | set(envelope(b, 20)) == set(idx)
    assert len(union((), 20)) == 0


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 50_000), st.integers(1, 700), st.integers(0, 2**32 - 1))
def test_a_long_walk_with_spikes_keeps_each_columns_min_and_max(n, buckets, seed):
    """Long series (a 250 Hz run is 15 000 samples a minute) at any panel width: per pixel
    column the drawn samples span exactly what the full series spans."""
    rng = np.random.default_rng(seed)
    y = np.cumsum(rng.normal(size=n)) + 50.0 * (rng.random(n) < 0.001)   # walk + spikes
    t = np.arange(n) / 250.0
    idx = envelope(y, buckets, t)
    assert idx[0] == 0 and idx[-1] == n - 1
    col = _columns(t, buckets)
    full_lo = np.full(buckets, np.inf)
    full_hi = np.full(buckets, -np.inf)
    np.minimum.at(full_lo, col, y)
    np.maximum.at(full_hi, col, y)
    kept_lo = np.full(buckets, np.inf)
    kept_hi = np.full(buckets, -np.inf)
    np.minimum.at(kept_lo, col[idx], y[idx])
    np.maximum.at(kept_hi, col[idx], y[idx])
    assert np.array_equal(kept_lo, full_lo) and np.array_equal(kept_hi, full_hi)
    assert len(idx) <= max(4 * buckets, min(n, 4 * buckets))
