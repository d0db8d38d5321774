"""The checks of a thrust fit that looks fine and may not be: outlying plateaus against the
rig's plateau-to-plateau spread (kept or excluded), every plateau in the hysteresis table,
a systematic up/down difference with its paired t interval, and the stated minimums of
points, tare samples and rows in plateaus (generated logs: qc_synth, tare_synth; the rpm
log of test_command_units)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from qc_synth import SE_N, UP_DOWN, plateau_means, staircase_log, thrust_n, total_sd

from pipeline.thrust.checks import review_fit
from pipeline.thrust.fit import FitOptions, fit_calibration
from pipeline.thrust.minimums import MIN_TARE_SAMPLES, check_minimums
from pipeline.thrust.outliers import bonferroni_threshold, outlier_test
from pipeline.thrust.plateaus import Plateau
from pipeline.thrust.points import ThrustPoints
from pipeline.thrust.updown import updown_difference

OPTS = FitOptions(offset=True)


def _cal(pwm: np.ndarray, y: np.ndarray):
    return fit_calibration(ThrustPoints(pwm, y, np.full(pwm.size, SE_N)), OPTS)


# --- the outlier test ----------------------------------------------------------------------


def test_bonferroni_threshold_is_the_stated_quantile():
    from scipy import stats

    assert bonferroni_threshold(21) == pytest.approx(stats.norm.ppf(1 - 0.05 / 42))
    assert bonferroni_threshold(21, dof=15) == pytest.approx(stats.t.ppf(1 - 0.05 / 42, 15))
    assert bonferroni_threshold(1) == pytest.approx(1.959964, abs=1e-6)


def test_against_each_plateaus_own_se_every_plateau_would_be_an_outlier():
    """The rig's spread (3 % of the thrust) is 5 to 125 times the plateaus' se: tested
    against se alone most plateaus are flagged; against the total sd none is."""
    pwm, y = plateau_means(np.random.default_rng([2304, 0]))
    cal = _cal(pwm, y)
    own = outlier_test(cal, np.full(pwm.size, SE_N))
    assert len(own.flagged) > pwm.size // 2
    assert outlier_test(cal, total_sd(pwm)).flagged == ()
    assert outlier_test(cal).flagged == ()  # the fallback: the fit's own scatter


def test_false_alarms_with_the_total_sd_given_are_at_alpha():
    """Family-wise level 5 % over 21 plateaus (Bonferroni: 1 - (1 - 0.05/21)^21 = 4.88 %).
    300 clean logs (seeds [2305, 0..299]): expected 14.6 flagged, binomial sd 3.7; two-sided
    3 sd: 4..26 (0 would be a test that never fires, 30 a threshold too low)."""
    flagged = 0
    for i in range(300):
        pwm, y = plateau_means(np.random.default_rng([2305, i]))
        flagged += bool(outlier_test(_cal(pwm, y), total_sd(pwm)).flagged)
    assert 4 <= flagged <= 26, flagged


def test_false_alarms_of_the_fallback_are_near_alpha():
    """The fallback (scatter from the residuals, leave-one-out z, Student's t): 100 clean
    logs (seeds [2306, 0..99]); measured 5.3 % on 300 logs. Expected about 5, binomial sd
    2.2: 1..12 (two-sided; 0 of 100 has probability 0.6 % at 5 %)."""
    flagged = 0
    for i in range(100):
        pwm, y = plateau_means(np.random.default_rng([2306, i]))
        flagged += bool(outlier_test(_cal(pwm, y)).flagged)
    assert 1 <= flagged <= 12, flagged


def test_a_motor_start_plateau_far_off_the_curve_is_flagged():
    """Plateau 1 (1520 us, the first with the motor running) 0.15 N high: 7 times the rig's
    spread there (3 % of 0.72 N). Given the total sd it is found in every one of 100 logs
    (seeds [2308, 0..99]) and, stepwise, alone in all but the 5 % the level allows (at
    least 89: 3 binomial sd below 95); by the fallback in 91 of 100 (measured): at least 30
    of 40."""
    pwm0 = np.asarray(UP_DOWN)
    hits = alone = 0
    for i in range(100):
        pwm, y = plateau_means(np.random.default_rng([2308, i]), shift=(1, 0.15))
        test = outlier_test(_cal(pwm, y), total_sd(pwm0))
        hits += 1 in test.flagged
        alone += test.flagged == (1,)
    assert hits == 100 and alone >= 89, (hits, alone)
    hits = 0
    for i in range(40):
        pwm, y = plateau_means(np.random.default_rng([2308, i]), shift=(1, 0.15))
        hits += 1 in outlier_test(_cal(pwm, y)).flagged
    assert hits >= 30, hits


def test_total_sd_as_an_array_or_a_callable_gives_the_same_test():
    pwm, y = plateau_means(np.random.default_rng([2304, 1]), shift=(4, 0.5))
    cal = _cal(pwm, y)
    by_array = outlier_test(cal, total_sd(pwm))
    by_call = outlier_test(cal, lambda pts: total_sd(pts.pwm))
    assert [p.z for p in by_array.plateaus] == pytest.approx([p.z for p in by_call.plateaus])
    assert by_array.flagged == by_call.flagged == (4,)
    assert by_array.reference == "normal" and outlier_test(cal).reference == "student-t"
    with pytest.raises(ValueError, match="3 values for 21 points"):
        outlier_test(cal, np.ones(3))


def test_z_is_the_residual_over_its_own_standard_deviation():
    """With the total sd given, z_i = r_i / (sd_i sqrt(1 - h_ii)) has unit variance: over
    400 logs (seeds [2309, 0..399]) the pooled variance of the z of the 21 plateaus is 1
    within 3 of its sd (sqrt(2 / 8400) relative, about 0.046, counting the z as
    independent; they are weakly correlated)."""
    zs = []
    for i in range(400):
        pwm, y = plateau_means(np.random.default_rng([2309, i]))
        zs += [p.z for p in outlier_test(_cal(pwm, y), total_sd(pwm)).plateaus]
    assert float(np.var(zs)) == pytest.approx(1.0, abs=0.15)


# --- a log through the command: flagged, kept or excluded, every plateau on the page ---------


@pytest.fixture(scope="module")
def motor_start_log(tmp_path_factory) -> Path:
    """20 s tare (plateau 0, "start"), up 1520..1700 and down to 1500; the motor-start
    plateau 1 (1520 us) 0.2 N high."""
    path = tmp_path_factory.mktemp("qc") / "log.csv"
    staircase_log(2310, shift=(1, 0.2)).to_csv(path, index=False)
    return path


def test_outlier_kept_is_flagged_in_the_document(cli, tmp_path: Path, motor_start_log: Path):
    out = tmp_path / "f.json"
    assert cli("thrust", motor_start_log, "--out", out) == (0, "")
    doc = json.loads(out.read_text())
    block = doc["outliers"]
    assert block["action"] == "keep" and block["flagged"] == [1] and block["excluded"] == []
    assert "Bonferroni" in block["method"] and block["alpha"] == 0.05
    assert doc["plateaus"][1]["used"] is True
    assert any(w.startswith("plateau 1 (1520 us, up) lies +0.") and "kept in the fit" in w
               for w in doc["warnings"])


def test_outlier_excluded_refits_without_it(cli, tmp_path: Path, motor_start_log: Path):
    out, kept = tmp_path / "f.json", tmp_path / "kept.json"
    assert cli("thrust", motor_start_log, "--out", out, "--outliers", "exclude") == (0, "")
    assert cli("thrust", motor_start_log, "--out", kept) == (0, "")
    doc, keep = json.loads(out.read_text()), json.loads(kept.read_text())
    [gone] = doc["outliers"]["excluded"]
    assert gone["index"] == 1 and abs(gone["z"]) > gone["threshold"]
    assert [p["used"] for p in doc["plateaus"]] == [i != 1 for i in range(len(doc["plateaus"]))]
    assert 1 not in {r["point"] for r in doc["residuals"]}
    assert doc["points"] == keep["points"] - 1
    assert any("excluded from the fit" in w for w in doc["warnings"])
    # the low plateau 0.2 N high pulled K_L up; without it the fit is nearer the truth
    assert abs(doc["K_L"] - 3.123e-2) < abs(keep["K_L"] - 3.123e-2)


def test_the_hysteresis_table_shows_every_plateau_with_its_flags(cli, tmp_path: Path,
                                                                  motor_start_log: Path):
    from pipeline.report.thrust_checks import check_items, levels_table, outlier_table

    out = tmp_path / "f.json"
    assert cli("thrust", motor_start_log, "--out", out) == (0, "")
    doc = json.loads(out.read_text())
    table = levels_table(doc, str(out))
    listed = [int(w.split()[0]) for row in table.rows for w in row[5].split(", ")]
    assert sorted(listed) == [p["index"] for p in doc["plateaus"]]  # the start one too
    by_pwm = {row[0]: row for row in table.rows}
    assert by_pwm[1500.0][1] is not None  # the start plateau's mean (not in doc's hysteresis)
    assert "1: outlier" in by_pwm[1520.0][6] and "kept" in by_pwm[1520.0][6]
    assert 1500.0 not in {h["pwm"] for h in doc["hysteresis"]}
    rows = outlier_table(doc).rows
    assert [r[0] for r in rows] == [p["index"] for p in doc["plateaus"]]
    assert [r[9] for r in rows if r[9]] == ["kept"]
    assert any(i.startswith("plateau 1 (1520 us, up)") for i in check_items(doc))


# --- the systematic up/down difference ---------------------------------------------------------


def _plateaus(pwm: np.ndarray, y: np.ndarray) -> tuple[Plateau, ...]:
    out = []
    for i, (p, m) in enumerate(zip(pwm, y, strict=True)):
        direction = "start" if i == 0 else ("up" if p > pwm[i - 1] else "down")
        out.append(Plateau(index=i, pwm=float(p), direction=direction, t_step=10.0 * i,
                           t_stop=10.0 * i + 10, t_start=10.0 * i + 2, t_end=10.0 * i + 9,
                           mean=float(m), std=0.1, se=SE_N, samples=1000, n_eff=100.0))
    return tuple(out)


def test_paired_interval_covers_the_true_difference_at_95_percent():
    """Down reads 0.012 N higher at every level, the rig's spread 0.05 % of the thrust: over
    400 staircases (seeds [2307, 0..399]) the 95 % paired t interval holds 0.012 N in
    95 % +- 3 binomial sd (1.09 %): 367..393 (two-sided: too wide fails too)."""
    covered = 0
    for i in range(400):
        pwm, y = plateau_means(np.random.default_rng([2307, i]), down_offset_n=0.012,
                               tau_rel=5e-4)
        ud = updown_difference(_plateaus(pwm, y))
        covered += ud.ci95[0] <= 0.012 <= ud.ci95[1]
        assert ud.levels == 9  # 1520..1680; 1500 was the start, then reached from above
    assert 367 <= covered <= 393, covered


def test_updown_needs_two_levels_both_ways():
    pwm = np.array([1500.0, 1600.0, 1700.0, 1600.0])
    assert updown_difference(_plateaus(pwm, thrust_n(pwm))) is None


def test_a_systematic_difference_is_stated_in_one_sentence(cli, tmp_path: Path):
    from pipeline.report.thrust_checks import check_items, updown_text

    log = tmp_path / "log.csv"
    staircase_log(2311, down_offset_n=0.012, tau_rel=5e-4).to_csv(log, index=False)
    out = tmp_path / "f.json"
    assert cli("thrust", log, "--out", out) == (0, "")
    doc = json.loads(out.read_text())
    ud = doc["updown"]
    assert ud["excludes_zero"] and ud["levels"] == 9 and ud["higher_down"] == 9
    assert ud["ci95"][0] <= 0.012 <= ud["ci95"][1] and ud["ci95"][0] > 0
    sentence = ud["sentence"]
    assert sentence.startswith("Going down reads 0.01") and "N higher than going up" in sentence
    assert sentence in check_items(doc) and updown_text(doc) == sentence
    # the same rig without the difference: the interval contains 0, no warning sentence
    staircase_log(2311, tau_rel=5e-4).to_csv(log, index=False)
    assert cli("thrust", log, "--out", out) == (0, "")
    doc = json.loads(out.read_text())
    assert not doc["updown"]["excludes_zero"]
    assert doc["updown"]["sentence"].startswith("No systematic up/down difference")
    assert doc["updown"]["sentence"] not in check_items(doc)


# --- the stated minimums -----------------------------------------------------------------------


def test_the_rpm_log_with_four_levels_warns(cli, tmp_path: Path):
    """test_command_units' rpm log: 4 levels after the tare, 5 plateaus for K_L, K_Q and the
    offset: dof 2, and R^2 near 1 says nothing."""
    rate, dwell = 50.0, 12.0
    cmd = np.repeat([0.0, 4000.0, 8000.0, 12000.0, 16000.0], int(dwell * rate))
    force = 1e-5 * cmd + 3e-8 * cmd * cmd
    rng = np.random.default_rng(11)
    log = tmp_path / "log.csv"
    pd.DataFrame({"t": np.arange(cmd.size) / rate, "pwm": cmd,
                  "cell_1": force + 0.3 + 0.01 * force.max() * rng.standard_normal(cmd.size)}
                 ).to_csv(log, index=False)
    out = tmp_path / "f.json"
    assert cli("thrust", log, "--out", out, "--command-unit", "rpm") == (0, "")
    doc = json.loads(out.read_text())
    assert doc["R2"] > 0.999
    [warning] = [w for w in doc["warnings"] if "dof" in w]
    assert warning.startswith("only 5 plateaus fitted for 3 parameters (K_L, K_Q, offset): "
                              "dof = 2, below the minimum of 4 (at least 7 points)")
    assert f"R^2 = {doc['R2']:.4f}" in warning
    assert doc["minimums"]["curves"]["both"] == {"points": 5, "parameters": 3, "dof": 2,
                                                 "min_points": 7}


def test_a_jittery_rpm_command_leaves_most_rows_outside_plateaus(cli, tmp_path: Path):
    """A 10 Hz log whose measured rpm jitters (sd 80 rpm, tolerance 50) on 6 of its 10
    levels: only the tare and 4 steady levels are plateaus, 750 of 1650 rows."""
    rate, dwell = 10.0, 15.0
    levels = np.arange(4000.0, 13001.0, 1000.0)
    rng = np.random.default_rng(2312)
    cmd = np.repeat(np.r_[0.0, levels], int(dwell * rate))
    jitter = np.repeat(np.r_[False, [i % 5 not in (0, 3) for i in range(10)]], int(dwell * rate))
    cmd = cmd + np.where(jitter, 80.0 * rng.standard_normal(cmd.size), 0.0)
    force = 1e-5 * cmd + 3e-8 * cmd * cmd
    log = tmp_path / "log.csv"
    pd.DataFrame({"t": np.arange(cmd.size) / rate, "pwm": np.round(cmd),
                  "cell_1": force + 0.3 + 0.01 * rng.standard_normal(cmd.size)}
                 ).to_csv(log, index=False)
    out = tmp_path / "f.json"
    assert cli("thrust", log, "--out", out, "--command-unit", "rpm",
               "--mean-window-s", "1") == (0, "")
    doc = json.loads(out.read_text())
    assert len(doc["plateaus"]) == 5
    share = [w for w in doc["warnings"] if "rows" in w]
    assert share == [f"only {doc['minimums']['plateau_rows']} of the 1650 rows (45 %) lie in "
                     "the plateaus found (fewer than 50 %; 5 fitted): the command jitters "
                     "beyond the PWM tolerance or holds too briefly; check --pwm-tolerance-us "
                     "and --min-dwell-s"]
    assert any("dof = 2" in w for w in doc["warnings"])


def test_a_tare_of_two_samples_warns_with_its_se():
    """The issue's tare: 2 samples (tare_s = 0.01 s at 200 Hz)."""
    from tare_synth import tare_log

    from pipeline.core.manifest import FilterSettings, LoadCellCalibration
    from pipeline.filter.filtering import FilterParams
    from pipeline.thrust import PlateauSettings, detect_plateaus, series_from_log
    from pipeline.thrust.plateaus import tare_reference

    df, _ = tare_log("tare_first", 2313)
    series = series_from_log(df, source="log", calibration=LoadCellCalibration(
        units="N", tare_s=0.01), filter_params=FilterParams.from_settings(FilterSettings(),
                                                                          "loadcell"))
    plateaus = detect_plateaus(series.t, series.pwm, series.force,
                               PlateauSettings(min_trim_s=series.settle_s))
    tare = tare_reference(plateaus, series.metadata)
    assert tare is not None and tare.samples == 2
    cal = fit_calibration(plateaus.points(), OPTS, "log", tare)
    _, review = review_fit(cal, lambda pts: cal, plateaus, tare=tare, rows=len(series.t))
    [warning] = [w for w in review.warnings if "tare" in w]
    assert warning.startswith("the tare is the mean of only 2 sample(s) (0.000-0.005 s, "
                              f"se {tare.se_n:.3g} N), below the minimum of 20")
    doc = review.document()["minimums"]
    assert (doc["tare_samples"], doc["tare_se_n"]) == (2, tare.se_n)
    # the same tare of 20 samples: no warning
    enough = replace(tare, samples=MIN_TARE_SAMPLES)
    assert not [w for w in check_minimums(cal, enough).warnings if "tare" in w]


def test_enough_points_and_tare_give_no_warning():
    pwm, y = plateau_means(np.random.default_rng([2304, 2]))
    m = check_minimums(_cal(pwm, y))
    assert m.warnings == () and m.curves == {"both": (21, 3, 18)}


def test_the_run_page_puts_the_checks_first(cli, tmp_path: Path, motor_start_log: Path):
    """The thrust run's page: a "Check before use" list of the warnings (here the excluded
    motor-start plateau) above the fit, the up/down sentence above the hysteresis table."""
    from pipeline.core.manifest import Run
    from pipeline.report.inputs import RunData
    from pipeline.report.run_page import run_sections

    out = tmp_path / "f.json"
    assert cli("thrust", motor_start_log, "--out", out, "--outliers", "exclude") == (0, "")
    doc = json.loads(out.read_text())
    sections = run_sections(RunData(run=Run("t", "thrust", (Path("t.csv"),)), files={},
                                    fit=doc))
    first = sections[0]
    assert (first.id, first.css) == ("checks", "warnings")
    assert any("plateau 1 (1520 us, up)" in i and "excluded from the fit" in i
               for i in first.items)
    models = next(s for s in sections if s.id == "models")
    assert [t.id for t in models.tables] == ["thrust_models", "hysteresis", "outliers"]
    assert models.text == doc["updown"]["sentence"]
    # a clean fit has no such list
    clean = {k: v for k, v in doc.items() if k not in ("warnings", "updown")}
    assert run_sections(RunData(run=Run("t", "thrust", (Path("t.csv"),)), files={},
                                fit=clean))[0].id == "thrust"


def test_an_exclusion_that_leaves_too_few_levels_keeps_the_plateaus_and_says_so():
    from pipeline.core.errors import ThrustFitError
    from pipeline.thrust.plateaus import PlateauSet

    pwm, y = plateau_means(np.random.default_rng([2304, 3]), shift=(4, 1.0))  # 7.7 sd
    cal = _cal(pwm, y)
    plateaus = PlateauSet(_plateaus(pwm, y), 1.0, False, 200.0, ())

    def refuse(points):
        raise ThrustFitError("log", "3 point(s) at 3 distinct PWM level(s)")

    final, review = review_fit(cal, refuse, plateaus, action="exclude")
    assert final is cal and review.excluded == () and review.test.flagged == (4,)
    assert review.warnings[0] == ("the outlying plateaus could not be excluded (3 point(s) "
                                  "at 3 distinct PWM level(s)); they are kept")
    assert "kept in the fit" in review.warnings[1]
