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
from thrust_synth import Rig, log_plateaus, make_log

from pipeline.thrust import FitOptions, fit_calibration

TRIALS = 200


def _fit(rig: Rig, seed: int):
    plateaus, _ = log_plateaus(make_log(rig, seed), f"seed {seed}")
    return plateaus, fit_calibration(plateaus.points(), FitOptions(offset=True)).forward


@pytest.mark.slow
def test_95_percent_intervals_cover_the_truth_in_90_to_99_percent() -> None:
    rig = Rig(dwell_s=20.0)
    hits = np.zeros(2)
    z = np.zeros((TRIALS, 2))
    chi2 = np.zeros(TRIALS)
    for seed in range(TRIALS):
        plateaus, side = _fit(rig, seed)
        assert len(plateaus.plateaus) == len(rig.levels)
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
