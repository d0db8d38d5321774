"""The 90 % bands hold 0.90 +- 0.05 of the measured samples over runs that the model itself
generated, each with its own parameter draw from the stated distributions."""

from __future__ import annotations

import numpy as np
from unc_helpers import config, design_for, free_decay

from pipeline.core.settings_uncertainty import Stated
from pipeline.uncertainty.analysis import bands
from pipeline.uncertainty.batch import plan_sweep, poses, simulate_values
from pipeline.uncertainty.distributions import run_values
from pipeline.uncertainty.sampling import designs

RUNS = 300


def _roll(plan, values):
    return poses(plan, simulate_values(plan, values))["A.rpy"][:, 1:, 0]  # t > 0


def test_bands_cover_ninety_percent_of_runs_the_model_generated():
    sc = free_decay(3.0, 10.0)
    cfg = config(Stated("hydrostatic.linear_damping.K_p", "uniform", rel=0.5),
                 Stated("hydrostatic.r_b.z", "normal", sd=0.002),
                 Stated("hydrostatic.inertia.xx", "uniform", low=0.11, high=0.15))
    ctx, design = design_for(cfg, sc)
    plan = plan_sweep(sc, np.arange(31) / 10.0)
    ds = designs(design.problem(), 64, 11, 10)
    step = ds.step
    draws = [r for i, r in enumerate(ds.sobol) if i % step in (0, step - 1)]  # A and B rows
    ensemble = _roll(plan, [run_values(design, ctx, r) for r in draws])
    # the "measured" runs: the model with its own independent draw each (another stream)
    truth_rows = np.random.default_rng(2024).random((RUNS, len(design.factors)))
    truth = _roll(plan, [run_values(design, ctx, r) for r in truth_rows])
    shares = [bands(ensemble[:, None, :], m[None, :]).coverage for m in truth]
    assert len(draws) == 128
    print(f"coverage {np.mean(shares):.3f} over {RUNS} runs")
    assert abs(np.mean(shares) - 0.90) < 0.05, np.mean(shares)
    # and the 25-75 % band holds about half
    half = np.mean([np.mean((m >= np.quantile(ensemble, 0.25, axis=0))
                            & (m <= np.quantile(ensemble, 0.75, axis=0))) for m in truth])
    assert abs(half - 0.5) < 0.1
