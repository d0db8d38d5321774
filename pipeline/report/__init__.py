"""Validation reports: HTML pages per run and per campaign, and paper exports.

- :mod:`~pipeline.report.inputs` reads the processed outputs and parameter files;
- :mod:`~pipeline.report.tables` builds the tables as data (Table II, run metrics) from the
  typed comparisons, with :mod:`~pipeline.report.thrust_tables` (Table IV) and
  :mod:`~pipeline.report.params` (Tables I, III); :mod:`~pipeline.report.table` holds the
  primitives;
- :mod:`~pipeline.report.figures` draws the overlays (Figs. 5, 6) and thrust curves (Fig. 7);
- :mod:`~pipeline.report.latex` writes booktabs tables;
- one module per page fills its jinja2 template (autoescaped):
  :mod:`~pipeline.report.campaign_page` (the index), :mod:`~pipeline.report.run_page` (a run,
  by kind: :mod:`~pipeline.report.measurement_page`, :mod:`~pipeline.report.thrust_page`,
  :mod:`~pipeline.report.motion_page`), :mod:`~pipeline.report.identify_page`,
  :mod:`~pipeline.report.sensitivity_page`; the paper exports are
  :mod:`~pipeline.report.paper_exports`; :mod:`~pipeline.report.views` is what they share
  (views, the environment, embedded figures);
- :mod:`~pipeline.report.workers`, :mod:`~pipeline.report.tee` and
  :mod:`~pipeline.report.fonts` make the figures fast: forked workers, one draw for the PDF
  and the SVG, lean PDF font subsets.
"""

from __future__ import annotations

from pipeline.compare.paper import PAPER_TABLE_II, PAPER_TABLE_IV
from pipeline.report.table import Column, Table

__all__ = ["PAPER_TABLE_II", "PAPER_TABLE_IV", "Column", "Table"]
