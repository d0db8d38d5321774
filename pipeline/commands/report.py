"""``reconflab report-run | report-campaign | report-paper``: the HTML report and the paper
exports, from a campaign's processed outputs."""

from __future__ import annotations

import argparse
import functools
import shlex
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.core.errors import ReportError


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


@functools.cache
def _recorded_class() -> type:
    """RecordedProvenance, defined on first use: pipeline.core.io imports pandas, and every CLI
    call imports this module to build the parser."""
    from pipeline.core.io import Provenance

    @dataclass(frozen=True)
    class RecordedProvenance(Provenance):
        """A provenance record taken once, so that a page and its sidecar show the same one."""

        recorded: Mapping[str, Any] = field(default_factory=dict)

        def record(self) -> dict[str, Any]:
            return dict(self.recorded)

    return RecordedProvenance


def _command(args: argparse.Namespace, *positional: str) -> str:
    parts = ["reconflab", args.command, str(args.manifest), *positional,
             "--processed", str(args.processed), "--out", str(args.out)]
    return shlex.join(parts)


def _check_out(out: Path, suffix: str) -> None:
    if out.suffix != suffix:
        raise ReportError(out, f"the output must be a {suffix} file")


def _provenance(stage: str, inputs: list[Path], params: dict[str, Any]) -> Any:
    """A RecordedProvenance (a pipeline.core.io.Provenance whose record is taken now)."""
    from pipeline.core.io import Provenance, existing

    base = Provenance(stage, existing(inputs), params)
    return _recorded_class()(base.stage, base.inputs, base.parameters, base.record())


def write_page(out: Path, render: Any, provenance: Any) -> None:
    """Render a page (``render()`` returns its HTML) collecting its CSVs, then write them
    beside it and the page (:mod:`pipeline.report.pagefiles`): nothing is written when
    rendering fails."""
    from pipeline.report import pagefiles

    with pagefiles.collecting(out) as files:
        html = render()
    pagefiles.write(out, html, files, provenance)


def _view(prov: Any, command: str) -> Any:
    from pipeline.report.inputs import upstream
    from pipeline.report.render import provenance_view

    ups = {p: upstream(Path(p)) for p in prov.inputs}
    return provenance_view(prov.recorded, command, ups, Path.cwd())


def run_page(args: argparse.Namespace) -> int:
    from pipeline.core.manifest import load_campaign
    from pipeline.report.inputs import load_run
    from pipeline.report.render import run_nav
    from pipeline.report.render import run_page as render

    _check_out(args.out, ".html")
    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    run = campaign.run(args.run)
    data = load_run(campaign, run, args.processed)
    command = _command(args, args.run)
    prov = _provenance("report-run", [campaign.manifest, *data.files.values()],
                       {"run": run.name, "processed": str(args.processed), "command": command})
    view = _view(prov, command)
    write_page(args.out, lambda: render(campaign, data, view, run_nav(campaign, run)), prov)
    return 0


def campaign_page(args: argparse.Namespace) -> int:
    from pipeline.core.manifest import load_campaign
    from pipeline.report.inputs import load_campaign_data, load_run
    from pipeline.report.render import campaign_page as render

    _check_out(args.out, ".html")
    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    cdata = load_campaign_data(campaign, args.processed)
    runs = [load_run(campaign, r, args.processed) for r in campaign.runs.values()
            if r.kind in ("hydrostatic", "hydrodynamic") and r.name not in cdata.failures]
    command = _command(args)
    inputs = [*cdata.files, *(p for r in runs for p in r.files.values())]
    prov = _provenance("report-campaign", list(dict.fromkeys(inputs)),
                       {"processed": str(args.processed), "command": command})
    # --- identify: link the identification page when there is an identification
    from pipeline.report.identified import identification_path

    ident = identification_path(Path(args.processed) / campaign.root.name).exists()
    view = _view(prov, command)
    write_page(args.out, lambda: render(cdata, view, run_data=runs,
                                        identify_href="identify.html" if ident else None),
               prov)
    return 0


