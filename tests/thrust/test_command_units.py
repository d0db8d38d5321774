"""Thrust commands in other units (us, counts, percent, rpm), force units in column names,
and the Crazyflie-format load-cell log (16-bit PWM, neutral 0, ``weight[g]``, no time)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from crazyflie_data import FILE, K_L, K_Q, LEVELS, crazyflie_log, thrust_n
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.core.command import SYMBOLS, CommandUnit, coefficient_units
from pipeline.core.errors import ManifestError, ThrustFitError
from pipeline.core.forceunits import FORCE_UNITS, G0, force_unit_from_name
from pipeline.thrust.points import points_from_table

CF = ("--command-unit", "counts", "--command-full-scale", "65535")


# --- the units themselves ----------------------------------------------------------------


@pytest.mark.parametrize(("unit", "full", "neutral", "plausible", "symbol"), [
    ("us", None, 1500.0, (800.0, 2200.0), "us"),
    ("counts", 65535.0, 0.0, (0.0, 65535.0), "counts"),
    ("counts", 255.0, 0.0, (0.0, 255.0), "counts"),
    ("percent", None, 0.0, (-100.0, 100.0), "%"),
    ("rpm", None, 0.0, (-200000.0, 200000.0), "rpm"),
])
def test_each_unit_has_its_neutral_and_range(unit, full, neutral, plausible, symbol):
    c = CommandUnit(unit, full)
    assert (c.neutral, c.plausible, c.symbol) == (neutral, plausible, symbol)
    c.check(np.array([plausible[0], plausible[1], np.nan]), "x")  # the ends are plausible
    for outside in (plausible[0] - 1.0, plausible[1] + 1.0):
        with pytest.raises(ThrustFitError, match=f"outside any plausible command "
                                                 rf"\({plausible[0]:g}..{plausible[1]:g}"):
            c.check(np.array([neutral, outside]), "x")
    lin, quad = coefficient_units(unit)
    assert (lin, quad) == (f"N/{symbol}", f"N/{symbol}^2")
    assert c.as_dict()["K_L_unit"] == lin and c.as_dict()["unit"] == unit


@pytest.mark.parametrize(("unit", "full", "key", "message"), [
    ("counts", None, "command_full_scale", "need their full scale"),
    ("counts", 0.0, "command_full_scale", "must be positive"),
    ("us", 65535.0, "command_full_scale", "applies to command_unit = 'counts'"),
    ("pwm", None, "command_unit", "must be one of us, counts, percent, rpm"),
])
def test_bad_units_name_the_key(unit, full, key, message):
    with pytest.raises(ManifestError, match=message) as info:
        CommandUnit(unit, full)
    assert info.value.key == key


@pytest.mark.parametrize(("name", "unit"), [
    ("Thrust (kgf)", "kgf"), ("Force [N]", "N"), ("thrust_N", "N"), ("weight[g]", "gf"),
    ("Thrust [gf]", "gf"), ("Thrust (ozf)", "ozf"), ("Thrust (lbf)", "lbf"), ("lbf", "lbf"),
    ("kgf", "kgf"), ("gf", "gf"), ("thrust lbf", "lbf"), ("Force (Kg f)", "kgf"),
    ("Thrust (gf)", "gf"), ("Thrust (N)", "N"), ("thrust_grams", "gf"), ("Thrust (kg)", "kgf"),
    # nothing stated: nothing guessed
    ("thrust", None), ("Force", None), ("weight", None), ("thrust_1", None), ("N", None),
    ("Torque (N·m)", None), ("cell_2", None), ("Thrust (volts)", None),
])
def test_force_unit_is_read_from_the_name_never_guessed(name, unit):
    assert force_unit_from_name(name) == unit


def test_force_units_in_newtons():
    assert FORCE_UNITS["kgf"] == G0 and FORCE_UNITS["gf"] == pytest.approx(G0 / 1000)
    assert FORCE_UNITS["lbf"] == pytest.approx(4.4482216152605)  # exact by definition
    assert FORCE_UNITS["ozf"] == pytest.approx(4.4482216152605 / 16)


@pytest.mark.parametrize("column", ["weight[g]", "Thrust [gf]", "Thrust (ozf)", "thrust lbf"])
def test_table_points_converted_from_the_named_unit(column):
    unit = force_unit_from_name(column)
    pwm = np.array([1550.0, 1600.0, 1650.0])
    force_n = np.array([0.5, 1.5, 3.0])
    df = pd.DataFrame({"pwm": pwm, column: force_n / FORCE_UNITS[unit]})
    pts, cols = points_from_table(df)
    np.testing.assert_allclose(pts.force, force_n, rtol=1e-12)
    assert cols["force_unit"] == unit


def test_table_without_a_stated_unit_is_refused():
    df = pd.DataFrame({"pwm": [1550.0, 1600.0], "thrust": [1.0, 2.0]})
    with pytest.raises(ThrustFitError, match="unit of column 'thrust' is not stated"):
        points_from_table(df)


def test_table_in_counts_recovers_the_curve():
    n = np.arange(0.0, 65536.0, 4096.0)
    df = pd.DataFrame({"pwm": n, "Thrust (N)": thrust_n(n)})
    with pytest.raises(ThrustFitError, match=r"PWM ranges 0..61440 us"):
        points_from_table(df)
    pts, _ = points_from_table(df, command=CommandUnit("counts", 65535.0))
    np.testing.assert_allclose(pts.pwm, n)


# --- the Crazyflie log through the command line -----------------------------------------


def test_fixture_is_what_its_generator_writes():
    committed = pd.read_csv(FILE)
    pd.testing.assert_frame_equal(committed, crazyflie_log(), check_dtype=False)


def test_crazyflie_log_in_us_is_refused_with_the_unit_hint(cli, tmp_path: Path):
    status, err = cli("thrust", FILE, "--out", tmp_path / "f.json", "--sample-rate-hz", "10")
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert "PWM ranges 0..45000 us, outside any plausible command (800..2200 us)" in err
    assert "--command-unit" in err
    assert not (tmp_path / "f.json").exists()


def test_crazyflie_log_without_time_is_refused_not_fitted_point_by_point(cli, tmp_path: Path):
    status, err = cli("thrust", FILE, "--out", tmp_path / "f.json", *CF)
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert ("no time column 't' and 1000 rows hold only 10 distinct command values, each "
            "held for 100 rows (median)") in err
    assert "--sample-rate-hz" in err and "--kind table" in err
    assert not (tmp_path / "f.json").exists()


def test_crazyflie_log_fits_in_counts_with_the_units_stated(cli, tmp_path: Path):
    out = tmp_path / "f.json"
    status, err = cli("thrust", FILE, "--out", out, "--sample-rate-hz", "10", *CF)
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["neutral_pwm"] == 0.0
    assert doc["command"] == {"unit": "counts", "full_scale": 65535.0, "neutral": 0.0,
                              "plausible": [0.0, 65535.0], "K_L_unit": "N/counts",
                              "K_Q_unit": "N/counts^2"}
    assert [p["pwm"] for p in doc["plateaus"]] == [0.0, *map(float, LEVELS)]  # tare first
    for name, truth in (("K_L", K_L), ("K_Q", K_Q)):  # the truth, within 3 standard errors
        assert abs(doc[name] - truth) < 3 * doc[f"{name}_se"], (name, doc[name], truth)
    assert doc["K_Q_ci95"][0] < K_Q < doc["K_Q_ci95"][1]
    window = doc["provenance"]["parameters"]["mean_window"]
    assert window == {"mean_window_s": 2.5, "mean_window_samples": 25, "filter_fs_hz": 10.0,
                      "shortest_plateau_s": 10.0}  # 2.5 s at 10 Hz = 25 samples


def test_table_kind_fits_point_by_point_with_a_warning(cli, tmp_path: Path):
    out = tmp_path / "f.json"
    status, err = cli("thrust", FILE, "--out", out, "--kind", "table", *CF)
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert len(doc["warnings"]) == 1 and "transients are fitted too" in doc["warnings"][0]
    assert doc["columns"]["force_column"] == "weight[g]" and doc["columns"]["force_unit"] == "gf"


def test_ingest_loadcell_reads_counts_and_grams(cli, tmp_path: Path):
    out = tmp_path / "lc.parquet"
    status, err = cli("ingest", "loadcell", FILE, "--out", out, "--cells", "weight[g]",
                      "--sample-rate-hz", "10", "--pwm-column", "pwm", *CF)
    assert status == 0 and err.startswith(f"ingest {out}: ") and err.count("\n") == 1
    from pipeline.core.io import read_table

    table = read_table(out)
    meta = table.attrs["metadata"]
    assert meta["units"] == "gf" and meta["command"]["unit"] == "counts"
    assert meta["neutral_pwm"] == 0.0 and meta["tare"]["samples"] == 100
    # tared: the 0.8 g scale offset is gone; the last plateau is the truth in N (49 samples
    # of 0.2 g noise: SE 2.8e-4 N; 1e-3 N is 3.5 SE)
    assert meta["tare"]["values_n"][0] == pytest.approx(0.8e-3 * 9.80665, abs=8e-4)  # 4 SE
    end = table.loc[(table.t > 95.0) & (table.t < 99.95), "thrust"].mean()
    assert end == pytest.approx(thrust_n(np.array([45000.0]))[0], abs=1e-3)


def test_ingest_loadcell_without_the_unit_refuses_the_counts(cli, tmp_path: Path):
    status, err = cli("ingest", "loadcell", FILE, "--out", tmp_path / "lc.parquet",
                      "--cells", "weight[g]", "--sample-rate-hz", "10", "--pwm-column", "pwm")
    assert status == 2 and "PWM ranges 0..45000 us" in err


# --- the mean window in seconds against the plateaus ----------------------------------------


def test_the_old_500_sample_window_at_10_hz_is_refused_with_both_numbers(cli, tmp_path: Path):
    """At 10 Hz the paper's 500 samples are 50 s, five plateaus of 10 s."""
    status, err = cli("thrust", FILE, "--out", tmp_path / "f.json", "--sample-rate-hz", "10",
                      *CF, "--mean-window", "500")
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert "--mean-window = 500" in err
    assert "spans 50 s (500 samples at 10 Hz), longer than the shortest command plateau " \
           "(10 s at 5000 counts)" in err
    status, err = cli("thrust", FILE, "--out", tmp_path / "f.json", "--sample-rate-hz", "10",
                      *CF, "--mean-window-s", "12")
    assert status == 2 and "--mean-window-s = 12" in err and "spans 12 s (120 samples" in err


