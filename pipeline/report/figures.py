"""Report figures (matplotlib, no pyplot state): trajectory overlays like the paper's
Figs. 5 and 6 and the thrust characteristic of Fig. 7, as deterministic SVG and PDF.

Determinism: SVG ids come from ``svg.hashsalt`` (fixed per figure), dates are left out of
the metadata, so the same data gives the same bytes. Long 250 Hz series are reduced for
plotting only (the metrics come from comparison.json, never from the plot) to the M4
envelope of the panel's pixel columns (:mod:`pipeline.report.decimate`): a page's figure at
the screen's 96 px per inch, a paper's at 300 dpi; every peak stays drawn.
"""

from __future__ import annotations

import io
import threading
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from numpy.typing import ArrayLike

from model.rotation import quat_multiply, rotation_matrix, rpy_from_quat
from pipeline.core.errors import ReportError
from pipeline.report import decimate
from pipeline.report.fonts import lean_subsets
from pipeline.report.tee import pdf_and_svg
from pipeline.thrust.figure import thrust_figure as fig7

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

#: Two-column paper sizes, inches (IEEE: 3.5 in column, 7.16 in full text width).
COLUMN_WIDTH_IN = 3.5
FULL_WIDTH_IN = 7.16
#: Columns the paper's figure data keep per series (:func:`table_rows`): the envelope of a
#: 300 dpi print of a full-width panel. A page's data files keep every sample.
PRINT_TABLE_COLUMNS = 600
POSITIONS = ("x", "y", "z")
ANGLES = ("roll", "pitch", "yaw")
#: Smallest y span of a panel (m, deg): rounding noise is not drawn as a signal.
MIN_SPAN = {"m": 1e-3, "deg": 0.1}
MEASURED_STYLE: dict[str, Any] = {"color": "#0072B2", "lw": 1.0}  # Okabe-Ito blue
SIM_STYLE: dict[str, Any] = {"color": "#D55E00", "lw": 1.0, "ls": "--"}  # Okabe-Ito vermillion

_RC: dict[RcKeyType, Any] = {
    "font.size": 7.0,
    "axes.titlesize": 7.0,
    "axes.labelsize": 7.0,
    "xtick.labelsize": 6.5,
    "ytick.labelsize": 6.5,
    "legend.fontsize": 6.5,
    "axes.linewidth": 0.6,
    "lines.linewidth": 1.0,
    "svg.fonttype": "none",
    "pdf.fonttype": 42,
    "path.simplify": True,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.5,
}


def table_rows(v: np.ndarray, columns: int | None) -> np.ndarray:
    """The samples of ``v`` a figure's data table holds: every one (``columns`` None) or
    those of its envelope at ``columns`` columns (:func:`pipeline.report.decimate.envelope`)."""
    return np.arange(len(v)) if columns is None else decimate.envelope(v, columns)


def _is_identity(q: ArrayLike, t: ArrayLike) -> bool:
    qa = np.asarray(q, float)
    return bool(np.allclose(np.abs(qa), [1, 0, 0, 0], atol=1e-12)
                and np.allclose(t, 0.0, atol=1e-12))


