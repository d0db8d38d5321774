"""A motion run's page (hydrostatic, hydrodynamic): the measured and simulated overlays
(Figs. 5 and 6), the alignment, the joint check, the errors per channel and the joint loads.
"""

from __future__ import annotations

from typing import Any

from pipeline.report import decimate, figures, glance, joint_loads, tables
from pipeline.report.inputs import RunData
from pipeline.report.tables import Table
from pipeline.report.views import FigureView, Section, figure_view
from pipeline.report.workers import fork_map


def overlay_bodies(data: RunData) -> list[str]:
    """The modules of a compared run that get an overlay figure, in order."""
    comp = data.comparison
    return list((comp.bodies if comp is not None else ()) or data.run.bodies)


def overlay_figure(data: RunData, body: str, width: float = figures.FULL_WIDTH_IN,
                   reuse: bool = False, dpi: float = decimate.SCREEN_DPI) -> Any:
    """Figs. 5 and 6 for one module of a compared run (``reuse``, ``dpi``: see
    :func:`pipeline.report.figures.overlay_figure`; render it before the next one)."""
    assert data.measured is not None and data.sim is not None  # a compared run read both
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


def motion_sections(data: RunData) -> list[Section]:
    """The sections of a compared (motion) run's page."""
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

