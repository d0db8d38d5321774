"""Building blocks: quaternion kinematics, restoring forces, thrust curves, input signals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from model_builders import make_module

from model import InputSignal, ModelError, ThrustCurve
from model.dynamics import ModuleSet, restoring
from model.rotation import (
    axis_angle_matrix,
    quat_from_matrix,
    quat_from_rpy,
    quat_multiply,
    quat_rate,
    rotation_matrix,
    rpy_from_quat,
)

angles = st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
quats = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1)


@given(quats, quats)
def test_rotation_matrix_is_a_rotation_and_a_homomorphism(p, q):
    Rp, Rq = rotation_matrix(p), rotation_matrix(q)
    assert np.allclose(Rp @ Rp.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(Rp) == pytest.approx(1.0)
    assert np.allclose(rotation_matrix(quat_multiply(p, q)), Rp @ Rq, atol=1e-12)
    u = np.asarray(p) / np.linalg.norm(p)
    back = quat_from_matrix(Rp)
    assert np.allclose(back, u, atol=1e-9) or np.allclose(back, -u, atol=1e-9)


@given(quats, st.floats(-3.1, 3.1))
def test_axis_angle_matrix_is_the_quaternion_rotation(axis, angle):
    """Rodrigues' formula equals the rotation of the quaternion [cos a/2, sin a/2 k]."""
    k = np.asarray(axis[:3]) / np.linalg.norm(axis[:3]) if np.linalg.norm(axis[:3]) > 0.1 \
        else np.array([0.0, 0.0, 1.0])
    q = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * k])
    assert np.allclose(axis_angle_matrix(k, angle), rotation_matrix(q), atol=1e-12)
    c, s = np.cos(angle), np.sin(angle)
    assert np.allclose(axis_angle_matrix([0.0, 0.0, 1.0], angle),
                       [[c, -s, 0], [s, c, 0], [0, 0, 1]], atol=1e-15)


@given(angles)
def test_rpy_round_trip_zyx(rpy):
    r, p, y = rpy
    R = rotation_matrix(quat_from_rpy(r, p, y))
    Rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    Ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    assert np.allclose(R, Rz @ Ry @ Rx, atol=1e-12)
    assert np.allclose(rpy_from_quat(quat_from_rpy(r, p, y)), rpy, atol=1e-9)


@settings(max_examples=30)
@given(quats, st.tuples(*[st.floats(-3, 3)] * 3))
def test_quaternion_rate_matches_rotation_kinematics(q, w):
    """R(u)_dot = R S(w) for u_dot = T_u w (eqs. 3-4), checked by finite differences."""
    u = np.asarray(q) / np.linalg.norm(q)
    w = np.asarray(w)
    h = 1e-6
    dR = (rotation_matrix(u + h * quat_rate(u, w)) - rotation_matrix(u - h * quat_rate(u, w)))
    S = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])
    assert np.allclose(dR / (2 * h), rotation_matrix(u) @ S, atol=1e-6)
    assert abs(u @ quat_rate(u, w)) < 1e-12  # tangent to the unit sphere


def test_restoring_forces_fossen_general_form():
    """g(eta) for a module rolled by phi and pitched by theta (Fossen 2011 eq. 4.6)."""
    p = make_module(np.random.default_rng(3))
    ms = ModuleSet.build(["A"], [p])
    phi, theta = 0.3, -0.2
    R = rotation_matrix(quat_from_rpy(phi, theta, 0.7))[None]
    g = restoring(ms, R)[0]
    W, B = p.weight, p.buoyancy
    xg, yg, zg = p.r_g
    xb, yb, zb = p.r_b
    c, s = np.cos, np.sin
    expected = [
        (W - B) * s(theta),
        -(W - B) * c(theta) * s(phi),
        -(W - B) * c(theta) * c(phi),
        -(yg * W - yb * B) * c(theta) * c(phi) + (zg * W - zb * B) * c(theta) * s(phi),
        (zg * W - zb * B) * s(theta) + (xg * W - xb * B) * c(theta) * c(phi),
        -(xg * W - xb * B) * c(theta) * s(phi) - (yg * W - yb * B) * s(theta),
    ]
    assert np.allclose(g, expected, atol=1e-12)


def test_thrust_curve():
    curve = ThrustCurve(K_L=3.123e-2, K_Q=2.52e-4, neutral=1500.0, deadband=5.0)
    assert curve.thrust(1600.0) == pytest.approx(5.643)
    assert curve.thrust(1400.0) == pytest.approx(-5.643)
    assert curve.thrust(1504.0) == 0.0
    assert np.allclose(curve.thrust([1500.0, 1510.0]), [0.0, 0.3123 + 0.0252])
    rev = ThrustCurve(0.03, 0.0002, reverse=(0.01, 0.0001))
    assert rev.thrust(1400.0) == pytest.approx(-(0.01 * 100 + 0.0001 * 100**2))
    fit = ThrustCurve.from_fit({"K_L": 0.03, "K_Q": 0.0002, "neutral_pwm": 1490.0,
                                "deadband": 0.0, "reverse": {"K_L": 0.01, "K_Q": 0.0001}})
    assert fit.neutral == 1490.0 and fit.reverse == (0.01, 0.0001)
    with pytest.raises(ModelError, match="needs K_L and K_Q"):
        ThrustCurve.from_fit({"K": 1.0})


def test_input_signals():
    steps = InputSignal.steps("pwm", [(0.0, 1500.0), (2.0, 1600.0), (5.0, 1600.0)])
    assert steps(1.999) == 1500.0 and steps(2.0) == 1600.0 and steps(-1.0) == 1500.0
    assert list(steps.breakpoints()) == [2.0]
    lin = InputSignal("thrust", [0.0, 1.0], [0.0, 2.0], "linear")
    assert lin(0.25) == 0.5 and lin(3.0) == 2.0 and lin.breakpoints().size == 0
    with pytest.raises(ModelError, match="strictly increasing"):
        InputSignal("pwm", [0.0, 0.0], [1.0, 2.0])
    with pytest.raises(ModelError, match="kind must be"):
        InputSignal("rpm", [0.0], [1.0])
