"""Report tables: known values, formats, CSV round trips, LaTeX, and bad documents."""

from __future__ import annotations

import copy
import csv
import io
import math
import re
import statistics
from dataclasses import replace

import pytest
from hypothesis import given
from hypothesis import strategies as st

from pipeline.compare.result import Comparison
from pipeline.core.errors import CompareError, ReportError
from pipeline.core.manifest import load_campaign
from pipeline.report import latex, tables
from pipeline.report.campaign_page import campaign_tables, parameter_tables
from pipeline.report.inputs import load_campaign_data
from pipeline.report.tables import Column, Table, format_number

XSS = "<script>alert(1)</script>"


def _parse_display(text: str) -> float:
    """Inverse of format_number for the tests: '3.123×10⁻²' -> 0.03123."""
    sup = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻", "0123456789-")
    if "×10" in text:
        mant, exp = text.split("×10")
        return float(mant) * 10.0 ** int(exp.translate(sup))
    return float(text)


@pytest.mark.parametrize(("value", "fmt", "digits", "expected"), [
    (0.002, "sig", 4, "0.002"),
    (0.0042, "sig", 4, "0.0042"),
    (3.123e-2, "sig", 4, "0.03123"),
    (2.52e-4, "sig", 4, "0.000252"),
    (1.645e-5, "sig", 4, "1.645×10⁻⁵"),
    (3.123e-2, "sci", 3, "3.123×10⁻²"),
    (2.5e-4, "sci", 3, "2.5×10⁻⁴"),
    (1520.0, "fixed", 1, "1520.0"),
    (4800.0, "int", 0, "4800"),
    (math.nan, "sig", 4, "–"),
    (None, "sig", 4, "–"),
])
def test_format_number_known_values(value, fmt, digits, expected):
    assert format_number(value, fmt, digits) == expected


@given(st.floats(min_value=1e-12, max_value=1e12), st.integers(min_value=1, max_value=8))
def test_format_number_round_trips_to_its_significant_digits(x, digits):
    back = _parse_display(format_number(x, "sig", digits))
    assert back == pytest.approx(x, rel=0.51 * 10.0 ** (1 - digits))


@given(st.lists(st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.none()),
                min_size=1, max_size=6))
def test_csv_keeps_full_precision(values):
    t = Table("t", "T", (Column("v", "V", "m"),), tuple((v,) for v in values))
    rows = list(csv.reader(io.StringIO(t.to_csv())))
    assert rows[0] == ["V (m)"]
    for v, (text,) in zip(values, rows[1:], strict=True):
        assert (text == "") if v is None else (float(text) == v)


def test_table_rejects_ragged_rows():
    with pytest.raises(ValueError, match=r"row 0 has 1 values for 2 columns"):
        Table("t", "T", (Column("a", "A"), Column("b", "B")), ((1.0,),))


def test_column_rejects_unknown_format():
    with pytest.raises(ValueError, match="fmt must be one of"):
        Column("a", "A", fmt="percent")


def test_mse_table_mean_and_spread(labweek):
    c = load_campaign(labweek.manifest)
    t = campaign_tables(load_campaign_data(c, labweek.processed))["mse"]
    hydro = ["hydrostatic_1", "hydrostatic_2", XSS]       # manifest order
    assert t.column("run")[:3] == hydro
    values = [labweek.comparisons[n]["mse"]["primary"] for n in hydro]
    assert t.column("mse")[:3] == values
    assert t.column("mse")[3] == pytest.approx(statistics.fmean(values), rel=1e-15)
    assert t.column("mse")[4] == pytest.approx(statistics.stdev(values), rel=1e-12)
    assert t.column("paper")[:3] == [0.002, 0.0042, 0.0038]
    paper = [0.002, 0.0042, 0.0038, 0.0154, 0.0064]
    assert t.column("paper")[3] == pytest.approx(statistics.fmean(paper), rel=1e-15)
    assert t.column("paper")[4] == pytest.approx(statistics.stdev(paper), rel=1e-12)
    pos = [labweek.comparisons[n]["mse"]["position_m2"] for n in hydro]
    assert t.column("position_mse")[:3] == pos
    assert t.emphasis == frozenset({3, 4})


