"""Time and frame alignment of a measured run with its simulation, and the joint check.

The tracking system's frame {t} may be offset from the model's NED frame {n} by an unknown
rigid transform: ``p^t = R p^n + t`` and ``R_b^t = R R_b^n``. The dynamics are invariant to
a rotation about the NED z axis and to a translation (constant, here zero, current) but not
to a tilt of the vertical, so the transform is split as ``R = R_tilt Rz(psi)``: the tilt is
what the simulation's initial state needs, yaw and translation only matter for the overlay.

Conventions (DESIGN.md): quaternions ``[w, x, y, z]`` body -> frame, ZYX Euler angles in rad,
pose tables with columns ``NAME.x .. NAME.yaw``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
from pipeline.errors import CompareError
from pipeline.filtering import moving_mean

POSITION_AXES = ("x", "y", "z")
QUAT_AXES = ("qw", "qx", "qy", "qz")
EULER_AXES = ("roll", "pitch", "yaw")
E3 = np.array([0.0, 0.0, 1.0])


# --- pose-table access ------------------------------------------------------------------


def check_bodies(table: pd.DataFrame, bodies: Sequence[str], where: str) -> None:
    """Raise CompareError naming the first body whose pose columns are missing."""
    for body in bodies:
        missing = [f"{body}.{a}" for a in (*POSITION_AXES, *QUAT_AXES)
                   if f"{body}.{a}" not in table]
        if missing:
            have = sorted({c.split(".", 1)[0] for c in table.columns if "." in c})
            raise CompareError(
                where, f"body {body!r} is missing from the pose table (no column {missing[0]}; "
                f"bodies present: {', '.join(have) or 'none'}); check the run's bodies mapping",
            )


def drop_invalid(table: pd.DataFrame, bodies: Sequence[str],
                 where: str) -> tuple[pd.DataFrame, int]:
    """The rows where every body's pose is finite (a filtered table holds NaN across gaps
    too long to bridge) and how many were dropped; CompareError when none is left."""
    cols = ["t", *(f"{b}.{a}" for b in bodies for a in (*POSITION_AXES, *QUAT_AXES))]
    ok = np.isfinite(table[cols].to_numpy(dtype=float)).all(axis=1)
    if ok.sum() < 10:
        raise CompareError(where, f"only {int(ok.sum())} samples hold a finite pose of every "
                                  f"body ({', '.join(bodies)}); check the tracking data")
    if ok.all():
        return table, 0
    out = table.loc[ok].reset_index(drop=True)
    out.attrs = dict(table.attrs)
    return out, int((~ok).sum())


def positions(table: pd.DataFrame, body: str) -> np.ndarray:
    """Positions of ``body``, m, shape (n, 3)."""
    return table[[f"{body}.{a}" for a in POSITION_AXES]].to_numpy(dtype=float)


def quaternions(table: pd.DataFrame, body: str) -> np.ndarray:
    """Unit quaternions of ``body`` (sign-continuous, normalised), shape (n, 4)."""
    q = table[[f"{body}.{a}" for a in QUAT_AXES]].to_numpy(dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return continuous_sign(q)


def pose_columns(body: str) -> list[str]:
    """The pose-table columns of one body (position, quaternion, Euler angles)."""
    return [f"{body}.{a}" for a in (*POSITION_AXES, *QUAT_AXES, *EULER_AXES)]


def pose_frame(t: np.ndarray, poses: Mapping[str, tuple[np.ndarray, np.ndarray]]) -> pd.DataFrame:
    """A pose table from ``body -> (positions (n,3) m, quaternions (n,4))``; Euler recomputed."""
    cols: dict[str, np.ndarray] = {"t": np.asarray(t, dtype=float)}
    for body, (p, q) in poses.items():
        rpy = rpy_from_quat(q)
        for i, a in enumerate(POSITION_AXES):
            cols[f"{body}.{a}"] = p[:, i]
        for i, a in enumerate(QUAT_AXES):
            cols[f"{body}.{a}"] = q[:, i]
        for i, a in enumerate(EULER_AXES):
            cols[f"{body}.{a}"] = rpy[:, i]
    return pd.DataFrame(cols)


def body_velocities(t: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Body velocities ``nu = [u, v, w, p, q, r]`` from sampled pose, shape (n, 6).

    Central finite differences (``numpy.gradient``) of position and quaternion, then
    ``v^b = R(q)^T p_dot`` and ``omega^b = 2 vec(q* (x) q_dot)`` (inverse of eq. 3).

    Args:
        t: sample times, s.
        p: positions in the frame of ``q``, m, (n, 3).
        q: sign-continuous unit quaternions body -> frame, (n, 4).
    """
    if len(t) < 3:
        raise CompareError("velocity", f"need at least 3 samples to differentiate, got {len(t)}")
    p_dot = np.gradient(p, t, axis=0)
    q_dot = np.gradient(q, t, axis=0)
    v_b = np.einsum("nji,nj->ni", rotation_matrix(q), p_dot)
    w_b = 2.0 * quat_multiply(quat_conjugate(q), q_dot)[:, 1:]
    return np.concatenate([v_b, w_b], axis=1)


