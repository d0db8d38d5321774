"""Pages and paper exports: jinja2 templates (autoescape on for everything) filled from the
report tables and figures.

Manifest text (run names, notes, topics, descriptions) only ever reaches the templates as
values, so the environment escapes it; the one piece of trusted markup is the templates
themselves. Figures are embedded as ``data:`` SVG images (decimated to what the screen
resolves, :mod:`pipeline.report.decimate`); the CSV of every table and figure is a file
beside the page (:mod:`pipeline.report.pagefiles`), so a page and its ``csv/`` folder open
from file:// with no network.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import quote

import jinja2

from pipeline.compare.paper import PAPER_TABLE_II
from pipeline.core.manifest import Campaign, Run
from pipeline.report import (
    decimate,
    figures,
    glance,
    identified,
    joint_loads,
    latex,
    pagefiles,
    paper_identified,
    quality,
    sensitivity,
    svgpack,
    tables,
    thrust_checks,
    thrust_tables,
)
from pipeline.report import paper_tables as paper_tables_tex
from pipeline.report.inputs import CampaignData, RunData
from pipeline.report.table import format_value, pretty_unit
from pipeline.report.tables import Column, Table
from pipeline.report.workers import fork_map

PX_PER_IN = 96


# --- views -------------------------------------------------------------------------------


@dataclass(frozen=True)
class FigureView:
    """An embedded figure: ``data:`` URI, alt text, caption and its size in CSS px; ``data``
    (optional) is what it draws, offered beside it as a CSV download named ``data_name``."""

    id: str
    uri: str
    alt: str
    caption: str
    width_px: int
    height_px: int
    css: str = ""
    data: Table | None = None
    data_name: str = ""


@dataclass(frozen=True)
class Section:
    """A titled part of a run page."""

    id: str
    title: str
    tables: tuple[Table, ...] = ()
    figures: tuple[FigureView, ...] = ()
    text: str = ""
    items: tuple[str, ...] = ()
    css: str = ""


@dataclass(frozen=True)
class InputView:
    path: str
    sha256: str
    made_by: str


@dataclass(frozen=True)
class ProvenanceView:
    """The provenance block: what the page was built from, when, how and by what."""

    stage: str
    version: str
    git_revision: str | None
    created_utc: str
    command: str
    parameters: tuple[tuple[str, str], ...]
    inputs: tuple[InputView, ...]


@dataclass(frozen=True)
class Link:
    name: str
    href: str
    kind: str = ""


@dataclass(frozen=True)
class RunNav:
    """Links of a run page: the campaign index and the neighbouring runs."""

    index_href: str = "../index.html"
    prev: Link | None = None
    next: Link | None = None


def provenance_view(record: Mapping[str, Any], command: str,
                    upstream: Mapping[str, Mapping[str, Any] | None] | None = None,
                    base: Path | None = None) -> ProvenanceView:
    """The provenance block from a :meth:`pipeline.core.io.Provenance.record`.

    Args:
        record: the page's provenance record (the same one its sidecar holds).
        command: how the page was built (the command line).
        upstream: input path -> that file's own provenance sidecar (stage that made it).
        base: show input paths relative to this folder when below it.
    """
    upstream = upstream or {}
    inputs = []
    for item in record.get("inputs", []):
        path = str(item.get("path", ""))
        up = upstream.get(path)
        made_by = "–"
        if up:
            made_by = (f"{up.get('stage', '?')} (reconflab {up.get('version', '?')}, "
                       f"{up.get('created_utc', '?')})")
        inputs.append(InputView(_show_path(path, base), str(item.get("sha256", "")), made_by))
    params = tuple((str(k), json.dumps(v, sort_keys=True) if not isinstance(v, str) else v)
                   for k, v in sorted(record.get("parameters", {}).items()) if k != "command")
    return ProvenanceView(
        stage=str(record.get("stage", "")), version=str(record.get("version", "")),
        git_revision=record.get("git_revision"), created_utc=str(record.get("created_utc", "")),
        command=command, parameters=params, inputs=tuple(inputs),
    )


def _show_path(path: str | Path, base: Path | None) -> str:
    p = Path(path)
    if base is not None:
        try:
            return str(p.resolve().relative_to(base.resolve()))
        except ValueError:
            pass
    return str(p)


# --- jinja ------------------------------------------------------------------------------


def csv_uri(table: Table) -> str:
    """A ``data:text/csv`` URI holding the table as CSV (for a download link)."""
    return "data:text/csv;charset=utf-8," + quote(table.to_csv(), safe="")


def csv_href(table: Table, name: str) -> str:
    """The download link of ``table`` as the file ``name``: a relative link to that file
    beside the page while it renders inside :func:`pipeline.report.pagefiles.collecting`,
    else (a page rendered alone) a :func:`csv_uri`."""
    files = pagefiles.current()
    return csv_uri(table) if files is None else files.add(name, table.to_csv())


@functools.cache
def environment() -> jinja2.Environment:
    """The template environment: autoescape on for every template and string."""
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("pipeline.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=False,
        lstrip_blocks=False,
        keep_trailing_newline=True,
    )
    env.filters["csv_href"] = csv_href
    return env


def table_html(table: Table, csv_name: str, links: Mapping[int, str] | None = None,
               link_key: str = "run") -> str:
    """One table as the page shows it (used by the golden-file tests)."""
    macro = environment().get_template("macros.html").module.data_table
    return str(macro(table, csv_name, links=links, link_key=link_key))


# --- figures ------------------------------------------------------------------------------


def figure_view(fig: Any, fig_id: str, alt: str, caption: str, css: str = "",
                data: Table | None = None, data_name: str = "") -> FigureView:
    """Render a matplotlib figure to an embedded SVG view (ids salted by ``fig_id``), packed
    for the screen (:func:`pipeline.report.svgpack.pack`)."""
    svg = svgpack.pack(figures.svg_bytes(fig, fig_id))
    w, h = fig.get_size_inches()
    return FigureView(fig_id, figures.svg_data_uri(svg), alt, caption,
                      round(w * PX_PER_IN), round(h * PX_PER_IN), css, data, data_name)


def overlay_bodies(data: RunData) -> list[str]:
    """The modules of a compared run that get an overlay figure, in order."""
    comp = data.comparison
    return list((comp.bodies if comp is not None else ()) or data.run.bodies)


def overlay_figure(data: RunData, body: str, width: float = figures.FULL_WIDTH_IN,
                   reuse: bool = False, dpi: float = decimate.SCREEN_DPI) -> Any:
    """Figs. 5 and 6 for one module of a compared run (``reuse``, ``dpi``: see
    :func:`pipeline.report.figures.overlay_figure`; render it before the next one)."""
    # the figures read the comparison's document (time and frame alignment, window)
    comp = data.comparison.to_document() if data.comparison else {}
    src = str(data.files.get("comparison", "comparison.json"))
    aligned = figures.align_measured(data.measured, [body], comp, src)
    window = figures.compared_window(comp, data.sim["t"].to_numpy(float))
    return figures.overlay_figure(aligned, data.sim, body, window, width,
                                  title=f"Module {body}: measured and simulated",
                                  source=str(data.files.get("sim", "sim.parquet")),
                                  reuse=reuse, bands=data.bands, dpi=dpi)


def overlay_table(data: RunData, body: str, columns: int | None = None) -> Table:
    """The overlay's data: measured and simulated x, y, z (m) and roll, pitch, yaw (deg) of
    one module over the compared window, every sample (``columns``: only the envelope of
    that many columns, :func:`pipeline.report.figures.table_rows`)."""
    assert data.comparison is not None and data.sim is not None and data.measured is not None
    comp = data.comparison.to_document()
    src = str(data.files.get("comparison", "comparison.json"))
    aligned = figures.align_measured(data.measured, [body], comp, src)
    window = figures.compared_window(comp, data.sim["t"].to_numpy(float))
    channels = [f"{body}.{c}" for c in (*figures.POSITIONS, *figures.ANGLES)]
    return glance.series_table(f"overlay-{data.run.slug}-{body}",
                               f"Module {body}: measured and simulated",
                               glance.channel_series(aligned, data.sim, channels, window),
                               columns)


def overlay_figures(data: RunData, width: float = figures.FULL_WIDTH_IN) -> list[tuple[str, Any]]:
    """(body, Figure) of every module of a compared run (Figs. 5 and 6)."""
    return [(b, overlay_figure(data, b, width)) for b in overlay_bodies(data)]


def _call(job: Callable[[], Any]) -> Any:
    return job()


def thrust_curve_figure(fits: Mapping[str, Mapping[str, Any]],
                        width: float = figures.COLUMN_WIDTH_IN, source: str = "thrust_fit.json"
                        ) -> Any:
    """Fig. 7 for the given fits (label -> thrust_fit.json)."""
    return figures.thrust_figure(fits, width, source)


# --- run pages ----------------------------------------------------------------------------


def _facts(run: Run, campaign: Campaign) -> list[tuple[str, str]]:
    facts = [("Kind", run.kind), ("Campaign", campaign.name)]
    facts.append(("Raw files", ", ".join(_show_path(f, campaign.root) for f in run.files)))
    if run.bodies:
        facts.append(("Bodies", "; ".join(f"{b}: {t}" for b, t in run.bodies.items())))
    if run.scenario:
        facts.append(("Scenario", _show_path(run.scenario, campaign.root)))
    if run.kind != "thrust":
        facts.append(("Time source", run.time_source))
    if run.release_time_s is not None:
        facts.append(("Release time (manifest)", f"{run.release_time_s:g} s"))
    if run.onset_time_s is not None:
        facts.append(("Onset time (manifest)", f"{run.onset_time_s:g} s"))
    if run.pwm_topic:
        facts.append(("PWM topic", f"{run.pwm_topic} ({', '.join(run.pwm_channels)})"))
    if run.thrust_fits:
        facts.append(("Thrust fits", "; ".join(f"{k}: {v}" for k, v in run.thrust_fits.items())))
    if run.vehicle:
        facts.append(("Vehicle", run.vehicle))
    return facts


def failure_section(data: RunData) -> Section:
    """What failed, for a run whose last build failed."""
    st = data.failure
    assert st is not None
    what = ("was not built: an input of it failed" if st.outcome == "skipped"
            else "failed")
    return Section("failed", "Build failed", items=(st.error,), css="warnings",
                   text=f"The {st.stage} stage of this run {what} ({st.output}); the rest of "
                   "the campaign was built without it. Fix the file or manifest key named "
                   "below and run make again.")


def quality_sections(data: RunData) -> list[Section]:
    """A measurement run's page: the data quality per body, the lost intervals and each
    body's trajectory and attitude."""
    assert data.quality is not None and data.raw is not None and data.measured is not None
    src = str(data.files.get("quality", "quality.json"))
    tabs = [quality.body_table(data.quality, src)]
    lost = quality.intervals_table(data.quality, src)
    if lost is not None:
        tabs.append(lost)
    bodies = list(data.quality.get("bodies") or {})

    def view(body: str) -> FigureView:
        return figure_view(
            quality.trajectory_figure(data.raw, data.measured, body), f"fig-trajectory-{body}",
            f"Measured trajectory and attitude of {body}",
            f"Body {body}: positions (m) and ZYX Euler angles (deg, wrapped to ±180) over "
            "the run; light: every ingested sample, dark: the filtered signal.",
            data=quality.plotted_table(data.raw, data.measured, body, data.run.slug),
            data_name=f"{data.run.slug}-{body}-trajectory.csv")

    return [Section("quality", "Data quality", tuple(tabs),
                    text="What the tracking delivered before any model: the sample rate and "
                    "its jitter, what was lost, the gaps the filter bridged or split, and the "
                    "noise floor of the stillest stretch."),
            Section("trajectories", "Trajectories and attitudes",
                    figures=tuple(fork_map(view, bodies)))]


