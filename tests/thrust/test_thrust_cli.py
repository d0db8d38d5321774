"""``reconflab thrust`` / ``thrust-run`` end to end, and bad logs: one line, exit 2,
nothing written."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from thrust_synth import Rig, make_log

from pipeline.core.errors import ThrustFitError
from pipeline.core.io import Provenance, write_table
from pipeline.core.manifest import FilterSettings, LoadCellCalibration
from pipeline.filter.filtering import FilterParams, filter_loadcell_table
from pipeline.ingest.loadcell import loadcell_table
from pipeline.thrust import PlateauSettings, detect_plateaus, series_from_log

FS = 200.0
RIG = Rig(dwell_s=12.0, levels=tuple(float(v) for v in range(1500, 1701, 40)))


def _log(t: np.ndarray, pwm: np.ndarray, rng_seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(rng_seed)
    f = np.where(np.isfinite(pwm), 0.03 * (np.nan_to_num(pwm) - 1500), 0.0)
    return pd.DataFrame({"t": t, "pwm": pwm,
                         "cell_1": 0.5 * f + 3.0 + 0.2 * rng.standard_normal(t.size),
                         "cell_2": 0.5 * f - 1.0 + 0.2 * rng.standard_normal(t.size)})


def _write(tmp: Path, df: pd.DataFrame, name: str = "log.csv") -> Path:
    path = tmp / name
    df.to_csv(path, index=False)
    return path


def _bad_logs() -> dict[str, tuple[pd.DataFrame, str]]:
    t = np.arange(int(60 * FS)) / FS
    ramp = 1500 + 200 * t / t[-1]
    single = np.where(t < 30, 1500.0, 1500 + 200 * (t - 30) / 30)
    steps = np.repeat([1500.0, 1550.0, 1600.0, 1650.0], t.size // 4)
    nan_cells = _log(t, steps)
    nan_cells["cell_2"] = np.nan
    backwards = _log(t, steps)
    backwards.loc[5000, "t"] = backwards.loc[4000, "t"]
    return {
        "no plateau": (_log(t, ramp), r"no PWM plateau of at least 5 s"),
        "single plateau": (_log(t, single), r"1 distinct PWM level\(s\) \(1500 us\); fitting "
                                            r"K_L, K_Q and the offset needs at least 4"),
        "constant pwm": (_log(t, np.full(t.size, 1600.0)), r"PWM is constant at 1600 us"),
        "all-NaN cells": (nan_cells, r"column 'cell_2' is all NaN or empty"),
        "implausible pwm": (_log(t, steps / 1000.0), r"PWM ranges 1.5..1.65 us, outside any "
                                                     r"plausible command \(800..2200 us\)"),
        "pwm in percent": (_log(t, np.repeat([0.0, 25.0, 50.0, 75.0], t.size // 4)),
                           r"outside any plausible command"),
        "time backwards": (backwards, r"time goes backwards \(or repeats\) at row 5001: "
                                      r"24.995 s then 20 s"),
    }


@pytest.mark.parametrize("case", list(_bad_logs()))
def test_bad_logs_give_one_line_and_exit_2_and_write_nothing(case: str, cli,
                                                             tmp_path: Path) -> None:
    df, message = _bad_logs()[case]
    log = _write(tmp_path, df)
    out = tmp_path / "fit.json"
    fig = tmp_path / "fit.svg"
    status, err = cli("thrust", log, "--out", out, "--figure", fig)
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {log}: "), lines[0]
    assert re.search(message, lines[0]), lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv"]


@pytest.mark.parametrize("case", list(_bad_logs()))
def test_bad_logs_raise_thrust_fit_error_in_the_library(case: str) -> None:
    df, message = _bad_logs()[case]
    with pytest.raises(ThrustFitError, match=message):
        series = series_from_log(df, source="log.csv",
                                 calibration=LoadCellCalibration(cells=("cell_1", "cell_2"),
                                                                 units="N"),
                                 filter_params=FilterParams.from_settings(FilterSettings(),
                                                                          "loadcell"))
        plateaus = detect_plateaus(series.t, series.pwm, series.force,
                                   PlateauSettings(min_trim_s=series.settle_s), "log.csv")
        from pipeline.thrust import FitOptions, fit_calibration

        fit_calibration(plateaus.points(), FitOptions(offset=True), "log.csv")


def test_bad_table_and_options_give_one_line(cli, tmp_path: Path) -> None:
    table = _write(tmp_path, pd.DataFrame({"pwm": [1500, 1600, "x"], "thrust (N)": [0, 1, 2]}),
                   "chart.csv")
    out = tmp_path / "fit.json"
    status, err = cli("thrust", table, "--out", out)
    assert status == 2 and err.count("\n") == 1
    assert "row 4 (line 4 of a CSV): non-numeric or empty 'pwm'" in err
    good = _write(tmp_path, pd.DataFrame({"pwm": [1500, 1550, 1600, 1650],
                                          "thrust (N)": [0, 1.6, 3.5, 5.9]}), "good.csv")
    status, err = cli("thrust", good, "--out", out, "--range", "1700")
    assert (status, err) == (2, f"error: {good}: --pwm-range-us = \"1700\": expected LO:HI in "
                                "us (e.g. 1500:1700)\n")
    status, err = cli("thrust", good, "--out", out, "--range", "1800:1900")
    assert status == 2 and "no points inside --range 1800:1900 us" in err
    assert not out.exists()


def test_raw_log_end_to_end_with_figure(cli, tmp_path: Path) -> None:
    log = _write(tmp_path, make_log(RIG, 1))
    out, fig = tmp_path / "fit.json", tmp_path / "fit.svg"
    status, err = cli("thrust", log, "--out", out, "--figure", fig, "--vehicle", "standard")
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["input_kind"] == "log" and doc["vehicle"] == "standard"
    assert doc["K_L"] == pytest.approx(RIG.K_L, rel=0.1)
    assert doc["K_Q"] == pytest.approx(RIG.K_Q, rel=0.1)
    assert doc["K_L_ci95"][0] < doc["K_L"] < doc["K_L_ci95"][1]
    assert doc["weighted"] is True and doc["offset"] is not None
    assert len(doc["plateaus"]) == len(RIG.levels)
    # the first plateau (1500 us) is the tare segment: it observes the offset
    assert doc["tare"]["role"] == "plateau" and doc["tare"]["plateaus"] == [0]
    assert 0 < doc["tare"]["se_n"] < doc["plateaus"][0]["se"] * 1.5
    assert {"pwm", "mean", "std", "se", "samples", "t_start", "t_end", "direction"} <= set(
        doc["plateaus"][0])
    assert doc["provenance"]["parameters"]["filter"]["mean_window"] == 500
    assert fig.read_text().lstrip().startswith("<?xml")
    assert (tmp_path / "fit.svg.provenance.json").exists()


def _campaign(tmp: Path, schedule: bool, fit: str = "") -> tuple[Path, Path]:
    """A campaign with one thrust run and its filtered table made by the pipeline stages
    (``fit``: the run's [fit] table, TOML)."""
    raw = make_log(RIG, 2)
    (tmp / "standard.toml").write_text("name = 'standard'\n")
    raw.to_csv(tmp / "thrust_standard.csv", index=False)
    sched = ""
    if schedule:
        levels = ", ".join(f"{v:g}" for v in RIG.levels)
        sched = (f"[runs.thrust_standard.pwm_schedule]\nstart_s = 0.0\nlevels_pwm_us = [{levels}]\n"
                 f"dwell_s = {RIG.dwell_s}\n")
    (tmp / "campaign.toml").write_text(
        "[vehicles.standard]\nparams = 'standard.toml'\n\n"
        "[loadcell]\nunits = 'N'\nrating_kg = 18.0\nresolution_n = 0.05\n\n"
        "[runs.thrust_standard]\nkind = 'thrust'\nvehicle = 'standard'\n"
        "files = ['thrust_standard.csv']\n" + sched
        + (f"[runs.thrust_standard.fit]\n{fit}\n" if fit else "")
        + "\n[runs.hydro]\nkind = 'thrust'\nvehicle = 'standard'\nfiles = ['thrust_standard.csv']\n")
    cal = LoadCellCalibration(units="N", rating_kg=18.0, resolution_n=0.05)
    t = raw["t"].to_numpy()
    table = loadcell_table(t - t[0], raw["pwm"].to_numpy(),
                           raw[["cell_1", "cell_2", "cell_3"]].to_numpy().T, cal)
    filtered = filter_loadcell_table(table, FilterParams.from_settings(FilterSettings(),
                                                                       "loadcell"))
    if schedule:
        filtered = filtered.drop(columns="pwm")
    path = tmp / "loadcell_filtered.parquet"
    write_table(path, filtered, Provenance("filter"), filtered.attrs["metadata"])
    return tmp / "campaign.toml", path


@pytest.mark.parametrize("schedule", [False, True])
def test_thrust_run_from_the_manifest(cli, tmp_path: Path, schedule: bool) -> None:
    manifest, filtered = _campaign(tmp_path, schedule)
    out = tmp_path / "thrust_fit.json"
    status, err = cli("thrust-run", manifest, "thrust_standard", "--in", filtered, "--out", out)
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["run"] == "thrust_standard" and doc["vehicle"] == "standard"
    assert doc["loadcell"] == {"rating_kg": 18.0, "resolution_n": 0.05, "neutral_pwm": 1500.0,
                              "units": "N"}
    assert doc["K_L"] == pytest.approx(RIG.K_L, rel=0.1)
    assert doc["K_Q"] == pytest.approx(RIG.K_Q, rel=0.1)
    assert [p["pwm"] for p in doc["plateaus"]] == list(RIG.levels)
    assert doc["tare"]["role"] == "plateau"  # the filtered table keeps the ingest's tare
    assert ("schedule" in doc["notes"][0]) is schedule
    inputs = [Path(i["path"]).name for i in doc["provenance"]["inputs"]]
    # the vehicle's file too: the fit is checked against the vehicle's weight
    assert inputs == ["loadcell_filtered.parquet", "campaign.toml", "standard.toml"]
    # the same file through the standalone command gives the same curve
    out2 = tmp_path / "standalone.json"
    if not schedule:
        assert cli("thrust", filtered, "--out", out2) == (0, "")
        other = json.loads(out2.read_text())
        assert other["input_kind"] == "filtered"
        assert other["K_L"] == pytest.approx(doc["K_L"], rel=1e-12)


def test_thrust_run_takes_the_fit_settings_of_the_manifest(cli, tmp_path: Path) -> None:
    """[runs.X.fit] steers thrust-run (which make calls without options); an option given on
    the command line wins over it."""
    fit = "deadband_us = 12.0\nweighted = false\npwm_range_us = [1500, 1660]\nmin_dwell_s = 8.0"
    manifest, filtered = _campaign(tmp_path, False, fit)
    out = tmp_path / "fit.json"
    assert cli("thrust-run", manifest, "thrust_standard", "--in", filtered, "--out", out) == (0, "")
    doc = json.loads(out.read_text())
    assert (doc["deadband"], doc["weighted"], doc["pwm_range_requested"]) == (12.0, False, [1500, 1660])
    assert max(p["pwm"] for p in doc["plateaus"] if p["used"]) == 1660
    params = doc["provenance"]["parameters"]
    assert params["plateaus"]["min_duration_s"] == 8.0 and params["fit"]["deadband_us"] == 12.0
    plain = tmp_path / "plain.json"
    (tmp_path / "plain").mkdir()
    manifest2, _ = _campaign(tmp_path / "plain", False)
    assert cli("thrust-run", manifest2, "thrust_standard", "--in", filtered, "--out", plain) == (0, "")
    assert json.loads(plain.read_text())["K_L"] != doc["K_L"]  # the settings change the fit
    over = tmp_path / "over.json"
    status, err = cli("thrust-run", manifest, "thrust_standard", "--in", filtered, "--out", over,
                      "--deadband", "0", "--range", "1500:1700")
    assert (status, err) == (0, "")
    doc2 = json.loads(over.read_text())
    assert (doc2["deadband"], doc2["weighted"], doc2["pwm_range_requested"]) == (0.0, False, [1500, 1700])


def test_bad_fit_option_is_one_line(cli, tmp_path: Path) -> None:
    manifest, filtered = _campaign(tmp_path, False)
    out = tmp_path / "fit.json"
    status, err = cli("thrust-run", manifest, "thrust_standard", "--in", filtered, "--out", out,
                      "--min-dwell-s", "0")
    assert (status, err) == (2, f"error: {filtered}: --min-dwell-s = 0.0: must be positive, "
                                "got 0.0\n")
    status, err = cli("thrust-run", manifest, "thrust_standard", "--in", filtered, "--out", out,
                      "--min-dwell", "0")  # the option's old name
    assert status == 2 and "--min-dwell-s = 0.0: must be positive" in err
    assert not out.exists()


def test_thrust_run_rejects_unknown_runs(cli, tmp_path: Path) -> None:
    manifest, filtered = _campaign(tmp_path, False)
    out = tmp_path / "thrust_fit.json"
    status, err = cli("thrust-run", manifest, "nope", "--in", filtered, "--out", out)
    assert status == 2 and "no run named 'nope' (runs: thrust_standard, hydro)" in err
    assert not out.exists()


def test_fit_file_feeds_the_model_thrust_curve(cli, t200_16v, tmp_path: Path) -> None:
    model = pytest.importorskip("model")
    out = tmp_path / "fit.json"
    assert cli("thrust", t200_16v, "--out", out, "--separate-reverse") == (0, "")
    doc = json.loads(out.read_text())
    curve = model.ThrustCurve.from_fit(doc)
    pwm = np.array([1100.0, 1300.0, 1500.0, 1600.0, 1900.0])
    from pipeline.thrust.document import curve_from_document

    np.testing.assert_allclose(curve.thrust(pwm), curve_from_document(doc, pwm), rtol=1e-12)


def test_raw_counts_with_cell_scale_match_the_log_in_newtons(cli, tmp_path: Path) -> None:
    df = make_log(RIG, 4)
    counts = df.copy()
    for c in ("cell_1", "cell_2", "cell_3"):
        counts[c] = np.round(df[c] / 0.05) + 100  # the cells already step by 0.05 N
    n_log, c_log = _write(tmp_path, df, "newtons.csv"), _write(tmp_path, counts, "counts.csv")
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert cli("thrust", n_log, "--out", a) == (0, "")
    assert cli("thrust", c_log, "--out", b, "--cell-scale", "0.05", "--cell-offset",
               "100") == (0, "")
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert db["K_L"] == pytest.approx(da["K_L"], rel=1e-9)
    assert db["K_Q"] == pytest.approx(da["K_Q"], rel=1e-9)
    status, err = cli("thrust", c_log, "--out", b, "--cell-scale", "0.05,0.05")
    assert (status, err) == (2, f"error: {c_log}: --cell-scale = \"0.05,0.05\": give one value "
                                "or one per cell (3), got 2\n")


def test_raw_log_cutoff_above_nyquist_names_the_option(cli, tmp_path: Path) -> None:
    log = _write(tmp_path, make_log(RIG, 4), "newtons.csv")
    out = tmp_path / "fit.json"
    status, err = cli("thrust", log, "--out", out, "--cutoff-hz", "150")
    rate = 1.0 / float(np.median(np.diff(make_log(RIG, 4)["t"])))
    assert (status, err) == (2, f"error: {log}: --cutoff-hz = 150.0: above the Nyquist "
                                f"frequency ({rate / 2:g} Hz) of the {rate:g} Hz stream; "
                                f"choose less than {rate / 2:g}\n")
    assert not out.exists()
