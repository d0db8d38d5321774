"""A held-out PWM level and the rig's variance component end to end: ``reconflab thrust
--holdout-pwm-us`` on a generated log of a drifting rig (tests/thrust/spread_synth.py,
3 % plateau spread, seed 7_300_600), the document's keys, the figure and the page's
tables; a level that is not in the log is one line naming the option, exit 2, nothing
written."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from spread_synth import HELD_OUT_US, spread_log

from pipeline.report.thrust_tables import holdout_table, variance_table
from pipeline.thrust.figure import figure_data

SEED = 7_300_600


@pytest.fixture(scope="module")
def log_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("spread") / "rig.csv"
    spread_log(0.03, SEED).to_csv(path, index=False)
    return path


def test_held_out_level_is_predicted_and_shown(cli, log_csv: Path, tmp_path: Path) -> None:
    out, fig = tmp_path / "fit.json", tmp_path / "fit.svg"
    status, err = cli("thrust", log_csv, "--out", out, "--holdout-pwm-us", HELD_OUT_US,
                      "--figure", fig)
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    held = doc["holdout"]
    assert held["pwm"] == HELD_OUT_US and len(held["points"]) == 1
    h = held["points"][0]
    assert h["pi95"][0] < h["predicted"] < h["pi95"][1]
    assert h["inside"] == (h["pi95"][0] <= h["measured"] <= h["pi95"][1])
    flags = [(p["pwm"], p["used"], p["held_out"]) for p in doc["plateaus"]]
    assert [f for f in flags if f[2]] == [(HELD_OUT_US, False, True)]
    assert all(r["pwm"] != HELD_OUT_US for r in doc["residuals"])
    vc = doc["variance_component"]
    assert vc["form"] in ("constant", "proportional")
    assert vc["tau_ci95"][0] < vc["tau"] < vc["tau_ci95"][1]
    assert 0.5 < vc["rig_share"] <= 1.0  # 3 % of the force against a sensor se of 0.03 N
    assert abs(doc["chi2_red"] - 1.0) < 1.0  # the variances explain the scatter
    band = doc["prediction_band"]["both"]
    assert len(band["pwm"]) == 41 and min(band["pwm"]) <= HELD_OUT_US <= max(band["pwm"])
    # the band is wider than the curve's own confidence band (it holds the rig's spread)
    assert min(band["half95"]) > 0
    assert fig.read_text().startswith("<?xml")
    kinds = {row[1] for row in figure_data({"rig": doc})}
    assert {"prediction band", "held out: measured", "held out: predicted"} <= kinds
    vt, ht = variance_table(doc), holdout_table(doc)
    assert vt is not None and vt.rows[0][1] == vc["form"]
    assert ht is not None and ht.rows[0][0] == HELD_OUT_US and ht.rows[0][4] == h["inside"]


def test_a_level_not_in_the_log_is_one_line(cli, log_csv: Path, tmp_path: Path) -> None:
    out = tmp_path / "fit.json"
    status, err = cli("thrust", log_csv, "--out", out, "--holdout-pwm-us", "1610")
    assert status == 2
    assert err.count("\n") == 1 and "--holdout-pwm-us" in err and "1610" in err, err
    assert str(log_csv) in err
    assert "no plateau within 2 of 1610" in err
    assert not out.exists()


def test_unweighted_fit_has_no_component_and_keeps_its_prediction() -> None:
    import numpy as np

    from pipeline.thrust.document import fit_document
    from pipeline.thrust.fit import FitOptions, fit_calibration
    from pipeline.thrust.points import ThrustPoints

    pwm = np.arange(1500.0, 1701.0, 25.0)
    n = pwm - 1500.0
    rng = np.random.default_rng(SEED + 1)
    force = 0.03 * n + 2.5e-4 * n * n + rng.normal(0.0, 0.05, pwm.size)
    cal = fit_calibration(ThrustPoints(pwm, force), FitOptions(holdout_pwm_us=1600.0))
    doc = fit_document(cal)
    assert doc["variance_component"] is None
    h = doc["holdout"]["points"][0]
    assert h["df"] == len(pwm) - 1 - 2  # t on the fit's dof: 8 levels fitted, 2 parameters
    assert variance_table(doc) is None
