"""``reconflab report-run | report-campaign | report-paper``: the HTML report and the paper
exports, from a campaign's processed outputs."""

from __future__ import annotations

import argparse
from pathlib import Path

from pipeline.commands.pages import (
    check_out,
    command_line,
    failed_stage_page,
    hashed_once,
    page_provenance,
    page_view,
    write_page,
)


def register(sub: argparse._SubParsersAction) -> None:
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("manifest", type=Path, help="raw/<campaign>/campaign.toml")
    common.add_argument("--processed", type=Path, default=Path("processed"),
                        help="the processed/ folder (default: %(default)s)")
    p = sub.add_parser(
        "report-run", parents=[common], help="the HTML page of one run",
        description="Write the HTML page of RUN (overlays, alignment, joint check, "
        "metrics; thrust runs: the thrust curve and its fit) to OUT, normally "
        "reports/<campaign>/runs/<run>.html, and the CSV of each of its tables and figures "
        "beside it in csv/<run>/ (the page needs that folder, no network).")
    p.add_argument("run", help="the run's name in the manifest")
    p.add_argument("--out", type=Path, required=True, help="the page to write (.html)")
    p.set_defaults(func=run_page)
    p = sub.add_parser(
        "report-campaign", parents=[common], help="the campaign's index page",
        description="Write the campaign page (runs, vehicles, thrust fits, the MSE table "
        "beside the paper's Table II, parameter tables, links to the run pages) to OUT, "
        "normally reports/<campaign>/index.html, and its CSVs beside it in csv/index/.")
    p.add_argument("--out", type=Path, required=True, help="the page to write (.html)")
    p.set_defaults(func=campaign_page)
    p = sub.add_parser(
        "report-paper", parents=[common], help="LaTeX tables and vector figures for a paper",
        description="Write booktabs LaTeX tables (MSE, thrust fits, parameters) and PDF/SVG "
        "figures sized for a two-column paper into OUT's folder, then OUT (MANIFEST.json) "
        "listing them with their SHA-256.")
    p.add_argument("--out", type=Path, required=True, help="the manifest to write (.json)")
    p.set_defaults(func=paper)
    register_identify(sub)


def run_page(args: argparse.Namespace) -> int:
    from pipeline.core.manifest import load_campaign
    from pipeline.report.inputs import load_run
    from pipeline.report.render import run_nav
    from pipeline.report.render import run_page as render

    check_out(args.out, ".html")
    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    run = campaign.run(args.run)
    data = load_run(campaign, run, args.processed)
    command = command_line(args, args.run)
    prov = page_provenance("report-run", [campaign.manifest, *data.files.values()],
                           {"run": run.name, "processed": str(args.processed),
                            "command": command})
    view = page_view(prov, command)
    write_page(args.out, lambda: render(campaign, data, view, run_nav(campaign, run)), prov)
    return 0


def campaign_page(args: argparse.Namespace) -> int:
    from pipeline.core.manifest import load_campaign
    from pipeline.report.inputs import load_campaign_data, load_run
    from pipeline.report.render import campaign_page as render

    check_out(args.out, ".html")
    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    cdata = load_campaign_data(campaign, args.processed)
    runs = [load_run(campaign, r, args.processed) for r in campaign.runs.values()
            if r.kind in ("hydrostatic", "hydrodynamic") and r.name not in cdata.failures]
    command = command_line(args)
    inputs = [*cdata.files, *(p for r in runs for p in r.files.values())]
    prov = page_provenance("report-campaign", list(dict.fromkeys(inputs)),
                           {"processed": str(args.processed), "command": command})
    # --- identify: link the identification page when there is an identification
    from pipeline.report.identified import identification_path

    ident = identification_path(Path(args.processed) / campaign.root.name).exists()
    view = page_view(prov, command)
    write_page(args.out, lambda: render(cdata, view, run_data=runs,
                                        identify_href="identify.html" if ident else None),
               prov)
    return 0


