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
from pipeline.runsim.document import Fields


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
            raise CompareError(None, "joint thresholds must be positive, got "
                                     f"{self.distance_m * 1000:g} mm, {self.angle_deg:g} deg, "
                                     f"{self.smooth_s:g} s", key="joint_thresholds")


@dataclass(frozen=True)
class DistanceStats:
    """Centre distance of a joined pair over the window, m.

    Attributes:
        mean, std: of the distance. max_dev: largest deviation of its moving mean from the
        mean. max_dev_raw: sample by sample. nominal: the model's. offset_from_nominal:
        mean - nominal. drift: last tenth minus first tenth.
    """

    mean: float
    std: float
    max_dev: float
    max_dev_raw: float
    nominal: float
    offset_from_nominal: float
    drift: float

    def to_document(self) -> dict[str, float]:
        return dict(vars(self))

    @classmethod
    def from_fields(cls, f: Fields) -> DistanceStats:
        return cls(*(f.num(k) for k in ("mean", "std", "max_dev", "max_dev_raw", "nominal",
                                        "offset_from_nominal", "drift")))


@dataclass(frozen=True)
class AngleStats:
    """Relative attitude of a joined pair over the window, degrees.

    Attributes:
        mean_dev, std: deviation of its moving mean from the mean attitude. max_dev: the
        largest; max_dev_raw: sample by sample. from_nominal: mean attitude from the model's.
        drift: last tenth against first tenth.
    """

    mean_dev: float
    std: float
    max_dev: float
    max_dev_raw: float
    from_nominal: float
    drift: float

    def to_document(self) -> dict[str, float]:
        return dict(vars(self))

    @classmethod
    def from_fields(cls, f: Fields) -> AngleStats:
        return cls(*(f.num(k) for k in ("mean_dev", "std", "max_dev", "max_dev_raw",
                                        "from_nominal", "drift")))


@dataclass(frozen=True)
class JointCheck:
    """How well one rigid joint held (:func:`joint_integrity`).

    Attributes:
        joint: its name. bodies: the joined pair.
        distance: centre distance, m. relative_angle: relative attitude, degrees.
        thresholds: the limits applied. ok: both deviations within them.
    """

    joint: str
    bodies: tuple[str, str]
    distance: DistanceStats
    relative_angle: AngleStats
    thresholds: JointThresholds
    ok: bool

    def to_document(self) -> dict[str, object]:
        th = self.thresholds
        return {"joint": self.joint, "bodies": list(self.bodies),
                "distance_m": self.distance.to_document(),
                "relative_angle_deg": self.relative_angle.to_document(),
                "thresholds": {"distance_m": th.distance_m, "angle_deg": th.angle_deg,
                               "smooth_s": th.smooth_s},
                "ok": self.ok}

    @classmethod
    def from_fields(cls, f: Fields) -> JointCheck:
        th = f.obj("thresholds")
        bodies = f.texts("bodies")
        if len(bodies) != 2:
            f.fail("expected two bodies", "bodies")
        return cls(f.text("joint"), (bodies[0], bodies[1]),
                   DistanceStats.from_fields(f.obj("distance_m")),
                   AngleStats.from_fields(f.obj("relative_angle_deg")),
                   JointThresholds(th.num("distance_m"), th.num("angle_deg"),
                                   th.num("smooth_s")), f.flag("ok"))


def joint_integrity(table: pd.DataFrame, a: str, b: str, r_a: np.ndarray, r_b: np.ndarray,
                    q_rel: np.ndarray, thresholds: JointThresholds,
                    window: tuple[float, float] | None = None, name: str = "") -> JointCheck:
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
        name: the joint's name.
    """
    t = table["t"].to_numpy(dtype=float)
    sel = np.ones(len(t), bool) if window is None else (t >= window[0]) & (t <= window[1])
    if sel.sum() < 2:
        raise CompareError(None, f"no measured samples of {a} and {b} in the window for the "
                                 "joint check")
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
    return JointCheck(
        joint=name, bodies=(a, b),
        distance=DistanceStats(float(d.mean()), float(d.std()), float(d_dev.max()),
                               float(d_raw.max()), nominal, float(d.mean() - nominal), drift_d),
        relative_angle=AngleStats(float(dev.mean()), float(dev.std()), float(dev.max()),
                                  float(dev_raw.max()), float(quat_angle_deg(
                                      mean_rel[None, :], np.asarray(q_rel, dtype=float))[0]),
                                  drift_a),
        thresholds=thresholds, ok=ok)
