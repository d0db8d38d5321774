"""The check that the joint held: relative position and attitude of a joined pair."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from model.rotation import continuous_sign, quat_conjugate, quat_multiply, rotation_matrix
from pipeline.core.errors import CompareError
from pipeline.core.frames import mean_quaternion, quat_angle_deg
from pipeline.core.posetable import positions, quaternions
from pipeline.filter.filtering import moving_mean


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

