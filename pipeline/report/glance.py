"""The campaign page at a glance: small multiples of every compared run, the primary MSE per
run beside the paper's Table II, and the free-decay period and log decrement, measured
against simulated.

Each figure comes with the table of what it draws (its CSV beside it) and a caption; colours
are the Okabe–Ito palette (distinct for colour-blind readers), and measured and simulated
also differ by line style (solid, dashed) and marker (filled, open).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from pipeline.compare.result import Comparison
from pipeline.core.stages import HYDRODYNAMIC, HYDROSTATIC
from pipeline.report import decimate, figures
from pipeline.report.table import Column, Table

#: Okabe & Ito (2008), "Color Universal Design": distinct under the common colour-vision
#: deficiencies.
OKABE_ITO = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442")
MEASURED = {"color": "#0072B2", "lw": 1.0}
SIMULATED = {"color": "#D55E00", "lw": 1.0, "ls": "--"}
IDENTIFIED = {"color": "#009E73", "lw": 1.0, "ls": ":"}
SMALL_WIDTH_IN = 2.4
"""Width of one small multiple, in."""


def _small_figure(width: float = SMALL_WIDTH_IN) -> tuple[Figure, Any]:
    with mpl.rc_context(figures._RC):
        fig = Figure(figsize=(width, width * 0.62))
        ax = fig.add_axes((0.2, 0.2, 0.76, 0.66))
    return fig, ax


def primary_series(aligned: pd.DataFrame, sim: pd.DataFrame, comparison: Comparison,
                   window: tuple[float, float]) -> dict[str, tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray, np.ndarray]]:
    """The comparison's primary channels (:func:`channel_series`)."""
    return channel_series(aligned, sim, comparison.mse.primary_channels, window)


def channel_series(aligned: pd.DataFrame, sim: pd.DataFrame, channels: Sequence[str],
                   window: tuple[float, float]) -> dict[str, tuple[np.ndarray, np.ndarray,
                                                                   np.ndarray, np.ndarray]]:
    """Per channel (``A.roll``, ``A.x``, ...): (t measured, measured, t simulated,
    simulated) over the compared window, in sim time (s); angles in deg (readable: unwrapped
    while within a turn), positions in m."""
    lo, hi = window
    tm = aligned["t"].to_numpy(float)
    ts = sim["t"].to_numpy(float)
    km, ks = (tm >= lo) & (tm <= hi), (ts >= lo) & (ts <= hi)
    out = {}
    for ch in channels:
        m = aligned[ch].to_numpy(float)[km]
        s = sim[ch].to_numpy(float)[ks]
        if ch.split(".", 1)[1] in figures.ANGLES:
            s, m = figures.readable_angles_deg(s, m)
        out[ch] = (tm[km], m, ts[ks], s)
    return out


