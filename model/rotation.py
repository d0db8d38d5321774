"""Unit-quaternion kinematics (paper eqs. 2-6), scalar first ``[w, x, y, z]``, body -> NED.

All functions accept a single quaternion ``(4,)`` or a stack ``(..., 4)`` and broadcast.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def skew(v: ArrayLike) -> Array:
    """S(v) of eq. 6: ``skew(v) @ x == cross(v, x)``; shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    s = np.zeros((*v.shape[:-1], 3, 3))
    s[..., 0, 1] = -v[..., 2]
    s[..., 0, 2] = v[..., 1]
    s[..., 1, 0] = v[..., 2]
    s[..., 1, 2] = -v[..., 0]
    s[..., 2, 0] = -v[..., 1]
    s[..., 2, 1] = v[..., 0]
    return s


def axis_angle_matrix(axis: ArrayLike, angle: float) -> Array:
    """Rotation by ``angle`` (rad) about the unit vector ``axis`` (Rodrigues' formula)."""
    k = skew(axis)
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def rotation_matrix(u: ArrayLike) -> Array:
    """R_b^n(u) of eq. 2 for a unit quaternion; shape (..., 3, 3).

    The quaternion is normalised first, so a state whose norm drifted still maps to a
    rotation.
    """
    u = np.asarray(u, dtype=float)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    w, x, y, z = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
    r = np.empty((*u.shape[:-1], 3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def quat_multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product p (x) q, so that R(p (x) q) = R(p) R(q)."""
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_conjugate(q: ArrayLike) -> Array:
    """q* = [w, -x, -y, -z] (the inverse of a unit quaternion)."""
    q = np.array(q, dtype=float)
    q[..., 1:] *= -1.0
    return q


def quat_rate(u: ArrayLike, omega_b: ArrayLike, gain: float = 0.0) -> Array:
    """u_dot = T_u(u) omega (eqs. 3-4) = 1/2 u (x) [0, omega], plus a norm-keeping term.

    Args:
        u: quaternion(s), (..., 4).
        omega_b: body angular velocity [p, q, r], rad/s, (..., 3).
        gain: gamma of the term ``gamma/2 (1 - |u|^2) u`` (1/s) that pulls |u| back to 1
            (zero on the unit sphere, so it does not change exact unit-norm solutions).
    """
    u = np.asarray(u, dtype=float)
    w = np.asarray(omega_b, dtype=float)
    zero = np.zeros((*w.shape[:-1], 1))
    rate = 0.5 * quat_multiply(u, np.concatenate([zero, w], axis=-1))
    if gain:
        rate = rate + 0.5 * gain * (1.0 - np.sum(u * u, axis=-1, keepdims=True)) * u
    return rate


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> Array:
    """Quaternion of the ZYX Euler angles (rad): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def rpy_from_quat(u: ArrayLike) -> Array:
    """ZYX Euler angles [roll, pitch, yaw] (rad) of quaternion(s), (..., 3)."""
    u = np.asarray(u, dtype=float)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    w, x, y, z = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def quat_from_matrix(r: ArrayLike) -> Array:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method)."""
    m = np.asarray(r, dtype=float)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.asarray(q)
    q = q / np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def continuous_sign(q: ArrayLike) -> Array:
    """Flip quaternion samples (n, 4) so that consecutive samples have a positive dot product."""
    q = np.array(q, dtype=float)
    if len(q) < 2:
        return q
    dots = np.einsum("ij,ij->i", q[1:], q[:-1])
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return q * flips[:, None]
