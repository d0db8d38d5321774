"""The campaign's index page: the runs, vehicles, MSE tables beside the paper's Table II,
data quality, joint loads, thrust fits and parameters, opened by the glance figures."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.compare.paper import PAPER_TABLE_II
from pipeline.core.stages import HYDRODYNAMIC, HYDROSTATIC, MOTION_KINDS
from pipeline.report import figures, glance, joint_loads, quality, tables, thrust_tables
from pipeline.report.inputs import CampaignData, RunData
from pipeline.report.table import format_value, pretty_unit
from pipeline.report.tables import Column, Table
from pipeline.report.thrust_page import thrust_curve_figure
from pipeline.report.views import (
    FigureView,
    Link,
    ProvenanceView,
    call,
    environment,
    figure_view,
    show_path,
)
from pipeline.report.workers import fork_map


def runs_table(cdata: CampaignData) -> Table:
    """What was run: kind, raw files, scenario or vehicle, MSE, joint check, notes."""
    cols: tuple[Column, ...] = (
        Column("run", "Run", fmt="text"), Column("kind", "Kind", fmt="text"),
        Column("files", "Raw files", fmt="text"),
        Column("setup", "Scenario / vehicle", fmt="text"),
        Column("mse", "Primary MSE"), Column("joint", "Joints held", fmt="text"),
        Column("notes", "Notes", fmt="text"))
    rows: list[tuple[str | float | None, ...]] = []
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
        setup = run.vehicle or (show_path(run.scenario, c.root) if run.scenario else "")
        rows.append((run.name, run.kind, ", ".join(f.name for f in run.files), setup, mse,
                     joint, notes))
    drop = set()
    if not any(r.kind in MOTION_KINDS for r in c.runs.values()):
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
    rows: list[tuple[str, str, str, float | None, str]] = []
    for v in cdata.campaign.vehicles.values():
        ps = cdata.vehicles.get(v.name)
        if ps is None:  # its parameter file is missing or unreadable: say so, with why
            why = cdata.vehicle_errors.get(v.name, "missing or unreadable")
            rows.append((v.name, v.description, f"{show_path(v.params, cdata.campaign.root)} "
                         f"(not used: {why})", None, "unknown"))
            continue
        thr = ", ".join(t.name for t in ps.params.thrusters)
        rows.append((v.name, v.description, show_path(v.params, cdata.campaign.root),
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
        ref = {HYDROSTATIC: " (cf. Table I)", HYDRODYNAMIC: " (cf. Table III)"}
        label = "/".join(run_kinds)
        title = f"Parameters used for the {label} simulation{ref.get(label, '')}"
        cols = {f"{s.name} ({s.path.name})": s.params for s in sets}
        notes = [f"Scenario {show_path(path, cdata.campaign.root)}, used by "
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
    scen = {r: show_path(s, c.root) if (s := c.runs[r].scenario) else "–" for r in peaks}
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
    what = ("path seen from above, x against y (m)" if kind == HYDRODYNAMIC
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
                      if kind == HYDROSTATIC else "")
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
    jobs: list[Callable[[], FigureView | list[FigureView]]] = [
        *(functools.partial(glance_view, r) for r in compared),
        functools.partial(glance_charts, cdata)]
    views = fork_map(call, jobs)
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
        campaign=c, prov=prov, stem=c.root.name, manifest_path=show_path(c.manifest, Path.cwd()),
        counts=counts, runs_table=t["runs"], run_links=run_links,
        vehicles_table=t["vehicles"], mse_table=t["mse"], mse_wide=t["mse_wide"],
        mse_hydrodynamic=t["mse_hydrodynamic"],
        joint_loads_table=t["joint_loads"], joint_links=joint_links,
        thrust_table=t["thrust"], thrust_links=thrust_links, thrust_figures=thrust_figures,
        parameter_tables=parameter_tables(cdata),
        quality_table=t["quality"],
        glance=campaign_glance(cdata, run_data),
        sensitivity_href=sensitivity_href(cdata),
        modelled=any(r.kind in MOTION_KINDS for r in runs),
        failures=[*((n, st, f"runs/{c.runs[n].slug}.html")
                    for n, st in cdata.failures.items()),
                  *((f"the campaign's {stage}", st, None)
                    for stage, st in cdata.stage_failures.items())],
        run_pages=[Link(r.name, f"runs/{r.slug}.html", r.kind) for r in runs],
        paper_href=paper_href, identify_href=identify_href,
    )