def run_sections(data: RunData) -> list[Section]:
    """The sections of a run page (tables and figures), from its processed outputs."""
    if data.failure is not None:
        return [failure_section(data)]
    if data.run.kind == "measurement":
        return quality_sections(data)
    if data.run.kind == "thrust":
        assert data.fit is not None
        src = str(data.files.get("fit", "thrust_fit.json"))
        label = str(data.fit.get("vehicle") or data.run.name)
        fig = thrust_curve_figure({label: data.fit}, figures.COLUMN_WIDTH_IN, src)
        view = figure_view(fig, "fig-thrust", f"Thrust against PWM for {label}",
                           "Plateau means with 95 % error bars, the fitted curve of eq. 34 "
                           "with its 95 % band, the 95 % prediction band of a new plateau "
                           "(dotted; with the rig's plateau-to-plateau variance), a held-out "
                           "level (open diamond) and the residuals (cf. Fig. 7).", "narrow",
                           data=thrust_tables.figure_table({label: data.fit}),
                           data_name=f"{data.run.slug}-thrust.csv")
        fit_tables = [tables.thrust_fit_table({data.run.name: data.fit}, {data.run.name: src}),
                      *(t for t in (thrust_tables.variance_table(data.fit),
                                    thrust_tables.holdout_table(data.fit)) if t is not None),
                      tables.plateau_table(data.fit, src)]
        extra = [t for t in (tables.alternatives_table(data.fit),
                             thrust_checks.levels_table(data.fit, src),
                             thrust_checks.outlier_table(data.fit)) if t is not None]
        notes = tuple(str(n) for n in data.fit.get("notes") or [] if isinstance(n, str))
        model = data.fit.get("model")
        checks = thrust_checks.check_items(data.fit)
        return [*([Section("checks", "Check before use", items=checks, css="warnings")]
                  if checks else []),
                Section("thrust", "Thrust characteristic", tuple(fit_tables), (view,),
                        text=f"Model: {model}" if isinstance(model, str) else "",
                        items=notes),
                Section("models", "Models, hysteresis and outliers", tuple(extra),
                        text=thrust_checks.updown_text(data.fit)
                        or ("" if extra else "The fit compared no other models."))]
    comp = data.comparison
    assert comp is not None  # load_run reads it for every motion run

    def view(body: str) -> FigureView:
        return figure_view(
            overlay_figure(data, body, reuse=True), f"fig-overlay-{body}",
            f"Measured and simulated trajectory of module {body}",
            f"Module {body}: positions (m) and Euler angles (deg, ZYX) of the measurement "
            "(solid, after the time and frame alignment) and the simulation (dashed); "
            "the small panels are the residuals, measured − simulated."
            + (" Shaded: the 5–95 % and 25–75 % prediction bands of the simulation under "
               "the campaign's parameter uncertainty (sensitivity page)."
               if data.bands is not None else ""),
            data=overlay_table(data, body),
            data_name=f"{data.run.slug}-{body}-overlay.csv")

    # one module per worker process (matplotlib draws under the GIL)
    views = fork_map(view, overlay_bodies(data))
    sections = []
    warnings = tables.warnings_of(comp)
    if warnings:
        sections.append(Section("warnings", "Warnings", items=tuple(warnings), css="warnings",
                                text="The comparison stage reported:"))
    sections += [
        Section("metrics", "Metrics", (tables.run_metrics_table(comp),)),
        Section("trajectories", "Trajectories (cf. Figs. 5 and 6)", figures=tuple(views)),
        Section("alignment", "Alignment applied", (tables.alignment_table(comp),),
                text="Simulation time 0 is the detected (or given) release or onset; the "
                "measured poses were mapped from the tracking frame into the model frame by "
                "the one rigid transform below, shared by all bodies of the run."),
    ]
    joints = tables.joint_table(comp)
    sections.append(Section("joints", "Joint integrity", (joints,) if joints else (),
                            text="" if joints else "The comparison reported no joint check."))
    decay = tables.free_decay_table(comp)
    if decay is not None:
        sections.append(Section("decay", "Free decay", (decay,)))
    sections.append(Section("channels", "Error per channel", (tables.channel_table(comp),)))
    loads = joint_loads_section(data)
    if loads is not None:
        sections.append(loads)
    return sections