def test_mse_table_notes_a_summary_that_disagrees():
    summary = {"mse_table": {"metric": "primary", "unit": "rad^2", "runs": {"a": 1.0, "b": 3.0},
                             "mean": 2.0, "std": 1.0}}
    t = tables.mse_table(summary, [])
    assert t.column("mse")[2:] == [2.0, pytest.approx(math.sqrt(2.0))]
    assert any("states spread 1" in n for n in t.notes)       # ddof=0 vs ddof=1


def test_mse_table_of_the_thrust_steps_has_no_paper_column(labweek):
    c = load_campaign(labweek.manifest)
    t = campaign_tables(load_campaign_data(c, labweek.processed))["mse_hydrodynamic"]
    assert "paper" not in [col.key for col in t.columns]
    assert t.column("run") == ["hydrodynamic_identical", "mean", "spread (std, n−1)"]
    pos = labweek.comparisons["hydrodynamic_identical"]["mse"]["position_m2"]
    assert t.column("mse")[:2] == [pos, pos] and t.column("mse")[2] is None
    assert t.columns[2].header == "MSE (primary) (m²)"


def test_mse_table_wide_layout(labweek):
    c = load_campaign(labweek.manifest)
    t = campaign_tables(load_campaign_data(c, labweek.processed))
    wide = t["mse_wide"]
    assert [col.key for col in wide.columns] == ["what", "run1", "run2", "run3", "mean", "std"]
    assert wide.rows[1][1:4] == (0.002, 0.0042, 0.0038)
    assert wide.rows[0][1:] == tuple(t["mse"].column("mse"))


def test_thrust_fit_table_holds_the_fits_and_the_paper_row(labweek):
    fits = labweek.fits
    t = tables.thrust_fit_table(fits)
    assert t.column("vehicle") == ["small", "standard", "paper (Table IV)"]
    assert t.column("K_L")[1] == fits["thrust_standard"]["K_L"]
    assert t.column("K_Q_ci95")[0] == tuple(fits["thrust_small"]["K_Q_ci95"])
    assert t.column("plateaus")[:2] == [10, 10]
    assert t.rows[-1][2] == 3.123e-2 and t.rows[-1][5] == 2.52e-4 and t.rows[-1][8] == 0.992


def test_thrust_fit_table_shows_a_separate_reverse_curve(labweek):
    doc = dict(labweek.fits["thrust_small"])
    doc["reverse"] = {"K_L": 0.02, "K_Q": 0.0002, "R2": 0.98}
    t = tables.thrust_fit_table({"thrust_small": doc}, paper=False)
    assert t.column("run") == ["thrust_small", "thrust_small (reverse, n < 0)"]
    assert t.column("K_L")[1] == 0.02


def test_thrust_fits_naming_no_vehicle_are_told_apart_by_run(labweek):
    from pipeline.report import paper_tables

    fits = {name: {k: v for k, v in doc.items() if k != "vehicle"}
            for name, doc in labweek.fits.items()}
    t = tables.thrust_fit_table(fits)
    assert t.title == "Thrust fits per run (cf. Table IV)"
    assert [c.key for c in t.columns][:2] == ["run", "K_L"]  # no empty vehicle column
    assert t.column("run") == ["thrust_small", "thrust_standard", "paper (Table IV)"]
    column = paper_tables.thrust_column(t)
    assert "\nthrust\\_small & " in column and "Runs:" not in column
    full = paper_tables.thrust_full(t)
    assert "thrust\\_small & thrust\\_small" not in full and "per run" in full
    # one fit naming its vehicle keeps the column (and the other fit its run as label)
    fits["thrust_small"] = labweek.fits["thrust_small"]
    mixed = tables.thrust_fit_table(fits, paper=False)
    assert mixed.title == "Thrust fits per vehicle (cf. Table IV)"
    assert mixed.column("vehicle") == [None, "small"]
    assert "\nthrust\\_standard & " in paper_tables.thrust_column(mixed)
    assert "\nsmall & " in paper_tables.thrust_column(mixed)


