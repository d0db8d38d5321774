"""The sensitivity page: the MSE distributions, the Monte Carlo bands and the Sobol'
indices per run (:mod:`pipeline.report.sensitivity` draws them) and the tables."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pandas as pd

from pipeline.report.sensitivity import mse_figure, page_sections
from pipeline.report.tables import Table
from pipeline.report.views import ProvenanceView, environment, figure_view


def sensitivity_page(campaign: str, doc: Mapping[str, Any], bands: Mapping[str, pd.DataFrame],
                     summary: Table, indices: Table, prov: ProvenanceView) -> str:
    """The HTML page of the sweep ``doc`` (uncertainty.json; ``bands``: run -> its bands)."""
    return environment().get_template("sensitivity.html").render(
        campaign=campaign, method=doc.get("method", ""), summary=summary, indices=indices,
        mse=figure_view(mse_figure(doc["runs"]), "mse-distributions",
                        "MSE distributions", "Primary MSE of every draw (box 25-75 %, "
                        "whiskers 5-95 %) and the nominal MSE (diamond), per run."),
        sections=page_sections(doc, bands, figure_view), prov=prov)
