"""With ``--alignment initial`` the trajectory fit is only a cross-check: when it cannot be
computed the comparison still runs, with a note (it used to fail the same way)."""

from __future__ import annotations

import pytest

from pipeline.compare.compare import CompareOptions, compare
from pipeline.core.errors import CompareError
from pipeline.runsim.simulate import SimOptions, simulate_run


def _sim(scenario, truth, measured_from, pwm_from):
    measured = measured_from(truth, sigma_p=1e-3, sigma_a=1e-3, seed=4)
    rs = simulate_run(scenario, "hydrodynamic", ["A", "B"], measured,
                      options=SimOptions(rate_hz=100.0), pwm=pwm_from(scenario, 10.0))
    return rs, measured


def test_initial_alignment_survives_a_cross_check_it_cannot_make(
        hydrodynamic_scenario, hydrodynamic_truth, measured_from, pwm_from):
    rs, measured = _sim(hydrodynamic_scenario, hydrodynamic_truth, measured_from, pwm_from)
    tiny = (0.0, 0.02)  # two samples: no trajectory fit
    with pytest.raises(CompareError, match="overlap in only"):
        compare(rs.table, measured, ["A", "B"], "hydrodynamic", rs.record.event, (),
                rs.record, CompareOptions(alignment="umeyama", align_window=tiny))
    result = compare(rs.table, measured, ["A", "B"], "hydrodynamic", rs.record.event, (),
                     rs.record, CompareOptions(alignment="initial", align_window=tiny))
    doc = result.to_document()
    assert doc["frame_alignment"]["method"] == "initial-pose"
    assert "umeyama" not in doc["frame_alignment"]
    assert any("cross-check of the initial-pose alignment was not possible" in w
               for w in doc["warnings"])
    assert doc["mse"]["position_m2"] < 1e-4