def align_measured(measured: pd.DataFrame, bodies: Sequence[str],
                   comparison: Mapping[str, Any], source: str = "comparison.json"
                   ) -> pd.DataFrame:
    """The measured poses on the simulation's time and frame, as the comparison applied.

    Time: ``t - t_event`` (simulation t = 0 at release or onset). Frame: comparison.json's
    one rigid transform of the run maps the model frame {n} into the tracking frame {t}
    (pipeline.core.frames: p^t = R p^n + translation, u^t = q (x) u^n), so the measured
    poses are brought back with its inverse, p^n = R^T (p^t - translation) and
    u^n = q* (x) u^t; Euler angles are recomputed from the aligned quaternion.
    """
    ta = comparison.get("time_alignment") or {}
    fa = comparison.get("frame_alignment") or {}
    t_event = ta.get("t_event", 0.0)
    if not isinstance(t_event, (int, float)) or isinstance(t_event, bool):
        raise ReportError(source, "time_alignment.t_event must be a number (s)")
    q = fa.get("quaternion", [1.0, 0.0, 0.0, 0.0])
    tr = fa.get("translation_m", [0.0, 0.0, 0.0])
    try:
        qa = np.asarray(q, float).reshape(4)
        tra = np.asarray(tr, float).reshape(3)
    except (TypeError, ValueError) as err:
        raise ReportError(source, "frame_alignment.quaternion needs 4 numbers and "
                          "translation_m 3") from err
    if "t" not in measured:
        raise ReportError(source, "the measured table has no 't' column")
    out = {"t": measured["t"].to_numpy(float) - float(t_event)}
    identity = _is_identity(qa, tra)
    R = rotation_matrix(qa)
    for b in bodies:
        pos_cols = [f"{b}.{c}" for c in POSITIONS]
        missing = [c for c in pos_cols if c not in measured]
        if missing:
            raise ReportError(source, f"the measured table has no column {missing[0]!r}")
        p = measured[pos_cols].to_numpy(float)
        quat_cols = [f"{b}.q{c}" for c in "wxyz"]
        if identity and all(f"{b}.{a}" in measured for a in ANGLES):
            eul = measured[[f"{b}.{a}" for a in ANGLES]].to_numpy(float)
        elif all(c in measured for c in quat_cols):
            q_conj = qa * np.array([1.0, -1.0, -1.0, -1.0])
            uq = quat_multiply(q_conj, measured[quat_cols].to_numpy(float))
            eul = rpy_from_quat(uq)
        else:
            raise ReportError(source, f"the measured table has no quaternion columns of {b!r}")
        if not identity:
            p = (p - tra) @ R
        for i, c in enumerate(POSITIONS):
            out[f"{b}.{c}"] = p[:, i]
        for i, a in enumerate(ANGLES):
            out[f"{b}.{a}"] = eul[:, i]
    return pd.DataFrame(out)


def compared_window(comparison: Mapping[str, Any], t_sim: np.ndarray) -> tuple[float, float]:
    """The compared window (s, simulation time) of comparison.json, else the whole run."""
    w = comparison.get("window") or {}
    start = w.get("start", float(t_sim[0]))
    end = w.get("end", float(t_sim[-1]))
    return float(start), float(end)


def _unwrap_deg(v: np.ndarray) -> np.ndarray:
    good = np.isfinite(v)
    out = np.full_like(v, np.nan)
    out[good] = np.degrees(np.unwrap(v[good]))
    return out


#: Largest span (deg) an unwrapped angle is drawn with; a body turning further is drawn
#: wrapped to (-180, 180] instead, with breaks at the wrap (readable at any spin).
MAX_UNWRAPPED_DEG = 360.0


BAND_STYLE: dict[str, Any] = {"color": "#D55E00", "lw": 0}
"""The prediction bands' shade (the simulation's colour): 5-95 % light, 25-75 % darker."""


def _shade_bands(ax: Any, bands: pd.DataFrame, key: str, unit: str, drawn: np.ndarray,
                 window: tuple[float, float], dpi: float) -> list[Any]:
    """Shade the 5-95 % and 25-75 % bands of ``key`` (deg for angles, put on the same turn
    as the drawn simulation) over the window, as an image on a screen's figure
    (:func:`pipeline.report.decimate.raster`); returns the artists."""
    t = bands["t"].to_numpy(float)
    keep = (t >= window[0]) & (t <= window[1])
    if not keep.any():
        return []
    t = t[keep]
    q = {p: bands[f"{key}.q{p:02d}"].to_numpy(float)[keep] for p in (5, 25, 75, 95)}
    if unit == "deg":
        q = {p: np.degrees(np.unwrap(v)) for p, v in q.items()}
        if np.isfinite(drawn).any():
            turn = np.round((drawn[np.isfinite(drawn)][0] - q[5][0]) / 360.0) * 360.0
            q = {p: v + turn for p, v in q.items()}
    idx = decimate.union(q.values(), decimate.columns(ax, dpi), t)
    raster = decimate.raster(dpi)
    return [ax.fill_between(t[idx], q[5][idx], q[95][idx], alpha=0.18, zorder=0,
                            label="5–95 %", rasterized=raster, **BAND_STYLE),
            ax.fill_between(t[idx], q[25][idx], q[75][idx], alpha=0.32, zorder=0,
                            label="25–75 %", rasterized=raster, **BAND_STYLE)]