def test_thrust_fit_without_coefficient_names_the_file():
    with pytest.raises(ReportError, match=r"fit\.json: missing number 'K_Q'"):
        tables.thrust_fit_table({"r": {"vehicle": "v", "K_L": 0.1, "R2": 0.9}},
                                {"r": "fit.json"})


def test_parameter_tables_match_the_files(labweek):
    c = load_campaign(labweek.manifest)
    cdata = load_campaign_data(c, labweek.processed)
    vehicles, hydrostatic, hydrodynamic = parameter_tables(cdata)
    rows = {r[0]: r[2:] for r in vehicles.rows}
    assert rows["X_|u|u"] == (3.8, 3.8)
    assert rows["K_p"] == (0.048, 0.048)
    assert rows["X_u̇"] == (7.06, 7.06)
    assert rows["I_xx"] == (0.13, 0.08)                 # small: 3x3 inertia, diagonal
    assert rows["BG_z = z_b − z_g"] == (-0.0114, -0.0114)
    assert rows["W"] == (pytest.approx(14.0 * 9.80665), pytest.approx(9.5 * 9.80665))
    assert rows["T1: K_L"] == (3.123e-2, 3.123e-2)
    assert "Table I" in hydrostatic.title and "Table III" in hydrodynamic.title
    hd = {r[0]: r[2:] for r in hydrodynamic.rows}
    assert hd["Y_|v|v"] == (18.9, 3.8)                  # inline override of module A
    assert hd["m"] == (14.3, 14.0)


def test_parameter_tables_show_what_the_model_loads(labweek):
    import model

    c = load_campaign(labweek.manifest)
    cdata = load_campaign_data(c, labweek.processed)
    _, _, hydrodynamic = parameter_tables(cdata)
    scenario = model.load_scenario(c.runs["hydrodynamic_identical"].scenario)
    hd = {r[0]: r[2:] for r in hydrodynamic.rows}
    assert hd["Y_|v|v"] == tuple(float(m.quadratic_damping[1])
                                 for m in scenario.modules.values())
    assert hd["W"] == tuple(m.weight for m in scenario.modules.values())


def _comparison(labweek, name: str) -> Comparison:
    return Comparison.from_document(labweek.comparisons[name])


def test_channel_table_in_body_then_axis_order(labweek):
    doc = labweek.comparisons["hydrostatic_1"]
    t = tables.channel_table(_comparison(labweek, "hydrostatic_1"))
    assert t.column("channel")[:6] == ["A.x", "A.y", "A.z", "A.roll", "A.pitch", "A.yaw"]
    assert t.column("mse")[3] == doc["channels"]["A.roll"]["mse"]
    assert t.column("rmse_deg")[3] == pytest.approx(
        math.degrees(doc["channels"]["A.roll"]["rmse"]), rel=1e-12)


@pytest.mark.parametrize(("path", "value", "message"), [
    (("channels",), [1, 2], "c.json: channels: expected a JSON object, got list"),
    (("mse", "primary"), "big", "c.json: mse.primary: expected a number, got str"),
    (("frame_alignment", "quaternion"), [1.0], "frame_alignment.quaternion: expected a list "
                                                "of 4 numbers"),
    (("joint_integrity", "A-B", "ok"), None, "joint_integrity.A-B.ok: missing"),
    (("schema_version",), 0, "c.json: a comparison document of schema_version 0"),
])
def test_a_malformed_comparison_names_the_file_and_the_field(labweek, path, value, message):
    doc = copy.deepcopy(labweek.comparisons["hydrostatic_1"])
    block = doc
    for key in path[:-1]:
        block = block[key]
    if value is None:
        del block[path[-1]]
    else:
        block[path[-1]] = value
    with pytest.raises(CompareError) as info:
        Comparison.from_document(doc, "c.json")
    assert message in str(info.value)
    assert "\n" not in str(info.value)


