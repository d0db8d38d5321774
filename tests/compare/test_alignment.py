"""Frame alignment primitives: Umeyama, tilt/yaw split, static tilt, velocities, joint check."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from model.rotation import quat_from_rpy, quat_multiply, rotation_matrix
from pipeline.compare.joints import JointThresholds, joint_integrity
from pipeline.core.errors import CompareError
from pipeline.core.frames import RigidTransform, rot_z, split_tilt_yaw, umeyama_rigid, umeyama_yaw
from pipeline.core.posetable import body_velocities, pose_frame
from pipeline.runsim.tilt import static_tilt

angles = st.floats(-np.pi, np.pi)


def _rt(roll: float, pitch: float, yaw: float, t: tuple[float, float, float]) -> RigidTransform:
    return RigidTransform.from_quaternion(quat_from_rpy(roll, pitch, yaw), t)


@settings(max_examples=40, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles,
       st.tuples(*[st.floats(-10, 10)] * 3), st.integers(0, 2**31))
def test_umeyama_recovers_a_rigid_transform_exactly(roll, pitch, yaw, t, seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(30, 3))
    true = _rt(roll, pitch, yaw, t)
    tr, rms = umeyama_rigid(x, true.apply_points(x))
    assert np.allclose(tr.rotation, true.rotation, atol=1e-9)
    assert np.allclose(tr.translation, true.translation, atol=1e-9)
    assert rms < 1e-9
    assert np.linalg.det(tr.rotation) == pytest.approx(1.0)  # never a reflection


def test_umeyama_with_noise_has_the_noise_as_residual():
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, size=(5000, 3))
    true = _rt(0.1, -0.2, 2.0, (1.0, 2.0, 3.0))
    y = true.apply_points(x) + rng.normal(0, 1e-3, x.shape)
    tr, rms = umeyama_rigid(x, y)
    assert rms == pytest.approx(np.sqrt(3) * 1e-3, rel=0.05)  # 3-D RMS of 1 mm per axis
    assert RigidTransform(tr.rotation.T @ true.rotation, np.zeros(3)).angle_deg < 0.01


def test_umeyama_rejects_collinear_points():
    x = np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 0.5])
    with pytest.raises(CompareError, match="on a line"):
        umeyama_rigid(x, x + 1.0)


@settings(max_examples=40, deadline=None)
@given(st.floats(-0.5, 0.5), st.floats(-0.5, 0.5), angles)
def test_tilt_yaw_split_recomposes(roll, pitch, yaw):
    r = rotation_matrix(quat_from_rpy(roll, pitch, yaw))
    tilt, psi = split_tilt_yaw(r)
    assert np.allclose(tilt @ rot_z(psi), r, atol=1e-12)
    assert np.allclose(tilt @ [0, 0, 1.0], r @ [0, 0, 1.0], atol=1e-12)
    axis = np.array([tilt[2, 1] - tilt[1, 2], tilt[0, 2] - tilt[2, 0], tilt[1, 0] - tilt[0, 1]])
    assert abs(axis[2]) < 1e-12  # the tilt turns about a horizontal axis


def test_static_tilt_recovers_the_frame_tilt_of_level_bodies():
    t = np.arange(200) / 100.0
    off = _rt(np.radians(1.2), np.radians(-0.7), np.radians(25.0), (0.3, 0.1, 0.0))
    rng = np.random.default_rng(0)
    poses = {}
    for body, yaw in (("A", 0.3), ("B", -1.0)):
        q = np.tile(quat_from_rpy(0.0, 0.0, yaw), (len(t), 1))  # level, any heading
        q = off.apply_quaternions(q)
        dq = np.column_stack([np.ones(len(t)), rng.normal(0, 5e-4, (len(t), 3))])
        q = quat_multiply(q, dq)
        poses[body] = (np.zeros((len(t), 3)), q / np.linalg.norm(q, axis=1, keepdims=True))
    table = pose_frame(t, poses)
    tilt = static_tilt(table, ["A", "B"], (0.0, 2.0))
    true_tilt, _ = split_tilt_yaw(off.rotation)
    assert RigidTransform(tilt.T @ true_tilt, np.zeros(3)).angle_deg < 0.01


def test_yaw_umeyama_keeps_the_given_tilt_and_finds_yaw_and_translation():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(100, 3))
    tilt = rotation_matrix(quat_from_rpy(0.02, -0.01, 0.0))
    true = RigidTransform(tilt @ rot_z(0.7), np.array([1.0, -2.0, 0.5]))
    tr, rms = umeyama_yaw(x, true.apply_points(x), tilt)
    assert np.allclose(tr.rotation, true.rotation, atol=1e-12)
    assert np.allclose(tr.translation, true.translation, atol=1e-12)
    assert rms < 1e-12


def test_body_velocities_of_a_known_motion():
    t = np.linspace(0, 2, 2001)
    w = np.array([0.3, -0.2, 0.5])  # constant body rate, rad/s
    angle = np.linalg.norm(w) * t
    axis = w / np.linalg.norm(w)
    q = np.column_stack([np.cos(angle / 2), np.outer(np.sin(angle / 2), axis)])
    v_b = np.array([0.1, 0.0, -0.05])  # constant body velocity along a rotating frame
    p = np.cumsum(np.einsum("nij,j->ni", rotation_matrix(q), v_b), axis=0) * (t[1] - t[0])
    nu = body_velocities(t, p, q)
    inner = slice(10, -10)
    assert np.allclose(nu[inner, 3:], w, atol=1e-6)
    assert np.allclose(nu[inner, :3], v_b, atol=1e-3)


def _pair(n: int, slip_deg: float = 0.0, stretch_m: float = 0.0):
    """A rigid pair (B 0.596 m along +y_A, rolled 90 deg) tumbling, optionally slipping."""
    t = np.arange(n) / 100.0
    qa = np.array([quat_from_rpy(0.3 * np.sin(x), 0.1 * x, 0.2 * x) for x in t])
    q_rel = quat_from_rpy(np.pi / 2, 0.0, 0.0)
    slip = np.array([quat_from_rpy(0.0, 0.0, np.radians(slip_deg) * x / t[-1]) for x in t])
    qb = quat_multiply(quat_multiply(qa, q_rel), slip)
    ra = rotation_matrix(qa)
    pa = np.column_stack([t, np.zeros(n), np.ones(n)])
    lever = np.array([0.0, 0.596, 0.0]) + np.outer(t / t[-1], [0.0, stretch_m, 0.0])
    pb = pa + np.einsum("nij,nj->ni", ra, lever)
    table = pose_frame(t, {"A": (pa, qa), "B": (pb, qb)})
    return table, q_rel


def test_joint_integrity_of_a_rigid_pair_is_ok():
    table, q_rel = _pair(500)
    rep = joint_integrity(table, "A", "B", np.array([0.0, 0.298, 0.0]),
                          np.array([0.0, 0.0, 0.298]), q_rel, JointThresholds())
    assert rep.ok
    assert rep.distance.mean == pytest.approx(0.596, abs=1e-9)
    assert rep.distance.nominal == pytest.approx(0.596, abs=1e-12)
    assert rep.relative_angle.max_dev < 1e-6
    assert rep.relative_angle.from_nominal < 1e-6


def test_a_slipping_joint_is_flagged():
    table, q_rel = _pair(500, slip_deg=4.0)
    rep = joint_integrity(table, "A", "B", np.array([0.0, 0.298, 0.0]),
                          np.array([0.0, 0.0, 0.298]), q_rel, JointThresholds())
    assert not rep.ok
    assert rep.relative_angle.drift == pytest.approx(3.6, abs=0.2)  # tenths: 0.05..0.95
    assert rep.relative_angle.max_dev == pytest.approx(2.0, abs=0.05)


def test_a_stretching_joint_is_flagged():
    table, q_rel = _pair(500, stretch_m=0.02)
    rep = joint_integrity(table, "A", "B", np.array([0.0, 0.298, 0.0]),
                          np.array([0.0, 0.0, 0.298]), q_rel, JointThresholds())
    assert not rep.ok
    assert rep.distance.max_dev == pytest.approx(0.01, abs=5e-4)
