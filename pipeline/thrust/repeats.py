"""A table of points whose commands repeat row after row is a log without time stamps."""

from __future__ import annotations

import numpy as np

from pipeline.core.errors import ThrustFitError
from pipeline.thrust.points import ThrustPoints

LOG_RUN_ROWS = 5  #: rows per command (median run) from which a table is a log without time


def repeats_warning(pts: ThrustPoints, auto: bool, time_column: str, source: str
                    ) -> str | None:
    """None for a chart (one row per command) or a few replicates per command; for a table
    whose commands are held for several rows in a row (median run >= :data:`LOG_RUN_ROWS`),
    a ThrustFitError when its kind was guessed (``auto``), else the warning that it was
    fitted point by point."""
    runs = np.diff(np.flatnonzero(np.r_[True, np.diff(pts.pwm) != 0, True]))
    if not len(runs) or float(np.median(runs)) < LOG_RUN_ROWS:
        return None
    n, levels = len(pts), len(np.unique(pts.pwm))
    what = (f"{n} rows hold only {levels} distinct command values, each held for "
            f"{float(np.median(runs)):g} rows (median): a log without time stamps, not a "
            f"table of points")
    if auto:
        raise ThrustFitError(source, f"no time column {time_column!r} and {what}; give "
                                     f"the time column (--time-column) or the log's rate "
                                     f"(--sample-rate-hz), or --kind table to fit every row "
                                     f"as a point (transients included)")
    return (f"fitted point by point: {what}; no time column, so no plateau detection, "
            f"filter or settling trim: transients are fitted too and the intervals ignore "
            f"their correlation")
