"""Joint loads in the report: peaks and their times from a hand-made table, the labweek
fixture's rod at rest against B BG sin 45 deg, the run-page section, the campaign's design
loads and the paper exports."""

from __future__ import annotations

import csv
import io
import json
import math
import re
from urllib.parse import unquote

import numpy as np
import pandas as pd
import pytest

import model
from pipeline.core.manifest import load_campaign
from pipeline.report import joint_loads, latex
from pipeline.report.campaign_page import campaign_tables
from pipeline.report.inputs import load_campaign_data, load_run


def _hand_table() -> pd.DataFrame:
    """Two joints at 10 Hz over 2 s with loads placed by hand: j1 has |F| = 5 N (3-4-0) at
    t = 0.7 s and |M| = 13 N m (0, 5, -12) at t = 1.9 s, 1 N / 1 N m elsewhere; j2 a
    force ramp fz = -t (peak 2 N at t = 2 s) and no moment."""
    t = np.arange(21) / 10.0
    one = np.ones_like(t)
    z = np.zeros_like(t)
    cols = {"t": t, "j1.fx": one.copy(), "j1.fy": z.copy(), "j1.fz": z.copy(),
            "j1.mx": z.copy(), "j1.my": one.copy(), "j1.mz": z.copy(),
            "j2.fx": z, "j2.fy": z, "j2.fz": -t, "j2.mx": z, "j2.my": z, "j2.mz": z,
            "A.x": z}
    cols["j1.fx"][7], cols["j1.fy"][7] = 3.0, 4.0
    cols["j1.my"][19], cols["j1.mz"][19] = 5.0, -12.0
    return pd.DataFrame(cols)


def test_peaks_and_times_of_a_hand_made_table():
    sim = _hand_table()
    assert joint_loads.joints_of(sim) == ["j1", "j2"]
    p1, p2 = joint_loads.peaks(sim)
    assert (p1.joint, p1.force_n, p1.force_t_s, p1.moment_nm, p1.moment_t_s) == (
        "j1", 5.0, 0.7, 13.0, 1.9)
    assert (p2.joint, p2.force_n, p2.force_t_s, p2.moment_nm, p2.moment_t_s) == (
        "j2", 2.0, 2.0, 0.0, 0.0)
    s = joint_loads.series(sim, "j1")
    assert list(s.columns) == list(joint_loads.SERIES)
    assert s["F"].iat[7] == 5.0 and s["M"].iat[19] == 13.0
    table = joint_loads.peaks_table([p1, p2])
    assert table.column("peak_M") == [13.0, 0.0]
    assert "Peak |F| (N)" in table.to_csv().splitlines()[0]


def test_design_loads_keep_the_run_that_sets_each_peak():
    a = [joint_loads.Peak("rod", 5.0, 1.0, 2.0, 3.0)]
    b = [joint_loads.Peak("rod", 4.0, 0.5, 7.0, 0.25)]
    c = [joint_loads.Peak("rod", 9.0, 2.0, 1.0, 1.0)]
    loads = joint_loads.design_loads({"a": a, "b": b, "c": c},
                                     {"a": "s1", "b": "s1", "c": "s2"})
    assert [(d.scenario, d.joint, d.force, d.moment) for d in loads] == [
        ("s1", "rod", (5.0, "a", 1.0), (7.0, "b", 0.25)),
        ("s2", "rod", (9.0, "c", 2.0), (1.0, "c", 1.0))]
    assert joint_loads.largest_run({"a": a, "b": b, "c": c}) == "c"
    text = latex.booktabs(joint_loads.design_table(loads), columns=("scenario", "joint",
                                                                    "peak_F", "peak_M"))
    assert "\\toprule" in text and "\\begin{table}" in text


def test_figure_has_two_panels_with_units_and_keeps_every_peak():
    t = np.arange(20001) / 1000.0
    sim = pd.DataFrame({"t": t, **{f"rod.{c}": np.sin(t * (k + 1)) for k, c in
                                   enumerate(joint_loads.LOADS)}})
    sim.loc[12345, "rod.fx"] = 50.0
    fig = joint_loads.figure(sim)
    force, moment = fig.axes
    assert force.get_ylabel() == "force (N)" and moment.get_ylabel() == "moment (N m)"
    assert moment.get_xlabel() == "t (s)"
    fx = force.get_lines()[0]
    assert len(fx.get_xdata()) < 2000 and max(fx.get_ydata()) == 50.0
    data = joint_loads.plotted_table(sim, "r")             # the page's CSV: every sample
    assert len(data.rows) == len(sim) and max(data.column("fx")) == 50.0
    paper = joint_loads.plotted_table(sim, "r", columns=600)   # the paper's: its envelope
    assert len(paper.rows) < len(sim) and max(paper.column("fx")) == 50.0


