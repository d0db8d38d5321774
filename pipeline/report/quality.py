"""The data-quality views: per-body tables, the campaign's table across runs, and the
trajectory and attitude figure of a measured body (a measurement run's page).

Numbers come from quality.json (:mod:`pipeline.quality.document`); the figure from the
ingested and filtered pose tables. Angles are drawn wrapped to (-180, 180] deg: a spinning
body stays readable.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from pipeline.core.timeline import late_or_early
from pipeline.report import decimate, figures
from pipeline.report.table import Column, Table

RAW_STYLE: dict[str, Any] = {"color": "#9aa7b8", "lw": 0.6}
FILTERED_STYLE: dict[str, Any] = {"color": "#0072B2", "lw": 1.0}  # Okabe-Ito blue

QUALITY_COLUMNS = (
    Column("start", "Starts", "s", fmt="fixed", digits=3),
    Column("end", "Ends", "s", fmt="fixed", digits=3),
    Column("rate", "Rate", "Hz", digits=4),
    Column("jitter", "Jitter σ", "ms", digits=2),
    Column("jitter_p99", "Jitter p99", "ms", digits=2),
    Column("valid", "Valid", fmt="int"),
    Column("lost", "Lost", fmt="int"),
    Column("lost_runs", "Lost runs", fmt="int"),
    Column("bridged", "Bridged", fmt="int"),
    Column("split", "Split", fmt="int"),
    Column("noise_mm", "Noise pos.", "mm", digits=2),
    Column("noise_deg", "Noise att.", "deg", digits=2),
)


def _row(q: Mapping[str, Any]) -> tuple[Any, ...]:
    noise = q.get("noise") or {}
    return (q.get("start_s"), q.get("end_s"), q.get("rate_hz"), q.get("jitter_std_ms"),
            q.get("jitter_p99_ms"), q.get("valid"), q.get("lost"), q.get("lost_interval_count"),
            q.get("interpolated_gaps"),
            q.get("split_gaps"), noise.get("position_rms_mm"), noise.get("attitude_rms_deg"))


NOTES = ("Rate: 1 / the median sample spacing; jitter: the spread of the spacings around it "
         "(std and 99th percentile of the deviation; spacings over 1.5 median are gaps).",
         "Each body on its own timeline: starts / ends: its first and last recorded "
         "sample; valid: its samples with a pose; lost: its samples recorded without one "
         "plus those its own stamps imply missing (a spacing over 1.5 of its median), in "
         "'lost runs' intervals; before it starts and after it ends nothing is lost. "
         "Bridged / split: gaps the filter interpolated (up to max_gap_s) or split the "
         "track at.",
         "Noise: RMS of ingested − filtered position (pos.) and attitude angle (att.) in the "
         "stillest 2 s of the run.")


def recording_notes(doc: Mapping[str, Any]) -> tuple[str, ...]:
    """A line per body whose recording starts later or ends earlier than the run's (the
    first and last sample of any body) by more than one of its periods: it starts at /
    ends at that time, which is not a loss (:func:`pipeline.core.timeline.late_or_early`)."""
    bodies = {b: q for b, q in (doc.get("bodies") or {}).items()
              if q.get("start_s") is not None and q.get("end_s") is not None}
    spans = {b: (float(q["start_s"]), float(q["end_s"]),
                 1.0 / q["rate_hz"] if q.get("rate_hz") else float("nan"))
             for b, q in bodies.items()}
    if not spans:
        return ()
    first = min(v[0] for v in spans.values())
    last = max(v[1] for v in spans.values())
    out = []
    for b, span in late_or_early(spans).items():
        said = ([f"starts at {span.starts_s:.3f} s"] if span.starts_s is not None else []) + \
            ([f"ends at {span.ends_s:.3f} s"] if span.ends_s is not None else [])
        out.append(f"{b}: the recording {' and '.join(said)} (the run spans {first:.3f} to "
                   f"{last:.3f} s); not lost.")
    return tuple(out)


def body_table(doc: Mapping[str, Any], source: str) -> Table:
    """One row per body of a run."""
    cols = (Column("body", "Body", fmt="text"), *QUALITY_COLUMNS)
    rows = tuple((b, *_row(q)) for b, q in (doc.get("bodies") or {}).items())
    return Table("quality", "Data quality per body", cols, rows,
                 notes=(*NOTES, *recording_notes(doc), f"From {source}."))


def campaign_table(qualities: Mapping[str, Mapping[str, Any]]) -> Table | None:
    """One row per body of every motion run (manifest order); None without any."""
    cols = (Column("run", "Run", fmt="text"), Column("body", "Body", fmt="text"),
            *QUALITY_COLUMNS)
    rows = tuple((run, b, *_row(q)) for run, doc in qualities.items()
                 for b, q in (doc.get("bodies") or {}).items())
    if not rows:
        return None
    said = tuple(f"{run}, {line}" for run, doc in qualities.items()
                 for line in recording_notes(doc))
    return Table("quality", "Tracking data quality", cols, rows, notes=(*NOTES, *said))


def intervals_table(doc: Mapping[str, Any], source: str) -> Table | None:
    """The lost intervals of every body (the longest ones), None when nothing was lost."""
    cols = (Column("body", "Body", fmt="text"), Column("start", "From", "s", fmt="fixed",
                                                       digits=3),
            Column("end", "To", "s", fmt="fixed", digits=3),
            Column("samples", "Samples", fmt="int"))
    rows = tuple((b, iv["start_s"], iv["end_s"], iv["samples"])
                 for b, q in (doc.get("bodies") or {}).items()
                 for iv in q.get("lost_intervals") or ())
    if not rows:
        return None
    return Table("lost-intervals", "Lost intervals (each body's own samples without a valid "
                 "pose, or missing between its stamps)", cols, rows,
                 notes=("The longest 20 per body; a missing sample's time is spread evenly "
                        f"over its gap; from {source}.",))


def plotted(table: pd.DataFrame, body: str, column: str, cols: int) -> tuple[np.ndarray,
                                                                         np.ndarray]:
    """(t, value) of one channel as drawn: m for positions, wrapped deg for angles,
    decimated to its envelope at ``cols`` columns (:func:`pipeline.report.decimate.envelope`)."""
    t = table["t"].to_numpy(dtype=float)
    v = table[f"{body}.{column}"].to_numpy(dtype=float)
    if column in figures.ANGLES:
        v = figures.wrap_with_breaks(np.degrees(v))
    i = decimate.envelope(v, cols, t)
    return t[i], v[i]


def trajectory_figure(raw: pd.DataFrame, filtered: pd.DataFrame, body: str,
                      width: float = figures.FULL_WIDTH_IN, title: str | None = None,
                      dpi: float = decimate.SCREEN_DPI) -> Figure:
    """x, y, z (m) and roll, pitch, yaw (deg, wrapped) of one body over the run: the
    ingested samples (light) under the filtered signal (dark), each drawn as its envelope
    at ``dpi`` columns per inch."""
    with mpl.rc_context(figures._RC):
        fig = Figure(figsize=(width, width * 0.48))
        gs = fig.add_gridspec(2, 3, left=0.08, right=0.985, bottom=0.11, top=0.86,
                              wspace=0.30, hspace=0.38)
        first = None
        for row, (names, unit) in enumerate(((figures.POSITIONS, "m"),
                                             (figures.ANGLES, "deg"))):
            for j, ch in enumerate(names):
                ax = fig.add_subplot(gs[row, j], sharex=first)
                first = first or ax
                cols = decimate.columns(ax, dpi)
                ax.plot(*plotted(raw, body, ch, cols), label="ingested", **RAW_STYLE)
                ax.plot(*plotted(filtered, body, ch, cols), label="filtered",
                        **FILTERED_STYLE)
                ax.set_title(f"{ch} ({unit})", pad=2)
                ax.yaxis.set_major_locator(MaxNLocator(5))
                if row == 1:
                    ax.set_xlabel("t (s)")
                else:
                    ax.tick_params(labelbottom=False)
        assert first is not None
        handles, labels = first.get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper right", ncols=2, frameon=False,
                   bbox_to_anchor=(0.99, 0.995))
        if title:
            fig.suptitle(title, x=0.01, ha="left", y=0.985, fontsize=7.5)
    return fig


def plotted_table(raw: pd.DataFrame, filtered: pd.DataFrame, body: str, run_slug: str
                  ) -> Table:
    """The figure's filtered series (its CSV beside it), every sample: t (s), x, y, z (m),
    roll, pitch, yaw (deg, wrapped)."""
    t = filtered["t"].to_numpy(dtype=float)
    keep = np.arange(t.size)
    columns = [Column("t", "t", "s", digits=7)]
    columns += [Column(c, c, "m", digits=6) for c in figures.POSITIONS]
    columns += [Column(c, c, "deg", digits=6) for c in figures.ANGLES]
    values = [t[keep]]
    values += [filtered[f"{body}.{c}"].to_numpy(dtype=float)[keep] for c in figures.POSITIONS]
    values += [figures.wrapped_deg(np.degrees(
        filtered[f"{body}.{c}"].to_numpy(dtype=float)[keep])) for c in figures.ANGLES]
    rows = tuple(tuple(float(v[i]) for v in values) for i in range(keep.size))
    return Table(f"trajectory-{run_slug}-{body}", f"Filtered pose of {body}",
                 tuple(columns), rows, notes=("every filtered sample",))
