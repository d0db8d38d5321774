"""A measurement run's page: the data quality per body, the lost intervals and each body's
trajectory and attitude."""

from __future__ import annotations

from pipeline.report import quality
from pipeline.report.inputs import RunData
from pipeline.report.views import FigureView, Section, figure_view
from pipeline.report.workers import fork_map


def quality_sections(data: RunData) -> list[Section]:
    """A measurement run's page: the data quality per body, the lost intervals and each
    body's trajectory and attitude."""
    raw, measured = data.raw, data.measured
    assert data.quality is not None and raw is not None and measured is not None
    src = str(data.files.get("quality", "quality.json"))
    tabs = [quality.body_table(data.quality, src)]
    lost = quality.intervals_table(data.quality, src)
    if lost is not None:
        tabs.append(lost)
    bodies = list(data.quality.get("bodies") or {})

    def view(body: str) -> FigureView:
        return figure_view(
            quality.trajectory_figure(raw, measured, body), f"fig-trajectory-{body}",
            f"Measured trajectory and attitude of {body}",
            f"Body {body}: positions (m) and ZYX Euler angles (deg, wrapped to ±180) over "
            "the run; light: every ingested sample, dark: the filtered signal.",
            data=quality.plotted_table(raw, measured, body, data.run.slug),
            data_name=f"{data.run.slug}-{body}-trajectory.csv")

    return [Section("quality", "Data quality", tuple(tabs),
                    text="What the tracking delivered before any model: the sample rate and "
                    "its jitter, what was lost, the gaps the filter bridged or split, and the "
                    "noise floor of the stillest stretch."),
            Section("trajectories", "Trajectories and attitudes",
                    figures=tuple(fork_map(view, bodies)))]

