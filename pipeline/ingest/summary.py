"""The one line an ingest prints on success: rows, rate, and per body the valid, lost and
frozen samples and the gaps (runs of invalid samples, with the longest in s)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd


def _rate_hz(t: np.ndarray) -> float | None:
    dt = np.diff(t[np.isfinite(t)])
    dt = dt[dt > 0]
    return float(1.0 / np.median(dt)) if dt.size else None


def _gaps(t: np.ndarray, ok: np.ndarray) -> tuple[int, float]:
    """Runs of invalid samples between valid ones, and the longest time across one, s."""
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return 0, 0.0
    starts = bad[np.r_[True, np.diff(bad) > 1]]
    stops = bad[np.r_[np.diff(bad) > 1, True]]
    longest = 0.0
    for a, b in zip(starts, stops, strict=True):
        lo = t[a - 1] if a > 0 else t[a]
        hi = t[b + 1] if b + 1 < t.size else t[b]
        longest = max(longest, float(hi - lo))
    return int(starts.size), longest


def summary_line(table: pd.DataFrame, metadata: Mapping[str, Any]) -> str:
    """``N rows, R Hz; A: valid v, lost l, frozen f, gaps g (longest s s); ...``."""
    t = table["t"].to_numpy(dtype=float) if "t" in table else np.zeros(0)
    rate = _rate_hz(t)
    parts = [f"{len(table)} rows, " + (f"{rate:.4g} Hz" if rate else "no rate")]
    for body, info in dict(metadata.get("bodies", {})).items():
        if f"{body}.x" not in table:
            continue
        ok = np.isfinite(table[f"{body}.x"].to_numpy(dtype=float))
        n, longest = _gaps(t, ok)
        gap = f"gaps {n}" + (f" (longest {longest:.3g} s)" if n else "")
        parts.append(f"{body}: valid {info.get('valid', int(ok.sum()))}, lost "
                     f"{info.get('lost', 0)}, frozen {info.get('frozen', 0)}, {gap}")
    return "; ".join(parts)
