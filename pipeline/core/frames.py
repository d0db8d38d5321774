"""Rigid transforms between the tracking frame and the model's NED frame.

The tracking system's frame {t} may be offset from the model's NED frame {n} by an unknown
rigid transform: ``p^t = R p^n + t`` and ``R_b^t = R R_b^n``. The dynamics are invariant to
a rotation about the NED z axis and to a translation (constant, here zero, current) but not
to a tilt of the vertical, so the transform is split as ``R = R_tilt Rz(psi)``: the tilt is
what the simulation's initial state needs, yaw and translation only matter for the overlay.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from model.rotation import (
    axis_angle_matrix,
    continuous_sign,
    quat_conjugate,
    quat_from_matrix,
    quat_multiply,
    rotation_matrix,
    rpy_from_quat,
)
from pipeline.core.errors import CompareError
from pipeline.core.posetable import pose_frame, positions, quaternions

E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class RigidTransform:
    """``x^t = R x^n + t``: maps model-frame (NED) points into the tracking frame.

    Attributes:
        rotation: R, proper orthonormal 3x3.
        translation: t, m.
    """

    rotation: np.ndarray
    translation: np.ndarray

    def __post_init__(self) -> None:
        r = np.array(self.rotation, dtype=float).reshape(3, 3)
        t = np.array(self.translation, dtype=float).reshape(3)
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-8) or np.linalg.det(r) < 0:
            raise CompareError(None, "rotation is not a proper rotation matrix")
        r.setflags(write=False)
        t.setflags(write=False)
        object.__setattr__(self, "rotation", r)
        object.__setattr__(self, "translation", t)

    @classmethod
    def identity(cls) -> RigidTransform:
        return cls(np.eye(3), np.zeros(3))

    @classmethod
    def from_quaternion(cls, q: Sequence[float], translation: Sequence[float]) -> RigidTransform:
        return cls(rotation_matrix(np.asarray(q, dtype=float)), np.asarray(translation))

    @property
    def quaternion(self) -> np.ndarray:
        """R as a unit quaternion [w, x, y, z] with w >= 0."""
        return quat_from_matrix(self.rotation)

    @property
    def rpy_deg(self) -> np.ndarray:
        """R as ZYX Euler angles [roll, pitch, yaw], degrees."""
        return np.degrees(rpy_from_quat(self.quaternion))

    @property
    def angle_deg(self) -> float:
        """Rotation angle of R, degrees."""
        c = np.clip((np.trace(self.rotation) - 1.0) / 2.0, -1.0, 1.0)
        return float(np.degrees(np.arccos(c)))

    def compose(self, inner: RigidTransform) -> RigidTransform:
        """``self o inner``: x -> R_s (R_i x + t_i) + t_s."""
        return RigidTransform(self.rotation @ inner.rotation,
                              self.rotation @ inner.translation + self.translation)

    def inverse(self) -> RigidTransform:
        return RigidTransform(self.rotation.T, -self.rotation.T @ self.translation)

    def apply_points(self, p: np.ndarray) -> np.ndarray:
        """Points (n, 3) -> R p + t."""
        moved: np.ndarray = np.asarray(p, dtype=float) @ self.rotation.T + self.translation
        return moved

    def apply_quaternions(self, q: np.ndarray) -> np.ndarray:
        """Attitudes body -> frame (n, 4) -> q_R (x) q."""
        return quat_multiply(self.quaternion, np.asarray(q, dtype=float))

    def document(self) -> dict[str, object]:
        """JSON-ready: quaternion, rpy_deg, translation_m, angle_deg."""
        return {"quaternion": self.quaternion.tolist(), "rpy_deg": self.rpy_deg.tolist(),
                "translation_m": self.translation.tolist(), "angle_deg": self.angle_deg}


def transform_pose_table(table: pd.DataFrame, bodies: Sequence[str],
                         transform: RigidTransform) -> pd.DataFrame:
    """The pose table with every body's pose mapped by ``transform`` (Euler recomputed);
    other columns are dropped."""
    poses = {b: (transform.apply_points(positions(table, b)),
                 continuous_sign(transform.apply_quaternions(quaternions(table, b))))
             for b in bodies}
    return pose_frame(table["t"].to_numpy(dtype=float), poses)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The minimal rotation matrix taking unit vector ``a`` to unit vector ``b``."""
    a = np.asarray(a, dtype=float) / np.linalg.norm(a)
    b = np.asarray(b, dtype=float) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    s = float(np.linalg.norm(v))
    if s < 1e-15:
        if c > 0:
            return np.eye(3)
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        half_turn: np.ndarray = 2.0 * np.outer(axis, axis) - np.eye(3)
        return half_turn
    return axis_angle_matrix(v / s, np.arctan2(s, c))


