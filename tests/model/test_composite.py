"""Rigidly joined modules equal ONE composite rigid body built from them (model.composite)."""

from __future__ import annotations

import dataclasses

import pytest
from model_builders import assert_matches_composite, chain_scenario

from model import InputSignal


@pytest.mark.slow
def test_rigid_pair_equals_composite(rng):
    sc = chain_scenario(2, rng, thrusters=1)
    inputs = {
        "M0.T1": InputSignal("thrust", [0.0, 5.0, 20.0], [0.0, 4.0, 1.0], "linear"),
        "M1.T1": InputSignal("pwm", [0.0, 10.0, 20.0], [1500.0, 1650.0, 1400.0], "linear"),
    }
    sc = dataclasses.replace(sc, inputs=inputs)
    assert_matches_composite(sc, 20.0, 1e-7)


@pytest.mark.slow
def test_skewed_triple_with_thrust_and_current_equals_composite(rng):
    sc = chain_scenario(3, rng, thrusters=2, skew=True)
    inputs = {
        f"M{i}.T{k}": InputSignal("thrust", [0.0, 3.0 + i, 20.0], [0.0, 2.0 * k - 1.5, 1.0],
                                  "linear")
        for i in range(3) for k in (1, 2)
    }
    sc = dataclasses.replace(sc, inputs=inputs, current=(0.05, -0.1, 0.02))
    assert_matches_composite(sc, 20.0, 1e-7)
