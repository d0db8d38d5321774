"""The paper exports: booktabs tables with their CSVs, vector figures (PDF and SVG) at
column or full width with the plotted data, and the MANIFEST.json listing them."""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from pipeline.core.stages import THRUST
from pipeline.report import (
    decimate,
    figures,
    identified,
    joint_loads,
    latex,
    paper_identified,
    sensitivity,
    thrust_tables,
)
from pipeline.report import paper_tables as paper_tables_tex
from pipeline.report.campaign_page import campaign_tables, parameter_tables, vehicle_fits
from pipeline.report.inputs import CampaignData, RunData
from pipeline.report.motion_page import (
    joint_loads_figure,
    overlay_bodies,
    overlay_figure,
    overlay_table,
)
from pipeline.report.thrust_page import thrust_curve_figure
from pipeline.report.views import call
from pipeline.report.workers import fork_map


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
        w_in, h_in = fig.get_size_inches()
        size = (float(w_in), float(h_in))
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
        if data.run.kind == THRUST:
            continue
        for body in overlay_bodies(data):
            jobs.append(functools.partial(overlay, data, body))
    largest = joint_loads.largest_run(cdata.joint_peaks)
    for data in runs:
        if data.run.name == largest:
            jobs.append(functools.partial(joint_loads_exports, data, exports))
    return [e for group in fork_map(call, jobs, workers) for e in group]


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

