"""Simulated joint loads: the wrench each joint exerts on its module A at the joint point,
in A's body frame, as the model writes it to sim.parquet (``J.fx J.fy J.fz`` in N,
``J.mx J.my J.mz`` in N m; docs/formats.md), with the magnitudes |F| (N), |M| (N m), their
peaks and the simulation times (s) they occur at; the run figure, its tables and the
campaign's design loads (the largest peak per scenario and joint, and the run that sets it).

Peaks are taken from every sample of the simulation (never from the decimated plot).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from pipeline.core.errors import ReportError
from pipeline.report import decimate, figures
from pipeline.report.table import Column, Table

FORCES = ("fx", "fy", "fz")
MOMENTS = ("mx", "my", "mz")
LOADS = (*FORCES, *MOMENTS)
#: Series of one joint: t (s), the force components and |F| (N), the moment's and |M| (N m).
SERIES = ("t", *FORCES, "F", *MOMENTS, "M")
UNITS = {"t": "s", **{c: "N" for c in (*FORCES, "F")}, **{c: "N m" for c in (*MOMENTS, "M")}}
# Okabe-Ito blue, orange, reddish purple: distinct for colour-blind readers
COLORS = {"fx": "#0072B2", "fy": "#E69F00", "fz": "#CC79A7", "mx": "#0072B2",
          "my": "#E69F00", "mz": "#CC79A7"}


@dataclass(frozen=True)
class Peak:
    """Peak loads of one joint over a run: |F| (N) and |M| (N m) and when (sim time, s)."""

    joint: str
    force_n: float
    force_t_s: float
    moment_nm: float
    moment_t_s: float


def joints_of(sim: pd.DataFrame) -> list[str]:
    """The joints whose six load columns the simulated table has, in column order."""
    names = [c[: -len(".fx")] for c in sim.columns if str(c).endswith(".fx")]
    return [j for j in names if all(f"{j}.{c}" in sim for c in LOADS)]


def series(sim: pd.DataFrame, joint: str, source: str = "sim.parquet") -> pd.DataFrame:
    """One joint's loads over the run: columns :data:`SERIES` (s, N, N m)."""
    missing = [f"{joint}.{c}" for c in LOADS if f"{joint}.{c}" not in sim]
    if "t" not in sim or missing:
        raise ReportError(source, f"the simulated table has no column "
                          f"{(missing or ['t'])[0]!r}")
    out = {"t": sim["t"].to_numpy(float)}
    for c in LOADS:
        out[c] = sim[f"{joint}.{c}"].to_numpy(float)
    out["F"] = np.sqrt(out["fx"] ** 2 + out["fy"] ** 2 + out["fz"] ** 2)
    out["M"] = np.sqrt(out["mx"] ** 2 + out["my"] ** 2 + out["mz"] ** 2)
    return pd.DataFrame({k: out[k] for k in SERIES})


def _peak(t: np.ndarray, v: np.ndarray) -> tuple[float, float]:
    """Largest finite value and its first time; (nan, nan) when none is finite."""
    good = np.isfinite(v)
    if not good.any():
        return float("nan"), float("nan")
    i = int(np.argmax(np.where(good, v, -np.inf)))
    return float(v[i]), float(t[i])


def peaks(sim: pd.DataFrame, source: str = "sim.parquet") -> list[Peak]:
    """Peak |F| and |M| of every joint of the run (all samples), with their times."""
    out = []
    for j in joints_of(sim):
        s = series(sim, j, source)
        t = s["t"].to_numpy()
        f, tf = _peak(t, s["F"].to_numpy())
        m, tm = _peak(t, s["M"].to_numpy())
        out.append(Peak(j, f, tf, m, tm))
    return out


def peaks_table(run_peaks: Sequence[Peak], source: str = "sim.parquet") -> Table:
    """Peak |F| (N) and |M| (N m) per joint of one run, with their sim times (s)."""
    cols = (Column("joint", "Joint", fmt="text"),
            Column("peak_F", "Peak |F|", "N", latex=r"$\max|F|$ (N)"),
            Column("t_F", "at t", "s", fmt="fixed", digits=2, latex=r"$t$ (s)"),
            Column("peak_M", "Peak |M|", "N m", latex=r"$\max|M|$ (N\,m)"),
            Column("t_M", "at t", "s", fmt="fixed", digits=2, latex=r"$t$ (s)"))
    rows = tuple((p.joint, p.force_n, p.force_t_s, p.moment_nm, p.moment_t_s)
                 for p in run_peaks)
    return Table("joint-peaks", "Peak joint loads", cols, rows, notes=(
        f"From every sample of {source}: the wrench the joint exerts on module A at the "
        "joint point, in A's body frame; t is simulation time (0 at release or onset).",))


def plotted_table(sim: pd.DataFrame, run_slug: str, source: str = "sim.parquet",
                  columns: int | None = None) -> Table:
    """The figure's data as a table (its CSV): every sample of every joint (``columns``:
    only the union of each series' envelope at that many columns)."""
    cols = [Column("joint", "Joint", fmt="text")]
    cols += [Column(c, {"F": "|F|", "M": "|M|"}.get(c, c), UNITS[c], digits=6) for c in SERIES]
    rows: list[tuple[str | float, ...]] = []
    for j in joints_of(sim):
        s = series(sim, j, source)
        keep = (np.arange(len(s)) if columns is None else
                decimate.union((s[c].to_numpy() for c in SERIES[1:]), columns))
        values = s[list(SERIES)].to_numpy(float)[keep]
        rows.extend((j, *map(float, v)) for v in values)
    what = ("every sample" if columns is None
            else "min/max envelope of each series (every peak kept)")
    title = "Joint loads" if columns is None else "Joint loads as plotted"
    return Table(f"joint-loads-{run_slug}", title, tuple(cols), tuple(rows),
                 notes=(what,))


