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
    rotation: Array = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    return rotation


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


def quat_from_rpy(roll: ArrayLike, pitch: ArrayLike, yaw: ArrayLike) -> Array:
    """Quaternion of the ZYX Euler angles (rad): R = Rz(yaw) Ry(pitch) Rx(roll) (Fossen
    eq. 2.18 composed in closed form); scalars give (4,), arrays (..., 4)."""
    roll, pitch, yaw = (np.asarray(a, dtype=float) for a in (roll, pitch, yaw))
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=-1,
    )


def rpy_from_quat(u: ArrayLike, *, unit: bool = False) -> Array:
    """ZYX Euler angles [roll, pitch, yaw] (rad) of quaternion(s), (..., 3).

    roll = atan2(2(w x + y z), 1 - 2(x² + y²)), pitch = asin(2(w y - z x)) (clipped to
    [-1, 1]), yaw = atan2(2(w z + x y), 1 - 2(y² + z²)) (eq. 2.18 inverted), computed by
    :func:`rpy_into`. NaN rows stay NaN.

    Args:
        u: quaternion(s) [w, x, y, z], (..., 4).
        unit: the quaternions are unit already: skip the normalisation (values the caller
            normalised pass bit-exact).
    """
    u = np.asarray(u, dtype=np.float64)
    if not unit:
        u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    out = np.empty((*u.shape[:-1], 3))
    if u.ndim == 2 and u.shape[0]:
        cols = np.empty((7, u.shape[0]))
        cols[:4] = u.T  # contiguous components: the ufuncs below stream through them
        angles = np.empty((3, u.shape[0]))
        rpy_into(cols[0], cols[1], cols[2], cols[3], angles, cols[4:])
        out[:] = angles.T
        return out
    w, x, y, z = u[..., 0], u[..., 1], u[..., 2], u[..., 3]
    rpy_into(w, x, y, z, np.moveaxis(out, -1, 0), np.empty((3, *w.shape)))
    return out


def rpy_into(w: Array, x: Array, y: Array, z: Array, out: Array, tmp: Array) -> None:
    """The formula of :func:`rpy_from_quat` in place, for unit quaternions given by their
    components: roll, pitch, yaw into ``out`` (3, ...), with the scratch space ``tmp``
    (3, ...). Every operation is in the formula's order, so the results are bit-identical
    to it written with numpy temporaries."""
    a, b, c = tmp[0, ...], tmp[1, ...], tmp[2, ...]  # views, also when 0-d
    # roll = atan2(2 (w x + y z), 1 - 2 (x x + y y))
    np.multiply(w, x, out=a)
    np.multiply(y, z, out=c)
    a += c
    a *= 2.0
    np.multiply(x, x, out=b)
    np.multiply(y, y, out=c)
    b += c
    b *= 2.0
    np.subtract(1.0, b, out=b)
    np.arctan2(a, b, out=out[0, ...])
    # pitch = asin(clip(2 (w y - z x), -1, 1))
    np.multiply(w, y, out=a)
    np.multiply(z, x, out=c)
    a -= c
    a *= 2.0
    np.clip(a, -1.0, 1.0, out=a)
    np.arcsin(a, out=out[1, ...])
    # yaw = atan2(2 (w z + x y), 1 - 2 (y y + z z))
    np.multiply(w, z, out=a)
    np.multiply(x, y, out=c)
    a += c
    a *= 2.0
    np.multiply(y, y, out=b)
    np.multiply(z, z, out=c)
    b += c
    b *= 2.0
    np.subtract(1.0, b, out=b)
    np.arctan2(a, b, out=out[2, ...])


def quat_from_matrix(r: ArrayLike) -> Array:
    """Unit quaternion(s), w >= 0, of rotation matrices (3, 3) or (..., 3, 3).

    Shepperd's method: the component of largest magnitude is computed from the diagonal
    (w when the trace is positive, else x, y or z by the largest diagonal element), the
    others from the off-diagonal pairs. Non-finite matrices give NaN.
    """
    m = np.asarray(r, dtype=float)
    a = m.reshape(-1, 3, 3)
    d0, d1, d2 = a[:, 0, 0], a[:, 1, 1], a[:, 2, 2]
    tr = d0 + d1 + d2
    pick = np.where(tr > 0, 0, np.where((d0 > d1) & (d0 > d2), 1, np.where(d1 > d2, 2, 3)))
    ok = np.isfinite(a).all(axis=(1, 2))
    anti = (a[:, 2, 1] - a[:, 1, 2], a[:, 0, 2] - a[:, 2, 0], a[:, 1, 0] - a[:, 0, 1])
    sym = {(1, 2): a[:, 0, 1] + a[:, 1, 0], (1, 3): a[:, 0, 2] + a[:, 2, 0],
           (2, 3): a[:, 1, 2] + a[:, 2, 1]}
    lead = (1.0 + tr, 1.0 + d0 - d1 - d2, 1.0 + d1 - d0 - d2, 1.0 + d2 - d0 - d1)
    q = np.full((a.shape[0], 4), np.nan)
    for k in range(4):
        sel = ok & (pick == k)
        if not sel.any():
            continue
        s = 2.0 * np.sqrt(lead[k][sel])
        comp = []
        for j in range(4):
            if j == k:
                comp.append(0.25 * s)
            elif 0 in (j, k):  # w and a vector part: the antisymmetric pair
                comp.append(anti[max(j, k) - 1][sel] / s)
            else:  # two vector parts: the symmetric pair
                comp.append(sym[min(j, k), max(j, k)][sel] / s)
        q[sel] = np.stack(comp, axis=1)
    if m.ndim == 2:
        one: Array = q[0] / np.linalg.norm(q[0])
        return one if one[0] >= 0 else -one
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1.0
    return q.reshape(*m.shape[:-2], 4)


def continuous_sign(q: ArrayLike, *, inplace: bool = False,
                    finite: NDArray[np.bool_] | None = None) -> Array:
    """Quaternion samples (n, 4) with signs flipped so that consecutive finite samples lie
    in the same hemisphere (q and -q are the same rotation).

    A sample is negated when its dot product with the previous finite sample (after that
    one's own flip) is negative; non-finite rows are skipped and left unchanged.

    Args:
        q: (n, 4) quaternions; any layout (a transposed view of channels-first data works).
        inplace: flip ``q`` itself (a float64 array) instead of a copy.
        finite: (n,) its finite rows, when the caller knows them.
    """
    q = np.asarray(q, dtype=np.float64) if inplace else np.array(q, dtype=np.float64)
    if finite is None:
        finite = np.isfinite(q[:, 0])
        for j in range(1, q.shape[1]):
            finite &= np.isfinite(q[:, j])
    every = bool(finite.all())
    idx = None if every else np.flatnonzero(finite)
    qf = q if every else q[idx]
    if qf.shape[0] < 2:
        return q
    negative = np.einsum("ij,ij->i", qf[1:], qf[:-1]) < 0
    if not negative.any():
        return q
    flip = np.zeros(qf.shape[0], dtype=bool)
    np.not_equal(np.cumsum(negative) % 2, 0, out=flip[1:])
    np.negative(qf, out=qf, where=flip[:, None])
    if not every:
        q[idx] = qf
    return q
