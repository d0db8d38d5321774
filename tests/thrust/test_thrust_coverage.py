"""Honest intervals: on generated logs with a known curve the 95 % intervals of K_L and K_Q
cover the truth in 90-99 % of 200 seeded trials.

Each trial is a full log (thrust_synth: three cells at 200 Hz rated 18 kg, 0.05 N
resolution, 0.6 N noise per cell, tare offsets, a first-order spin-up lag, slow
turbulence proportional to thrust, 1 % dropped samples and two gaps) through the
pipeline's ingest and filter stages (Butterworth + mean filter of 500), plateau
detection and the weighted fit with its nuisance offset. The dwell is 20 s instead of the
paper's 30 s to keep the test fast.
"""

from __future__ import annotations

import numpy as np
import pytest
from thrust_synth import Rig, make_log

from pipeline.core.manifest import FilterSettings, LoadCellCalibration
from pipeline.filter.filtering import FilterParams
from pipeline.thrust import (
    FitOptions,
    PlateauSettings,
    detect_plateaus,
    fit_calibration,
    series_from_log,
    tare_reference,
)

TRIALS = 200


def _fit(rig: Rig, seed: int):
    series = series_from_log(make_log(rig, seed), source=f"seed {seed}",
                             calibration=LoadCellCalibration(units="N"),
                             filter_params=FilterParams.from_settings(FilterSettings(),
                                                                      "loadcell"))
    plateaus = detect_plateaus(series.t, series.pwm, series.force,
                               PlateauSettings(min_trim_s=series.settle_s))
    tare = tare_reference(plateaus, series.metadata)
    return plateaus, fit_calibration(plateaus.points(), FitOptions(offset=True), None,
                                     tare).forward


@pytest.mark.slow
def test_95_percent_intervals_cover_the_truth_in_90_to_99_percent() -> None:
    rig = Rig(dwell_s=20.0)
    hits = np.zeros(2)
    z = np.zeros((TRIALS, 2))
    chi2 = np.zeros(TRIALS)
    for seed in range(TRIALS):
        plateaus, side = _fit(rig, seed)
        assert len(plateaus.plateaus) == len(rig.levels)  # the first (1500 us) is the tare
        q = side.quadratic
        for j, (name, true) in enumerate((("K_L", rig.K_L), ("K_Q", rig.K_Q))):
            lo, hi = q.ci_of(name)
            hits[j] += lo <= true <= hi
            z[seed, j] = (q[name] - true) / q.se_of(name)
        chi2[seed] = q.chi2_red
    coverage = hits / TRIALS
    assert np.all((coverage >= 0.90) & (coverage <= 0.99)), coverage
    # the standardised errors are centred (no bias beyond 3 standard errors of their mean)
    assert np.all(np.abs(z.mean(axis=0)) < 3 * z.std(axis=0) / np.sqrt(TRIALS)), z.mean(axis=0)
    # the plateau standard errors are honest on their own: chi^2_red averages near 1
    assert 0.8 < chi2.mean() < 1.4, chi2.mean()


def test_one_generated_log_recovers_the_curve() -> None:
    rig = Rig(dwell_s=20.0)
    plateaus, side = _fit(rig, 7)
    q = side.quadratic
    assert q["K_L"] == pytest.approx(rig.K_L, rel=0.05)
    assert q["K_Q"] == pytest.approx(rig.K_Q, rel=0.03)
    # the tare error is absorbed by the offset, which is small against the tare (12 N)
    assert abs(q["offset"]) < 0.1
    # the pooled autocorrelation time is about the mean filter's window (500 samples)
    assert 350 < plateaus.tau_samples < 800
    # trims: at least the filter's step half-width (1.71 s) at both ends
    for p in plateaus.plateaus:
        assert p.t_start - p.t_step >= 1.7
        assert p.t_stop - p.t_end >= 1.7


# Issue #15 item 1: logs that begin with a no-thrust tare segment (pipeline.synth.loadcell
# coverage_log: 3 cells, 200 Hz, 0.4 s lag, 1.2 N noise, 0.18 N counts, a few N of tare).
# 10 logs of each of the 4 shapes. With the right covariance each interval covers with
# p = 0.95: P(fewer than 34 of 40) = P(X <= 33 | 40, 0.95) = 0.34 %, so the bound of 85 %
# does not flake (and the seeds are fixed). Coverage alone cannot tell 89 % from 95 % in
# 40 logs (P(X >= 34 | 0.89) = 0.73); what caught the bug is checked directly: the tare
# plateau is not a fit point, and the offset's variance carries the tare's. The full
# >= 92 % over 240 logs is benchmarks/bench_thrust_coverage.py.
TARE_LOGS_PER_SHAPE = 10


