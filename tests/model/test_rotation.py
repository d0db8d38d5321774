"""One function per rotation conversion, and scipy's Rotation agrees with the paper-equation
versions of model.rotation (eq. 2 and the ZYX Euler angles) at random quaternions."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from model.rotation import (
    continuous_sign,
    quat_from_matrix,
    quat_from_rpy,
    rotation_matrix,
    rpy_from_quat,
)

ROOT = Path(__file__).resolve().parents[2]

# each conversion concept (a pattern of function names) -> the one function, file: name
CONCEPTS = {
    "ZYX Euler angles": (r"(quat|rpy|euler|rotation)_?(to|from)_?(rpy|euler(?!_xyz)|quat)",
                         {("model/rotation.py", "quat_from_rpy"),
                          ("model/rotation.py", "rpy_from_quat")}),
    "QTM's intrinsic XYZ angles": (r"xyz",
                                   {("pipeline/ingest/qtm.py", "quat_from_euler_xyz_intrinsic")}),
    "rotation matrix": (r"quat_from_matrix|matrix_(to|from)_quat|quat_to_matrix|rotation_matrix",
                        {("model/rotation.py", "quat_from_matrix"),
                         ("model/rotation.py", "rotation_matrix")}),
    "sign continuity": (r"sign_continu|continuous_sign",
                        {("model/rotation.py", "continuous_sign")}),
}


def _defined_functions() -> list[tuple[str, str]]:
    out = []
    for top in ("model", "pipeline"):
        for path in sorted((ROOT / top).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            out += [(str(path.relative_to(ROOT)), node.name) for node in ast.walk(tree)
                    if isinstance(node, ast.FunctionDef)]
    return out


@pytest.mark.parametrize("concept", list(CONCEPTS))
def test_one_function_per_conversion(concept):
    pattern, want = CONCEPTS[concept]
    assert {(f, n) for f, n in _defined_functions() if re.search(pattern, n)} == want


def _unit_quats(seed: int, n: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return q


def _scipy(q: np.ndarray) -> Rotation:
    return Rotation.from_quat(q[..., [1, 2, 3, 0]])  # scipy is scalar last


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 50))
def test_scipy_agrees_with_the_paper_equations(seed, n):
    q = _unit_quats(seed, n)
    np.testing.assert_allclose(rotation_matrix(q), _scipy(q).as_matrix(), atol=1e-14)
    rpy = rpy_from_quat(q)
    # scipy's intrinsic "ZYX" = R = Rz(yaw) Ry(pitch) Rx(roll)
    yaw_pitch_roll = _scipy(q).as_euler("ZYX")
    np.testing.assert_allclose(rotation_matrix(quat_from_rpy(*rpy.T)),
                               Rotation.from_euler("ZYX", yaw_pitch_roll).as_matrix(),
                               atol=1e-12)
    back = quat_from_rpy(*rpy.T)
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", back, q)), 1.0, atol=1e-12)
    qs = _scipy(q).as_quat()[:, [3, 0, 1, 2]]
    qs[qs[:, 0] < 0] *= -1.0
    m = rotation_matrix(q)
    np.testing.assert_allclose(quat_from_matrix(m), qs, atol=1e-12)


def test_batched_and_single_matrix_agree_and_lost_matrices_are_nan():
    q = _unit_quats(3, 400)
    m = rotation_matrix(q)
    batch = quat_from_matrix(m)
    single = np.stack([quat_from_matrix(x) for x in m])
    np.testing.assert_allclose(batch, single, atol=2e-16, rtol=0)
    m[5] = np.nan
    assert np.isnan(quat_from_matrix(m)[5]).all() and np.isfinite(quat_from_matrix(m)[4]).all()
    assert quat_from_matrix(m.reshape(20, 20, 3, 3)).shape == (20, 20, 4)


def test_quat_from_rpy_broadcasts_and_keeps_scalar_shape():
    assert quat_from_rpy(0.1, 0.2, 0.3).shape == (4,)
    angles = np.random.default_rng(4).uniform(-3, 3, size=(3, 10))
    np.testing.assert_array_equal(quat_from_rpy(*angles),
                                  np.stack([quat_from_rpy(*a) for a in angles.T]))


def test_rpy_from_quat_unit_skips_normalisation_bit_exactly():
    q = _unit_quats(5, 1000)
    w, x, y, z = q.T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    assert np.array_equal(rpy_from_quat(q, unit=True)[:, 0], roll)
    assert np.array_equal(rpy_from_quat(q[7], unit=True), rpy_from_quat(q[7:8], unit=True)[0])
    assert np.isnan(rpy_from_quat(np.full((2, 4), np.nan), unit=True)).all()


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_continuous_sign_skips_lost_samples_and_works_in_place(seed):
    rng = np.random.default_rng(seed)
    angle = np.cumsum(rng.uniform(0, 0.3, 80))
    q = np.column_stack([np.cos(angle / 2), np.sin(angle / 2), 0 * angle, 0 * angle])
    noisy = q * rng.choice([-1.0, 1.0], 80)[:, None]
    noisy[rng.random(80) < 0.2] = np.nan
    out = continuous_sign(noisy)
    ok = np.isfinite(out[:, 0])
    good = out[ok]
    assert (np.einsum("ij,ij->i", good[1:], good[:-1]) >= 0).all()
    np.testing.assert_array_equal(np.abs(out[ok]), np.abs(noisy[ok]))
    same = noisy.copy()
    assert continuous_sign(same, inplace=True) is same
    np.testing.assert_array_equal(same, out)