def test_window_shorter_than_a_sample_is_refused(cli, tmp_path: Path):
    status, err = cli("thrust", FILE, "--out", tmp_path / "f.json", "--sample-rate-hz", "10",
                      *CF, "--mean-window-s", "0.01")
    assert status == 2
    assert "0.01 s is 0.1 samples at the 10 Hz stream; give at least one sample (0.1 s)" in err


def test_window_in_seconds_equals_the_same_window_in_samples():
    from pipeline.filter.filtering import FilterParams, filter_loadcell_table

    fs = 200.0
    rng = np.random.default_rng(3)
    t = np.arange(4000) / fs
    df = pd.DataFrame({"t": t, "pwm": np.where(t < 10, 1500.0, 1600.0),
                       "cell_1": rng.standard_normal(t.size)})
    df["thrust"] = df["cell_1"]
    by_s = filter_loadcell_table(df, FilterParams("loadcell", 2.0, mean_window_s=2.5))
    by_n = filter_loadcell_table(df, FilterParams("loadcell", 2.0, mean_window=500))
    pd.testing.assert_frame_equal(by_s, by_n)
    assert by_s.attrs["metadata"]["filter"]["parameters"]["mean_window"] == 500
    assert by_s.attrs["metadata"]["filter"]["parameters"]["mean_window_s"] == 2.5


