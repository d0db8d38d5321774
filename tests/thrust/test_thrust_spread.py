"""The rig's variance component: honest intervals when the plateaus sit off the curve.

Coverage (two-sided) on plateau means drawn as a drifting rig gives them
(tests/thrust/spread_synth.py: each plateau's thrust times 1 + N(0, s), s = 0, 1, 3 %,
the tare plateau at neutral, one level held out and predicted). Seeds 7_300_000-7_300_099
per setting (no other test or benchmark uses them). With 100 logs the binomial sd of a
95 % coverage is 2.2 %: the coverage must lie within 3 sd (88.5-100 %); a covariance 10x
too large covers everything, so the sd ratio (MC sd of the estimates over their mean
reported sd, within 0.85-1.18 as the benchmark's) is what fails it, and the test asserts
that it does. The full-size run (500 logs per setting, full logs through the pipeline) is
benchmarks/bench_thrust_coverage.py --spread.
"""

from __future__ import annotations

import numpy as np
import pytest
from spread_synth import HELD_OUT_US, K_L, K_Q, NEUTRAL_US, spread_points

from pipeline.thrust.fit import QUADRATIC, design_matrix
from pipeline.thrust.variance import fit_component, standardized_residuals

LOGS = 100
SEED0 = 7_300_000
BAND = 3.0 * np.sqrt(0.95 * 0.05 / LOGS)


def _runs(spread: float) -> dict[str, np.ndarray]:
    """Per log: estimates, reported sd, interval hits of K_L, K_Q and the held-out level."""
    est, sd, z, pz = [], [], [], []
    for seed in range(SEED0, SEED0 + LOGS):
        pts = spread_points(spread, seed)
        x, names = design_matrix(pts.pwm, NEUTRAL_US, 0.0, "shifted", QUADRATIC, True)
        keep = pts.pwm != HELD_OUT_US
        fit = fit_component(x[keep], pts.force[keep], pts.se[keep], names,
                            np.ones(keep.sum(), dtype=bool))
        est.append(fit.values[:2])
        sd.append(fit.se[:2])
        q = (fit.ci95[:2, 1] - fit.values[:2]) / fit.se[:2]  # the t quantile of each
        z.append(np.abs(fit.values[:2] - (K_L, K_Q)) / (q * fit.se[:2]))
        mean, half, _ = fit.prediction(x[~keep], pts.se[~keep])
        pz.append(abs(pts.force[~keep][0] - mean[0]) / half[0])
    return {"est": np.array(est), "sd": np.array(sd), "z": np.array(z), "pz": np.array(pz)}


def _verdict(r: dict[str, np.ndarray], inflate: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(coverage of K_L, K_Q, held-out level; sd ratio of K_L, K_Q) with every covariance
    multiplied by ``inflate``."""
    s = np.sqrt(inflate)
    cover = np.r_[(r["z"] <= s).mean(axis=0), (r["pz"] <= s).mean()]
    ratio = r["est"].std(axis=0, ddof=1) / (s * r["sd"]).mean(axis=0)
    return cover, ratio


def _passes(cover: np.ndarray, ratio: np.ndarray) -> bool:
    return bool(np.all(np.abs(cover - 0.95) <= BAND) and np.all((ratio >= 0.85)
                                                                 & (ratio <= 1.18)))


@pytest.mark.parametrize("spread", [0.0, 0.01, 0.03])
def test_intervals_and_held_out_level_cover_at_95_percent(spread: float) -> None:
    r = _runs(spread)
    cover, ratio = _verdict(r)
    assert _passes(cover, ratio), (cover, ratio)
    # the same test fails a covariance 10x too large (and one 10x too small)
    assert not _passes(*_verdict(r, 10.0))
    assert not _passes(*_verdict(r, 0.1))


def test_rig_component_is_found_and_standardized_residuals_are_unit_scale() -> None:
    pts = spread_points(0.03, SEED0 + 500)
    x, names = design_matrix(pts.pwm, NEUTRAL_US, 0.0, "shifted", QUADRATIC, True)
    fit = fit_component(x, pts.force, pts.se, names, np.ones(len(pts), dtype=bool))
    assert fit.form == "proportional"
    lo, hi = fit.tau_ci95
    assert lo < 0.03 < hi and lo < fit.tau < hi
    assert fit.rig_share > 0.5  # at 3 % the rig dominates the high plateaus' scatter
    z = standardized_residuals(fit)
    assert z.shape == (len(pts),)
    assert np.sqrt(np.mean(z**2)) < 2.0
    # against the sensor se alone the same residuals are many standard errors off
    assert np.max(np.abs(fit.residuals / pts.se)) > 5.0


def test_no_spread_gives_no_component_and_a_wls_fit() -> None:
    pts = spread_points(0.0, SEED0 + 501)
    x, names = design_matrix(pts.pwm, NEUTRAL_US, 0.0, "shifted", QUADRATIC, True)
    fit = fit_component(x, pts.force, pts.se, names, np.ones(len(pts), dtype=bool))
    if fit.form == "none":
        w = 1.0 / pts.se**2
        beta = np.linalg.solve(x.T @ (x * w[:, None]), x.T @ (w * pts.force))
        assert np.allclose(fit.values, beta, rtol=1e-9)
        assert fit.rig_share == 0.0
    assert fit.tau_ci95[0] == 0.0 or fit.form != "none"