def paper(args: argparse.Namespace) -> int:
    from pipeline.core.io import write_bytes, write_json
    from pipeline.core.manifest import load_campaign
    from pipeline.report.inputs import load_campaign_data, load_run
    from pipeline.report.render import paper_figures, paper_manifest, paper_tables

    _check_out(args.out, ".json")
    campaign = load_campaign(args.manifest, {})  # a missing file is its run's failure
    cdata = load_campaign_data(campaign, args.processed)
    runs = [load_run(campaign, r, args.processed) for r in campaign.runs.values()
            if r.kind in ("hydrostatic", "hydrodynamic") and r.name not in cdata.failures]
    exports = [*paper_tables(cdata), *paper_figures(cdata, runs)]
    folder = args.out.parent
    command = _command(args)
    hashed: dict[str, str] = {}  # each input hashed once, not once per export naming it
    for e in exports:
        write_bytes(folder / e.name, e.data,
                    _hashed_once("report-paper", (str(campaign.manifest), *e.inputs),
                                 {"file": e.name, "command": command}, hashed))
    inputs = [*cdata.files, *(p for r in runs for p in r.files.values())]
    write_json(args.out, paper_manifest(cdata, exports),
               _hashed_once("report-paper", tuple(dict.fromkeys(str(p) for p in inputs)),
                            {"processed": str(args.processed), "command": command}, hashed),
               kind="paper_manifest")
    return 0


def _hashed_once(stage: str, inputs: tuple[str, ...], params: dict[str, Any],
                 hashed: dict[str, str]) -> Any:
    """Provenance(stage, inputs, params), its inputs' SHA-256 taken from ``hashed`` (and
    added to it): the paper's exports name the same few processed files many times."""
    from pipeline.core.io import Provenance, sha256_file

    record = Provenance(stage, (), params).record()
    record["inputs"] = [{"path": p, "sha256": hashed.get(p) or hashed.setdefault(
        p, sha256_file(p))} for p in map(str, inputs)]
    return _recorded_class()(stage, tuple(inputs), params, record)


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


def failed_stage_page(args: argparse.Namespace, campaign: Any, document: Path,
                      title: str) -> bool:
    """When a campaign-wide stage's document is missing because its last attempt failed,
    write the page that says so (a whole page, with provenance) and return True."""
    from pipeline.core.status import read_status, status_path
    from pipeline.report.render import environment

    st = read_status(document)
    if document.exists() or st is None or st.ok:
        return False
    command = _command(args)
    prov = _provenance(f"report-{st.stage}", [campaign.manifest, status_path(document)],
                       {"processed": str(args.processed), "command": command})
    view = _view(prov, command)
    # through write_page: the CSVs of the page it replaces go with it
    write_page(args.out, lambda: environment().get_template("failed.html").render(
        campaign=campaign, title=title, status=st, prov=view, stem=campaign.root.name), prov)
    return True


def identify_page(args: argparse.Namespace) -> int:
    from pipeline.core.manifest import load_campaign
    from pipeline.report import identified
    from pipeline.report.render import environment, figure_view

    _check_out(args.out, ".html")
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
    command = _command(args)
    prov = _provenance("report-identify", inputs, {"processed": str(args.processed),
                                                    "command": command})
    view = _view(prov, command)
    write_page(args.out, lambda: environment().get_template("identify.html").render(
        campaign=campaign, prov=view, stem=campaign.root.name,
        method=doc.get("method", ""), training=", ".join(doc["training_runs"]),
        validation=", ".join(doc["validation_runs"]) or "none",
        cost_facts=identified.cost_facts(doc), truth_summary=truth_note,
        evaluations=doc.get("iterations", ""),
        parameter_table=identified.parameter_table(doc, truth),
        mse_table=identified.mse_table(doc),
        correlation=corr, overlays=overlays), prov)
    return 0