def joint_loads_figure(data: RunData, width: float = figures.FULL_WIDTH_IN,
                       dpi: float = decimate.SCREEN_DPI) -> Any:
    """The joint loads of a motion run over its simulation (:func:`joint_loads.figure`)."""
    assert data.sim is not None
    return joint_loads.figure(data.sim, width, title=f"Run {data.run.name}: joint loads",
                              source=str(data.files.get("sim", "sim.parquet")), dpi=dpi)


def joint_loads_section(data: RunData) -> Section | None:
    """"Joint loads": the figure, the peaks per joint and the plotted series as CSV; None
    for a run whose simulation has no joints."""
    if data.sim is None or not joint_loads.joints_of(data.sim):
        return None
    src = str(data.files.get("sim", "sim.parquet"))
    view = figure_view(joint_loads_figure(data), "fig-joint-loads",
                       f"Simulated joint loads of run {data.run.name}", joint_loads.CAPTION,
                       data=joint_loads.plotted_table(data.sim, data.run.slug, src),
                       data_name=f"{data.run.slug}-joint-loads.csv")
    return Section("joint-loads", "Joint loads",
                   (joint_loads.peaks_table(joint_loads.peaks(data.sim, src), src),), (view,),
                   text="As the model gives them: the wrench each joint exerts on its module "
                   "A at the joint point, in A's body frame (B feels the opposite).")


