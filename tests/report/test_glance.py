"""The campaign page's small multiples: what they draw is what their CSV holds."""

from __future__ import annotations

import numpy as np

from pipeline.report import glance


def _series(offset: float = 0.0) -> dict:
    t = np.linspace(0, 10, 500)
    return {"A.roll": (t, 40 * np.cos(t) + offset, t, 40 * np.cos(t) * 0.9 + offset)}


def test_identified_simulation_is_drawn_and_in_the_csv():
    series, ident = _series(), _series(1.0)
    fig = glance.small_multiple("r", "hydrostatic", series, identified=ident)
    styles = sorted(line.get_linestyle() for line in fig.axes[0].get_lines())
    assert styles == ["-", "--", ":"]  # measured, simulated, identified
    table = glance.small_multiple_table("r", series, ident)
    sources = {row[1] for row in table.rows}
    assert sources == {"measured", "simulated", "identified"}
    drawn = [r[3] for r in table.rows if r[1] == "identified"]
    assert max(drawn) == max(ident["A.roll"][3])  # the envelope keeps the extremes


def test_without_identification_there_is_no_third_line():
    fig = glance.small_multiple("r", "hydrostatic", _series())
    assert len(fig.axes[0].get_lines()) == 2
    assert {r[1] for r in glance.small_multiple_table("r", _series()).rows} == {
        "measured", "simulated"}