def small_multiple(run: str, kind: str, series: Mapping[str, tuple[np.ndarray, ...]],
                   bands: pd.DataFrame | None = None,
                   identified: Mapping[str, tuple[np.ndarray, ...]] | None = None,
                   dpi: float = decimate.SCREEN_DPI) -> Figure:
    """One run's primary channels: a free decay's angles against time (with ``bands``, the
    uncertainty stage's 5-95 % band shaded under the simulation), a thrust step's path seen
    from above (x against y of each body); each series drawn as its envelope at ``dpi``
    columns per inch (:mod:`pipeline.report.decimate`)."""
    fig, ax = _small_figure()
    with mpl.rc_context(figures._RC):
        cols = decimate.columns(ax, dpi)
        if kind == HYDRODYNAMIC:
            bodies = sorted({ch.split(".", 1)[0] for ch in series})
            for b in bodies:
                _, mx, _, sx = series[f"{b}.x"]
                _, my, _, sy = series[f"{b}.y"]
                i, j = decimate.union((mx, my), cols), decimate.union((sx, sy), cols)
                ax.plot(my[i], mx[i], **MEASURED)
                ax.plot(sy[j], sx[j], **SIMULATED)
                if identified and f"{b}.x" in identified:
                    _, _, _, ix = identified[f"{b}.x"]
                    _, _, _, iy = identified[f"{b}.y"]
                    k = decimate.union((ix, iy), cols)
                    ax.plot(iy[k], ix[k], **IDENTIFIED)
            ax.set_xlabel("y (m)", labelpad=1)
            ax.set_ylabel("x (m)", labelpad=1)
            ax.set_aspect("equal", adjustable="datalim")
        else:
            for ch, (tm, m, ts, s) in series.items():
                if bands is not None and f"{ch}.q05" in bands and not np.isnan(s).any():
                    t = bands["t"].to_numpy(float)
                    keep = (t >= ts[0]) & (t <= ts[-1])
                    lo, hi = (np.degrees(np.unwrap(bands[f"{ch}.q{p:02d}"].to_numpy(float)))
                              for p in (5, 95))
                    turn = np.round((s[0] - lo[keep][0]) / 360.0) * 360.0 if keep.any() else 0
                    tb, lo, hi = t[keep], lo[keep] + turn, hi[keep] + turn
                    kb = decimate.union((lo, hi), cols, tb)
                    ax.fill_between(tb[kb], lo[kb], hi[kb], alpha=0.22, lw=0,
                                    color=SIMULATED["color"], zorder=0,
                                    rasterized=decimate.raster(dpi))
                i, j = decimate.envelope(m, cols, tm), decimate.envelope(s, cols, ts)
                ax.plot(tm[i], m[i], **MEASURED)
                ax.plot(ts[j], s[j], **SIMULATED)
                if identified and ch in identified:
                    _, _, ti, si = identified[ch]
                    k = decimate.envelope(si, cols, ti)
                    ax.plot(ti[k], si[k], **IDENTIFIED)
            ax.set_xlabel("t (s)", labelpad=1)
            names = sorted({ch.split(".", 1)[1] for ch in series})
            ax.set_ylabel(f"{'/'.join(names)} (deg)", labelpad=1)
        for axis in (ax.xaxis, ax.yaxis):
            axis.set_major_locator(MaxNLocator(4))
        ax.set_title(run, pad=2, fontsize=7)
    return fig


def small_multiple_table(run: str, series: Mapping[str, tuple[np.ndarray, ...]],
                         identified: Mapping[str, tuple[np.ndarray, ...]] | None = None
                         ) -> Table:
    """The small multiple's data: per channel every measured and simulated sample of the
    compared window (and the simulation with the identified parameters, when there is
    one)."""
    table = series_table(f"glance-{run}", f"Run {run}: primary channels, every sample", series)
    if not identified:
        return table
    extra = series_table("x", "x", {ch: (v[2], v[3], v[2], v[3])
                                    for ch, v in identified.items()})
    rows = tuple((r[0], "identified", r[2], r[3]) for r in extra.rows if r[1] == "simulated")
    return Table(table.id, table.title, table.columns, table.rows + rows, table.notes)


def series_table(table_id: str, title: str,
                 series: Mapping[str, tuple[np.ndarray, ...]],
                 columns: int | None = None) -> Table:
    """Measured and simulated series of a figure, one row per sample: channel (with its
    unit), source, t (s), value; every sample (``columns`` None) or the envelope of
    ``columns`` columns (:func:`pipeline.report.figures.table_rows`)."""
    cols = (Column("channel", "Channel", fmt="text"), Column("source", "Source", fmt="text"),
            Column("t", "t", "s", digits=7), Column("value", "Value", fmt="sig", digits=7))
    rows = []
    for ch, (tm, m, ts, s) in series.items():
        unit = "deg" if ch.split(".", 1)[1] in figures.ANGLES else "m"
        for label, t, v in (("measured", tm, m), ("simulated", ts, s)):
            for k in figures.table_rows(v, columns):
                rows.append((f"{ch} ({unit})", label, float(t[k]), float(v[k])))
    what = "every sample" if columns is None else "min/max envelope"
    return Table(table_id, title, cols, tuple(rows),
                 notes=(f"sim time (s); angles in deg, positions in m; {what}",))


