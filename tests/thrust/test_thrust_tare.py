"""The tare of a load-cell log as the fit's zero reference.

Logs from tare_synth (3 cells, 200 Hz, 1.2 N noise per cell, 0.18 N quantisation, 0.4 s
lag, tare offsets of a few N, 1525..1700 us in 25 us steps held 30 s) through ingest,
filter, plateaus and the fit. The full coverage study (600 logs) is
benchmarks/bench_thrust_coverage.py; here 4 logs of each of the 6 shapes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from tare_synth import K_L, K_Q, NOISE_N, QUANTUM_N, SHAPES, tare_plateaus

from pipeline.thrust import FitOptions
from pipeline.thrust.document import fit_document
from pipeline.thrust.fit import TARE_LABEL, fit_calibration, weighted_lstsq
from pipeline.thrust.plateaus import PlateauSet, TareReference, tare_reference

LOGS_PER_SHAPE = 4
SIGMA2_N2 = 3 * (NOISE_N**2 + QUANTUM_N**2 / 12)  # white noise of the summed cells, N^2


def _log(shape: str, seed: int) -> tuple[PlateauSet, TareReference]:
    plateaus, tare = tare_plateaus(shape, seed)
    assert tare is not None
    return plateaus, tare


@pytest.fixture(scope="module")
def logs() -> dict[str, list[tuple[PlateauSet, TareReference]]]:
    return {shape: [_log(shape, seed) for seed in range(LOGS_PER_SHAPE)] for shape in SHAPES}


def _covered(cal) -> np.ndarray:
    q = cal.forward.quadratic
    return np.array([q.ci_of(n)[0] <= v <= q.ci_of(n)[1] for n, v in (("K_L", K_L),
                                                                        ("K_Q", K_Q))])


def test_intervals_cover_with_and_without_the_offset(logs) -> None:
    """24 logs, 2 fits each: with the right covariance each interval covers with p = 0.95,
    P(X <= 19 | 24, 0.95) = 0.7 %; taking the tare as exact beside the tare plateau as an
    independent zero point (the old no-offset fit) covered 65.5 % of K_L on the 600 logs of
    benchmarks/bench_thrust_coverage.py (12 of these 24)."""
    hits = {"offset": np.zeros(2), "shared": np.zeros(2), "tare exact": np.zeros(2)}
    for items in logs.values():
        for plateaus, tare in items:
            pts = plateaus.points()
            hits["offset"] += _covered(fit_calibration(pts, FitOptions(offset=True), None,
                                                       tare))
            hits["shared"] += _covered(fit_calibration(pts, FitOptions(offset=False), None,
                                                       tare))
            old = fit_calibration(pts, FitOptions(offset=False))
            hits["tare exact"] += _covered(old)
    n = LOGS_PER_SHAPE * len(SHAPES)
    assert np.all(hits["offset"] >= 20), hits
    assert np.all(hits["shared"] >= 20), hits
    # the test can tell: the old no-offset fit misses far more often on the same logs
    assert hits["tare exact"][0] <= n - 5, hits


def test_roles_and_the_document(logs) -> None:
    for shape, items in logs.items():
        plateaus, tare = items[0]
        first = plateaus.plateaus[0]
        pts = plateaus.points()
        cal = fit_calibration(pts, FitOptions(offset=True), None, tare)
        doc = fit_document(cal, plateaus=plateaus)
        assert doc["tare"]["role"] == cal.tare.role
        assert doc["tare"]["se_n"] == pytest.approx(tare.se_n)
        assert all(r["point"] != TARE_LABEL for r in doc["residuals"])
        if shape == "short_tare":  # 4 s: no plateau at neutral; the tare observes b
            assert first.pwm == 1525.0 and tare.plateaus == ()
            assert cal.tare.role == "observation"
            assert cal.forward.points.labels[-1] == TARE_LABEL
            assert len(cal.forward.points) == len(pts) + 1
            assert cal.forward.quadratic.dof == len(pts) + 1 - 3
            assert doc["tare"]["residual"] is not None
        else:  # a plateau overlaps the tare: it observes b, the tare is not added again
            assert first.pwm == 1500.0 and tare.plateaus == (first.index,)
            assert cal.tare.role == "plateau" and len(cal.forward.points) == len(pts)
            main = fit_calibration(pts, FitOptions(offset=True))
            np.testing.assert_array_equal(cal.forward.quadratic.ci95, main.forward.quadratic.ci95)
        if shape == "up_down":  # the final neutral plateau is a measurement, never dropped
            shared = fit_calibration(pts, FitOptions(offset=False), None, tare)
            assert plateaus.plateaus[-1].pwm == 1500.0 and shared.used[-1]
        shared = fit_calibration(pts, FitOptions(offset=False), None, tare)
        assert shared.tare.role == "shared"
        assert shared.used.sum() == len(pts) - len(tare.plateaus)
        assert [p["used"] for p in fit_document(shared, plateaus=plateaus)["plateaus"]] == \
            list(shared.used)


def test_the_tare_standard_error_is_that_of_its_mean(logs) -> None:
    """se_t = sigma / sqrt(N_t) for white noise: the estimate (from the plateaus' noise
    model) is within 10 % of it on average over the 24 logs."""
    ratios = [tare.se_n / math.sqrt(SIGMA2_N2 / tare.samples)
              for items in logs.values() for _, tare in items]
    assert 0.85 < np.mean(ratios) < 1.1, ratios
    for items in logs.values():
        for _, tare in items:
            assert tare.samples in (800, 2000, 6000)  # 4 s, 10 s, 30 s at 200 Hz


def test_the_tare_plateau_scatters_by_its_difference_to_the_tare(logs) -> None:
    """The derivation's point: a tared plateau inside the tare segment is the tare minus
    itself; it scatters by sqrt(s_0^2 - s_t^2), far less than its own s_0 (its error about
    the offset b = -e_t), so it is no independent measurement of zero thrust."""
    y0 = [items[i][0].plateaus[0].mean for items in (logs["tare_first"], logs["drift"])
          for i in range(LOGS_PER_SHAPE)]
    se0 = np.mean([logs["tare_first"][i][0].plateaus[0].se for i in range(LOGS_PER_SHAPE)])
    assert np.sqrt(np.mean(np.square(y0))) < 0.6 * se0


def test_tare_observation_is_gls_with_the_shared_term() -> None:
    """The tare as the point 0 = b + e_t beside a fitted b gives exactly the K_L, K_Q,
    covariance, chi2 and dof of GLS without b and Cov = D + s_t^2 1 1^T (b eliminated)."""
    rng = np.random.default_rng(5)
    n = np.arange(25.0, 201.0, 25.0)
    se = rng.uniform(0.02, 0.04, n.size)
    y = K_L * n + K_Q * n * n + rng.normal(0.0, se) + rng.normal(0.0, 0.03)
    st = 0.03
    aug = np.column_stack([np.r_[n, 0.0], np.r_[n * n, 0.0], np.ones(n.size + 1)])
    with_b = weighted_lstsq(aug, np.r_[y, 0.0], 1.0 / np.r_[se, st] ** 2,
                            ("K_L", "K_Q", "offset"))
    a = np.column_stack([n, n * n])
    gls = weighted_lstsq(a, y, 1.0 / se**2, ("K_L", "K_Q"), shared_var=st**2)
    np.testing.assert_allclose(with_b.values[:2], gls.values, rtol=1e-9)
    np.testing.assert_allclose(with_b.cov[:2, :2], gls.cov, rtol=1e-8)
    assert with_b.chi2 == pytest.approx(gls.chi2, rel=1e-9) and with_b.dof == gls.dof
    # and the GLS against a direct solve with the full covariance
    v = np.diag(se**2) + st**2
    vi = np.linalg.inv(v)
    cov = np.linalg.inv(a.T @ vi @ a)
    x = cov @ a.T @ vi @ y
    r = y - a @ x
    np.testing.assert_allclose(gls.values, x, rtol=1e-9)
    np.testing.assert_allclose(gls.cov, cov * (r @ vi @ r) / (n.size - 2), rtol=1e-8)
    tq = stats.t.ppf(0.975, n.size - 2)
    np.testing.assert_allclose(gls.ci95[:, 1] - gls.values, tq * gls.se, rtol=1e-12)


def test_no_tare_recorded_gives_none() -> None:
    plateaus, _ = _log("short_tare", 0)
    assert tare_reference(plateaus, {}) is None
    assert tare_reference(plateaus, {"tare": {"t_start": "x"}}) is None
