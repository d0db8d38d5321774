"""Draws: modules sharing one thrust-fit document share one draw; fit draws follow the fit's
covariance; stated distributions have their stated moments and bounds."""

from __future__ import annotations

import numpy as np
from unc_helpers import config, scenario

from pipeline.core.settings_uncertainty import Shared, Stated
from pipeline.uncertainty.distributions import RunContext, build_design, run_values

FIT_A = {"K_L": 0.03, "K_Q": 2.5e-4, "covariance": {"params": ["K_L", "K_Q"], "matrix": [
    [4e-6, -2e-8], [-2e-8, 4e-10]]}}
FIT_B = {"K_L": 0.02, "K_Q": 2.0e-4, "covariance": {"params": ["K_L", "K_Q"], "matrix": [
    [1e-6, 0.0], [0.0, 1e-10]]}}


def _draws(fits, docs, n=4000):
    sc = scenario("hydrodynamic_identical", 1.0, 10.0)
    ctx = RunContext("r", sc, fits)
    d = build_design(config(Shared("standard.thrusters.T1", "fit"),
                            Stated("standard.mass", "normal", sd=0.1, low=14.2, high=14.5),
                            Stated("standard.r_b.z", "uniform", rel=0.5)),
                     [ctx], docs, None, "m")
    rows = np.random.default_rng(5).random((n, len(d.factors)))
    return d, [run_values(d, ctx, r) for r in rows]


def test_modules_sharing_a_fit_document_share_one_draw():
    d, vals = _draws({"A.T1": "fa", "B.T1": "fa"}, {"fa": FIT_A})
    assert len(d.groups) == 3 and len(d.factors) == 4
    a = np.array([[v[1]["A"]["thrusters.T1.K_L"], v[1]["A"]["thrusters.T1.K_Q"]] for v in vals])
    b = np.array([[v[1]["B"]["thrusters.T1.K_L"], v[1]["B"]["thrusters.T1.K_Q"]] for v in vals])
    assert np.array_equal(a, b)
    np.testing.assert_allclose(a.mean(axis=0), [0.03, 2.5e-4], rtol=0.01)
    cov = np.cov(a.T)
    np.testing.assert_allclose(cov, FIT_A["covariance"]["matrix"], rtol=0.1, atol=1e-12)


def test_modules_with_their_own_fits_draw_independently():
    d, vals = _draws({"A.T1": "fa", "B.T1": "fb"}, {"fa": FIT_A, "fb": FIT_B})
    assert len(d.groups) == 4
    ka = np.array([v[1]["A"]["thrusters.T1.K_L"] for v in vals])
    kb = np.array([v[1]["B"]["thrusters.T1.K_L"] for v in vals])
    assert abs(np.corrcoef(ka, kb)[0, 1]) < 0.05
    np.testing.assert_allclose([kb.mean(), kb.std()], [0.02, 1e-3], rtol=0.05)


def test_stated_distributions_keep_their_bounds():
    d, vals = _draws({"A.T1": "fa", "B.T1": "fa"}, {"fa": FIT_A})
    mass = np.array([v[0]["standard.mass"] for v in vals])
    arm = np.array([v[0]["standard.r_b.z"] for v in vals])
    assert mass.min() >= 14.2 and mass.max() <= 14.5  # truncated normal
    nominal = float(d.groups[2].mean[0])
    lo, hi = sorted([0.5 * nominal, 1.5 * nominal])
    assert arm.min() >= lo and arm.max() <= hi
    assert abs(arm.mean() - nominal) < 0.02 * abs(nominal)
