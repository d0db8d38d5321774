"""The sensitivity page: Monte Carlo bands over the measurement, MSE distributions beside the
nominal MSE, Sobol' indices per run as bar charts with their bootstrap intervals, and the
indices table for a paper (LaTeX booktabs and CSV).

Reads processed/<c>/uncertainty/uncertainty.json and bands/<run>.parquet
(docs/formats.md, "Uncertainty").
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pipeline.core.posetable import EULER_AXES, POSITION_AXES
from pipeline.report import decimate, figures
from pipeline.report.table import Column, Table
from pipeline.report.views import call
from pipeline.report.workers import fork_map

CHANNELS = (*POSITION_AXES, *EULER_AXES)
ANGLES = EULER_AXES


def bands_figure(bands: pd.DataFrame, body: str, title: str,
                 width: float = figures.FULL_WIDTH_IN,
                 dpi: float = decimate.SCREEN_DPI) -> Figure:
    """One module's six channels: the 5-95 % and 25-75 % bands, the median of the
    simulations and the measurement (m; angles in deg), in sim time; each series drawn as
    its envelope at ``dpi`` columns per inch, the bands as an image on a screen
    (:mod:`pipeline.report.decimate`)."""
    t = bands["t"].to_numpy(float)
    raster = decimate.raster(dpi)
    with mpl.rc_context(figures._RC):
        fig = Figure(figsize=(width, 0.62 * width), layout="constrained")
        axes = fig.subplots(2, 3, sharex=True)
        for ax, ch in zip(axes.ravel(), CHANNELS, strict=True):
            k = 180.0 / np.pi if ch in ANGLES else 1.0
            q = {p: bands[f"{body}.{ch}.q{p:02d}"].to_numpy(float) * k
                 for p in (5, 25, 50, 75, 95)}
            m = bands[f"{body}.{ch}.measured"].to_numpy(float) * k
            cols = decimate.columns(ax, dpi)
            for lo, hi, color, label in ((5, 95, "#9ecae1", "5-95 %"),
                                         (25, 75, "#4292c6", "25-75 %")):
                i = decimate.union((q[lo], q[hi]), cols, t)
                ax.fill_between(t[i], q[lo][i], q[hi][i], color=color, lw=0, label=label,
                                rasterized=raster, antialiased=False)
            for v, color, label in ((q[50], "#08306b", "median"), (m, "#d94801", "measured")):
                i = decimate.envelope(v, cols, t)
                ax.plot(t[i], v[i], color=color, lw=0.7, label=label)
            ax.set_title(f"{ch} ({'deg' if ch in ANGLES else 'm'})", fontsize=7)
            ax.tick_params(labelsize=6)
        for ax in axes[1]:
            ax.set_xlabel("t after the event (s)", fontsize=6)
        h, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(h, labels, loc="outside upper right", ncols=4, frameon=False, fontsize=6)
        fig.suptitle(title, x=0.02, ha="left", fontsize=8)
    return fig


def indices_figure(run: str, doc: Mapping[str, Any], width: float = figures.FULL_WIDTH_IN
                   ) -> Figure | None:
    """S1 and ST of the run's primary MSE per group, with the bootstrap 95 % intervals."""
    s = doc.get("sobol", {}).get("mse.primary")
    if not s:
        return None
    labels = list(s["S1"])
    x = np.arange(len(labels))
    with mpl.rc_context(figures._RC):
        fig = Figure(figsize=(width, 0.32 * width + 0.12 * len(labels)), layout="constrained")
        ax = fig.subplots()
        for off, key, color in ((-0.2, "S1", "#4292c6"), (0.2, "ST", "#d94801")):
            v = np.array([s[key][g] for g in labels])
            e = np.array([s[f"{key}_conf"][g] for g in labels])
            ax.barh(x + off, v, height=0.38, xerr=e, color=color, label=key,
                    error_kw={"lw": 0.6, "capsize": 1.5})
        ax.set_yticks(x, labels, fontsize=6)
        ax.invert_yaxis()
        ax.axvline(0.0, color="#888888", lw=0.5)
        ax.set_xlabel("Sobol' index of the primary MSE (bars: bootstrap 95 % intervals)",
                      fontsize=6)
        ax.tick_params(labelsize=6)
        ax.legend(fontsize=6, frameon=False)
        ax.set_title(f"{run}: first-order (S1) and total (ST) indices", fontsize=8, loc="left")
    return fig


def mse_figure(runs: Mapping[str, Mapping[str, Any]], width: float = figures.FULL_WIDTH_IN
               ) -> Figure:
    """Per run the primary MSE of every draw (box: 25-75 %, whiskers: 5-95 %) beside the
    nominal MSE (diamond), on a log axis (units per run in the labels)."""
    names = list(runs)
    with mpl.rc_context(figures._RC):
        fig = Figure(figsize=(width, 0.25 * width + 0.18 * len(names)), layout="constrained")
        ax = fig.subplots()
        data = [np.asarray(runs[n]["mse_primary"]["draws"], float) for n in names]
        ax.boxplot(data, orientation="horizontal", whis=(5, 95), showfliers=False, widths=0.5)
        for i, n in enumerate(names):
            ax.plot(data[i], np.full(len(data[i]), i + 1.0), "|", color="#4292c6", ms=3,
                    alpha=0.5)
            ax.plot([runs[n]["mse_primary"]["nominal"]], [i + 1], "D", color="#d94801", ms=3,
                    label="nominal" if i == 0 else None)
        ax.set_yticks(np.arange(1, len(names) + 1),
                      [f"{n} ({runs[n]['primary_unit']})" for n in names], fontsize=6)
        ax.set_xscale("log")
        ax.invert_yaxis()
        ax.set_xlabel("primary MSE under the parameter uncertainty", fontsize=6)
        ax.tick_params(labelsize=6)
        ax.legend(fontsize=6, frameon=False)
    return fig