def paper(args: argparse.Namespace) -> int:
    from pipeline.core.io import write_bytes, write_json
    from pipeline.core.manifest import load_campaign
    from pipeline.report.inputs import load_campaign_data, load_run
    from pipeline.report.render import paper_figures, paper_manifest, paper_tables

    check_out(args.out, ".json")
    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    cdata = load_campaign_data(campaign, args.processed)
    runs = [load_run(campaign, r, args.processed) for r in campaign.runs.values()
            if r.kind in ("hydrostatic", "hydrodynamic") and r.name not in cdata.failures]
    exports = [*paper_tables(cdata), *paper_figures(cdata, runs)]
    folder = args.out.parent
    command = command_line(args)
    hashed: dict[str, str] = {}  # each input hashed once, not once per export naming it
    for e in exports:
        write_bytes(folder / e.name, e.data,
                    hashed_once("report-paper", (str(campaign.manifest), *e.inputs),
                                {"file": e.name, "command": command}, hashed))
    inputs = [*cdata.files, *(p for r in runs for p in r.files.values())]
    write_json(args.out, paper_manifest(cdata, exports),
               hashed_once("report-paper", tuple(dict.fromkeys(str(p) for p in inputs)),
                           {"processed": str(args.processed), "command": command}, hashed),
               kind="paper_manifest")
    return 0


# --- identify: the identification page ---------------------------------------------------


def register_identify(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report-identify", help="the identification page (after reconflab identify)",
        description="Write the campaign's identification page: identified parameters beside "
        "the vehicle files' and the paper's values, the correlation heat map, MSE before and "
        "after per run, and the validation runs' overlays (nominal and identified).")
    p.add_argument("manifest", type=Path, help="the campaign manifest")
    p.add_argument("--processed", type=Path, default=Path("processed"))
    p.add_argument("--out", type=Path, required=True, help="identify.html")
    p.set_defaults(func=identify_page)


def identify_page(args: argparse.Namespace) -> int:
    from pipeline.core.manifest import load_campaign
    from pipeline.report import identified
    from pipeline.report.render import environment, figure_view

    check_out(args.out, ".html")
    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    base = args.processed / campaign.root.name / "identify"
    path = identified.identification_path(args.processed / campaign.root.name)
    if failed_stage_page(args, campaign, path, "Identification"):
        return 0
    doc = identified.read(path)
    inputs = [campaign.manifest, path]
    truth, truth_note = None, ""
    if campaign.truth is not None:  # a generated campaign's truth, beside the estimates
        from pipeline.report.truth import campaign_truth, truth_summary

        truth = campaign_truth(campaign.truth, campaign.manifest, doc["parameters"])
        truth_note = truth_summary(truth)
        inputs.append(campaign.truth)
    overlays = []
    for name in doc["validation_runs"]:
        series = identified.validation_series(campaign, name, str(args.processed), base)
        fig = identified.overlay_figure(name, *series)
        overlays.append(figure_view(fig, f"fig-validation-{campaign.runs[name].slug}",
                                    f"{name}: measured, nominal and identified",
                                    f"Validation run {name} (not fitted): the fitted "
                                    "channels measured (model frame), simulated with the "
                                    "vehicle files' parameters and with the identified ones."))
    corr = None
    if len(doc["names"]) > 1:
        corr = figure_view(identified.correlation_figure(doc), "fig-correlation",
                           "Correlation matrix of the fitted parameters",
                           "Correlation of the fitted parameters (sandwich covariance); "
                           "rows numbered as the columns"
                           + ("." if len(doc["names"]) <= identified.ANNOTATE_ALL_UP_TO else
                              "; r written where |r| >= 0.5."))
    command = command_line(args)
    prov = page_provenance("report-identify", inputs, {"processed": str(args.processed),
                                                        "command": command})
    view = page_view(prov, command)
    write_page(args.out, lambda: environment().get_template("identify.html").render(
        campaign=campaign, prov=view, stem=campaign.root.name,
        method=doc.get("method", ""), training=", ".join(doc["training_runs"]),
        validation=", ".join(doc["validation_runs"]) or "none",
        cost_facts=identified.cost_facts(doc), truth_summary=truth_note,
        adequacy_facts=identified.adequacy_facts(doc),
        adequacy_table=identified.adequacy_table(doc),
        residual_table=identified.residual_table(doc),
        evaluations=doc.get("iterations", ""),
        parameter_table=identified.parameter_table(doc, truth),
        mse_table=identified.mse_table(doc),
        correlation=corr, overlays=overlays), prov)
    return 0