def mse_chart(comparisons: Mapping[str, Comparison], paper: Sequence[float],
              kind: str) -> tuple[Figure, Table] | None:
    """Horizontal bars of each run's primary MSE (one kind), with the paper's Table II values
    beside them for the free decays; None when no run of that kind was compared."""
    runs = [(n, c.mse.primary) for n, c in comparisons.items() if c.kind == kind]
    if not runs:
        return None
    unit = next(c.mse.primary_unit for c in comparisons.values() if c.kind == kind)
    rows: list[tuple[str, str, float]] = [(n, "this campaign", v) for n, v in runs]
    if kind == HYDROSTATIC:
        rows += [(f"paper run {i + 1}", "paper, Table II", float(v)) for i, v in
                 enumerate(paper)]
    with mpl.rc_context(figures._RC):
        height = 0.7 + 0.16 * len(rows)
        fig = Figure(figsize=(figures.COLUMN_WIDTH_IN, height))
        ax = fig.add_axes((0.36, 0.55 / height, 0.6, 1 - 0.8 / height))
        y = np.arange(len(rows))[::-1]
        colors = [OKABE_ITO[0] if src == "this campaign" else "#999999" for _, src, _ in rows]
        hatches = ["" if src == "this campaign" else "///" for _, src, _ in rows]
        bars = ax.barh(y, [v for *_, v in rows], color=colors, height=0.7)
        for b, h in zip(bars, hatches, strict=True):
            b.set_hatch(h)
        ax.set_yticks(y, [n for n, *_ in rows])
        ax.set_xlabel(f"primary MSE ({unit.replace('^2', '²')})", labelpad=1)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.grid(axis="y", visible=False)
    cols = (Column("run", "Run", fmt="text"), Column("source", "Source", fmt="text"),
            Column("mse", "Primary MSE", unit, digits=6))
    what = "free decays" if kind == HYDROSTATIC else "thrust steps"
    table = Table(f"glance-mse-{kind}", f"Primary MSE of the {what}, as drawn", cols,
                  tuple(rows))
    return fig, table


def decay_chart(comparisons: Mapping[str, Comparison]) -> tuple[Figure, Table] | None:
    """Period (s) and log decrement of every free-decay channel, measured (filled) against
    simulated (open), per run; None without free-decay metrics."""
    rows = []
    for name, c in comparisons.items():
        for ch, d in (c.free_decay or {}).items():
            rows.append((name, ch, d.period_s.measured, d.period_s.simulated,
                         d.log_decrement.measured, d.log_decrement.simulated))
    if not rows:
        return None
    with mpl.rc_context(figures._RC):
        height = 0.75 + 0.17 * len(rows)
        fig = Figure(figsize=(figures.COLUMN_WIDTH_IN, height))
        left = 0.36
        axes = (fig.add_axes((left, 0.55 / height, 0.28, 1 - 0.85 / height)),
                fig.add_axes((left + 0.33, 0.55 / height, 0.28, 1 - 0.85 / height)))
        y = np.arange(len(rows))[::-1]
        for ax, (k, label) in zip(axes, ((2, "period (s)"), (4, "log decrement")),
                                  strict=True):
            m = np.array([r[k] if r[k] is not None else np.nan for r in rows], float)
            s = np.array([r[k + 1] if r[k + 1] is not None else np.nan for r in rows], float)
            ax.hlines(y, np.fmin(m, s), np.fmax(m, s), color="#bbbbbb", lw=0.8)
            ax.plot(m, y, "o", color=MEASURED["color"], ms=3.5, label="measured")
            ax.plot(s, y, "o", mfc="white", mec=SIMULATED["color"], ms=3.5,
                    label="simulated")
            ax.set_xlabel(label, labelpad=1)
            ax.xaxis.set_major_locator(MaxNLocator(3))
            ax.grid(axis="y", visible=False)
        axes[0].set_yticks(y, [f"{r[0]} {r[1]}" for r in rows])
        axes[1].set_yticks(y, [""] * len(rows))
        axes[1].legend(loc="lower right", bbox_to_anchor=(1.02, 1.0), ncols=2, frameon=False,
                       borderaxespad=0.1, handletextpad=0.2, columnspacing=0.8)
    cols = (Column("run", "Run", fmt="text"), Column("channel", "Channel", fmt="text"),
            Column("period_m", "Period, measured", "s", digits=5),
            Column("period_s", "Period, simulated", "s", digits=5),
            Column("logdec_m", "Log decrement, measured", digits=4),
            Column("logdec_s", "Log decrement, simulated", digits=4))
    return fig, Table("glance-decay", "Free-decay period and log decrement, as drawn", cols,
                      tuple(rows))