def joint_broken(data: RunData) -> bool:
    """True when the comparison says a joint did not hold."""
    return data.comparison is not None and not data.comparison.joints_ok


def run_page(campaign: Campaign, data: RunData, prov: ProvenanceView,
             nav: RunNav | None = None) -> str:
    """The HTML page of one run."""
    nav = nav or RunNav()
    return environment().get_template("run.html").render(
        campaign=campaign, run=data.run, facts=_facts(data.run, campaign),
        sections=run_sections(data), prov=prov, stem=data.run.slug,
        index_href=nav.index_href, prev=nav.prev, next=nav.next,
        joint_broken=joint_broken(data),
    )


def run_nav(campaign: Campaign, run: Run) -> RunNav:
    """Index and previous/next links for a page in reports/<c>/runs/."""
    names = list(campaign.runs)
    i = names.index(run.name)
    prev = campaign.runs[names[i - 1]] if i > 0 else None
    nxt = campaign.runs[names[i + 1]] if i + 1 < len(names) else None
    return RunNav("../index.html",
                  Link(prev.name, f"{prev.slug}.html") if prev else None,
                  Link(nxt.name, f"{nxt.slug}.html") if nxt else None)


# --- campaign page ------------------------------------------------------------------------


def runs_table(cdata: CampaignData) -> Table:
    """What was run: kind, raw files, scenario or vehicle, MSE, joint check, notes."""
    cols = (Column("run", "Run", fmt="text"), Column("kind", "Kind", fmt="text"),
            Column("files", "Raw files", fmt="text"), Column("setup", "Scenario / vehicle",
                                                            fmt="text"),
            Column("mse", "Primary MSE"), Column("joint", "Joints held", fmt="text"),
            Column("notes", "Notes", fmt="text"))
    rows = []
    c = cdata.campaign
    for run in c.runs.values():
        mse, joint, notes = None, "", run.notes
        failure = cdata.failures.get(run.name)
        if failure is not None:
            joint = "–"
            notes = f"FAILED ({failure.stage}): {failure.error}" + (
                f" — {run.notes}" if run.notes else "")
        comp = cdata.comparisons.get(run.name)
        if comp is not None:
            mse = comp.mse.primary
            joint = ("yes" if comp.joints_ok else "NO") if comp.joint_integrity else "–"
        setup = run.vehicle or (_show_path(run.scenario, c.root) if run.scenario else "")
        rows.append((run.name, run.kind, ", ".join(f.name for f in run.files), setup, mse,
                     joint, notes))
    drop = set()
    if not any(r.kind in ("hydrostatic", "hydrodynamic") for r in c.runs.values()):
        drop |= {"mse", "joint"}
    if not any(row[3] for row in rows):  # no scenario, no vehicle (a thrust stand alone)
        drop.add("setup")
    if drop:
        keep = [i for i, col in enumerate(cols) if col.key not in drop]
        cols = tuple(cols[i] for i in keep)
        rows = [tuple(row[i] for i in keep) for row in rows]
    return Table("runs", "Runs of the campaign", cols, tuple(rows))


