"""The batched sweep kernel against model.simulate (LSODA at the scenario's 1e-10)."""

from __future__ import annotations

import numpy as np
import pytest
from unc_helpers import free_decay, scenario

import model
from model.parameters import scenario_with
from model.simulation import sample_times
from pipeline.uncertainty.batch import plan_sweep, poses, simulate_values


def _pose_error(sc, values, module_values=None):
    t = sample_times(sc.duration, sc.rate)
    plan = plan_sweep(sc, t)
    p = poses(plan, simulate_values(plan, [(values, module_values or {})]))
    ref = model.simulate(scenario_with(sc, values, module_values))
    err_p = err_a = 0.0
    for m in plan.modules:
        err_p = max(err_p, np.abs(p[f"{m}.pos"][0] - ref[[f"{m}.x", f"{m}.y", f"{m}.z"]]
                                  .to_numpy()).max())
        d = p[f"{m}.rpy"][0] - ref[[f"{m}.roll", f"{m}.pitch", f"{m}.yaw"]].to_numpy()
        err_a = max(err_a, np.abs((d + np.pi) % (2 * np.pi) - np.pi).max())
    return err_p, err_a


@pytest.mark.parametrize("values", [{}, {"hydrostatic.linear_damping.K_p": 0.3,
                                         "hydrostatic.r_b.z": -0.02}])
def test_free_decay_matches_lsoda(values):
    err_p, err_a = _pose_error(free_decay(6.0, 25.0), values)
    assert err_p < 1e-6 and err_a < 1e-6


def test_thrust_step_with_changed_curve_matches_lsoda():
    sc = scenario("hydrodynamic_small", 6.0, 25.0)
    assert sc.inputs  # the PWM step at 2 s: two segments
    err_p, err_a = _pose_error(sc, {"standard.thrusters.T1.yaw_deg": 3.0},
                               {"B": {"thrusters.T1.K_L": 0.04}})
    assert err_p < 1e-6 and err_a < 1e-6


def test_outputs_land_on_any_times():
    sc = free_decay(3.0, 20.0)
    t = np.sort(np.random.default_rng(3).uniform(0, 3.0, 57))
    plan = plan_sweep(sc, t)
    p = poses(plan, simulate_values(plan, [({}, {})]))
    ref = model.simulate(sc, rate=1000.0)
    roll = np.interp(t, ref["t"], ref["A.roll"])
    assert np.abs(p["A.rpy"][0, :, 0] - roll).max() < 1e-5
