"""The thrust fit on BlueRobotics' T200 chart (tests/data/t200): known values, an
independent least-squares route, the deadband, forward versus reverse, units."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from scipy.optimize import curve_fit
from thrust_data import G0, T200, t200_points

from pipeline.core.errors import ThrustFitError
from pipeline.thrust import (
    CLASSIC,
    QUADRATIC,
    FitOptions,
    ThrustPoints,
    estimate_deadband,
    fit_calibration,
    points_from_table,
)


def _window(volts: int, lo: float, hi: float) -> ThrustPoints:
    pwm, f = t200_points(volts)
    m = (pwm >= lo) & (pwm <= hi)
    return ThrustPoints(pwm[m], f[m])


def test_16v_forward_matches_independent_lstsq_and_the_stated_values() -> None:
    pts = _window(16, 1500, 1700)
    assert len(pts) == 51
    fit = fit_calibration(pts, FitOptions()).forward.quadratic
    n = pts.pwm - 1500.0
    design = np.column_stack([n, np.abs(n) * n])
    ref, *_ = np.linalg.lstsq(design, pts.force, rcond=None)
    np.testing.assert_allclose(fit.values, ref, rtol=1e-9, atol=0)
    resid = pts.force - design @ ref
    r2 = 1 - resid @ resid / np.sum((pts.force - pts.force.mean()) ** 2)
    assert fit.r2 == pytest.approx(r2, rel=1e-9)
    # the numbers (unweighted, no deadband, all points 1500..1700)
    assert fit["K_L"] == pytest.approx(2.05e-2, abs=0.005e-2)
    assert fit["K_Q"] == pytest.approx(3.57e-4, abs=0.005e-4)
    assert fit.r2 == pytest.approx(0.995, abs=0.0005)
    assert fit.rmse == pytest.approx(np.sqrt(np.mean(resid**2)), rel=1e-9)


def test_16v_standard_errors_match_curve_fit() -> None:
    pts = _window(16, 1500, 1700)
    fit = fit_calibration(pts, FitOptions()).forward.quadratic

    def model(pwm: np.ndarray, kl: float, kq: float) -> np.ndarray:
        n = pwm - 1500.0
        return kl * n + kq * np.abs(n) * n

    popt, pcov = curve_fit(model, pts.pwm, pts.force, p0=[0.02, 3e-4])
    np.testing.assert_allclose(fit.values, popt, rtol=1e-7)
    np.testing.assert_allclose(fit.cov, pcov, rtol=1e-6)
    # 95 % intervals: estimate +- t(0.975, 49) se
    assert fit.dof == 49
    half = fit.ci95[:, 1] - fit.values
    np.testing.assert_allclose(half, 2.0096 * fit.se, rtol=1e-4)


def test_cli_reproduces_the_fit_from_the_vendor_file(cli, t200_16v, tmp_path) -> None:
    out = tmp_path / "fit.json"
    status, err = cli("thrust", t200_16v, "--out", out, "--range", "1500:1700")
    assert (status, err) == (0, "")
    doc = json.loads(out.read_text())
    assert doc["columns"] == {"pwm_column": "PWM (µs)", "force_column": "Force (Kg f)",
                              "force_unit": "kgf"}
    pts = _window(16, 1500, 1700)
    n = pts.pwm - 1500.0
    ref, *_ = np.linalg.lstsq(np.column_stack([n, np.abs(n) * n]), pts.force, rcond=None)
    assert [doc["K_L"], doc["K_Q"]] == pytest.approx(list(ref), rel=1e-9)
    assert doc["weighted"] is False and doc["offset"] is None
    assert doc["pwm_range"] == [1500.0, 1700.0]
    assert doc["preferred"] == QUADRATIC
    assert sum(p["used"] for p in doc["plateaus"]) == 51
    assert len(doc["residuals"]) == 51
    assert doc["provenance"]["inputs"][0]["sha256"] == doc["source_sha256"]


@pytest.mark.parametrize(("volts", "lo", "hi"), [(16, 1472.0, 1528.0), (12, 1464.0, 1536.0)])
def test_deadband_estimate_lands_on_the_zero_force_range(volts: int, lo: float,
                                                         hi: float) -> None:
    pwm, f = t200_points(volts)
    est = estimate_deadband(ThrustPoints(pwm, f), 1500.0)
    assert est.lo == pytest.approx(lo, abs=4.0)
    assert est.hi == pytest.approx(hi, abs=4.0)
    assert est.half_width == pytest.approx((hi - lo) / 2, abs=4.0)
    # the zero-force range of the data itself
    zero = pwm[f == 0.0]
    assert (zero.min(), zero.max()) == (lo, hi)


def test_shifted_deadband_fits_the_t200_better_than_zeroed_or_none() -> None:
    pts = _window(16, 1500, 1700)
    rmse = {}
    for form, db in (("shifted", "auto"), ("zeroed", "auto"), ("shifted", 0.0)):
        pwm, f = t200_points(16)
        cal = fit_calibration(ThrustPoints(pwm, f), FitOptions(
            deadband_us=db, deadband_form=form, pwm_range_us=(1500, 1700)))
        rmse[(form, db)] = cal.forward.quadratic.rmse
        assert len(cal.forward.points) == len(pts)
    assert rmse[("shifted", "auto")] == pytest.approx(0.099, abs=0.002)
    assert rmse[("zeroed", "auto")] == pytest.approx(0.331, abs=0.002)
    assert rmse[("shifted", 0.0)] == pytest.approx(0.384, abs=0.002)


def test_reverse_and_forward_differ_as_the_data_says() -> None:
    pwm, f = t200_points(16)
    cal = fit_calibration(ThrustPoints(pwm, f), FitOptions(reverse="separate",
                                                           deadband_us="auto"))
    fwd, rev = cal.forward.quadratic, cal.reverse.quadratic
    # the T200 pushes less in reverse: at full throttle 4.07 kgf against 5.25 kgf
    data_ratio = abs(f[pwm == 1100][0]) / f[pwm == 1900][0]
    assert data_ratio == pytest.approx(0.776, abs=0.001)
    fit_ratio = -cal.thrust(np.array([1100.0]))[0] / cal.thrust(np.array([1900.0]))[0]
    assert fit_ratio == pytest.approx(data_ratio, rel=0.03)
    # both coefficients differ beyond their 95 % intervals
    for name in ("K_L", "K_Q"):
        (flo, fhi), (rlo, rhi) = fwd.ci_of(name), rev.ci_of(name)
        assert fhi < rlo or rhi < flo, name
    assert rev["K_Q"] < fwd["K_Q"]
    # one curve over both directions fits clearly worse than two
    both = fit_calibration(ThrustPoints(pwm, f), FitOptions(deadband_us="auto")).forward
    assert both.quadratic.rmse > 1.5 * max(fwd.rmse, rev.rmse)


def test_eq34_preferred_over_the_classic_law_by_aic() -> None:
    cal = fit_calibration(_window(16, 1500, 1700), FitOptions())
    side = cal.forward
    assert side.quadratic.aic < side.classic.aic - 10
    assert side.preferred == QUADRATIC
    # the classic law is its own least-squares solution
    n = side.points.pwm - 1500.0
    ref, *_ = np.linalg.lstsq((np.abs(n) * n)[:, None], side.points.force, rcond=None)
    assert side.classic["K"] == pytest.approx(ref[0], rel=1e-9)
    # on |n| n data plus noise the classic law usually wins: AIC prefers eq. 34 only when
    # its extra parameter lowers -2 log L by more than 2 (chi^2_1 > 2: about 16 % of cases)
    rng = np.random.default_rng(0)
    p = np.arange(1500.0, 1701.0, 10.0)
    wins = 0
    for _ in range(100):
        y = 4e-4 * (p - 1500) ** 2 + 0.05 * rng.standard_normal(p.size)
        wins += fit_calibration(ThrustPoints(p, y), FitOptions()).forward.preferred == CLASSIC
    assert 74 <= wins <= 94


@pytest.mark.parametrize(("unit", "scale"), [("kgf", 1.0), ("gf", 1000.0), ("N", G0)])
def test_force_units_convert_to_newtons(unit: str, scale: float) -> None:
    df = pd.read_csv(T200 / "T200_16V.csv")
    table = pd.DataFrame({"pwm": df["PWM (µs)"], "force": df["Force (Kg f)"] * scale})
    pts, cols = points_from_table(table, force_unit=unit)
    assert cols == {"pwm_column": "pwm", "force_column": "force", "force_unit": unit}
    np.testing.assert_allclose(pts.force, df["Force (Kg f)"].to_numpy() * G0, rtol=1e-12)


def test_table_columns_must_be_unambiguous_and_the_unit_stated() -> None:
    table = pd.DataFrame({"pwm": [1500.0, 1600.0], "force": [0.0, 1.0]})
    with pytest.raises(ThrustFitError, match=r"unit of column 'force' is not stated.*"
                                             r"--force-unit"):
        points_from_table(table)
    two = pd.DataFrame({"pwm": [1500.0], "force": [0.0], "thrust": [0.0]})
    with pytest.raises(ThrustFitError, match=r"cannot tell the force column.*force, thrust"):
        points_from_table(two, force_unit="N")
    with pytest.raises(ThrustFitError, match=r"no column 'F'"):
        points_from_table(table, force_column="F", force_unit="N")


def test_auto_reverse_separates_the_asymmetric_t200_but_not_a_symmetric_thruster() -> None:
    pwm, f = t200_points(16)
    cal = fit_calibration(ThrustPoints(pwm, f), FitOptions(reverse="auto", deadband_us="auto"))
    assert cal.reverse is not None and cal.reverse_test.p < 1e-10
    fwd_only = fit_calibration(_window(16, 1500, 1700), FitOptions(reverse="auto"))
    assert fwd_only.reverse is None and fwd_only.reverse_test is None
    rng = np.random.default_rng(5)
    p = np.arange(1300.0, 1701.0, 20.0)
    n = p - 1500
    joint = 0
    for _ in range(100):
        y = 0.03 * n + 2.5e-4 * np.abs(n) * n + rng.normal(0, 0.1, p.size)
        cal = fit_calibration(ThrustPoints(p, y), FitOptions(reverse="auto"))
        assert cal.reverse_test is not None and cal.reverse_test.dof == p.size - 4
        joint += cal.reverse is None
    assert joint >= 95  # the test's level is 1 %