def test_fixture_rod_moment_at_rest_is_b_bg_sin45(labweek):
    """hydrostatic_1 rests in its equilibrium: the rod holds A against its restoring couple,
    |M| = B BG sin 45 deg (tests/model/test_hydrostatic.py), and carries no force."""
    c = load_campaign(labweek.manifest)
    run = c.runs["hydrostatic_1"]
    a = model.load_scenario(run.scenario).modules["A"]
    expected = a.buoyancy * -a.r_b[2] * math.sin(math.radians(45.0))
    data = load_run(c, run, labweek.processed)
    s = joint_loads.series(data.sim, "rod")
    assert np.allclose(s["M"], expected, rtol=0.01)
    (peak,) = joint_loads.peaks(data.sim)
    assert abs(peak.moment_nm / expected - 1) < 0.01
    assert peak.force_n < 1e-6


@pytest.fixture(scope="module")
def cdata(labweek):
    return load_campaign_data(load_campaign(labweek.manifest), labweek.processed)


def test_design_loads_of_the_fixture(cdata):
    table = campaign_tables(cdata)["joint_loads"]
    assert table is not None and table.title.startswith("Peak joint loads per scenario")
    rows = {r[0]: r for r in table.rows}
    assert set(rows) == {"scenarios/hydrostatic.toml", "scenarios/hydrodynamic.toml"}
    peaks = cdata.joint_peaks
    hs = rows["scenarios/hydrostatic.toml"]
    best = max(("hydrostatic_1", "hydrostatic_2", "<script>alert(1)</script>"),
               key=lambda r: peaks[r][0].moment_nm)
    assert hs[6] == best and hs[5] == peaks[best][0].moment_nm
    assert hs[3] in peaks and hs[2] == peaks[hs[3]][0].force_n


def test_run_page_has_the_section_table_and_csv(built):
    page = (built / "runs" / "hydrostatic_2.html").read_text(encoding="utf-8")
    assert '<h2 id="s-joint-loads">Joint loads</h2>' in page
    assert 'data-table="joint-peaks"' in page and 'id="fig-joint-loads"' in page
    m = re.search(r'download="hydrostatic_2-joint-loads.csv" href="([^"]+)"', page)
    assert m, "no CSV of the plotted joint loads"
    assert m.group(1) == "csv/hydrostatic_2/hydrostatic_2-joint-loads.csv"   # beside the page
    text = (built / "runs" / unquote(m.group(1))).read_text(encoding="utf-8")
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == ["Joint", "t (s)", "fx (N)", "fy (N)", "fz (N)", "|F| (N)", "mx (N m)",
                       "my (N m)", "mz (N m)", "|M| (N m)"]
    assert {r[0] for r in rows[1:]} == {"rod"}
    thrust = (built / "runs" / "thrust_standard.html").read_text(encoding="utf-8")
    assert "s-joint-loads" not in thrust


def test_campaign_page_and_paper_exports(built):
    index = (built / "index.html").read_text(encoding="utf-8")
    assert 'data-table="joint-design-loads"' in index
    assert "Peak joint loads per scenario (design loads)" in index
    manifest = json.loads((built / "paper" / "MANIFEST.json").read_text(encoding="utf-8"))
    names = {f["name"]: f for f in manifest["files"]}
    for name in ("table_joint_loads.tex", "table_joint_loads.csv", "fig_joint_loads.pdf",
                 "fig_joint_loads.svg", "fig_joint_loads.csv"):
        assert name in names and (built / "paper" / name).is_file()
    tex = (built / "paper" / "table_joint_loads.tex").read_text(encoding="utf-8")
    assert "\\begin{table}[tbp]" in tex and "\\toprule" in tex and "N\\,m" in tex
    assert names["fig_joint_loads.pdf"]["size_in"][0] == pytest.approx(7.16)
    head = (built / "paper" / "fig_joint_loads.csv").read_text(encoding="utf-8").splitlines()[0]
    assert head.startswith("Joint,t (s),fx (N)") and head.endswith("|M| (N m)")