def vehicles_table(cdata: CampaignData) -> Table:
    cols = (Column("vehicle", "Vehicle", fmt="text"), Column("description", "Description",
                                                             fmt="text"),
            Column("params", "Parameter file", fmt="text"), Column("mass", "Mass", "kg"),
            Column("thrusters", "Thrusters", fmt="text"))
    rows = []
    for v in cdata.campaign.vehicles.values():
        ps = cdata.vehicles.get(v.name)
        if ps is None:  # its parameter file is missing or unreadable: say so, with why
            why = cdata.vehicle_errors.get(v.name, "missing or unreadable")
            rows.append((v.name, v.description, f"{_show_path(v.params, cdata.campaign.root)} "
                         f"(not used: {why})", None, "unknown"))
            continue
        thr = ", ".join(t.name for t in ps.params.thrusters)
        rows.append((v.name, v.description, _show_path(v.params, cdata.campaign.root),
                     ps.params.mass, thr or "none"))
    return Table("vehicles", "Vehicles (module types)", cols, tuple(rows))


def parameter_tables(cdata: CampaignData) -> list[Table]:
    """Module parameters per vehicle, then per scenario as simulated (Tables I and III)."""
    out = []
    if cdata.vehicles:
        out.append(tables.parameter_table(
            {n: s.params for n, s in cdata.vehicles.items()}, "params-vehicles",
            "Module parameters per vehicle"))
    kinds = {r.name: r.kind for r in cdata.campaign.runs.values()}
    for i, (path, (runs, sets)) in enumerate(cdata.scenarios.items()):
        run_kinds = sorted({kinds[r] for r in runs})
        ref = {"hydrostatic": " (cf. Table I)", "hydrodynamic": " (cf. Table III)"}
        label = "/".join(run_kinds)
        title = f"Parameters used for the {label} simulation{ref.get(label, '')}"
        cols = {f"{s.name} ({s.path.name})": s.params for s in sets}
        notes = [f"Scenario {_show_path(path, cdata.campaign.root)}, used by "
                 f"{len(runs)} run(s): {', '.join(runs)}."]
        fitted = sorted({f"{k} = {v}" for r in runs
                         for k, v in cdata.campaign.runs[r].thrust_fits.items()})
        if fitted:
            notes.append("Thruster K_L, K_Q as in the parameter files; the simulations used "
                         f"the fitted curves instead ({', '.join(fitted)}).")
        out.append(tables.parameter_table(cols, f"params-scenario-{i + 1}", title,
                                          notes=tuple(notes)))
    return out


def design_loads_table(cdata: CampaignData) -> Table | None:
    """Peak joint loads per scenario and the run that sets each; None without joints."""
    c = cdata.campaign
    peaks = {r: p for r, p in cdata.joint_peaks.items() if p}
    if not peaks:
        return None
    scen = {r: _show_path(c.runs[r].scenario, c.root) if c.runs[r].scenario else "–"
            for r in peaks}
    return joint_loads.design_table(joint_loads.design_loads(peaks, scen))


def campaign_tables(cdata: CampaignData) -> dict[str, Table | None]:
    """Every table of the campaign page, by role."""
    entries = tables.mse_entries(cdata.comparisons)
    has_mse = bool((cdata.summary.get("mse_table") or {}).get("runs"))
    mse = tables.mse_table(cdata.summary, entries, str(cdata.summary_path),
                           order=list(cdata.campaign.runs)) if has_mse else None
    hd = cdata.summary.get("mse_table_hydrodynamic")
    mse_hd = None
    if isinstance(hd, Mapping) and hd.get("runs"):
        mse_hd = tables.mse_table(
            cdata.summary, entries, str(cdata.summary_path), order=list(cdata.campaign.runs),
            key="mse_table_hydrodynamic", paper=False, table_id="mse_hydrodynamic",
            title="Mean square error of the thrust steps (cf. Fig. 6)")
    thrust = tables.thrust_fit_table(cdata.fits, cdata.where) if cdata.fits else None
    return {"runs": runs_table(cdata), "vehicles": vehicles_table(cdata), "mse": mse,
            "quality": quality.campaign_table(cdata.qualities),
            "joint_loads": design_loads_table(cdata),
            "mse_wide": tables.mse_table_wide(mse) if mse else None,
            "mse_hydrodynamic": mse_hd, "thrust": thrust}


def vehicle_fits(cdata: CampaignData) -> dict[str, Mapping[str, Any]]:
    """Legend label (vehicle, or vehicle: run when a vehicle has several) -> fit."""
    by_vehicle: dict[str, list[str]] = {}
    for run, doc in cdata.fits.items():
        by_vehicle.setdefault(str(doc.get("vehicle") or run), []).append(run)
    out = {}
    for vehicle, runs in by_vehicle.items():
        for run in runs:
            out[vehicle if len(runs) == 1 else f"{vehicle}: {run}"] = cdata.fits[run]
    return out


