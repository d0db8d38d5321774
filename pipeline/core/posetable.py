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

# The pose-table schema: every reader, stage and report takes the column names from here.
POSITION_AXES = ("x", "y", "z")
"""Position columns of a body (``NAME.x`` ...), m."""
QUAT_AXES = ("qw", "qx", "qy", "qz")
"""Quaternion columns of a body, [w, x, y, z], body -> frame."""
EULER_AXES = ("roll", "pitch", "yaw")
"""ZYX Euler-angle columns of a body, rad (derived from the quaternion)."""
POSE_CHANNELS = (*POSITION_AXES, *QUAT_AXES)
"""The measured channels of a body: position and quaternion."""
BODY_COLUMNS = (*POSE_CHANNELS, *EULER_AXES)
"""Every per-body column suffix of the pose table, in table order."""


def check_bodies(table: pd.DataFrame, bodies: Sequence[str], where: str) -> None:
    """Raise CompareError naming the first body whose pose columns are missing."""
    for body in bodies:
        missing = [f"{body}.{a}" for a in POSE_CHANNELS if f"{body}.{a}" not in table]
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
    cols = ["t", *(f"{b}.{a}" for b in bodies for a in POSE_CHANNELS)]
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
    return continuous_sign(q, inplace=True)


def pose_columns(body: str) -> list[str]:
    """The pose-table columns of one body (position, quaternion, Euler angles)."""
    return [f"{body}.{a}" for a in BODY_COLUMNS]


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
        raise CompareError(None, f"need at least 3 samples to differentiate, got {len(t)}")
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
    wrapped: np.ndarray = (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi
    return wrapped


# --- quaternion streams ---------------------------------------------------------------


def finite_rows(a: np.ndarray) -> np.ndarray:
    """(n,) True where every element of the row is finite (column by column: a reduction
    over a short last axis is slow in numpy)."""
    ok: np.ndarray = np.isfinite(a[:, 0])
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