def test_joint_table_flags_a_broken_joint():
    from pipeline.compare.joints import AngleStats, DistanceStats, JointCheck, JointThresholds
    from tests.compare.conftest import sample_comparison

    broken = JointCheck("rod", ("A", "B"), DistanceStats(0.6, 0.01, 0.05, 0.06, 0.596,
                                                         0.004, 0.0),
                        AngleStats(1.0, 2.0, 12.0, 13.0, 0.5, 0.1), JointThresholds(), False)
    comp = replace(sample_comparison(), joint_integrity={"A-B": broken})
    t = tables.joint_table(comp)
    assert t.rows == (("rod (A-B)", 0.596, 0.6, 0.01, 0.05, 0.06, 0.0, 12.0, 13.0, 0.5, 0.1,
                       "5 mm, 1 deg", False),)
    assert t.cells()[0][-1].text == "NO"


def test_joint_table_of_the_compare_stage(labweek):
    t = tables.joint_table(_comparison(labweek, XSS))
    row = dict(zip([c.key for c in t.columns], t.rows[0], strict=True))
    assert row["joint"] == "rod (A-B)" and row["nominal"] == 0.596 and row["ok"] is False
    assert row["dist_max"] == 0.0821 and row["limits"] == "10 mm, 2 deg"


def test_alignment_table_states_the_transform(labweek):
    t = tables.alignment_table(_comparison(labweek, "hydrostatic_1"))
    rows = {r[0]: r[1] for r in t.rows}
    assert rows["t_event used (from the run's start)"] == "3"
    assert rows["rotation roll, pitch, yaw"] == "0, 0, 30"
    assert rows["translation x, y, z"] == "0.25, -0.1, 0.05"
    assert rows["given in the manifest"] == "no"


def test_free_decay_table_also_in_degrees(labweek):
    t = tables.free_decay_table(_comparison(labweek, "hydrostatic_1"))
    assert t.column("quantity") == ["period_s", "period_zero_crossings_s", "log_decrement",
                                    "log_decrement_peaks", "equilibrium_rad",
                                    "equilibrium_deg", "fit_rms_rad"]
    assert t.rows[5][3] == pytest.approx(math.degrees(0.78), rel=1e-12)
    assert t.rows[0][5] == pytest.approx(4.0 - 4.1, rel=1e-12)


def test_paper_constants_are_defined_once():
    from pipeline.compare import paper

    assert tables.PAPER_TABLE_II is paper.PAPER_TABLE_II
    assert tables.PAPER_TABLE_IV is paper.PAPER_TABLE_IV


def test_latex_escapes_free_text_and_sets_numbers_in_math():
    assert latex.escape("a_b & 50% <x>") == r"a\_b \& 50\% \textless{}x\textgreater{}"
    assert latex.number(3.123e-2, "sci", 3) == r"$3.123\times10^{-2}$"
    assert latex.number(0.0042) == "$0.0042$"
    t = Table("t", "Runs & <fits>", (Column("run", "Run", fmt="text"), Column("v", "V", "m")),
              ((XSS, 1.5e-5), ("mean", 2.0)), ("50% of it",), frozenset({1}))
    tex = latex.booktabs(t)
    assert tex.count(r"\toprule") == tex.count(r"\bottomrule") == 1
    assert tex.count(r"\midrule") == 2                       # header and the summary row
    assert r"\textless{}script\textgreater{}alert(1)\textless{}/script\textgreater{}" in tex
    # a siunitx S column: 1.5e-5 and 2 span five decades, so each cell keeps its exponent
    assert r"S[table-format=1.1e-1,group-digits=none]" in tex
    assert r"alert(1)\textless{}/script\textgreater{} & 1.5e-5 \\" in tex
    assert r"mean & 2 \\" in tex and "Run & {V} \\\\\n & {m} \\\\" in tex  # units row
    assert "\\caption{Runs \\& \\textless{}fits\\textgreater{}}" in tex
    body = tex.split(r"\midrule")[1]
    assert re.search(r"\\\\\s*$", body.strip().splitlines()[-1])