def split_tilt_yaw(rotation: np.ndarray) -> tuple[np.ndarray, float]:
    """``R = R_tilt Rz(psi)``: the tilt (minimal rotation taking e3 to R e3) and psi, rad."""
    r = np.asarray(rotation, dtype=float)
    tilt = rotation_between(E3, r @ E3)
    rz = tilt.T @ r
    return tilt, float(np.arctan2(rz[1, 0], rz[0, 0]))


def rot_z(psi: float) -> np.ndarray:
    """Rotation about z by psi (rad)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def umeyama_rigid(model_points: np.ndarray, tracking_points: np.ndarray,
                  weights: np.ndarray | None = None) -> tuple[RigidTransform, float]:
    """Least-squares rigid transform (no scale) with ``tracking ~ R model + t``.

    Umeyama (1991), eqs. 38-41 with c = 1: the SVD of the cross-covariance
    ``Sigma = sum w (y - mu_y)(x - mu_x)^T = U D V^T`` gives ``R = U S V^T`` with
    ``S = diag(1, 1, det(U) det(V))`` and ``t = mu_y - R mu_x``.

    Args:
        model_points: x, (n, 3), m.
        tracking_points: y, (n, 3), m.
        weights: optional non-negative sample weights, (n,).

    Returns:
        The transform and the weighted RMS residual |y - (R x + t)|, m.

    Raises:
        CompareError: fewer than 3 points, non-finite values, or points on a line.
    """
    x = np.asarray(model_points, dtype=float)
    y = np.asarray(tracking_points, dtype=float)
    if x.shape != y.shape or x.ndim != 2 or x.shape[1] != 3:
        raise CompareError(None, f"point sets must both be (n, 3), got {x.shape} "
                                 f"and {y.shape}")
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=float)
    ok = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1) & (w > 0)
    x, y, w = x[ok], y[ok], w[ok]
    if len(x) < 3:
        raise CompareError(None, f"need at least 3 finite point pairs, got {len(x)}")
    w = w / w.sum()
    mx, my = w @ x, w @ y
    xc, yc = x - mx, y - my
    sigma = (yc * w[:, None]).T @ xc
    u, d, vt = np.linalg.svd(sigma)
    if d[1] < 1e-12 * max(d[0], 1e-300):
        raise CompareError(None, "the points lie on a line (or a point); the rotation about "
                                 "it is undetermined: use a longer window or more bodies")
    s = np.diag([1.0, 1.0, np.sign(np.linalg.det(u) * np.linalg.det(vt)) or 1.0])
    r = u @ s @ vt
    tr = RigidTransform(r, my - r @ mx)
    res = y - tr.apply_points(x)
    rms = float(np.sqrt(w @ np.sum(res * res, axis=1)))
    return tr, rms


def umeyama_yaw(x: np.ndarray, y: np.ndarray, tilt: np.ndarray) -> tuple[RigidTransform, float]:
    """Least squares ``y ~ R_tilt Rz(psi) x + t`` over psi and t (Umeyama in the plane)."""
    yd = y @ tilt  # R_tilt^T y: de-tilted tracking points
    ok = np.isfinite(x).all(axis=1) & np.isfinite(yd).all(axis=1)
    x, yd = x[ok], yd[ok]
    mx, my = x.mean(axis=0), yd.mean(axis=0)
    xc, yc = x - mx, yd - my
    s = (yc[:, 0] * xc[:, 0] + yc[:, 1] * xc[:, 1]).sum()
    c = (yc[:, 1] * xc[:, 0] - yc[:, 0] * xc[:, 1]).sum()
    if abs(s) + abs(c) < 1e-12:
        raise CompareError(None, "no horizontal spread of the points: the yaw is "
                                 "undetermined; use a longer window")
    rz = rot_z(float(np.arctan2(c, s)))
    r = tilt @ rz
    tr = RigidTransform(r, tilt @ (my - rz @ mx))
    res = y[ok] - tr.apply_points(x)
    return tr, float(np.sqrt(np.mean(np.sum(res * res, axis=1))))


def mean_quaternion(q: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of unit quaternions ``[w, x, y, z]`` (Markley et al. 2007: the top
    eigenvector of sum q q^T), by scipy's ``Rotation.mean``; sign: w >= 0."""
    from scipy.spatial.transform import Rotation

    m = Rotation.from_quat(np.asarray(q, dtype=float), scalar_first=True).mean()
    out = m.as_quat(scalar_first=True)
    return out if out[0] >= 0 else -out


def quat_angle_deg(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Rotation angle between attitudes ``q`` (n, 4) and ``ref`` (4,), degrees."""
    d = quat_multiply(quat_conjugate(np.asarray(ref, dtype=float)), np.atleast_2d(q))
    angle: np.ndarray = np.degrees(2.0 * np.arctan2(np.linalg.norm(d[:, 1:], axis=1),
                                                    np.abs(d[:, 0])))
    return angle

