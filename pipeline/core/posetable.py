"""The pose-table schema and its accessors.

A pose table (docs/formats.md) has a column ``t`` (s) and, per body ``NAME``, the columns
``NAME.x NAME.y NAME.z`` (m), ``NAME.qw .. NAME.qz`` (unit quaternion body -> frame,
``[w, x, y, z]``) and ``NAME.roll NAME.pitch NAME.yaw`` (ZYX Euler angles, rad).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from model.rotation import (
    continuous_sign,
    quat_conjugate,
    quat_multiply,
    rotation_matrix,
    rpy_from_quat,
)
from pipeline.core.errors import CompareError

POSITION_AXES = ("x", "y", "z")
QUAT_AXES = ("qw", "qx", "qy", "qz")
EULER_AXES = ("roll", "pitch", "yaw")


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


# --- quaternion streams ---------------------------------------------------------------


def quat_to_euler_zyx(q: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad, ZYX convention) of unit quaternions [w, x, y, z].

    roll = atan2(2(w x + y z), 1 - 2(x² + y²)), pitch = asin(2(w y - z x)) (clipped to
    [-1, 1]), yaw = atan2(2(w z + x y), 1 - 2(y² + z²)) — Fossen (2011) eq. 2.83 inverted.
    NaN rows stay NaN.
    """
    q = np.asarray(q, dtype=np.float64)
    out = np.empty((*q.shape[:-1], 3))
    if q.ndim == 2 and q.shape[0]:
        cols = np.empty((7, q.shape[0]))
        cols[:4] = q.T  # contiguous components: the ufuncs below stream through them
        angles = np.empty((3, q.shape[0]))
        euler_into(cols[0], cols[1], cols[2], cols[3], angles, cols[4:])
        out[:] = angles.T
        return out
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    euler_into(w, x, y, z, np.moveaxis(out, -1, 0), np.empty((3, *w.shape)))
    return out


def euler_into(
    w: np.ndarray, x: np.ndarray, y: np.ndarray, z: np.ndarray, out: np.ndarray, tmp: np.ndarray
) -> None:
    """:func:`quat_to_euler_zyx` of the components into ``out`` (3, ...): roll, pitch, yaw,
    with the scratch space ``tmp`` (3, ...); every operation in the same order as the
    formula, so the results are bit-identical to it."""
    a, b, c = tmp[0], tmp[1], tmp[2]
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
    np.arctan2(a, b, out=out[0])
    # pitch = asin(clip(2 (w y - z x), -1, 1))
    np.multiply(w, y, out=a)
    np.multiply(z, x, out=c)
    a -= c
    a *= 2.0
    np.clip(a, -1.0, 1.0, out=a)
    np.arcsin(a, out=out[1])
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
    np.arctan2(a, b, out=out[2])


def make_sign_continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternion signs so consecutive valid samples lie in the same hemisphere.

    q and -q are the same rotation; a sample is negated when its dot product with the
    previous finite sample (after that one's own flip) is negative. NaN rows are skipped
    and returned unchanged. Returns a new (n, 4) array.
    """
    q = np.array(q, dtype=np.float64, copy=True)
    return sign_continuous_inplace(q)


def sign_continuous_inplace(q: np.ndarray, ok: np.ndarray | None = None) -> np.ndarray:
    """:func:`make_sign_continuous` on ``q`` itself; ``ok``: its finite rows, if known."""
    ok = finite_rows(q) if ok is None else ok
    every = bool(ok.all())
    finite = None if every else np.flatnonzero(ok)
    qf = q if every else q[finite]
    if qf.shape[0] < 2:
        return q
    negative = np.einsum("ij,ij->i", qf[1:], qf[:-1]) < 0
    if not negative.any():
        return q
    flip = np.zeros(qf.shape[0], dtype=bool)
    np.not_equal(np.cumsum(negative) % 2, 0, out=flip[1:])
    np.negative(qf, out=qf, where=flip[:, None])
    if not every:
        q[finite] = qf
    return q


def finite_rows(a: np.ndarray) -> np.ndarray:
    """(n,) True where every element of the row is finite (column by column: a reduction
    over a short last axis is slow in numpy)."""
    ok = np.isfinite(a[:, 0])
    for j in range(1, a.shape[1]):
        ok &= np.isfinite(a[:, j])
    return ok


def detect_frozen_repeats(
    position: np.ndarray, quaternion: np.ndarray, min_repeats: int = 3
) -> np.ndarray:
    """Mask of frozen repeats: samples bit-identical to the sample before them.

    A mocap driver that loses a body republishes its last pose unchanged. A run of a pose
    followed by k >= ``min_repeats`` bit-identical copies marks the k copies (not the
    original, which was measured); shorter runs are kept, as a still body can repeat by
    chance at the system's resolution. NaN samples are never frozen (they are lost).
    The caller guarantees advancing stamps (one sample per stamp).
    """
    if min_repeats < 1:
        msg = f"min_repeats must be >= 1, got {min_repeats}"
        raise ValueError(msg)
    pos = np.ascontiguousarray(position, dtype=np.float64)
    quat = np.ascontiguousarray(quaternion, dtype=np.float64)
    n = pos.shape[0]
    frozen = np.zeros(n, dtype=bool)
    if n < 2:
        return frozen
    # one bit pattern per row; the quaternion compared only where the position repeats
    rows = pos.view(np.dtype((np.void, 24))).ravel()
    same = rows[1:] == rows[:-1]
    cand = np.flatnonzero(same)
    if cand.size == 0:
        return frozen
    qrows = quat.view(np.dtype((np.void, 32))).ravel()
    same[cand] = (qrows[cand + 1] == qrows[cand]) & np.isfinite(pos[cand + 1, 0])
    return mark_repeat_runs(same, min_repeats)


def mark_repeat_runs(same: np.ndarray, min_repeats: int) -> np.ndarray:
    """(n,) mask of the copies in runs of ``min_repeats`` or more: ``same[i]`` (n - 1,)
    says sample i + 1 is a copy of sample i; each run's original stays unmarked."""
    frozen = np.zeros(same.shape[0] + 1, dtype=bool)
    if not same.any():
        return frozen
    # runs of consecutive `same` flags
    padded = np.concatenate([[False], same, [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    starts, stops = edges[0::2], edges[1::2]  # same[starts:stops] all True
    for a, b in zip(starts, stops, strict=True):
        if b - a >= min_repeats:
            frozen[a + 1 : b + 1] = True
    return frozen

