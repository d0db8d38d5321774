"""Parameters by name: every path reads its nominal value, sets exactly that value, and the
derived physics follows (thrust, thruster wrench, mass matrix)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from model.errors import ParameterError
from model.parameters import (
    module_paths,
    nominal_value,
    scenario_with,
    split_name,
    with_values,
)
from model.scenario import load_module, load_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "model" / "scenarios"


@pytest.fixture(scope="module")
def standard():
    return load_module(SCENARIOS / "vehicles" / "standard.toml")


def test_every_path_round_trips(standard):
    paths = module_paths(standard)
    assert "linear_damping.K_p" in paths and "thrusters.T1.yaw_deg" in paths
    for i, path in enumerate(paths):
        nominal = nominal_value(standard, path)
        if path == "mass":
            new = nominal * 1.1
        elif path.startswith("inertia.x") and path != "inertia.xx":
            new = 0.001 * (i + 1)  # a small product of inertia keeps I_g SPD
        elif path.endswith(("yaw_deg", "pitch_deg")):
            new = 3.0
        else:
            new = nominal * 1.25 + 0.01
        changed = with_values(standard, {path: new})
        got = nominal_value(changed, path) if not path.endswith(
            ("yaw_deg", "pitch_deg", "thrust_scale")) else new
        assert math.isclose(got, new, rel_tol=1e-12), path
        # nothing else moved
        for other in paths:
            if other == path or other.endswith(("yaw_deg", "pitch_deg", "thrust_scale")):
                continue
            if path.startswith("thrusters.T1.thrust_scale") and other.endswith(("K_L", "K_Q")):
                continue
            assert nominal_value(changed, other) == nominal_value(standard, other), (path, other)


def test_no_values_is_the_same_object(standard):
    assert with_values(standard, {}) is standard


def test_mass_matrix_follows_the_added_mass(standard):
    changed = with_values(standard, {"added_mass.K_pdot": 0.5})
    assert changed.M[3, 3] == pytest.approx(standard.M[3, 3] - standard.added_mass[3, 3] + 0.5)


@settings(max_examples=40, deadline=None)
@given(scale=st.floats(0.2, 3.0), pwm=st.floats(1100.0, 1900.0))
def test_thrust_scale_scales_the_whole_curve(standard, scale, pwm):
    t0 = standard.thruster("T1")
    t1 = with_values(standard, {"thrusters.T1.thrust_scale": scale}).thruster("T1")
    assert t1.curve.thrust(pwm) == pytest.approx(scale * t0.curve.thrust(pwm), rel=1e-12,
                                                 abs=1e-15)


def test_misalignment_turns_the_direction(standard):
    # +x thruster: yaw +90 deg points it to +y (starboard), pitch +90 deg to -z (up)
    yawed = with_values(standard, {"thrusters.T1.yaw_deg": 90.0}).thruster("T1")
    np.testing.assert_allclose(yawed.direction, [0, 1, 0], atol=1e-15)
    pitched = with_values(standard, {"thrusters.T1.pitch_deg": 90.0}).thruster("T1")
    np.testing.assert_allclose(pitched.direction, [0, 0, -1], atol=1e-15)
    small = with_values(standard, {"thrusters.T1.yaw_deg": 2.0}).thruster("T1")
    assert math.degrees(math.atan2(small.direction[1], small.direction[0])) == pytest.approx(2.0)


def test_a_moved_thruster_makes_a_moment(standard):
    moved = with_values(standard, {"thrusters.T1.position.y": 0.1}).thruster("T1")
    # force along +x at y = 0.1: moment r x f = [0, 0, -0.1]
    np.testing.assert_allclose(moved.wrench, [1, 0, 0, 0, 0, -0.1], atol=1e-15)


@pytest.mark.parametrize("path", ["linear_damping.K_q", "thrusters.T9.K_L", "r_b.w", "colour"])
def test_unknown_path_lists_the_known_ones(standard, path):
    with pytest.raises(ParameterError) as info:
        with_values(standard, {path: 1.0})
    assert repr(path) in info.value.message
    assert "choose one of" in info.value.message


def test_values_that_break_the_physics_are_refused(standard):
    with pytest.raises(ParameterError, match="mass"):
        with_values(standard, {"mass": -1.0})
    with pytest.raises(ParameterError, match="finite"):
        with_values(standard, {"linear_damping.X_u": float("nan")})


def test_vehicle_values_reach_every_module_of_that_vehicle():
    scenario = load_scenario(SCENARIOS / "hydrodynamic_identical.toml")
    changed = scenario_with(scenario, {"standard.linear_damping.X_u": 1.5},
                            {"B": {"thrusters.T1.yaw_deg": 4.0, "linear_damping.X_u": 2.0}})
    a, b = changed.modules["A"], changed.modules["B"]
    assert a.linear_damping[0] == 1.5 and b.linear_damping[0] == 2.0  # the module's own wins
    np.testing.assert_allclose(a.thruster("T1").direction, [1, 0, 0])
    assert b.thruster("T1").direction[1] == pytest.approx(math.sin(math.radians(4.0)))
    assert scenario.modules["A"].linear_damping[0] == 0.61  # the nominal is untouched


def test_unknown_vehicle_or_module_is_named():
    scenario = load_scenario(SCENARIOS / "hydrodynamic_identical.toml")
    with pytest.raises(ParameterError, match="vehicles are standard"):
        scenario_with(scenario, {"sphere.linear_damping.K_p": 1.0})
    with pytest.raises(ParameterError, match="modules are A, B"):
        scenario_with(scenario, module_values={"C": {"mass": 1.0}})
    with pytest.raises(ParameterError, match=r"VEHICLE\.PATH"):
        split_name("linear_damping")


def _dimension(unit: str) -> dict[str, int]:
    """A unit as base exponents (N = kg m s^-2; rad and "1" dimensionless)."""
    out: dict[str, int] = {}
    num, _, den = unit.partition("/")
    for sign, part in ((1, num), (-1, den)):
        for token in part.split():
            name, _, power = token.partition("^")
            base = {"N": {"kg": 1, "m": 1, "s": -2}, "rad": {}, "1": {}}.get(name, {name: 1})
            for b, e in base.items():
                out[b] = out.get(b, 0) + sign * e * int(power or 1)
    return {b: e for b, e in out.items() if e}


def _times(*units: str) -> dict[str, int]:
    out: dict[str, int] = {}
    for u in units:
        for b, e in _dimension(u).items():
            out[b] = out.get(b, 0) + e
    return {b: e for b, e in out.items() if e}


def test_every_path_has_a_unit_that_makes_the_physics_consistent(standard):
    from model.parameters import unit_of

    assert all(unit_of(p) for p in module_paths(standard))
    # damping times the axis' velocity (or its square) is the axis' force or moment
    for axis, speed, load in (("X", "m/s", "N"), ("K", "rad/s", "N m")):
        lin = unit_of(f"linear_damping.{axis}_{'u' if axis == 'X' else 'p'}")
        quad = unit_of(f"quadratic_damping.{axis}_{'uu' if axis == 'X' else 'pp'}")
        assert _times(lin, speed) == _dimension(load)
        assert _times(quad, speed, speed) == _dimension(load)
    # added mass times the axis' acceleration, inertia times an angular acceleration
    assert _times(unit_of("added_mass.X_udot"), "m/s^2") == _dimension("N")
    assert _times(unit_of("added_mass.N_rdot"), "rad/s^2") == _dimension("N m")
    assert _times(unit_of("inertia.xy"), "rad/s^2") == _dimension("N m")
    # the thrust curve f = K_L n + K_Q |n| n with n in us
    t = standard.thrusters[0].name
    assert _times(unit_of(f"thrusters.{t}.K_L"), "us") == _dimension("N")
    assert _times(unit_of(f"thrusters.{t}.K_Q"), "us^2") == _dimension("N")
    assert unit_of("mass") == "kg" and unit_of("r_b.z") == unit_of(f"thrusters.{t}.position.x")
    # a name stating its unit: the identification's run-level nuisance parameters
    assert [unit_of(f"alignment.{k}") for k in ("time_shift_s", "tilt_x_deg", "shift_z_m")] \
        == ["s", "deg", "m"]
    assert unit_of("thrusters.T1.thrust_scale") == "1" and unit_of("no_such") == ""