@dataclass(frozen=True)
class Glance:
    """The campaign page's opening figures: one small multiple per compared run (linked to
    its page), the primary-MSE charts and the free-decay chart."""

    runs: tuple[tuple[FigureView, str], ...] = ()
    charts: tuple[FigureView, ...] = ()


def glance_view(data: RunData) -> FigureView:
    """The small multiple of one compared run (:func:`pipeline.report.glance.small_multiple`)."""
    assert data.comparison is not None and data.sim is not None and data.measured is not None
    comp = data.comparison.to_document()
    src = str(data.files.get("comparison", "comparison.json"))
    aligned = figures.align_measured(data.measured, list(data.comparison.bodies), comp, src)
    window = figures.compared_window(comp, data.sim["t"].to_numpy(float))
    series = glance.primary_series(aligned, data.sim, data.comparison, window)
    ident = None
    if data.identified_sim is not None:  # drawn against the same measurement
        ident = glance.primary_series(aligned, data.identified_sim, data.comparison, window)
    name, kind = data.run.name, data.run.kind
    what = ("path seen from above, x against y (m)" if kind == "hydrodynamic"
            else "decaying Euler angle of each module against time (deg)")
    mse = (f"{format_value(data.comparison.mse.primary, Column('m', 'm'))} "
           f"{pretty_unit(data.comparison.mse.primary_unit)}")
    return figure_view(glance.small_multiple(name, kind, series, data.bands, ident),
                       f"fig-glance-{data.run.slug}",
                       f"Run {name} ({kind}), {what}: measured (solid) and simulated "
                       f"(dashed); primary MSE {mse}",
                       f"{kind.capitalize()}: {what}. Primary MSE {mse}.", "small",
                       data=glance.small_multiple_table(name, series, ident),
                       data_name=f"{data.run.slug}-glance.csv")


def glance_charts(cdata: CampaignData) -> list[FigureView]:
    """The MSE charts (free decays beside the paper's Table II; thrust steps) and the
    free-decay chart."""
    out = []
    for kind, what in (("hydrostatic", "free decays"), ("hydrodynamic", "thrust steps")):
        chart = glance.mse_chart(cdata.comparisons, PAPER_TABLE_II, kind)
        if chart is not None:
            fig, table = chart
            beside = (" beside the paper's Table II values (hatched grey)"
                      if kind == "hydrostatic" else "")
            out.append(figure_view(fig, f"fig-glance-mse-{kind}",
                                   f"Bar chart of the primary MSE of the {what}",
                                   f"Primary MSE of each of the {what}{beside}.", "chart",
                                   data=table, data_name=f"glance-mse-{kind}.csv"))
    decay = glance.decay_chart(cdata.comparisons)
    if decay is not None:
        fig, table = decay
        out.append(figure_view(fig, "fig-glance-decay",
                               "Dot chart of free-decay period and log decrement",
                               "Free-decay period (s) and logarithmic decrement of each "
                               "decaying channel: measured (filled) against simulated (open).",
                               "chart", data=table, data_name="glance-decay.csv"))
    return out


def campaign_glance(cdata: CampaignData, runs: Sequence[RunData]) -> Glance:
    """The opening figures, each built in a worker process of its own."""
    compared = [r for r in runs if r.comparison is not None and r.sim is not None]
    views = fork_map(_call, [*(functools.partial(glance_view, r) for r in compared),
                             functools.partial(glance_charts, cdata)])
    return Glance(tuple((v, f"runs/{r.run.slug}.html") for v, r in
                        zip(views[:-1], compared, strict=True)), tuple(views[-1]))


def sensitivity_href(cdata: CampaignData) -> str | None:
    """The sensitivity page's link, when the sweep ran (its page says so when it failed)."""
    doc = cdata.summary_path.parent / "uncertainty" / "uncertainty.json"
    ran = doc.exists() or "uncertainty" in cdata.stage_failures
    return "sensitivity.html" if cdata.campaign.uncertainty is not None and ran else None


