"""Tyto Robotics / RCbenchmark thrust-stand exports: a real steps export (tests/data/
rcbenchmark_steps, GPL-3.0) fitted as points, and a continuous recording in the same format
fitted as a log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.core.errors import IngestError
from pipeline.ingest.thruststand import is_stand_export, read_stand_export

REAL = (Path(__file__).resolve().parents[1] / "data" / "rcbenchmark_steps"
        / "StepsTest_2020-05-22_102946.csv")
GF = 9.80665e-3  # N per gram-force
HEADER = ("Time (s),ESC signal (µs),Servo 1 (µs),Servo 2 (µs),Servo 3 (µs),AccX (g),AccY (g),"
          "AccZ (g),Torque (N·m),Thrust (kgf),Voltage (V),Current (A),"
          "Motor Electrical Speed (RPM),Motor Optical Speed (RPM),Electrical Power (W),"
          "Mechanical Power (W),Motor Efficiency (%),Propeller Mech. Efficiency (kgf/W),"
          "Overall Efficiency (kgf/W),Vibration (g),App message,")


def test_real_export_is_read_with_its_units():
    df = pd.read_csv(REAL)
    df.columns = [c.replace("\ufeff", "").strip() for c in df.columns]
    assert is_stand_export(df.columns)
    stand = read_stand_export(df, REAL)
    assert stand.kind == "points"  # one averaged row per step; its times do not increase
    assert stand.force_unit == "gf" and len(stand.table) == 21
    assert stand.columns["thrust"] == "Thrust (gf)" and stand.columns["pwm"] == "ESC signal (µs)"
    np.testing.assert_allclose(stand.table["pwm"], np.arange(1200.0, 1801.0, 30.0))
    assert stand.table["thrust"].iloc[0] == pytest.approx(6.384790880926726 * GF, rel=1e-12)
    assert stand.table["thrust"].iloc[-1] == pytest.approx(48.53719777074354 * GF, rel=1e-12)
    assert stand.table["torque_nm"].iloc[-1] == pytest.approx(0.0039264272420166755)
    assert stand.table["rpm_electrical"].iloc[-1] == 25594


def test_real_export_fits_directly(cli, tmp_path: Path):
    out = tmp_path / "fit.json"
    status, err = cli("thrust", REAL, "--out", out)
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["input_kind"] == "stand" and doc["neutral_pwm"] == 1000.0
    assert doc["command"]["unit"] == "us" and doc["command"]["K_Q_unit"] == "N/us^2"
    assert any("neutral 1000 us" in n for n in doc["notes"])
    assert doc["columns"]["thrust"] == "Thrust (gf)"
    assert len(doc["residuals"]) == 21
    # a smooth propeller curve: the fit explains it, thrust grows with the command
    assert doc["R2"] > 0.99 and doc["K_Q"] > 0
    n = 1800.0 - 1000.0
    assert doc["K_L"] * n + doc["K_Q"] * n * n == pytest.approx(48.537 * GF, rel=0.05)


def _continuous(path: Path, rate_hz: float = 50.0, seed: int = 5) -> tuple[float, float]:
    """A continuous recording in the stand's format: 1000 us for 8 s, then 1100..1500 us in
    100 us steps held 8 s; thrust in kgf. Returns the true (K_L, K_Q), N/us and N/us^2."""
    k_l, k_q = 2.0e-4, 2.5e-6
    rng = np.random.default_rng(seed)
    per = int(8 * rate_hz)
    esc = np.repeat([1000.0, 1100.0, 1200.0, 1300.0, 1400.0, 1500.0], per)
    n = esc - 1000.0
    kgf = (k_l * n + k_q * n * n) / 9.80665 + 0.002 + 0.003 * rng.standard_normal(esc.size)
    t = np.arange(esc.size) / rate_hz + 0.0217
    rows = [f"{t[i]:.5f},{esc[i]:g},,,,0,0,-1,0.001,{kgf[i]:.6f},16.0,1.0,0,0,16,0,0,0,0,0.1,,"
            for i in range(esc.size)]
    path.write_text("\ufeff" + HEADER + "\n" + "\n".join(rows) + "\n", encoding="utf-8")
    return k_l, k_q


def test_continuous_export_is_fitted_as_a_log(cli, tmp_path: Path):
    log = tmp_path / "continuous.csv"
    k_l, k_q = _continuous(log)
    out = tmp_path / "fit.json"
    status, err = cli("thrust", log, "--out", out)
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["input_kind"] == "stand"
    assert any("a time series" in note for note in doc["notes"])
    assert [p["pwm"] for p in doc["plateaus"]] == [1000.0, 1100.0, 1200.0, 1300.0, 1400.0,
                                                   1500.0]
    for name, truth in (("K_L", k_l), ("K_Q", k_q)):
        assert abs(doc[name] - truth) < 4 * doc[f"{name}_se"], (name, doc[name], truth)


def test_export_without_a_thrust_unit_is_refused(tmp_path: Path):
    df = pd.DataFrame({"ESC signal (µs)": [1100.0, 1200.0], "Thrust": [1.0, 2.0]})
    with pytest.raises(IngestError, match="'Thrust' states no force unit"):
        read_stand_export(df, tmp_path / "x.csv")


def test_export_with_a_non_numeric_thrust_names_the_line(cli, tmp_path: Path):
    log = tmp_path / "bad.csv"
    text = REAL.read_text(encoding="utf-8-sig").splitlines()
    fields = text[5].split(",")
    fields[9] = "oops"
    text[5] = ",".join(fields)
    log.write_text("\n".join(text) + "\n", encoding="utf-8")
    status, err = cli("thrust", log, "--out", tmp_path / "f.json")
    assert status == 2 and len(err.strip().splitlines()) == 1
    assert "column 'Thrust (gf)' has non-numeric value 'oops' on line 6" in err
    assert not (tmp_path / "f.json").exists()
