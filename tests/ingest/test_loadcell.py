"""Load-cell CSV logs: calibration, tare, schedule, metadata, bad input."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.core.errors import IngestError
from pipeline.core.manifest import LoadCellCalibration, PwmSchedule
from pipeline.ingest.loadcell import pwm_from_schedule, read_loadcell

CAL = LoadCellCalibration(
    cells=("c1", "c2", "c3"), units="counts", scale=(0.005, 0.004, 0.006),
    offset=(100.0, -50.0, 0.0), sample_rate_hz=200.0, time_column="time",
    pwm_column="pwm", rating_kg=18.0, resolution_n=0.0054, neutral_pwm_us=1500.0,
)


def write_log(path: Path, n: int = 2000, fs: float = 200.0, step_at: float = 4.0,
              thrust: float = 3.0, t0: float = 1000.0, seed: int = 0) -> tuple[np.ndarray, ...]:
    """A log whose cells share ``thrust`` after ``step_at`` s on top of per-cell biases."""
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) / fs
    pwm = np.where(t - t0 < step_at, 1500.0, 1600.0)
    force = np.where(t - t0 < step_at, 0.0, thrust)
    share = np.array([0.5, 0.3, 0.2])
    bias_n = np.array([1.0, -2.0, 0.5])
    cols = {"time": t, "pwm": pwm}
    for i, name in enumerate(CAL.cells):
        f = bias_n[i] + share[i] * force + 0.001 * rng.standard_normal(n)
        cols[name] = np.round(f / CAL.scale[i] + CAL.offset[i])
    pd.DataFrame(cols).to_csv(path, index=False)
    return t, pwm, force


def test_calibrated_tared_sum(tmp_path):
    log = tmp_path / "thrust.csv"
    t, pwm, force = write_log(log)
    table = read_loadcell(log, CAL)
    assert list(table.columns) == ["t", "pwm", "cell_1", "cell_2", "cell_3", "thrust"]
    np.testing.assert_allclose(table["t"], t - t[0], atol=1e-9)
    np.testing.assert_array_equal(table["pwm"], pwm)
    # rounding to counts limits the resolution to scale/2 per cell
    np.testing.assert_allclose(table["thrust"], force, atol=0.02)
    on = table["t"] > 5
    assert table.loc[on, "thrust"].mean() == pytest.approx(3.0, abs=2e-3)
    assert table.loc[on, "cell_1"].mean() == pytest.approx(1.5, abs=2e-3)
    meta = table.attrs["metadata"]
    assert meta["tare"]["source"] == "detected"
    assert meta["tare"]["t_end"] == pytest.approx(4.0 - 1 / 200)
    np.testing.assert_allclose(meta["tare"]["values_n"], [1.0, -2.0, 0.5], atol=2e-3)
    assert meta["rating_n"] == pytest.approx(18.0 * 9.80665)
    assert meta["resolution_n"] == 0.0054 and meta["neutral_pwm"] == 1500.0
    assert meta["absolute_start"] == pytest.approx(1000.0)
    assert meta["cells"] == {"cell_1": "c1", "cell_2": "c2", "cell_3": "c3"}
    assert meta["over_rating_samples"] == 0


def test_newtons_and_tare_s(tmp_path):
    log = tmp_path / "n.csv"
    t = np.arange(1000) / 100.0
    pd.DataFrame({"time": t, "pwm": np.where(t < 3, 1500, 1550),
                  "a": np.where(t < 3, 2.0, 4.0), "b": 1.0}).to_csv(log, index=False)
    cal = replace(CAL, cells=("a", "b"), units="N", scale=(), offset=(), tare_s=2.0)
    table = read_loadcell(log, cal)
    assert table.attrs["metadata"]["tare"] == {
        "source": "tare_s", "tare_s": 2.0, "t_start": 0.0, "t_end": 1.99, "samples": 200,
        "values_n": [2.0, 1.0]}
    np.testing.assert_allclose(table["thrust"], np.where(t < 3, 0.0, 2.0))


def test_sample_rate_and_schedule(tmp_path):
    log = tmp_path / "s.csv"
    n = 1200
    pd.DataFrame({"a": np.r_[np.zeros(400), np.ones(800)]}).to_csv(log, index=False)
    cal = LoadCellCalibration(cells=("a",), units="N", time_column=None, pwm_column=None,
                              sample_rate_hz=100.0)
    sched = PwmSchedule(start_s=4.0, levels_pwm_us=(1520.0, 1540.0), dwell_s=3.0)
    table = read_loadcell(log, cal, sched)
    np.testing.assert_allclose(table["t"], np.arange(n) / 100.0)
    expect = pwm_from_schedule(table["t"].to_numpy(), sched, 1500.0)
    np.testing.assert_array_equal(table["pwm"], expect)
    assert (table["pwm"].iloc[[0, 399, 400, 699, 700, 999, 1000]].tolist()
            == [1500, 1500, 1520, 1520, 1540, 1540, 1500])
    assert table.attrs["metadata"]["time"]["source"] == "sample_rate"
    assert table.attrs["metadata"]["absolute_start"] is None
    assert table.attrs["metadata"]["tare"]["samples"] == 400


def test_over_rating_is_counted(tmp_path):
    log = tmp_path / "o.csv"
    pd.DataFrame({"time": np.arange(10.0), "pwm": 1500.0,
                  "a": [0, 0, 0, 0, 200, 0, 0, 0, 0, 0]}).to_csv(log, index=False)
    cal = LoadCellCalibration(cells=("a",), units="N", time_column="time", rating_kg=18.0)
    assert read_loadcell(log, cal).attrs["metadata"]["over_rating_samples"] == 1


# --- bad input -------------------------------------------------------------------------


def test_missing_columns_are_named(tmp_path):
    log = tmp_path / "m.csv"
    pd.DataFrame({"time": [0.0, 1.0], "pwm": 1500.0, "c1": 1.0}).to_csv(log, index=False)
    with pytest.raises(IngestError, match=r"missing column\(s\) c2, c3 \(the file has: "
                                          r"time, pwm, c1\)"):
        read_loadcell(log, CAL)


def test_non_numeric_cell_names_line(tmp_path):
    log = tmp_path / "bad.csv"
    log.write_text("time,pwm,c1,c2,c3\n0,1500,1,2,3\n0.005,1500,1,oops,3\n")
    with pytest.raises(IngestError, match=r"column 'c2' has non-numeric value 'oops' on line 3"):
        read_loadcell(log, CAL)


def test_empty_and_header_only(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_bytes(b"")
    with pytest.raises(IngestError, match="empty file"):
        read_loadcell(empty, CAL)
    head = tmp_path / "head.csv"
    head.write_text("time,pwm,c1,c2,c3\n")
    with pytest.raises(IngestError, match="no data rows"):
        read_loadcell(head, CAL)


def test_all_nan_channel(tmp_path):
    log = tmp_path / "nan.csv"
    log.write_text("time,pwm,c1,c2,c3\n0,1500,1,,3\n1,1500,1,,3\n")
    with pytest.raises(IngestError, match="cell column\\(s\\) c2 hold no numbers"):
        read_loadcell(log, CAL)


def test_no_neutral_start_and_tare_into_thrust(tmp_path):
    log = tmp_path / "hot.csv"
    pd.DataFrame({"time": np.arange(10.0), "pwm": 1600.0, "c1": 1.0, "c2": 1.0,
                  "c3": 1.0}).to_csv(log, index=False)
    with pytest.raises(IngestError, match="starts at pwm 1600 us, not at neutral 1500 us"):
        read_loadcell(log, CAL)
    with pytest.raises(IngestError, match=r"tare_s=5 s reaches into commanded thrust"):
        read_loadcell(log, replace(CAL, tare_s=5.0))


def test_no_pwm_source(tmp_path):
    log = tmp_path / "p.csv"
    pd.DataFrame({"time": [0.0, 1.0], "c1": 1.0, "c2": 1.0, "c3": 1.0}).to_csv(log, index=False)
    with pytest.raises(IngestError, match="no PWM"):
        read_loadcell(log, replace(CAL, pwm_column=None))
