"""The sensitivity page's tables and figures from an uncertainty document."""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.report import decimate, latex
from pipeline.report.sensitivity import (
    bands_figure,
    bodies_of,
    indices_figure,
    indices_table,
    mse_figure,
    summary_table,
)

GROUPS = ("sphere.r_b.z", "fit thrust_standard")


def _doc():
    s = {"S1": dict(zip(GROUPS, (0.71, 0.0), strict=True)),
         "S1_conf": dict(zip(GROUPS, (0.2, 0.01), strict=True)),
         "ST": dict(zip(GROUPS, (0.93, 0.0), strict=True)),
         "ST_conf": dict(zip(GROUPS, (0.3, 0.01), strict=True))}
    run = {"primary_unit": "rad^2", "coverage_90": 0.87, "sobol": {"mse.primary": s},
           "mse_primary": {"nominal": 3.3e-4, "comparison": 3.31e-4, "q05": 1e-4, "q50": 4e-4,
                           "q95": 9e-3, "draws": list(np.geomspace(1e-4, 1e-2, 32))}}
    return {"samples": 16, "simulations": 144, "seed": 1, "runs": {"hs1": run}}


def test_indices_table_has_a_row_per_run_and_group_and_exports_to_latex():
    t = indices_table(_doc())
    assert [r[:2] for r in t.rows] == [("hs1", g) for g in GROUPS]
    assert t.rows[0][2] == 0.71 and t.rows[0][5] == 0.3
    tex = latex.booktabs(t, wide=True)
    assert "\\begin{table*}" in tex and "sphere.r\\_b.z" in tex and "0.71" in tex
    assert "hs1" in t.to_csv()
    m = summary_table(_doc())
    assert m.rows[0][2] == 3.3e-4 and m.rows[0][-1] == 0.87


def test_figures_draw_the_bands_the_indices_and_the_mse_draws():
    t = np.linspace(0, 10, 2000)
    cols = {"t": t}
    for ch in ("x", "y", "z", "roll", "pitch", "yaw"):
        for q, k in ((5, -2), (25, -1), (50, 0), (75, 1), (95, 2)):
            cols[f"A.{ch}.q{q:02d}"] = np.sin(t) + 0.01 * k
        cols[f"A.{ch}.measured"] = np.sin(t)
    cols["A.x.measured"][1234] = 3.0                        # one spike: drawn all the same
    b = pd.DataFrame(cols)
    assert bodies_of(b) == ["A"]
    fig = bands_figure(b, "A", "hs1")
    ax = fig.axes[0]
    assert len(ax.collections) == 2 and len(ax.lines) == 2  # two bands, median, measured
    # the measured line: the envelope of the panel's pixel columns (every extreme kept)
    assert len(ax.lines[1].get_xdata()) <= 4 * decimate.columns(ax, decimate.SCREEN_DPI)
    assert ax.lines[1].get_ydata().max() == 3.0
    assert all(c.get_rasterized() for c in ax.collections)   # the bands: an image on a page
    paper = bands_figure(b, "A", "hs1", dpi=decimate.PRINT_DPI)
    assert not any(c.get_rasterized() for c in paper.axes[0].collections)
    f = indices_figure("hs1", _doc()["runs"]["hs1"])
    assert f is not None and len(f.axes[0].patches) == 2 * len(GROUPS)
    assert indices_figure("hs1", {"sobol": {"mse.primary": None}}) is None
    assert mse_figure(_doc()["runs"]).axes[0].get_xscale() == "log"
