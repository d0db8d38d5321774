"""The one summary line an ingest or filter command prints on success, and quiet mode.

Quiet when the command is given ``--quiet`` or runs under ``make -s`` (GNU make passes
its single-letter flags as the first word of ``MAKEFLAGS``, e.g. ``s -j2 --jobserver...``
or ``ks``; a first word that is an ``--option`` or a ``VAR=value`` holds no letters).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping
from typing import Any


def make_silent(environ: Mapping[str, str] | None = None) -> bool:
    """True under ``make -s`` (``s`` among the letters of MAKEFLAGS's first word)."""
    flags = (os.environ if environ is None else environ).get("MAKEFLAGS", "").split()
    first = flags[0] if flags else ""
    return not first.startswith("-") and "=" not in first and "s" in first


def say(line: str, quiet: bool = False) -> None:
    """Print ``line`` on stderr unless quiet (``--quiet`` or ``make -s``)."""
    if not quiet and not make_silent():
        print(line, file=sys.stderr)


def _rate(hz: float | None) -> str:
    return "? Hz" if hz is None else f"{hz:.4g} Hz"


def ingest_summary(out: object, table: Any, metadata: Mapping[str, Any]) -> str:
    """``ingest OUT: N rows; A 100 Hz, lost 3, held 10, gaps 1; ...`` for a pose table, or
    the rows and rate of another table. Gaps: steps longer than 1.5 of the body's median
    step between its valid samples; ``, starts at T s`` / ``, ends at T s`` for a body whose
    recording starts later / ends earlier than the others' (not a loss)."""
    import numpy as np

    from pipeline.core.timeline import late_or_early

    bodies = metadata.get("bodies") or {}
    spans = late_or_early({
        name: (_num(info.get("start_s")), _num(info.get("end_s")), _num(info.get("period_s")))
        for name, info in bodies.items() if isinstance(info, Mapping) and "samples" in info})
    parts = []
    for name, info in bodies.items():
        if not isinstance(info, Mapping) or "samples" not in info:
            continue
        qw = f"{name}.qw"
        gaps = 0
        if qw in table.columns:
            tv = table["t"].to_numpy(dtype=float)[np.isfinite(table[qw].to_numpy(dtype=float))]
            dt = np.diff(tv)
            gaps = int(np.sum(dt > 1.5 * np.median(dt))) if len(dt) else 0
        rule = info.get("frozen_repeats") or {}
        kept = f", repeats kept {rule['kept']}" if rule.get("kept") else ""
        span = spans.get(name)
        late = "" if span is None or span.starts_s is None else \
            f", starts at {span.starts_s:.2f} s"
        early = "" if span is None or span.ends_s is None else f", ends at {span.ends_s:.2f} s"
        parts.append(f"{name} {_rate(info.get('rate_hz'))}, lost {info.get('lost', 0)}, "
                     f"held {info.get('held', 0)}{kept}, gaps {gaps}{late}{early}")
    head = f"ingest {out}: {len(table)} rows"
    if not parts:
        return head + (f", {_rate(_table_rate(table))}" if "t" in table.columns else "")
    return head + "; " + "; ".join(parts)


def _num(value: Any) -> float:
    return float("nan") if value is None else float(value)


def _table_rate(table: Any) -> float | None:
    import numpy as np

    t = table["t"].to_numpy(dtype=float)
    dt = np.diff(t[np.isfinite(t)])
    dt = dt[dt > 0]
    return 1.0 / float(np.median(dt)) if len(dt) else None


def filter_summary(out: object, table: Any, report: Mapping[str, Any],
                   metadata: Mapping[str, Any] | None = None) -> str:
    """``filter OUT: N rows at F Hz (grid: ...); A 100 Hz, lost 3, held 10, gaps 1 split /
    2 bridged, 1 segment[, cutoff lowered to X Hz]; ...``. Lost and held are the ingest's
    counts (the input's metadata) plus what the filter found itself."""
    bodies = dict((metadata or {}).get("bodies") or {})
    grid = report.get("grid", {})
    head = f"filter {out}: {len(table)} rows at {_rate(report.get('fs_hz'))}"
    if grid.get("source"):
        head += f" (grid: {grid['source']})"
    parts = []
    for name, g in (report.get("groups") or {}).items():
        info = bodies.get(name) if isinstance(bodies.get(name), Mapping) else {}
        causes = g.get("invalid_by_cause", {})
        lost = int(info.get("lost", 0)) if info else 0
        held = int(info.get("held", 0)) + int(causes.get("held", 0)) if info else \
            int(causes.get("held", 0))
        if not info:  # no ingest counts: the filter's own (NaN rows of a slower body too)
            lost = int(causes.get("nan", 0)) + int(causes.get("zeros", 0)) if causes else \
                int(g.get("invalid_samples", 0))
        line = (f"{name} {_rate(g.get('rate_hz'))}, lost {lost}, held {held}, gaps "
                f"{g.get('long_gaps', 0)} split / {g.get('interpolated_gaps', 0)} bridged, "
                f"{g.get('segments', 0)} segment{'s' if g.get('segments', 0) != 1 else ''}")
        if "cutoff_note" in g:
            line += f", cutoff lowered to {g['cutoff_hz']:.4g} Hz"
        parts.append(line)
    return head + ("; " + "; ".join(parts) if parts else "")
