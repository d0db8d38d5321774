"""``reconflab report-uncertainty``: the campaign's sensitivity page and its paper exports."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.commands.pages import failed_stage_page, write_page
from pipeline.core.errors import PipelineError
from pipeline.core.manifest import load_campaign


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report-uncertainty", help="the sensitivity page of a campaign (called by make)",
        description="Render reports/<c>/sensitivity.html from processed/<c>/uncertainty/: the "
        "bands over the measurement, the MSE distributions beside the nominal MSE, the Sobol' "
        "indices per run with their bootstrap intervals; and beside it sensitivity/ with the "
        "indices table as LaTeX (booktabs) and CSV.",
    )
    p.add_argument("manifest", type=Path, help="the campaign manifest")
    p.add_argument("--processed", type=Path, required=True, help="the processed/ folder")
    p.add_argument("--out", type=Path, required=True, help="reports/<c>/sensitivity.html")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pipeline.core.io import Provenance, read_json, read_table, write_text
    from pipeline.report import latex
    from pipeline.report.sensitivity import indices_table, summary_table
    from pipeline.report.sensitivity_page import sensitivity_page
    from pipeline.report.views import provenance_view
    from pipeline.uncertainty.layout import bands_path, document_path

    if args.out.suffix != ".html":
        raise PipelineError(args.out, "the sensitivity page is HTML; name the output *.html")
    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    doc_path = document_path(campaign, args.processed)
    if failed_stage_page(args, campaign, doc_path, "Uncertainty and sensitivity"):
        return 0
    doc = read_json(doc_path, "uncertainty")
    inputs = [str(doc_path)]
    bands = {}
    for name in doc["runs"]:
        p = bands_path(campaign, campaign.run(name), args.processed)
        if p.exists():
            bands[name] = read_table(p)
            inputs.append(str(p))
    summary, indices = summary_table(doc), indices_table(doc)
    prov = Provenance("report", tuple(inputs), {"page": "sensitivity"})
    export = args.out.parent / "sensitivity"
    for table in (indices, summary):
        write_text(export / f"{table.id}.tex", latex.booktabs(table, wide=True), prov)
        write_text(export / f"{table.id}.csv", table.to_csv(), prov)
    command = (f"reconflab report-uncertainty {args.manifest} --processed {args.processed} "
               f"--out {args.out}")
    write_page(args.out, lambda: sensitivity_page(
        campaign.name, doc, bands, summary, indices, provenance_view(prov.record(), command)),
        prov)
    return 0
