"""The thrust curve's scalar path (what the integrator calls at every right-hand side) equals
its array path, the reference, over commands, deadbands, both deadband forms and a separate
reverse curve; and a simulation without joint loads has the same poses."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import model
from model.params import DEADBAND_FORMS, ThrustCurve

SCENARIOS = Path(__file__).resolve().parents[2] / "model" / "scenarios"


@settings(max_examples=300, deadline=None)
@given(pwm=st.floats(1000.0, 2000.0), k_l=st.floats(0.0, 0.1), k_q=st.floats(0.0, 1e-3),
       deadband=st.sampled_from([0.0, 5.0, 25.0]), form=st.sampled_from(DEADBAND_FORMS),
       reverse=st.one_of(st.none(), st.tuples(st.floats(0.0, 0.1), st.floats(0.0, 1e-3))),
       on_edge=st.booleans())
def test_scalar_thrust_equals_the_array_path(pwm, k_l, k_q, deadband, form, reverse, on_edge):
    curve = ThrustCurve(k_l, k_q, neutral=1500.0, deadband=deadband, reverse=reverse,
                        deadband_form=form)
    if on_edge:  # exactly at the neutral or the deadband's edge
        pwm = 1500.0 + float(np.sign(pwm - 1500.0)) * deadband
    reference = curve.thrust(np.array([pwm]))[0]
    assert curve.thrust(pwm) == pytest.approx(reference, rel=1e-14, abs=1e-15)
    assert isinstance(curve.thrust(pwm), float)


def test_a_simulation_without_joint_loads_has_the_same_poses():
    s = model.load_scenario(SCENARIOS / "hydrodynamic_identical.toml")
    s = dataclasses.replace(s, duration=4.0)
    full, poses = model.simulate(s), model.simulate(s, joint_loads=False)
    assert set(full.columns) - set(poses.columns) and set(poses.columns) < set(full.columns)
    for c in poses.columns:
        np.testing.assert_array_equal(poses[c].to_numpy(), full[c].to_numpy())
