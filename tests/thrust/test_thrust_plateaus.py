"""Plateau detection and statistics: known values on noise-free staircases, the
autocorrelation time of filtered white noise, schedules, hysteresis, and the weighted
least-squares core against numpy."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.core.errors import ThrustFitError
from pipeline.core.manifest import PwmSchedule
from pipeline.filter.filtering import butter_lowpass, moving_mean
from pipeline.thrust import (
    FitOptions,
    PlateauSettings,
    ThrustPoints,
    detect_plateaus,
    fit_calibration,
    group_levels,
    hysteresis,
    series_from_table,
    step_settle_s,
    weighted_lstsq,
)
from pipeline.thrust.plateaus import integrated_autocorrelation, variance_model

FS = 200.0


def _filtered(x: np.ndarray) -> np.ndarray:
    return moving_mean(butter_lowpass(x, FS, 2.0, 6), 500)


def _staircase(levels: list[float], dwell_s: float, force_of) -> tuple[np.ndarray, ...]:
    n = int(dwell_s * FS)
    pwm = np.repeat(np.asarray(levels, dtype=float), n)
    t = np.arange(pwm.size) / FS
    return t, pwm, force_of(pwm)


def test_noise_free_staircase_gives_the_exact_levels_after_trimming() -> None:
    levels = [1500.0, 1540.0, 1580.0, 1620.0, 1660.0, 1700.0]
    t, pwm, f = _staircase(levels, 20.0, lambda p: 0.03 * (p - 1500) + 2.5e-4 * (p - 1500) ** 2)
    settle = step_settle_s(FS, 2.0, 6, 500)
    assert settle == pytest.approx(1.71, abs=0.02)
    ps = detect_plateaus(t, pwm, _filtered(f), PlateauSettings(min_trim_s=settle))
    assert [p.pwm for p in ps.plateaus] == levels
    assert [p.direction for p in ps.plateaus] == ["start"] + ["up"] * 5
    expect = 0.03 * (np.array(levels) - 1500) + 2.5e-4 * (np.array(levels) - 1500) ** 2
    # residual step transients after the trim are below 1e-3 of the step (about 0.03 N)
    np.testing.assert_allclose([p.mean for p in ps.plateaus], expect, atol=2e-3 * 2.2)
    for p in ps.plateaus:
        assert p.t_start - p.t_step >= settle - 1 / FS
        assert p.t_stop - p.t_end >= settle - 1 / FS
        assert (20.0 - 2 * settle) * FS - 20 <= p.samples <= (20.0 - 2 * settle) * FS + 1


def test_given_trims_are_applied_exactly() -> None:
    t, pwm, f = _staircase([1500.0, 1600.0, 1700.0], 10.0, lambda p: p - 1500)
    ps = detect_plateaus(t, pwm, f, PlateauSettings(trim_start_s=2.0, trim_end_s=1.0))
    for p in ps.plateaus:
        assert p.t_start - p.t_step == pytest.approx(2.0)
        assert p.t_stop - p.t_end == pytest.approx(1.0, abs=1 / FS + 1e-9)
        assert p.std == 0.0


def test_a_lagging_thruster_is_trimmed_longer_than_the_filter_alone() -> None:
    from scipy import signal

    t, pwm, target = _staircase([1500.0, 1550.0, 1600.0, 1650.0, 1700.0], 20.0,
                                lambda p: 0.05 * (p - 1500))
    a = np.exp(-1 / (FS * 1.5))  # 1.5 s spin-up lag
    f = signal.lfilter([1 - a], [1, -a], target)
    ps = detect_plateaus(t, pwm, _filtered(f), PlateauSettings(min_trim_s=1.71))
    trims = np.array([p.t_start - p.t_step for p in ps.plateaus])
    assert np.ptp(trims) < 1.5 / FS  # one common trim for every plateau
    assert trims.min() > 4.0  # ... longer than the filter's 1.71 s
    np.testing.assert_allclose([p.mean for p in ps.plateaus],
                               0.05 * (np.array([1500, 1550, 1600, 1650, 1700]) - 1500),
                               atol=0.01)


def test_up_down_staircase_reports_hysteresis_and_groups_repeats() -> None:
    levels = [1500.0, 1550.0, 1600.0, 1650.0, 1600.0, 1550.0, 1500.0, 1550.0]
    n = int(15 * FS)
    pwm = np.repeat(levels, n)
    t = np.arange(pwm.size) / FS
    down = np.repeat([0, 0, 0, 0, 1, 1, 1, 0], n).astype(bool)
    f = 0.04 * (pwm - 1500) + np.where(down, 0.25, 0.0)  # down-approach reads 0.25 N higher
    ps = detect_plateaus(t, pwm, _filtered(f), PlateauSettings(min_trim_s=1.71))
    assert [p.direction for p in ps.plateaus] == ["start", "up", "up", "up", "down", "down",
                                                  "down", "up"]
    hyst = {h.pwm: h for h in hysteresis(ps.plateaus)}
    assert sorted(hyst) == [1550.0, 1600.0]  # 1500: start and down, never approached up
    for pwm_level in (1550.0, 1600.0):
        assert hyst[pwm_level].difference == pytest.approx(0.25, abs=0.01)
    lv = {level.pwm: level for level in group_levels(ps.plateaus)}
    assert lv[1550.0].plateaus == 3 and lv[1650.0].plateaus == 1


def test_pooled_autocorrelation_time_of_filtered_white_noise() -> None:
    rng = np.random.default_rng(3)
    x = np.zeros(40001)
    x[20000] = 1.0
    h = _filtered(x)
    expected = 1.0 / np.sum(h * h)  # tau of white noise through the filter: 511 samples
    assert expected == pytest.approx(511, abs=2)
    taus = []
    for _ in range(20):
        y = _filtered(rng.standard_normal(11 * 4000))
        segs = [y[i * 4000 + 342:(i + 1) * 4000 - 342] for i in range(11)]
        taus.append(integrated_autocorrelation([s - s.mean() for s in segs]))
    assert np.mean(taus) == pytest.approx(expected, rel=0.15)
    assert integrated_autocorrelation([rng.standard_normal(5000)]) == pytest.approx(1, abs=0.5)


def test_variance_model_recovers_noise_plus_turbulence() -> None:
    f = np.linspace(0, 16, 11)
    v = 0.01 + 4e-4 * f**2
    np.testing.assert_allclose(variance_model(f, v), v, rtol=1e-9)
    noisy = v * np.random.default_rng(0).uniform(0.7, 1.3, v.size)
    model = variance_model(f, noisy)
    assert np.all(np.diff(model) >= 0)  # a + b f^2 with a, b >= 0
    np.testing.assert_allclose(model, v, rtol=0.35)


def test_pwm_from_the_manifest_schedule_matches_the_pwm_column() -> None:
    levels = [1500.0, 1550.0, 1600.0, 1650.0, 1700.0]
    t, pwm, f = _staircase(levels, 12.0, lambda p: 0.03 * (p - 1500))
    table = pd.DataFrame({"t": t, "pwm": pwm, "thrust": _filtered(f)})
    with_column = series_from_table(table, source="x")
    sched = PwmSchedule(start_s=0.0, levels_pwm_us=tuple(levels), dwell_s=12.0)
    without = series_from_table(table.drop(columns="pwm"), source="x", schedule=sched)
    np.testing.assert_array_equal(with_column.pwm, without.pwm)
    a = detect_plateaus(with_column.t, with_column.pwm, with_column.force)
    b = detect_plateaus(without.t, without.pwm, without.force)
    assert [p.mean for p in a.plateaus] == [p.mean for p in b.plateaus]


def test_deadband_plateaus_and_offset_fit() -> None:
    """A deadband of +-20 us, a tare error of 0.3 N: the fit with deadband and offset
    recovers the coefficients exactly on exact points."""
    pwm = np.arange(1400.0, 1601.0, 10.0)
    m = np.sign(pwm - 1500) * np.maximum(np.abs(pwm - 1500) - 20, 0)
    f = 0.03 * m + 2.5e-4 * np.abs(m) * m + 0.3
    se = np.full(pwm.size, 0.01)
    cal = fit_calibration(ThrustPoints(pwm, f, se), FitOptions(deadband_us="auto", offset=True,
                                                               zero_sigma=3.0))
    assert cal.deadband_estimate.lo == 1480.0 and cal.deadband_estimate.hi == 1520.0
    q = cal.forward.quadratic
    assert q["K_L"] == pytest.approx(0.03, rel=1e-9)
    assert q["K_Q"] == pytest.approx(2.5e-4, rel=1e-9)
    assert q["offset"] == pytest.approx(0.3, rel=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(4, 40), st.booleans())
def test_weighted_lstsq_equals_numpy_on_the_scaled_system(seed: int, m: int,
                                                          offset: bool) -> None:
    rng = np.random.default_rng(seed)
    n = rng.uniform(-400, 400, m)
    a = np.column_stack([n, np.abs(n) * n] + ([np.ones(m)] if offset else []))
    if np.linalg.matrix_rank(a) < a.shape[1] or m <= a.shape[1]:
        return
    y = a @ rng.normal(size=a.shape[1]) + rng.normal(size=m)
    w = rng.uniform(0.1, 10, m)
    names = ("K_L", "K_Q", "offset")[: a.shape[1]]
    fit = weighted_lstsq(a, y, w, names)
    sw = np.sqrt(w)
    ref, *_ = np.linalg.lstsq(a * sw[:, None], y * sw, rcond=None)
    # compared in the column-scaled coordinates where the solve is well conditioned: the
    # coefficients differ by orders of magnitude (K_Q ~ 1e-5 K_L), and a near-zero one has a
    # large relative but a round-off-sized absolute error there
    scale = np.linalg.norm(a * sw[:, None], axis=0)
    np.testing.assert_allclose(fit.values * scale, ref * scale, rtol=1e-9,
                               atol=1e-10 * np.abs(ref * scale).max())
    r = y - a @ ref
    chi2 = float(np.sum(w * r * r))
    cov = np.linalg.inv((a * w[:, None]).T @ a) * chi2 / (m - a.shape[1])
    np.testing.assert_allclose(fit.cov, cov, rtol=1e-6)


def test_settings_and_options_are_checked_on_construction() -> None:
    with pytest.raises(ThrustFitError, match="min_duration_s = 0"):
        PlateauSettings(min_duration_s=0)
    with pytest.raises(ThrustFitError, match="se_model"):
        PlateauSettings(se_model="magic")
    with pytest.raises(ThrustFitError, match=r"expected 'auto' or a half-width in us") as info:
        FitOptions(deadband_us="wide")
    assert (info.value.path, info.value.key) == (None, "deadband_us")
    with pytest.raises(ThrustFitError, match=r"needs lo < hi, got \[1700, 1500\]"):
        FitOptions(pwm_range_us=(1700, 1500))
    with pytest.raises(ThrustFitError, match="must be one of shifted, zeroed") as info:
        FitOptions(deadband_form="soft")
    assert info.value.key == "deadband_form"


@pytest.mark.parametrize("name, value", [
    ("reverse", "both"), ("deadband_us", -1.0), ("deadband_us", "wide"),
    ("deadband_form", "soft"), ("pwm_range_us", (1600.0, 1500.0))])
def test_manifest_and_stage_refuse_the_same_fit_values(name, value) -> None:
    """One set of rules: what ThrustFitSettings refuses, FitOptions refuses, in the same words."""
    from pipeline.core.errors import ManifestError
    from pipeline.core.manifest import ThrustFitSettings

    with pytest.raises(ManifestError) as manifest:
        ThrustFitSettings(**{name: value})
    with pytest.raises(ThrustFitError) as stage:
        FitOptions(**{name: value})
    assert (manifest.value.key, stage.value.key) == (name, name)
    assert manifest.value.message == stage.value.message