def indices_table(doc: Mapping[str, Any]) -> Table:
    """Every run's Sobol' indices of its primary MSE: one row per run and group."""
    rows = []
    for run, r in doc["runs"].items():
        s = (r.get("sobol") or {}).get("mse.primary")
        if not s:
            continue
        for g in s["S1"]:
            rows.append((run, g, s["S1"][g], s["S1_conf"][g], s["ST"][g], s["ST_conf"][g]))
    cols = (Column("run", "Run", fmt="text"), Column("group", "Parameter", fmt="text"),
            Column("S1", "S1", digits=2, fmt="fixed", latex="$S_1$"),
            Column("S1_conf", "S1 ±95 %", digits=2, fmt="fixed", latex="$\\pm$"),
            Column("ST", "ST", digits=2, fmt="fixed", latex="$S_T$"),
            Column("ST_conf", "ST ±95 %", digits=2, fmt="fixed", latex="$\\pm$"))
    return Table("sensitivity_indices", "Sobol' indices of each run's primary MSE",
                 cols, tuple(rows), notes=(
                     f"SALib Sobol' (Saltelli) design, N = {doc['samples']} "
                     f"({doc['simulations']} simulations), seed {doc['seed']}; ± is the "
                     "half-width of the bootstrap 95 % interval (wide at small N).",))


def summary_table(doc: Mapping[str, Any]) -> Table:
    """Per run: nominal and comparison MSE, the MSE distribution and the 90 % band coverage."""
    rows = []
    for run, r in doc["runs"].items():
        m = r["mse_primary"]
        rows.append((run, r["primary_unit"], m["nominal"], m["comparison"], m["q05"], m["q50"],
                     m["q95"], r["coverage_90"]))
    cols = (Column("run", "Run", fmt="text"), Column("unit", "Unit", fmt="text"),
            Column("nominal", "Nominal MSE"), Column("comparison", "Comparison MSE"),
            Column("q05", "MSE 5 %"), Column("q50", "MSE median"), Column("q95", "MSE 95 %"),
            Column("coverage", "Measured inside 90 % band", fmt="fixed", digits=2))
    return Table("uncertainty_mse", "Primary MSE under the parameter uncertainty", cols,
                 tuple(rows), notes=(
                     "Nominal: the sweep's kernel at the nominal parameters; comparison: "
                     "compare-run's. Coverage: share of measured samples inside the 5-95 % band, "
                     "all channels.",))


def bodies_of(bands: pd.DataFrame) -> list[str]:
    return list(dict.fromkeys(c.rsplit(".", 2)[0] for c in bands.columns
                              if c.endswith(".x.q05")))


def _bands_view(view: Any, b: pd.DataFrame, run: str, body: str, draws: int,
                coverage: float) -> Any:
    return view(bands_figure(b, body, f"{run}, module {body}: bands"), f"bands-{run}-{body}",
                f"Prediction bands of {run}, {body}",
                f"{run}, module {body}: 5-95 % and 25-75 % bands of the simulations ({draws} "
                f"draws), their median and the measurement; {coverage:.0%} of the measured "
                "samples lie inside the 90 % band.")


def _indices_view(view: Any, run: str, r: Mapping[str, Any]) -> Any:
    fig = indices_figure(run, r)
    if fig is None:
        return None
    return view(fig, f"sobol-{run}", f"Sobol' indices of {run}",
                f"{run}: Sobol' indices of the primary MSE ({r['primary_unit']}) with "
                "bootstrap 95 % intervals.")


def page_sections(doc: Mapping[str, Any], bands: Mapping[str, pd.DataFrame],
                  view: Any) -> list[dict[str, Any]]:
    """Per run: its band figures and its indices figure, as FigureViews made by ``view``
    (figure, id, alt, caption), each drawn in a worker process of its own
    (:func:`pipeline.report.workers.fork_map`; the page's figures are independent)."""
    jobs: list[tuple[str, Callable[[], Any]]] = []
    for run, r in doc["runs"].items():
        b = bands.get(run)
        if b is not None:
            jobs += [(run, functools.partial(_bands_view, view, b, run, body,
                                             len(r["mse_primary"]["draws"]),
                                             r["coverage_90"])) for body in bodies_of(b)]
        jobs.append((run, functools.partial(_indices_view, view, run, r)))
    views = fork_map(call, [job for _, job in jobs])
    return [{"run": run, "figures": [v for (owner, _), v in zip(jobs, views, strict=True)
                                     if owner == run and v is not None]}
            for run in doc["runs"]]


def runs_order(doc: Mapping[str, Any]) -> Sequence[str]:
    return list(doc["runs"])
