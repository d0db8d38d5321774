"""Free-decay metrics on known signals, and the campaign summary's table."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.compare.decay import decay_metrics
from pipeline.compare.summary import mse_table, paper_table_ii, summarize
from pipeline.core.errors import CompareError
from tests.compare.conftest import sample_comparison


@pytest.mark.parametrize(("period", "delta", "x_eq"), [(8.4, 0.25, -0.785), (3.0, 0.6, 0.2)])
def test_decay_metrics_of_a_damped_sinusoid(period, delta, x_eq):
    t = np.arange(0, 40, 0.02)
    omega = 2 * np.pi / period
    sigma = delta / period  # log decrement per period: sigma * T
    x = x_eq + 0.5 * np.exp(-sigma * t) * np.cos(omega * t + 0.3)
    m = decay_metrics(t, x + np.random.default_rng(0).normal(0, 1e-3, t.size))
    assert m["period_s"] == pytest.approx(period, rel=1e-3)
    assert m["log_decrement"] == pytest.approx(delta, rel=0.01)
    assert m["equilibrium"] == pytest.approx(x_eq, abs=1e-3)
    assert m["period_zero_crossings_s"] == pytest.approx(period, rel=0.01)
    assert m["log_decrement_peaks"] == pytest.approx(delta, rel=0.05)
    assert m["fit_rms"] == pytest.approx(1e-3, rel=0.1)


def test_decay_metrics_without_oscillation_give_no_period():
    t = np.arange(0, 10, 0.02)
    m = decay_metrics(t, np.exp(-t))
    assert m["period_zero_crossings_s"] is None


def _doc(kind: str, primary: float, unit: str):
    return sample_comparison(kind, primary, unit)


def test_mse_table_runs_as_columns_with_mean_and_spread():
    docs = {f"hydrostatic_{i}": _doc("hydrostatic", v, "rad^2")
            for i, v in enumerate((0.002, 0.004, 0.006), 1)}
    docs["hydrodynamic_identical"] = _doc("hydrodynamic", 0.5, "m^2")
    table = mse_table(docs, "hydrostatic")
    assert table["columns"] == ["hydrostatic_1", "hydrostatic_2", "hydrostatic_3"]
    assert table["mean"] == pytest.approx(0.004)
    assert table["std"] == pytest.approx(0.002)  # sample std
    assert (table["min"], table["max"], table["n"]) == (0.002, 0.006, 3)
    assert table["unit"] == "rad^2"
    hydro = mse_table(docs, "hydrodynamic")
    assert hydro["unit"] == "m^2" and hydro["std"] == 0.0


def test_mixed_units_in_one_kind_are_an_error():
    docs = {"a": _doc("hydrostatic", 0.1, "rad^2"), "b": _doc("hydrostatic", 0.1, "m^2")}
    with pytest.raises(CompareError, match="different units"):
        mse_table(docs, "hydrostatic")


def test_summary_holds_the_papers_table_and_the_fits():
    docs = {"hydrostatic_1": _doc("hydrostatic", 0.003, "rad^2")}
    fits = {"thrust_standard": {"vehicle": "standard", "K_L": 0.0312, "K_Q": 0.000252,
                                "R2": 0.99, "plateaus": []}}
    runs = {"hydrostatic_1": {"kind": "hydrostatic", "slug": "hydrostatic_1"},
            "thrust_standard": {"kind": "thrust", "slug": "thrust_standard"}}
    s = summarize("demo", True, runs, docs, fits)
    assert s["mse_table"]["paper_table_ii"] == [0.002, 0.0042, 0.0038, 0.0154, 0.0064]
    assert s["paper_table_ii"]["mean"] == pytest.approx(0.00636)
    assert s["paper_table_ii"]["std"] == pytest.approx(np.std(paper_table_ii()["values"],
                                                              ddof=1))
    assert s["thrust_fits"]["thrust_standard"] == {"vehicle": "standard", "K_L": 0.0312,
                                                   "K_Q": 0.000252, "R2": 0.99}
    assert s["runs"]["hydrostatic_1"]["primary_mse"] == 0.003
    with pytest.raises(CompareError, match="has no K_Q"):
        summarize("demo", True, runs, docs, {"thrust_standard": {"K_L": 1.0}})
