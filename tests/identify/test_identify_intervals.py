"""The interval parts on problems with a known answer: the HAC sandwich and its degrees of
freedom on a line through filtered noise (two-sided coverage), Cochran's Q and the
Hartung-Knapp interval, the held spreads and their propagation, the profile interval.

Seeds: 7_490_000-7_490_999 (used nowhere else); coverage bands are three binomial sd around
95 % for the number of draws, the sd ratio's band three of its own sd (1/sqrt(2 n))."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.signal import butter, sosfiltfilt

from pipeline.identify.clusters import RunEstimate, heterogeneity
from pipeline.identify.priors import held_covariance, held_spread, sweep_sd
from pipeline.identify.profile import crossing, direction, nonquadratic, profile_interval
from pipeline.identify.sandwich import hac_sandwich, long_run, parzen


def band(n: int) -> tuple[float, float]:
    s = 3.0 * math.sqrt(0.95 * 0.05 / n)
    return 0.95 - s, 0.95 + s


def _filtered(rng: np.random.Generator, n: int, cutoff: float) -> np.ndarray:
    sos = butter(4, cutoff, fs=50.0, output="sos")
    x = sosfiltfilt(sos, rng.normal(size=n + 200))[100:-100]
    return x / x.std()


def _line_draws(n: int, draws: int, cutoff: float, seed: int):
    """(errors, sd, quantile) of the slope of a line fit through filtered noise."""
    rng = np.random.default_rng(seed)
    t = np.linspace(-1.0, 1.0, n)
    X = np.column_stack([np.ones(n), t])
    out = []
    for _ in range(draws):
        e = _filtered(rng, n, cutoff)
        beta = np.linalg.lstsq(X, e, rcond=None)[0]  # truth 0
        r = e - X @ beta
        h = hac_sandwich([("run", -X, r, 1, 2)], np.zeros((0, 2)))
        sd = math.sqrt(h.matrix[1, 1])
        out.append((beta[1], sd, float(stats.t.ppf(0.975, h.dof()[1]))))
    return np.array(out)


def test_parzen_window():
    assert parzen(np.array([0.0, 0.5, 1.0, 1.5])) == pytest.approx([1.0, 0.25, 0.0, 0.0])


def test_long_run_by_fft_is_the_lag_sum():
    rng = np.random.default_rng(7_490_030)
    g = rng.normal(size=(300, 4))
    g[:, 1] += np.roll(g[:, 0], 3)
    L = 17.3
    S = g.T @ g
    for k in range(1, 18):
        G = g[:-k].T @ g[k:]
        S = S + float(parzen(np.array(k / L))) * (G + G.T)
    assert long_run(g, L) == pytest.approx(S, rel=1e-10, abs=1e-9)


@pytest.mark.parametrize("n, seed", [(400, 7_490_000), (800, 7_490_001)])
def test_hac_sandwich_covers_a_line_fit_through_filtered_noise(n, seed):
    # 5 Hz at 50 Hz: the generated tracking noise (about 60 and 130 effective samples); the
    # sd ratio's band: three of its sd, 1/sqrt(2 draws)
    d = _line_draws(n, 500, 5.0, seed)
    inside = np.mean(np.abs(d[:, 0]) <= d[:, 2] * d[:, 1])
    lo, hi = band(500)
    assert lo <= inside <= hi, inside
    ratio = d[:, 0].std(ddof=1) / d[:, 1].mean()
    assert 1 - 3 / math.sqrt(1000) <= ratio <= 1 + 3 / math.sqrt(1000), ratio


def test_few_effective_samples_give_few_degrees_of_freedom():
    short = _line_draws(120, 20, 2.0, 7_490_002)
    long = _line_draws(400, 20, 5.0, 7_490_003)
    assert np.median(short[:, 2]) > 2.1  # t well above 1.96
    assert np.median(long[:, 2]) < np.median(short[:, 2])


def test_cochran_q_and_i2_by_hand():
    runs = [RunEstimate("a", 1.0, 0.1), RunEstimate("b", 1.5, 0.1), RunEstimate("c", 0.8, 0.2)]
    h = heterogeneity(0, runs)
    w = np.array([100.0, 100.0, 25.0])
    y = np.array([1.0, 1.5, 0.8])
    ybar = w @ y / w.sum()
    q = w @ (y - ybar) ** 2
    assert h.q == pytest.approx(q)
    assert h.i2 == pytest.approx((q - 2) / q)
    assert h.p == pytest.approx(stats.chi2.sf(q, 2))
    assert h.heterogeneous
    assert heterogeneity(0, runs[:1]) is None


def test_hartung_knapp_covers_the_mean_when_runs_disagree():
    # three runs whose true values scatter by tau = 2 sd around the mean: the modified HK
    # interval on k - 1 dof holds the mean about 95 % of the time (the fixed-effect interval
    # far less)
    rng = np.random.default_rng(7_490_010)
    inside = fixed = 0
    draws = 500
    t = stats.t.ppf(0.975, 2)
    for _ in range(draws):
        sd = rng.uniform(0.8, 1.2, 3)
        y = rng.normal(0.0, 2.0, 3) + rng.normal(0.0, sd)
        h = heterogeneity(0, [RunEstimate(str(i), y[i], sd[i]) for i in range(3)])
        inside += abs(h.random_mean) <= t * h.hk_sd
        w = 1 / sd ** 2
        fixed += abs(w @ y / w.sum()) <= 1.96 / math.sqrt(w.sum())
    lo, hi = band(draws)
    assert lo <= inside / draws <= hi, inside / draws
    assert fixed / draws < 0.8


def test_held_spread_order_and_defaults():
    from pipeline.core.settings_uncertainty import Stated

    assert held_spread("v.a", 2.0, 2.0, (0, 4), (2.0, 0.3), {}).source == "prior"
    s = held_spread("v.a", 2.0, 2.0, (0, 4), None,
                    {"v.a": Stated("v.a", "uniform", rel=0.3)})
    assert (s.source, s.sd) == ("uncertainty", pytest.approx(0.3 * 2 / math.sqrt(3)))
    assert sweep_sd(Stated("v.a", "normal", sd=0.1), 2.0) == 0.1
    assert held_spread("v.a", 2.0, 2.0, (0, 4), None, {}).sd == pytest.approx(0.2)
    assert held_spread("v.a", 0.0, 0.0, (-1, 1), None, {}).sd == pytest.approx(0.02)


def test_held_spread_propagates_as_the_regression_says():
    # y = a x1 + b x2 + noise, b held: a's shift per unit of b is -(x1.x2)/(x1.x1)
    rng = np.random.default_rng(7_490_020)
    x1, x2 = rng.normal(size=50), rng.normal(size=50) + 0.5
    J = x1[:, None]
    A_inv = np.linalg.inv(J.T @ J)
    G, cov = held_covariance(A_inv, J.T @ x2[:, None], np.array([0.1]))
    assert G[0, 0] == pytest.approx(-(x1 @ x2) / (x1 @ x1))
    assert cov[0, 0] == pytest.approx((G[0, 0] * 0.1) ** 2)


def _quadratic_cost(A):
    def cost(points):
        return [0.5 * float(p @ A @ p) for p in points]
    return cost


def test_profile_of_a_quadratic_cost_is_the_wald_interval():
    A = np.array([[4.0, 1.0], [1.0, 2.0]])
    Ai = np.linalg.inv(A)
    sd = np.sqrt(np.diag(Ai))
    z = np.zeros(2)
    lo, hi = np.array([-10.0, -10.0]), np.array([10.0, 10.0])
    step = direction(Ai, 0, sd, 6 * sd[0])
    pf = profile_interval(0, "test", z, step, sd[0], 2.0, lo, hi, 1.0, _quadratic_cost(A))
    assert pf.lower == pytest.approx(-2.0 * sd[0], rel=1e-6)
    assert pf.upper == pytest.approx(2.0 * sd[0], rel=1e-6)
    assert pf.at_bound == ""


def test_profile_ends_at_a_near_bound():
    A = np.array([[1.0]])
    pf = profile_interval(0, "near a bound", np.array([0.0]), np.array([1.0]), 1.0, 2.0,
                          np.array([0.0]), np.array([10.0]), 1.0, _quadratic_cost(A))
    assert pf.lower == 0.0 and pf.at_bound == "lower"
    assert pf.upper == pytest.approx(2.0)


def test_nonquadratic_and_crossing():
    assert not nonquadratic(4.0, 4.4, 2.0)
    assert nonquadratic(4.0, 9.0, 2.0) and nonquadratic(2.0, 4.0, 2.0)
    assert crossing([0, 1, 2], [0, 1, 4], 1.5) == pytest.approx(1.5)
    assert crossing([0, 1, 2], [0, 0, 0], 1.5) is None


def test_page_tables_show_methods_runs_and_held_spreads():
    from pipeline.report.identified_intervals import interval_tables

    doc = {
        "parameters": [
            {"name": "v.k", "estimate": 1.0, "sd": 0.2, "interval_method": "random-effects-hk",
             "dof": 2.0, "quantile": 4.3, "sd_conditional": 0.1, "sd_held": 0.05},
            {"name": "v.h", "estimate": 3.0, "sd": None, "status": "held: ..."}],
        "score_runs": [{"run": "a", "bandwidth_samples": 14.0, "dof": 120.0}],
        "heterogeneity": [{"name": "v.k", "runs": [{"run": "a", "estimate": 0.8, "sd": 0.1},
                                                  {"run": "b", "estimate": 1.3, "sd": 0.1}],
                           "q": 12.5, "dof": 1, "p": 0.0004, "i2": 0.92, "tau": 0.34,
                           "random_mean": 1.05, "hk_sd": 0.25, "heterogeneous": True}],
        "held_spreads": [{"name": "v.h", "value": 3.0, "sd": 0.3, "source": "default",
                          "sensitivity": {"v.k": -0.5}}],
    }
    methods, runs, held = interval_tables(doc)
    assert methods.rows == (("v.k", "random effects (HK)", 2.0, 4.3, 0.1, 0.05, 0.2),)
    assert [r[1] for r in runs.rows] == ["pooled", "a", "b"]
    assert runs.rows[0][-1] == "widened (random effects)"
    assert held.rows[0][:5] == ("v.h", 3.0, 0.3, "default", "v.k")
    assert held.rows[0][5] == pytest.approx(0.5 * 0.3 / 0.2)
    assert interval_tables({"parameters": []}) == []