def interpolate_pose(t_src: np.ndarray, p: np.ndarray, q: np.ndarray,
                     t_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of positions and (normalised) quaternions onto ``t_new``.

    Componentwise quaternion interpolation followed by normalisation equals slerp to
    second order in the step; on filtered data at >= 50 Hz the difference is below 1e-8 rad.
    """
    pi = np.column_stack([np.interp(t_new, t_src, p[:, i]) for i in range(3)])
    qi = np.column_stack([np.interp(t_new, t_src, q[:, i]) for i in range(4)])
    qi /= np.linalg.norm(qi, axis=1, keepdims=True)
    return pi, qi


def spline_pose(t_src: np.ndarray, p: np.ndarray, q: np.ndarray,
                t_new: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cubic-spline interpolation of a smooth (simulated) pose onto ``t_new``.

    Used to evaluate the simulation at the measured samples: interpolating the noisy
    measurement instead would average neighbouring samples and lower its noise by up to a
    factor 2 depending on the sub-sample offset; the spline's error on a simulation sampled at
    50 Hz is orders of magnitude below the tracking noise.
    """
    from scipy.interpolate import CubicSpline

    pi = CubicSpline(t_src, p, axis=0)(t_new)
    qi = CubicSpline(t_src, q, axis=0)(t_new)
    qi /= np.linalg.norm(qi, axis=1, keepdims=True)
    return pi, qi


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi), rad."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


# --- rigid transforms -------------------------------------------------------------------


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
            raise CompareError("frame alignment", "rotation is not a proper rotation matrix")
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
        return np.asarray(p, dtype=float) @ self.rotation.T + self.translation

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
        return 2.0 * np.outer(axis, axis) - np.eye(3)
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


def static_tilt(table: pd.DataFrame, bodies: Sequence[str], window: tuple[float, float],
                equilibrium: Mapping[str, np.ndarray] | None = None) -> np.ndarray:
    """The tilt R_tilt of the tracking frame from a static segment at a known equilibrium.

    At equilibrium a body's model attitude is ``R_eq = Rz(.) R_level`` with known roll and
    pitch; the NED down axis seen in the tracking frame is ``g^t = R_b^t R_level^T e3`` for
    each body and sample. R_tilt is the minimal rotation taking e3 to the mean ``g^t``.

    Args:
        table: measured pose table (tracking frame).
        bodies: the bodies to use.
        window: (start, end) of the static segment, s in the table's time base.
        equilibrium: body -> equilibrium quaternion in the model frame (its yaw is ignored);
            default level (roll = pitch = 0) for every body.
    """
    t = table["t"].to_numpy(dtype=float)
    sel = (t >= window[0]) & (t <= window[1])
    if sel.sum() < 2:
        raise CompareError("frame alignment",
                           f"static segment {window[0]:.3f}..{window[1]:.3f} s holds "
                           f"{int(sel.sum())} samples; need at least 2")
    downs = []
    for body in bodies:
        r = rotation_matrix(quaternions(table, body)[sel])
        level = np.eye(3) if equilibrium is None or body not in equilibrium else (
            rotation_matrix(np.asarray(equilibrium[body], dtype=float)))
        # down axis of {n} in the body frame at equilibrium: R_eq^T e3 (yaw-invariant)
        down_b = level.T @ E3
        downs.append(r @ down_b)
    g = np.mean(np.concatenate(downs), axis=0)
    return rotation_between(E3, g)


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
        raise CompareError("frame alignment", f"point sets must both be (n, 3), got {x.shape} "
                                              f"and {y.shape}")
    w = np.ones(len(x)) if weights is None else np.asarray(weights, dtype=float)
    ok = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1) & (w > 0)
    x, y, w = x[ok], y[ok], w[ok]
    if len(x) < 3:
        raise CompareError("frame alignment", f"need at least 3 finite point pairs, got {len(x)}")
    w = w / w.sum()
    mx, my = w @ x, w @ y
    xc, yc = x - mx, y - my
    sigma = (yc * w[:, None]).T @ xc
    u, d, vt = np.linalg.svd(sigma)
    if d[1] < 1e-12 * max(d[0], 1e-300):
        raise CompareError("frame alignment", "the points lie on a line (or a point); the "
                                              "rotation about it is undetermined: use a longer "
                                              "window or more bodies")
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
        raise CompareError("frame alignment", "no horizontal spread of the points: the yaw "
                                              "is undetermined; use a longer window")
    rz = rot_z(float(np.arctan2(c, s)))
    r = tilt @ rz
    tr = RigidTransform(r, tilt @ (my - rz @ mx))
    res = y[ok] - tr.apply_points(x)
    return tr, float(np.sqrt(np.mean(np.sum(res * res, axis=1))))


# --- joint integrity --------------------------------------------------------------------


