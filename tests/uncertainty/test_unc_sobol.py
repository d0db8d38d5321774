"""Sobol' indices: the Ishigami function's known values, and unused parameters get ~0."""

from __future__ import annotations

import numpy as np
from unc_helpers import config, design_for, free_decay, target_of

from pipeline.core.settings_uncertainty import Stated
from pipeline.uncertainty.analysis import sobol_indices
from pipeline.uncertainty.chunks import simulate_chunk
from pipeline.uncertainty.distributions import run_values
from pipeline.uncertainty.sampling import designs, sobol_design
from pipeline.uncertainty.sweep import _tasks

# Ishigami, a = 7, b = 0.1 (Saltelli et al. 2008): V = a^2/8 + b pi^4/5 + b^2 pi^8/18 + 1/2
S1_ISHIGAMI = (0.3139, 0.4424, 0.0)
ST_ISHIGAMI = (0.5576, 0.4424, 0.2437)


def ishigami(x: np.ndarray) -> np.ndarray:
    x = -np.pi + 2 * np.pi * x
    return np.sin(x[:, 0]) + 7 * np.sin(x[:, 1]) ** 2 + 0.1 * x[:, 2] ** 4 * np.sin(x[:, 0])


def test_ishigami_indices_match_the_known_values():
    problem = {"num_vars": 4, "names": ["x1", "x2", "x3", "unused"], "bounds": [[0, 1]] * 4}
    x = sobol_design(problem, 4096, seed=7)
    ind = sobol_indices(problem, ishigami(x), resamples=100, seed=7)
    assert ind is not None
    np.testing.assert_allclose(ind.S1[:3], S1_ISHIGAMI, atol=0.03)
    np.testing.assert_allclose(ind.ST[:3], ST_ISHIGAMI, atol=0.03)
    assert abs(ind.S1[3]) < 0.01 and abs(ind.ST[3]) < 1e-12  # the unused input
    # the bootstrap intervals cover the known values
    assert np.all(np.abs(ind.ST[:3] - ST_ISHIGAMI) < ind.ST_conf[:3] + 0.01)


def test_same_seed_same_design_other_seed_other_design():
    problem = {"num_vars": 3, "names": list("abc"), "bounds": [[0, 1]] * 3}
    a, b = sobol_design(problem, 64, 1), sobol_design(problem, 64, 1)
    assert np.array_equal(a, b) and not np.array_equal(a, sobol_design(problem, 64, 2))


def test_a_parameter_the_model_does_not_use_gets_zero_indices():
    """A free decay of the hydrostatic modules does not see the standard vehicle's damping
    (no module of it) nor a surge damping when nothing surges much; roll damping and the
    restoring arm carry the variance."""
    sc = free_decay(4.0, 20.0)
    cfg = config(Stated("hydrostatic.linear_damping.K_p", "uniform", rel=0.3),
                 Stated("hydrostatic.r_b.z", "normal", sd=0.002),
                 Stated("hydrostatic.added_mass.N_rdot", "uniform", low=0.0, high=0.5),
                 samples=32, bootstrap=50)
    ctx, design = design_for(cfg, sc)
    target = target_of(sc)
    ds = designs(design.problem(), 32, 3, 10)
    from pipeline.uncertainty.setup import RunSetup

    setup = RunSetup(ctx, target, None, ())  # type: ignore[arg-type]
    tasks = _tasks(setup, design, ds.rows, np.zeros(len(ds.rows), bool), 400)
    y = np.concatenate([simulate_chunk(t).outputs for t in tasks])
    names = target.output_names()
    roll_period = y[:, names.index("A.roll.period_s")] if "A.roll.period_s" in names else None
    prim = y[:, names.index("mse.primary")]
    ind = sobol_indices(design.problem(), prim, 50, 3)
    assert ind is not None
    labels = design.labels
    k_unused = labels.index("hydrostatic.added_mass.N_rdot")
    assert abs(ind.ST[k_unused]) < 0.02 and abs(ind.S1[k_unused]) < 0.05
    assert ind.ST[labels.index("hydrostatic.r_b.z")] > 0.3
    assert roll_period is not None and np.all(np.isfinite(roll_period))
    # run_values: the drawn values are the stated distributions' (uniform within +-30 %)
    vals = [run_values(design, ctx, r)[0]["hydrostatic.linear_damping.K_p"] for r in ds.sobol]
    nominal = float(design.groups[0].mean[0])
    assert min(vals) >= 0.7 * nominal and max(vals) <= 1.3 * nominal