def campaign_page(cdata: CampaignData, prov: ProvenanceView,
                  paper_href: str | None = "paper/MANIFEST.json",
                  run_data: Sequence[RunData] = (),
                  identify_href: str | None = None) -> str:
    """The campaign index page (``run_data``: the compared runs' data, for the opening
    small multiples; ``identify_href``: the identification page, if any)."""
    c = cdata.campaign
    t = campaign_tables(cdata)
    runs = list(c.runs.values())
    run_links = {i: f"runs/{r.slug}.html" for i, r in enumerate(runs)}
    thrust_links = {}
    if t["thrust"] is not None:
        slug = {r.name: r.slug for r in runs}
        for i, name in enumerate(t["thrust"].column("run")):
            if name in slug:
                thrust_links[i] = f"runs/{slug[name]}.html"
    joint_links = {}
    if t["joint_loads"] is not None:
        slug = {r.name: r.slug for r in runs}
        joint_links = {i: f"runs/{slug[n]}.html#s-joint-loads"
                       for i, n in enumerate(t["joint_loads"].column("run_F")) if n in slug}
    thrust_figures = []
    if cdata.fits:
        fig = thrust_curve_figure(vehicle_fits(cdata), figures.COLUMN_WIDTH_IN)
        per = thrust_tables.fits_per(cdata.fits)  # vehicle, or run on a thrust stand alone
        thrust_figures.append(figure_view(
            fig, "fig-thrust", f"Thrust against PWM for every {per}",
            f"Thrust characteristic per {per}: plateau means with 95 % error bars, fitted "
            "curves of eq. 34 with their 95 % bands, residuals (cf. Fig. 7).", "narrow",
            data=thrust_tables.figure_table(vehicle_fits(cdata)),
            data_name=f"{c.root.name}-thrust.csv"))
    kinds: dict[str, int] = {}
    for r in runs:
        kinds[r.kind] = kinds.get(r.kind, 0) + 1
    counts = ", ".join(f"{n} {k}" for k, n in kinds.items())
    return environment().get_template("campaign.html").render(
        campaign=c, prov=prov, stem=c.root.name, manifest_path=_show_path(c.manifest, Path.cwd()),
        counts=counts, runs_table=t["runs"], run_links=run_links,
        vehicles_table=t["vehicles"], mse_table=t["mse"], mse_wide=t["mse_wide"],
        mse_hydrodynamic=t["mse_hydrodynamic"],
        joint_loads_table=t["joint_loads"], joint_links=joint_links,
        thrust_table=t["thrust"], thrust_links=thrust_links, thrust_figures=thrust_figures,
        parameter_tables=parameter_tables(cdata),
        quality_table=t["quality"],
        glance=campaign_glance(cdata, run_data),
        sensitivity_href=sensitivity_href(cdata),
        modelled=any(r.kind in ("hydrostatic", "hydrodynamic") for r in runs),
        failures=[*((n, st, f"runs/{c.runs[n].slug}.html")
                    for n, st in cdata.failures.items()),
                  *((f"the campaign's {stage}", st, None)
                    for stage, st in cdata.stage_failures.items())],
        run_pages=[Link(r.name, f"runs/{r.slug}.html", r.kind) for r in runs],
        paper_href=paper_href, identify_href=identify_href,
    )


# --- paper exports ------------------------------------------------------------------------


@dataclass(frozen=True)
class Export:
    """One file of the paper exports."""

    name: str
    data: bytes
    kind: str
    description: str
    inputs: tuple[str, ...] = ()
    size_in: tuple[float, float] | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.data).hexdigest()


def paper_tables(cdata: CampaignData) -> list[Export]:
    """The booktabs tables (laid out by :mod:`pipeline.report.paper_tables` for a 3.5 in
    column or the 7.16 in text width) and the CSV of each table."""
    t = campaign_tables(cdata)
    params = parameter_tables(cdata)
    tex = {e.name: e for e in paper_tables_tex.exports(t, params)}
    out: list[Export] = []

    def add(name: str, text: str, desc: str) -> None:
        out.append(Export(name, text.encode("utf-8"), "table", desc,
                          tuple(str(p) for p in cdata.files)))

    def add_tex(name: str) -> None:
        add(name, tex[name].text, tex[name].description)

    if t["mse"] is not None:
        add_tex("table_mse.tex")
        add_tex("table_mse_runs.tex")
        add("table_mse.csv", t["mse"].to_csv(), "MSE table as CSV")
    if t["mse_hydrodynamic"] is not None:
        add_tex("table_mse_hydrodynamic.tex")
        add("table_mse_hydrodynamic.csv", t["mse_hydrodynamic"].to_csv(),
            "MSE of the thrust steps as CSV")
    if t["thrust"] is not None:
        add_tex("table_thrust.tex")
        add_tex("table_thrust_full.tex")
        add("table_thrust.csv", t["thrust"].to_csv(), "Thrust fits as CSV")
    if t["joint_loads"] is not None:
        add_tex("table_joint_loads.tex")
        add("table_joint_loads.csv", t["joint_loads"].to_csv(),
            "Peak joint loads per scenario with the runs and times setting them, as CSV")
    for table in params:
        add_tex(f"table_{table.id}.tex")
        add(f"table_{table.id}.csv", table.to_csv(), f"{table.title} as CSV")
    # --- identify: the identified parameters, when the campaign has an identification
    ident = identified.identification_path(cdata.summary_path.parent)
    if ident.exists():
        doc = identified.read(ident)
        table = identified.parameter_table(doc)
        out.append(Export("table_identified.tex", paper_identified.identified(doc).encode(
            "utf-8"), "table", "Identified parameters with their sd, one column; held, "
            "conditional, not-adequate, bound and prior marks as notes", (str(ident),)))
        out.append(Export("table_identified.csv", table.to_csv().encode("utf-8"), "table",
                          "Identified parameters as CSV", (str(ident),)))
    # --- uncertainty: the Sobol' indices and the MSE distributions, when there is a sweep
    unc = cdata.summary_path.parent / "uncertainty" / "uncertainty.json"
    if cdata.campaign.uncertainty is not None and unc.exists():
        doc = json.loads(unc.read_text(encoding="utf-8"))
        for table, what in ((sensitivity.indices_table(doc), "Sobol' indices with 95 % "
                             "bootstrap intervals per run and output"),
                            (sensitivity.summary_table(doc), "MSE under the parameter "
                             "uncertainty beside the nominal MSE, per run")):
            out.append(Export(f"table_{table.id}.tex", latex.booktabs(
                table, f"tab:{table.id}", wide=True).encode("utf-8"), "table", what,
                (str(unc),)))
            out.append(Export(f"table_{table.id}.csv", table.to_csv().encode("utf-8"),
                              "table", f"{what}, as CSV", (str(unc),)))
    return out