# --- the report states the unit ------------------------------------------------------------


def test_report_table_labels_the_coefficients_with_the_command_unit(cli, tmp_path: Path):
    from pipeline.report.thrust_tables import thrust_fit_table

    out = tmp_path / "f.json"
    assert cli("thrust", FILE, "--out", out, "--sample-rate-hz", "10", *CF) == (0, "")
    counts = json.loads(out.read_text())
    table = thrust_fit_table({"cf": counts})
    units = {c.key: c.unit for c in table.columns}
    assert (units["K_L"], units["K_Q_ci95"]) == ("N/counts", "N/counts^2")
    run = [c.key for c in table.columns].index("run")  # no vehicle named: no vehicle column
    assert [r[run] for r in table.rows] == ["cf"]  # the paper's N/us row is left out
    assert any("K_L in N/counts" in n for n in table.notes)
    us = {**counts, "command": {"unit": "us"}}
    table = thrust_fit_table({"a": us})
    assert {c.key: c.unit for c in table.columns}["K_L"] == "N/us"
    assert table.rows[-1][0] == "paper (Table IV)"
    warned = {**us, "warnings": ["fitted point by point: x"]}
    assert "a: fitted point by point: x" in thrust_fit_table({"a": warned}).notes


@pytest.mark.parametrize(("unit", "levels", "k_l", "k_q", "extra"), [
    ("us", (1540.0, 1580.0, 1620.0, 1660.0, 1700.0), 0.03, 2.5e-4, ()),
    ("percent", (10.0, 25.0, 40.0, 55.0, 70.0), 0.05, 1.2e-3, ("--command-unit", "percent")),
    ("rpm", (4000.0, 8000.0, 12000.0, 16000.0), 1e-5, 3e-8, ("--command-unit", "rpm")),
    ("counts", (20.0, 60.0, 100.0, 140.0, 180.0), 2e-3, 1e-4,
     ("--command-unit", "counts", "--command-full-scale", "255")),
])
def test_log_in_each_unit_recovers_its_curve(cli, tmp_path: Path, unit, levels, k_l, k_q,
                                             extra):
    """A 50 Hz log in each unit, tare first at the unit's neutral: the fitted curve holds
    the truth within 4 standard errors and the document states the unit; the provenance's
    settings named ``_us`` hold their values in that unit (docs/formats.md)."""
    command = CommandUnit(unit, 255.0 if unit == "counts" else None)
    neutral = command.neutral
    rate, dwell = 50.0, 12.0
    cmd = np.repeat([neutral, *levels], int(dwell * rate))
    n = cmd - neutral
    rng = np.random.default_rng(11)
    force = k_l * n + k_q * np.abs(n) * n
    scale = float(np.max(force))
    log = tmp_path / "log.csv"
    pd.DataFrame({"t": np.arange(cmd.size) / rate, "pwm": cmd,
                  "cell_1": force + 0.3 + 0.01 * scale * rng.standard_normal(cmd.size)}
                 ).to_csv(log, index=False)
    out = tmp_path / "f.json"
    assert cli("thrust", log, "--out", out, *extra) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["command"]["unit"] == unit and doc["neutral_pwm"] == neutral
    assert doc["command"]["K_Q_unit"] == f"N/{SYMBOLS[unit]}^2"
    for name, truth in (("K_L", k_l), ("K_Q", k_q)):
        assert abs(doc[name] - truth) < 4 * doc[f"{name}_se"], (name, doc[name], truth)
    params = doc["provenance"]["parameters"]
    assert params["fit"]["neutral_pwm_us"] == neutral
    assert params["plateaus"]["pwm_tolerance_us"] == command.tolerance


