"""Validation reports: HTML pages per run and per campaign, and paper exports.

- :mod:`~pipeline.report.inputs` reads the processed outputs and parameter files;
- :mod:`~pipeline.report.tables` builds the tables as data (Table II, run metrics) from the
  typed comparisons, with :mod:`~pipeline.report.thrust_tables` (Table IV) and
  :mod:`~pipeline.report.params` (Tables I, III); :mod:`~pipeline.report.table` holds the
  primitives;
- :mod:`~pipeline.report.figures` draws the overlays (Figs. 5, 6) and thrust curves (Fig. 7);
- :mod:`~pipeline.report.latex` writes booktabs tables;
- :mod:`~pipeline.report.render` fills the jinja2 templates (autoescaped) and the exports;
- :mod:`~pipeline.report.workers`, :mod:`~pipeline.report.tee` and
  :mod:`~pipeline.report.fonts` make the figures fast: forked workers, one draw for the PDF
  and the SVG, lean PDF font subsets.
"""

from __future__ import annotations

from pipeline.compare.paper import PAPER_TABLE_II, PAPER_TABLE_IV
from pipeline.report.table import Column, Table

__all__ = ["PAPER_TABLE_II", "PAPER_TABLE_IV", "Column", "Table"]