def paper_figures(cdata: CampaignData, runs: Sequence[RunData],
                  workers: int | None = None) -> list[Export]:
    """Vector figures (PDF and SVG): thrust curves at column width, overlays at full width.

    Each figure is built and rendered in a worker process of its own
    (:func:`pipeline.report.workers.fork_map`, ``workers`` of them, default the usable
    cores); the exports come back in the same order.
    """

    def exports(stem: str, fig: Any, desc: str, inputs: Sequence[str]) -> list[Export]:
        size = tuple(float(x) for x in fig.get_size_inches())
        pdf, svg = figures.pdf_and_svg_bytes(fig, stem)  # one draw for both
        return [Export(f"{stem}.pdf", pdf, "figure", desc, tuple(inputs), size),
                Export(f"{stem}.svg", svg, "figure", desc, tuple(inputs), size)]

    def overlay(data: RunData, body: str) -> list[Export]:
        # rendered at once, so the worker's one overlay figure is refilled (reuse)
        fig = overlay_figure(data, body, figures.FULL_WIDTH_IN, reuse=True,
                             dpi=decimate.PRINT_DPI)
        stem = f"fig_overlay_{data.run.slug}_{body}"
        desc = f"Run {data.run.name}: module {body}, measured and simulated (cf. Figs. 5, 6)"
        inputs = [str(p) for p in data.files.values()]
        figs = exports(stem, fig, desc, inputs)
        csv = overlay_table(data, body, figures.PRINT_TABLE_COLUMNS).to_csv().encode("utf-8")
        return [*figs, Export(f"{stem}.csv", csv, "figure data",
                              f"{desc}: the plotted series as CSV", tuple(inputs))]

    jobs: list[Callable[[], list[Export]]] = []
    if cdata.fits:
        def thrust() -> list[Export]:
            inputs = [cdata.where[r] for r in cdata.fits]
            desc = (f"Thrust characteristic per {thrust_tables.fits_per(cdata.fits)} "
                    "(cf. Fig. 7), column width")
            figs = exports("fig_thrust", thrust_curve_figure(vehicle_fits(cdata),
                                                             figures.COLUMN_WIDTH_IN),
                           desc, inputs)
            csv = thrust_tables.figure_table(vehicle_fits(cdata)).to_csv().encode("utf-8")
            return [*figs, Export("fig_thrust.csv", csv, "figure data",
                                  f"{desc}: the plotted points and curves as CSV",
                                  tuple(inputs))]

        jobs.append(thrust)
    for data in runs:
        if data.run.kind == "thrust":
            continue
        for body in overlay_bodies(data):
            jobs.append(functools.partial(overlay, data, body))
    largest = joint_loads.largest_run(cdata.joint_peaks)
    for data in runs:
        if data.run.name == largest:
            jobs.append(functools.partial(joint_loads_exports, data, exports))
    return [e for group in fork_map(_call, jobs, workers) for e in group]


def joint_loads_exports(data: RunData, exports: Callable[..., list[Export]]) -> list[Export]:
    """fig_joint_loads.{pdf,svg} of a run (full width) and the plotted data beside them as
    fig_joint_loads.csv (s, N, N m)."""
    desc = (f"Joint loads of run {data.run.name} (largest peak |F| of the campaign), "
            "N and N m")
    sim = str(data.files.get("sim", "sim.parquet"))
    figs = exports("fig_joint_loads", joint_loads_figure(data, figures.FULL_WIDTH_IN,
                                                         decimate.PRINT_DPI), desc, [sim])
    assert data.sim is not None
    csv = joint_loads.plotted_table(data.sim, data.run.slug, sim,
                                    figures.PRINT_TABLE_COLUMNS).to_csv()
    return [*figs, Export("fig_joint_loads.csv", csv.encode("utf-8"), "figure data",
                          f"{desc}: the plotted series as CSV", (sim,))]


def paper_manifest(cdata: CampaignData, exports: Sequence[Export]) -> dict[str, Any]:
    """MANIFEST.json: every exported file with its SHA-256, size and what it is."""
    return {
        "campaign": cdata.campaign.name,
        "column_width_in": figures.COLUMN_WIDTH_IN,
        "full_width_in": figures.FULL_WIDTH_IN,
        "latex_packages": ["booktabs", "siunitx"],
        "files": [{"name": e.name, "kind": e.kind, "description": e.description,
                   "sha256": e.sha256, "bytes": len(e.data),
                   **({"size_in": list(e.size_in)} if e.size_in else {})}
                  for e in exports],
    }


def relative_href(target: Path, page: Path) -> str:
    """A relative link from ``page`` to ``target`` (both file paths)."""
    return Path(os.path.relpath(target, page.parent)).as_posix()