_WORD = st.text(alphabet=st.sampled_from("abcdefhijklmopqrstuvwxyzABCDEFHIJKLMOPQRSTUVWXYZ"),
                min_size=3, max_size=12).filter(
    lambda w: w.lower().replace(" ", "") not in _UNIT_WORDS)
_UNIT_WORDS = {"kgf", "gf", "lbf", "ozf", "grams", "gram", "pounds", "pound", "ounce",
               "ounces", "newton", "newtons", "kilogram", "kilograms", "lbs", "millinewton",
               "millinewtons"}


@given(word=_WORD, unit=st.sampled_from(sorted(FORCE_UNITS)),
       style=st.sampled_from(["{w} ({u})", "{w} [{u}]", "{w}[{u}]", "{w}_{u}", "{w} {u}"]))
@settings(max_examples=200, deadline=None)
def test_a_stated_unit_is_read_in_every_spelling(word, unit, style):
    assert force_unit_from_name(style.format(w=word, u=unit)) == unit


@given(word=_WORD)
@settings(max_examples=200, deadline=None)
def test_a_name_without_a_unit_gives_none(word):
    assert force_unit_from_name(word) is None
    assert force_unit_from_name(f"{word}_{word}") is None


def test_figure_and_plateau_table_state_the_unit(cli, tmp_path: Path):
    from pipeline.report.thrust_tables import plateau_table
    from pipeline.thrust.figure import thrust_figure

    out = tmp_path / "f.json"
    assert cli("thrust", FILE, "--out", out, "--sample-rate-hz", "10", *CF) == (0, "")
    doc = json.loads(out.read_text())
    fig = thrust_figure({"cf": doc})
    assert fig.axes[-1].get_xlabel() == "command (counts)"
    assert {c.key: c.unit for c in plateau_table(doc, "f.json").columns}["pwm"] == "counts"
    us = {**doc, "command": {"unit": "us"}}
    assert thrust_figure({"a": us}).axes[-1].get_xlabel() == "PWM (µs)"


def test_a_table_with_a_few_replicates_per_command_is_points(cli, tmp_path: Path):
    pwm = np.repeat([1550.0, 1600.0, 1650.0, 1700.0], 3)  # three trials per level
    n = pwm - 1500.0
    table = tmp_path / "chart.csv"
    pd.DataFrame({"PWM (us)": pwm, "Thrust (kgf)": (0.03 * n + 2.5e-4 * n * n) / G0}
                 ).to_csv(table, index=False)
    out = tmp_path / "f.json"
    assert cli("thrust", table, "--out", out) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["input_kind"] == "table" and "warnings" not in doc
    assert doc["K_Q"] == pytest.approx(2.5e-4, rel=1e-6)
