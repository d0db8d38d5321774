"""The identification page: the identified parameters beside the vehicle files' (and a
generated campaign's truth), the correlation heat map, the MSE before and after per run and
the validation runs' overlays (nominal and identified)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from pipeline.core.manifest import Campaign
from pipeline.report import identified, validation_tables
from pipeline.report.identified_intervals import interval_tables
from pipeline.report.truth import campaign_truth, truth_summary
from pipeline.report.views import FigureView, ProvenanceView, environment, figure_view


def identify_inputs(campaign: Campaign, document: Path) -> list[Path]:
    """What the page is made from: the manifest, the identification and the truth file."""
    return [campaign.manifest, document, *([campaign.truth] if campaign.truth is not None
                                           else [])]


def validation_views(campaign: Campaign, doc: Mapping[str, Any], processed: Path
                     ) -> list[FigureView]:
    """One overlay per validation run (not fitted): measured, nominal and identified."""
    base = processed / campaign.root.name / "identify"
    overlays = []
    for name in doc["validation_runs"]:
        series = identified.validation_series(campaign, name, str(processed), base)
        fig = identified.overlay_figure(name, *series)
        overlays.append(figure_view(fig, f"fig-validation-{campaign.runs[name].slug}",
                                    f"{name}: measured, nominal and identified",
                                    f"Validation run {name} (not fitted): the fitted "
                                    "channels measured (model frame), simulated with the "
                                    "vehicle files' parameters and with the identified ones."))
    return overlays


def correlation_view(doc: Mapping[str, Any]) -> FigureView | None:
    """The correlation heat map of the fitted parameters (None for a single one)."""
    if len(doc["names"]) <= 1:
        return None
    return figure_view(identified.correlation_figure(doc), "fig-correlation",
                       "Correlation matrix of the fitted parameters",
                       "Correlation of the fitted parameters (sandwich covariance); "
                       "rows numbered as the columns"
                       + ("." if len(doc["names"]) <= identified.ANNOTATE_ALL_UP_TO else
                          "; r written where |r| >= 0.5."))


def identify_page(campaign: Campaign, doc: Mapping[str, Any], processed: Path,
                  prov: ProvenanceView) -> str:
    """The HTML page of the identification ``doc`` (:func:`identified.read`)."""
    truth, truth_note = None, ""
    if campaign.truth is not None:  # a generated campaign's truth, beside the estimates
        truth = campaign_truth(campaign.truth, campaign.manifest, doc["parameters"])
        truth_note = truth_summary(truth)
    overlays = validation_views(campaign, doc, processed)
    return environment().get_template("identify.html").render(
        campaign=campaign, prov=prov, stem=campaign.root.name,
        method=doc.get("method", ""), training=", ".join(doc["training_runs"]),
        validation=", ".join(doc["validation_runs"]) or "none",
        cost_facts=identified.cost_facts(doc), truth_summary=truth_note,
        adequacy_facts=identified.adequacy_facts(doc),
        adequacy_table=identified.adequacy_table(doc),
        residual_table=identified.residual_table(doc),
        evaluations=doc.get("iterations", ""),
        parameter_table=identified.parameter_table(doc, truth),
        mse_table=identified.mse_table(doc),
        validation_mse=validation_tables.validation_mse_table(doc),
        validation_estimated=validation_tables.estimated_table(doc),
        interval_tables=interval_tables(doc),
        correlation=correlation_view(doc), overlays=overlays)
