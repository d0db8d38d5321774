"""Where scipy's Rotation serves (means, rotation vectors), it agrees with the equations it
replaced: the eigenvector mean of Markley et al. and Rodrigues' formula of model.rotation."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from model.rotation import axis_angle_matrix, quat_from_rpy, quat_multiply
from pipeline.core.frames import mean_quaternion
from pipeline.runsim.refine import tilt_of, vec_of


def eigen_mean(q: np.ndarray) -> np.ndarray:
    _vals, vecs = np.linalg.eigh(q.T @ q)
    m = vecs[:, -1]
    return m if m[0] >= 0 else -m


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), spread=st.floats(1e-4, 0.5), n=st.integers(2, 200))
def test_mean_is_the_top_eigenvector(seed, spread, n):
    rng = np.random.default_rng(seed)
    centre = quat_from_rpy(*rng.uniform(-np.pi, np.pi, 3))
    noise = quat_from_rpy(*rng.normal(scale=spread, size=(3, n)))  # (n, 4)
    q = quat_multiply(centre, noise)
    q = q * np.where(rng.random(n) < 0.5, -1.0, 1.0)[:, None]  # either hemisphere
    got = mean_quaternion(q)
    np.testing.assert_allclose(got, eigen_mean(q), atol=1e-12)
    assert got[0] >= 0 and abs(np.linalg.norm(got) - 1) < 1e-14


@settings(max_examples=60, deadline=None)
@given(a=st.floats(-1.2, 1.2), b=st.floats(-1.2, 1.2))
def test_tilt_rotation_vector_is_rodrigues(a, b):
    tilt = tilt_of(np.array([a, b]))
    w = np.array([a, b, 0.0])
    angle = float(np.linalg.norm(w))
    expect = np.eye(3) if angle < 1e-15 else axis_angle_matrix(w / angle, angle)
    np.testing.assert_allclose(tilt, expect, atol=1e-14)
    np.testing.assert_allclose(vec_of(tilt), [a, b], atol=1e-12)