def readable_angles_deg(s: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Simulated and measured angles (rad) as drawn, deg: unwrapped and on the same turn
    while both stay within :data:`MAX_UNWRAPPED_DEG`, else both wrapped to (-180, 180]
    with a NaN at each wrap so that no line crosses the panel."""
    s, m = _unwrap_deg(s), _unwrap_deg(m)
    if np.isfinite(s).any() and np.isfinite(m).any():
        k = np.round((s[np.isfinite(s)][0] - m[np.isfinite(m)][0]) / 360.0)
        m = m + 360.0 * k
    spans = [np.nanmax(v) - np.nanmin(v) for v in (s, m) if np.isfinite(v).any()]
    if not spans or max(spans) <= MAX_UNWRAPPED_DEG:
        return s, m
    return wrap_with_breaks(s), wrap_with_breaks(m)


def wrapped_deg(deg: np.ndarray) -> np.ndarray:
    """Angles (deg) wrapped to (-180, 180]; a NaN stays NaN."""
    result: np.ndarray = -np.mod(-np.asarray(deg, float) + 180.0, 360.0) + 180.0
    return result


def wrap_with_breaks(deg: np.ndarray) -> np.ndarray:
    """deg wrapped to (-180, 180]; the sample after each wrap jump becomes NaN."""
    w = wrapped_deg(deg)
    jump = np.flatnonzero(np.abs(np.diff(w)) > 180.0) + 1
    w[jump] = np.nan
    return w


def _floor_span(ax: Any, series: Sequence[np.ndarray], span: float) -> None:
    """Widen a panel's y range to at least ``span`` around its data."""
    vals = np.concatenate([np.asarray(v, float).ravel() for v in series])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return
    lo, hi = float(vals.min()), float(vals.max())
    if hi - lo < span:
        mid = 0.5 * (lo + hi)
        ax.set_ylim(mid - span / 2, mid + span / 2)


#: This thread's overlay figures by width (``overlay_figure(..., reuse=True)``).
_REUSABLE = threading.local()


def _overlay_skeleton(width: float) -> tuple[Figure, list[list[Any]]]:
    """The overlay figure without data: its 12 panels, empty lines, titles, labels, legend.

    Returns the figure and per channel [channel, unit, axes, residual axes, measured line,
    simulated line, residual line, zero line (None until the data is in)].
    """
    with mpl.rc_context(_RC):
        fig = Figure(figsize=(width, width * 0.72))
        gs = fig.add_gridspec(4, 3, height_ratios=[3, 1.2, 3, 1.2], left=0.09, right=0.985,
                              bottom=0.075, top=0.90, wspace=0.28, hspace=0.32)
        first = None
        panels = []
        for block, (names, unit) in enumerate(((POSITIONS, "m"), (ANGLES, "deg"))):
            for j, ch in enumerate(names):
                ax = fig.add_subplot(gs[2 * block, j], sharex=first)
                first = first or ax
                rax = fig.add_subplot(gs[2 * block + 1, j], sharex=first)
                for a, nbins in ((ax, 5), (rax, 3)):
                    a.yaxis.set_major_locator(MaxNLocator(nbins))
                    a.xaxis.set_major_locator(MaxNLocator(6))
                (measured,) = ax.plot([], [], label="measured", **MEASURED_STYLE)
                (simulated,) = ax.plot([], [], label="simulated", **SIM_STYLE)
                ax.set_title(f"{ch} ({unit})", pad=2, y=1.0)
                ax.tick_params(labelbottom=False)
                (residual,) = rax.plot([], [], color="#444444", lw=0.8)
                if j == 0:
                    rax.set_ylabel("resid.", labelpad=1)
                if block == 1:
                    rax.set_xlabel("t (s)")
                else:
                    rax.tick_params(labelbottom=False)
                # an axis without a label need not place it (by its tick labels' extents)
                # at every draw: a fixed place for the empty label saves that work
                for axis in (ax.xaxis, ax.yaxis, rax.xaxis, rax.yaxis):
                    if not axis.label.get_text():
                        axis.set_label_coords(0.5, 0.5)
                panels.append([ch, unit, ax, rax, measured, simulated, residual, None, []])
        assert first is not None
        handles, labels = first.get_legend_handles_labels()
        fig.legend(handles, labels, loc="upper right", ncols=2, frameon=False,
                   bbox_to_anchor=(0.99, 0.995))
    return fig, panels


def overlay_figure(aligned: pd.DataFrame, sim: pd.DataFrame, body: str,
                   window: tuple[float, float], width: float = FULL_WIDTH_IN,
                   title: str | None = None, source: str = "sim.parquet",
                   reuse: bool = False, bands: pd.DataFrame | None = None,
                   dpi: float = decimate.SCREEN_DPI) -> Figure:
    """Figs. 5/6 for one module: x, y, z (m) and roll, pitch, yaw (deg) of measurement and
    simulation over the compared window, each with a residual panel (measured - simulated);
    with ``bands`` (the uncertainty stage's bands/<run>.parquet: ``t`` in sim time and per
    channel ``CH.q05 .. CH.q95``, model frame, m and rad) the 5-95 % and 25-75 % prediction
    bands are shaded under the simulation.

    Args:
        dpi: the resolution the figure is shown at (its lines keep the envelope of that
            many columns per inch: :data:`pipeline.report.decimate.PRINT_DPI` for print).
        reuse: draw into this thread's overlay figure of that width, made on first use
            and kept: only the lines' data, the axis limits and the title are replaced, so
            the 12 panels, their ticks and texts are not built again (~0.3 s of CPU per
            figure). It draws what a new figure draws (tested), but the figure returned
            is only valid until the next ``reuse`` call: render it before.
    """
    for c in (*POSITIONS, *ANGLES):
        if f"{body}.{c}" not in sim:
            raise ReportError(source, f"the simulated table has no column '{body}.{c}'")
    ts = sim["t"].to_numpy(float)
    tm = aligned["t"].to_numpy(float)
    lo, hi = window
    ks = (ts >= lo) & (ts <= hi)
    km = (tm >= lo) & (tm <= hi)
    if not ks.any() or not km.any():
        raise ReportError(source, f"no samples of {body!r} in the compared window "
                          f"[{lo:g}, {hi:g}] s")
    ts, tm = ts[ks], tm[km]
    width_key = float(width)
    kept: dict[float, tuple[Figure, list[list[Any]]]] = _REUSABLE.__dict__.setdefault(
        "figures", {})
    if reuse and width_key in kept:
        fig, panels = kept[width_key]
    else:
        fig, panels = _overlay_skeleton(width)
        if reuse:
            kept[width_key] = (fig, panels)
    with mpl.rc_context(_RC):
        for panel in panels:
            ch, unit, ax, rax, measured, simulated, residual, zero, shaded = panel
            for artist in shaded:
                artist.remove()
            shaded.clear()
            s = sim[f"{body}.{ch}"].to_numpy(float)[ks]
            m = aligned[f"{body}.{ch}"].to_numpy(float)[km]
            wrapped = False
            if unit == "deg":
                s, m = readable_angles_deg(s, m)
                wrapped = bool(np.isnan(s).any() and np.isfinite(s).any())
            cols = decimate.columns(ax, dpi)
            key = f"{body}.{ch}"
            if bands is not None and f"{key}.q05" in bands and not wrapped:
                shaded.extend(_shade_bands(ax, bands, key, unit, s, (lo, hi), dpi))
            dm, ds = decimate.envelope(m, cols, tm), decimate.envelope(s, cols, ts)
            measured.set_data(tm[dm], m[dm])
            simulated.set_data(ts[ds], s[ds])
            ax.relim()
            ax.autoscale(enable=True)                # limits from this data (at draw)
            _floor_span(ax, (m[dm], s[ds]), MIN_SPAN[unit])
            res = np.interp(ts, tm, m, left=np.nan, right=np.nan) - s
            if unit == "deg":
                res = (res + 180.0) % 360.0 - 180.0
            dr = decimate.envelope(res, cols, ts)
            residual.set_data(ts[dr], res[dr])
            if zero is not None:
                zero.remove()
            rax.relim()
            rax.autoscale(enable=True)
            # added after the data, as always: axhline widens the limits only when 0 is
            # outside those of the residuals
            panel[7] = rax.axhline(0.0, color="#888888", lw=0.5)
            _floor_span(rax, (res[dr],), MIN_SPAN[unit])
        fig.suptitle(title or f"Module {body}", x=0.02, y=0.985, ha="left", fontsize=8)
    return fig


# --- thrust (Fig. 7) --------------------------------------------------------------------


def thrust_figure(fits: Mapping[str, Mapping[str, Any]], width: float = COLUMN_WIDTH_IN,
                  source: str = "thrust_fit.json") -> Figure:
    """Fig. 7 with the thrust stage's own drawing (:func:`pipeline.thrust.figure.thrust_figure`):
    points with 95 % error bars, fitted eq. 34 curves with their 95 % band, residuals; in
    the report's fonts, ``width`` inches wide.

    Args:
        fits: legend label (vehicle or run) -> thrust_fit.json document.
        width: figure width, in (3.5 for one column of a two-column paper).
        source: file named in error messages.
    """
    for label, doc in fits.items():
        for key in ("K_L", "K_Q", "neutral_pwm"):
            v = doc.get(key)
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ReportError(source, f"thrust fit {label!r}: {key!r} must be a number")
        if not doc.get("plateaus") and not doc.get("residuals"):
            raise ReportError(source, f"thrust fit {label!r} has no plateaus to plot")
    with mpl.rc_context(_RC):
        try:
            fig = fig7(dict(fits), figsize=(width, width * 0.95))
        except (KeyError, TypeError, ValueError, IndexError) as err:
            raise ReportError(source, f"cannot draw the thrust fit ({type(err).__name__}: "
                              f"{err}); re-run the thrust stage") from err
        # thrust rises from lower left to upper right (also through reverse): the upper
        # left corner is where the legend hides no data
        # (the coefficients are in the table beside the figure: keep the labels short)
        ax = fig.axes[0]
        handles, labels = ax.get_legend_handles_labels()
        labels = [lab.split(" K_L=")[0] for lab in labels]
        ax.legend(handles, labels, loc="upper left", fontsize=5.5, frameon=False,
                  handlelength=1.5)
    return fig


# --- output -----------------------------------------------------------------------------


def svg_bytes(fig: Figure, salt: str) -> bytes:
    """The figure as SVG with ids salted by ``salt`` and no date: same data, same bytes;
    rasterized artists (a page's bands) at :data:`pipeline.report.decimate.RASTER_DPI`."""
    buf = io.BytesIO()
    with mpl.rc_context({**_RC, "svg.hashsalt": salt}):
        fig.savefig(buf, format="svg", metadata={"Date": None}, dpi=decimate.RASTER_DPI)
    return buf.getvalue()


def pdf_bytes(fig: Figure) -> bytes:
    """The figure as PDF (TrueType fonts embedded, subset by
    :func:`pipeline.report.fonts.lean_subsets`) without creation or modification date."""
    buf = io.BytesIO()
    with mpl.rc_context(_RC), lean_subsets():
        fig.savefig(buf, format="pdf", metadata={"CreationDate": None, "ModDate": None})
    return buf.getvalue()


def pdf_and_svg_bytes(fig: Figure, salt: str) -> tuple[bytes, bytes]:
    """:func:`pdf_bytes` and :func:`svg_bytes` (ids salted by ``salt``) from one draw
    (:mod:`pipeline.report.tee`); the same PDF bytes, the SVG within ~0.05 pt of a save
    as SVG. Figures the one draw cannot serve (rasterized artists) are saved twice."""
    try:
        with lean_subsets():
            return pdf_and_svg(fig, {**_RC, "svg.hashsalt": salt},
                               {"CreationDate": None, "ModDate": None}, {"Date": None})
    except NotImplementedError:
        return pdf_bytes(fig), svg_bytes(fig, salt)


#: What an SVG's text keeps unescaped in a data: URI: printable ASCII but what a URL (``%``,
#: ``#``) or an HTML attribute (``"``, ``'``, ``&``, ``<``, ``>``) would read otherwise.
_URI_SAFE = "".join(chr(c) for c in range(0x20, 0x7F) if chr(c) not in "%#\"'&<>")


def svg_data_uri(svg: bytes) -> str:
    """A ``data:image/svg+xml`` URI for an ``<img>`` (a figure inside its page): the SVG's
    text percent-encoded where it must be, about a quarter smaller than base64."""
    return "data:image/svg+xml;charset=utf-8," + quote(svg.decode("utf-8"), safe=_URI_SAFE)