def _tare_fit(shape: str, seed: int):
    import pandas as pd

    from pipeline.synth.loadcell import coverage_log

    t, pwm, counts, _ = coverage_log(shape, seed)
    df = pd.DataFrame({"t": t, "pwm": pwm, **{f"cell_{i + 1}": counts[:, i] for i in range(3)}})
    series = series_from_log(df, source=f"{shape} {seed}",
                             calibration=LoadCellCalibration(units="counts", scale=(0.18,) * 3),
                             filter_params=FilterParams.from_settings(FilterSettings(),
                                                                      "loadcell"))
    plateaus = detect_plateaus(series.t, series.pwm, series.force,
                               PlateauSettings(min_trim_s=series.settle_s))
    tare = tare_reference(plateaus, series.metadata)
    return plateaus, tare, fit_calibration(plateaus.points(), FitOptions(offset=True), None, tare)


def test_tared_logs_95_percent_intervals_hold() -> None:
    from pipeline.synth.loadcell import COVERAGE_SHAPES
    from pipeline.thrust.document import fit_document

    true = {"K_L": 3.123e-2, "K_Q": 2.52e-4}
    hits = np.zeros(2)
    logs = 0
    for shape in COVERAGE_SHAPES:
        for seed in range(TARE_LOGS_PER_SHAPE):
            plateaus, tare, cal = _tare_fit(shape, seed)
            q = cal.forward.quadratic
            for j, (name, value) in enumerate(true.items()):
                lo, hi = q.ci_of(name)
                hits[j] += lo <= value <= hi
            logs += 1
            assert tare is not None
            first = plateaus.plateaus[0]
            if shape == "short_tare":  # 4 s: no plateau, nothing excluded
                assert tare.excluded == () and first.pwm == 1525.0
            else:  # the 30 s tare is a plateau at neutral: the zero reference, not fitted
                assert tare.excluded == (first.index,) and first.pwm == 1500.0
                assert not cal.used[0] and cal.used[1:].all()
            if shape == "up_down":  # the final neutral plateau is a measurement: fitted
                assert plateaus.plateaus[-1].pwm == 1500.0 and cal.used[-1]
            # the tare's error is that of a mean over 30 s (4 s) of the zero-thrust noise
            assert 0.015 < tare.se_n < (0.12 if shape == "short_tare" else 0.05)
            if seed == 0:
                doc = fit_document(cal, plateaus=plateaus)
                assert doc["tare"]["used_as_zero"] is True
                assert doc["tare"]["se_n"] == pytest.approx(tare.se_n)
                assert {"K_L_se", "K_Q_se", "K_L_ci95", "K_Q_ci95"} <= doc.keys()
                assert [p["used"] for p in doc["plateaus"]] == list(cal.used)
    coverage = hits / logs
    assert logs == 40
    assert np.all(coverage >= 0.85), coverage


def test_offset_absorbs_the_shared_tare_error_exactly() -> None:
    """GLS with Cov = D + c 1 1^T and an offset column: K_L, K_Q and their se as weighted
    least squares; only the offset's variance grows (by c, scaled like the rest)."""
    from pipeline.thrust import weighted_lstsq

    rng = np.random.default_rng(3)
    n = np.arange(25.0, 201.0, 25.0)
    a = np.column_stack([n, n * n, np.ones_like(n)])
    y = a @ [3e-2, 2.5e-4, 0.05] + rng.normal(0.0, 0.03, n.size)
    w = np.full(n.size, 1 / 0.03**2)
    names = ("K_L", "K_Q", "offset")
    wls = weighted_lstsq(a, y, w, names)
    gls = weighted_lstsq(a, y, w, names, shared_var=0.02**2)
    np.testing.assert_allclose(gls.values, wls.values, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(gls.se[:2], wls.se[:2], rtol=1e-9)
    assert gls.chi2 == pytest.approx(wls.chi2)
    assert gls.cov[2, 2] == pytest.approx(wls.cov[2, 2] + 0.02**2 * wls.chi2_red)
    # without the offset the shared term widens K_L and K_Q
    no_b = weighted_lstsq(a[:, :2], y, w, names[:2], shared_var=0.02**2)
    assert no_b.se[0] > weighted_lstsq(a[:, :2], y, w, names[:2]).se[0]