@dataclass(frozen=True)
class JointThresholds:
    """Limits beyond which a joint is flagged as broken or slipping.

    Attributes:
        distance_m: max deviation of the centre distance from its mean, m.
        angle_deg: max deviation of the relative attitude from its mean, degrees.
        smooth_s: moving-mean window applied before taking the deviations, s.
    """

    distance_m: float = 0.005
    angle_deg: float = 1.0
    smooth_s: float = 0.25

    def __post_init__(self) -> None:
        if self.distance_m <= 0 or self.angle_deg <= 0 or self.smooth_s <= 0:
            raise CompareError("joint thresholds", "thresholds must be positive")


def mean_quaternion(q: np.ndarray) -> np.ndarray:
    """Chordal L2 mean of unit quaternions (Markley et al. 2007): top eigenvector of sum q q^T
    (sign: w >= 0)."""
    _vals, vecs = np.linalg.eigh(q.T @ q)
    m = vecs[:, -1]
    return m if m[0] >= 0 else -m


def quat_angle_deg(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Rotation angle between attitudes ``q`` (n, 4) and ``ref`` (4,), degrees."""
    d = quat_multiply(quat_conjugate(np.asarray(ref, dtype=float)), np.atleast_2d(q))
    return np.degrees(2.0 * np.arctan2(np.linalg.norm(d[:, 1:], axis=1), np.abs(d[:, 0])))


def joint_integrity(table: pd.DataFrame, a: str, b: str, r_a: np.ndarray, r_b: np.ndarray,
                    q_rel: np.ndarray, thresholds: JointThresholds,
                    window: tuple[float, float] | None = None) -> dict[str, object]:
    """How well a rigid joint held in a measured pose table (frame-invariant quantities).

    Distance ``d = |p_B - p_A|`` (nominal ``|r_a - R(q_rel) r_b|`` from
    ``p_A + R_A r_a = p_B + R_B r_b`` and ``R_B = R_A R(q_rel)``) and relative attitude
    ``u_A* (x) u_B`` over time: mean, std and max deviation from the mean (``max_dev`` of
    the moving mean over ``thresholds.smooth_s``, so that tracking noise does not trip the
    check; ``max_dev_raw`` per sample); the joint is ``ok`` when both smoothed deviations
    stay within the thresholds.

    Args:
        table: pose table holding bodies a and b.
        a, b: the joined bodies.
        r_a, r_b: joint point from each CG in its body frame, m.
        q_rel: the fixed relative attitude u_A* (x) u_B of the model.
        thresholds: limits for flagging.
        window: (start, end) in the table's time base; default all samples.
    """
    t = table["t"].to_numpy(dtype=float)
    sel = np.ones(len(t), bool) if window is None else (t >= window[0]) & (t <= window[1])
    if sel.sum() < 2:
        raise CompareError("joint integrity", "no samples in the window")
    pa, pb = positions(table, a)[sel], positions(table, b)[sel]
    qa, qb = quaternions(table, a)[sel], quaternions(table, b)[sel]
    d = np.linalg.norm(pb - pa, axis=1)
    nominal = float(np.linalg.norm(np.asarray(r_a) - rotation_matrix(q_rel) @ np.asarray(r_b)))
    rel = continuous_sign(quat_multiply(quat_conjugate(qa), qb))
    mean_rel = mean_quaternion(rel)
    dev_raw = quat_angle_deg(rel, mean_rel)
    d_raw = np.abs(d - d.mean())
    # a slip or a break is slow: judge it on a moving mean over smooth_s (noise averaged)
    dt = float(np.median(np.diff(t[sel]))) if sel.sum() > 1 else 1.0
    n_avg = max(1, min(round(thresholds.smooth_s / dt), len(d)))
    d_dev = np.abs(moving_mean(d, n_avg) - d.mean())
    rel_s = moving_mean(rel, n_avg)
    dev = quat_angle_deg(rel_s / np.linalg.norm(rel_s, axis=1, keepdims=True), mean_rel)
    # drift: change from the first to the last tenth of the window (slip shows as a trend)
    k = max(1, len(d) // 10)
    drift_d = float(np.mean(d[-k:]) - np.mean(d[:k]))
    drift_a = float(quat_angle_deg(mean_quaternion(rel[-k:])[None, :],
                                   mean_quaternion(rel[:k]))[0])
    ok = bool(d_dev.max() <= thresholds.distance_m and dev.max() <= thresholds.angle_deg)
    return {
        "bodies": [a, b],
        "distance_m": {"mean": float(d.mean()), "std": float(d.std()),
                       "max_dev": float(d_dev.max()), "max_dev_raw": float(d_raw.max()),
                       "nominal": nominal,
                       "offset_from_nominal": float(d.mean() - nominal), "drift": drift_d},
        "relative_angle_deg": {"mean_dev": float(dev.mean()), "std": float(dev.std()),
                               "max_dev": float(dev.max()),
                               "max_dev_raw": float(dev_raw.max()),
                               "from_nominal": float(quat_angle_deg(
                                   mean_rel[None, :], np.asarray(q_rel, dtype=float))[0]),
                               "drift": drift_a},
        "thresholds": {"distance_m": thresholds.distance_m, "angle_deg": thresholds.angle_deg,
                       "smooth_s": thresholds.smooth_s},
        "ok": ok,
    }
