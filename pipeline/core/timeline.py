"""A body's own timeline: its nominal period, the samples its own stamps imply missing, and
the runs of lost samples.

In a pose table whose bodies run at different rates (or start and end at different times)
the rows that another body's samples add are none of this body's samples: what a body lost
is read from its own recorded stamps alone. Its nominal period is the median spacing of
those stamps (s); a spacing ``d`` longer than :data:`GAP_FACTOR` periods implies
``round(d / period) - 1`` samples missing there. Lost samples are those missing ones plus
the samples it recorded without a valid pose (NaN or zeros; a held repeat of the last pose
is not lost). Before its first and after its last recorded sample nothing is lost: the
recording starts later or ends earlier than the run.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

GAP_FACTOR = 1.5
"""A spacing longer than this many nominal periods is a gap (samples are missing in it)."""
MAX_INTERVALS = 20
"""Lost intervals kept per body (the longest ones); the counts cover all of them."""


@dataclass(frozen=True)
class LostRun:
    """A run of consecutive lost samples of one body.

    Attributes:
        start_s, end_s: time of its first and last lost sample, s (a missing sample's time is
            spread evenly over its gap).
        samples: lost samples in it.
    """

    start_s: float
    end_s: float
    samples: int


@dataclass(frozen=True)
class Timeline:
    """What a body's own stamps say (module docstring).

    Attributes:
        samples: recorded samples; start_s, end_s: the first and last of them, s.
        period_s: nominal period (median spacing of the recorded stamps), s; NaN with
            fewer than two samples.
        invalid: recorded samples counted as lost (no valid pose, not held).
        missing: samples its stamps imply missing (in spacings over GAP_FACTOR periods).
        runs: runs of consecutive lost samples; longest: the MAX_INTERVALS longest of
            them, in time order.
    """

    samples: int
    start_s: float
    end_s: float
    period_s: float
    invalid: int
    missing: int
    runs: int
    longest: tuple[LostRun, ...]

    @property
    def lost(self) -> int:
        """Lost samples: recorded without a pose plus missing from its stamps."""
        return self.invalid + self.missing


def runs_of(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index pairs of the runs of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def missing_in_gaps(t: np.ndarray, period_s: float) -> np.ndarray:
    """(n - 1,) samples missing after each stamp of ``t`` (s, increasing), given the
    nominal period: ``round(d / period) - 1`` where the spacing ``d`` exceeds
    :data:`GAP_FACTOR` periods, else 0."""
    dt = np.diff(np.asarray(t, dtype=float))
    miss = np.zeros(dt.shape[0], dtype=np.int64)
    if not np.isfinite(period_s) or period_s <= 0:
        return miss
    gap = dt > GAP_FACTOR * period_s
    miss[gap] = np.rint(dt[gap] / period_s).astype(np.int64) - 1
    return miss


def own_timeline(t: np.ndarray, lost: np.ndarray,
                 max_runs: int = MAX_INTERVALS) -> Timeline:
    """The timeline of one body from its recorded stamps ``t`` (s, strictly increasing) and
    the mask of those recorded without a valid pose that count as lost (module docstring)."""
    t = np.asarray(t, dtype=float)
    lost = np.asarray(lost, dtype=bool)
    n = t.shape[0]
    if n == 0:
        nan = float("nan")
        return Timeline(0, nan, nan, nan, 0, 0, 0, ())
    period = float(np.median(np.diff(t))) if n > 1 else float("nan")
    miss = missing_in_gaps(t, period)
    gaps = np.flatnonzero(miss)
    # the timeline as elements in time order: each recorded sample, and each gap holding
    # missing samples (lost, weighing its missing count) between its two stamps
    step = (t[gaps + 1] - t[gaps]) / (miss[gaps] + 1)
    key = np.concatenate([2 * np.arange(n), 2 * gaps + 1])
    order = np.argsort(key, kind="stable")
    is_lost = np.concatenate([lost, np.ones(gaps.shape[0], dtype=bool)])[order]
    weight = np.concatenate([lost.astype(np.int64), miss[gaps]])[order]
    first = np.concatenate([t, t[gaps] + step])[order]
    last = np.concatenate([t, t[gaps + 1] - step])[order]
    spans = np.array(runs_of(is_lost), dtype=np.int64).reshape(-1, 2)
    total = np.concatenate([[0], np.cumsum(weight)])
    sizes = total[spans[:, 1]] - total[spans[:, 0]]
    keep = np.sort(np.lexsort((first[spans[:, 0]], -sizes))[:max_runs])
    longest = tuple(LostRun(float(first[spans[i, 0]]), float(last[spans[i, 1] - 1]),
                            int(sizes[i])) for i in keep)
    return Timeline(int(n), float(t[0]), float(t[-1]), period, int(lost.sum()),
                    int(miss.sum()), int(spans.shape[0]), longest)


@dataclass(frozen=True)
class Span:
    """Where a body's recording lies in the run: ``starts_s`` / ``ends_s`` its first and
    last sample (s) when it starts later / ends earlier than the run (the first and last
    sample of any body) by more than one of its periods, else None."""

    starts_s: float | None
    ends_s: float | None


def late_or_early(spans: Mapping[str, tuple[float, float, float]]) -> dict[str, Span]:
    """The bodies (name -> (first, last sample s, period s)) whose recording starts later
    or ends earlier than the run's; nothing was lost there (module docstring)."""
    known = {b: v for b, v in spans.items() if all(np.isfinite(x) for x in v[:2])}
    if len(known) < 2:
        return {}
    first = min(v[0] for v in known.values())
    last = max(v[1] for v in known.values())
    out = {}
    for b, (start, end, period) in known.items():
        slack = period if np.isfinite(period) else 0.0
        span = Span(start if start - first > slack else None, end if last - end > slack else None)
        if span.starts_s is not None or span.ends_s is not None:
            out[b] = span
    return out