def figure(sim: pd.DataFrame, width: float = figures.FULL_WIDTH_IN, title: str | None = None,
           source: str = "sim.parquet", dpi: float = decimate.SCREEN_DPI) -> Figure:
    """Two panels over the run: force (N) and moment (N m) of every joint, the components
    (thin) and the magnitude (thick black; dashed for a second joint), each drawn as its
    envelope at ``dpi`` columns per inch (:mod:`pipeline.report.decimate`)."""
    joints = joints_of(sim)
    if not joints:
        raise ReportError(source, "the simulated table has no joint-load columns")
    with mpl.rc_context(figures._RC):
        fig = Figure(figsize=(width, width * 0.55))
        gs = fig.add_gridspec(2, 1, left=0.10, right=0.80, bottom=0.11, top=0.90, hspace=0.18)
        ax_f = fig.add_subplot(gs[0])
        ax_m = fig.add_subplot(gs[1], sharex=ax_f)
        styles = ("-", "--", ":", "-.")
        for k, j in enumerate(joints):
            s = series(sim, j, source)
            t = s["t"].to_numpy()
            ls = styles[k % len(styles)]
            for ax, comps, mag in ((ax_f, FORCES, "F"), (ax_m, MOMENTS, "M")):
                cols = decimate.columns(ax, dpi)
                for c in comps:
                    v = s[c].to_numpy()
                    i = decimate.envelope(v, cols, t)
                    ax.plot(t[i], v[i], color=COLORS[c], lw=0.7, ls=ls, label=f"{j}.{c}")
                v = s[mag].to_numpy()
                i = decimate.envelope(v, cols, t)
                ax.plot(t[i], v[i], color="black", lw=1.2, ls=ls, label=f"{j} |{mag}|")
        ax_f.set_ylabel("force (N)")
        ax_m.set_ylabel("moment (N m)")
        ax_m.set_xlabel("t (s)")
        ax_f.tick_params(labelbottom=False)
        for ax in (ax_f, ax_m):
            ax.yaxis.set_major_locator(MaxNLocator(5))
            ax.axhline(0.0, color="#888888", lw=0.5)
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False,
                      fontsize=5.5, handlelength=1.8)
        fig.suptitle(title or "Joint loads on module A", x=0.02, y=0.985, ha="left", fontsize=8)
    return fig


CAPTION = ("Force (N, top) and moment (N m, bottom) each joint exerts on module A at the joint "
           "point, in A's body frame, over the simulated run: components (colours) and "
           "magnitude (black); t is simulation time (s).")


@dataclass(frozen=True)
class DesignLoad:
    """The largest peak of one joint over the runs of one scenario, and the runs setting it."""

    scenario: str
    joint: str
    force: tuple[float, str, float]  # N, run, t (s)
    moment: tuple[float, str, float]  # N m, run, t (s)


def design_loads(run_peaks: Mapping[str, Sequence[Peak]],
                 scenario_of: Mapping[str, str]) -> list[DesignLoad]:
    """Per scenario and joint, the largest peak |F| and |M| over its runs (first run wins
    a tie), in run order. ``scenario_of``: run name -> scenario label."""
    best: dict[tuple[str, str], list[Any]] = {}
    for run, ps in run_peaks.items():
        for p in ps:
            key = (scenario_of[run], p.joint)
            f, m = (p.force_n, run, p.force_t_s), (p.moment_nm, run, p.moment_t_s)
            if key not in best:
                best[key] = [f, m]
                continue
            if np.isfinite(f[0]) and not f[0] <= best[key][0][0]:
                best[key][0] = f
            if np.isfinite(m[0]) and not m[0] <= best[key][1][0]:
                best[key][1] = m
    return [DesignLoad(s, j, tuple(v[0]), tuple(v[1])) for (s, j), v in best.items()]


def design_table(loads: Sequence[DesignLoad]) -> Table:
    """"Peak joint loads per scenario (design loads)": scenario, joint, peak |F| (N), the run
    and time (s) it occurs in, peak |M| (N m), its run and time."""
    cols = (Column("scenario", "Scenario", fmt="text"), Column("joint", "Joint", fmt="text"),
            Column("peak_F", "Peak |F|", "N", latex=r"$\max|F|$ (N)"),
            Column("run_F", "Run", fmt="text"),
            Column("t_F", "at t", "s", fmt="fixed", digits=2, latex=r"$t$ (s)"),
            Column("peak_M", "Peak |M|", "N m", latex=r"$\max|M|$ (N\,m)"),
            Column("run_M", "Run", fmt="text"),
            Column("t_M", "at t", "s", fmt="fixed", digits=2, latex=r"$t$ (s)"))
    rows = tuple((d.scenario, d.joint, d.force[0], d.force[1], d.force[2], d.moment[0],
                  d.moment[1], d.moment[2]) for d in loads)
    return Table("joint-design-loads", "Peak joint loads per scenario (design loads)", cols,
                 rows, notes=("Largest |F| and |M| over the simulated motion runs of each "
                              "scenario (wrench on module A at the joint point, A's frame); "
                              "t is simulation time of that run.",))


def largest_run(run_peaks: Mapping[str, Sequence[Peak]]) -> str | None:
    """The run with the largest peak |F| of any joint (first on a tie), None if none."""
    best, name = -np.inf, None
    for run, ps in run_peaks.items():
        for p in ps:
            if np.isfinite(p.force_n) and p.force_n > best:
                best, name = p.force_n, run
    return name
