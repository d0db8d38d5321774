"""Motion-capture artifacts: tracking-frame offset, marker noise, dropouts, frozen repeats.

Applied to true poses sampled at the capture rate, in this order:

1. frame offset: p_m = R_off p_n + t_off, q_m = q_off (x) q_n (the tracking frame {m} was
   initialised off NED {n}; identity for the hydrostatic runs);
2. marker noise: p += N(0, sigma_p^2) per axis, q <- q (x) exp(N(0, sigma_a^2) per axis / 2);
3. frozen repeats: the driver republishes the last pose unchanged (new stamps) for some
   samples;
4. dropouts: lost tracking, either no message at all or a message full of NaN;
5. the driver's quaternion hemisphere: w >= 0 (so the sign can flip between samples).

Every interval is recorded (:class:`ArtifactLog`) for truth.toml and the tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from model.rotation import quat_from_rpy, quat_multiply, rotation_matrix
from pipeline.synth.bags import PoseStream
from pipeline.synth.config import SynthConfig

Array = NDArray[np.float64]


@dataclass(frozen=True)
class FrameOffset:
    """The tracking frame's offset from NED: p_m = R(q) p_n + translation, q_m = q (x) q_n.

    Attributes:
        rpy_deg: roll, pitch, yaw of q (ZYX), deg.
        translation_m: t, m, in the tracking frame.
    """

    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translation_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def quaternion(self) -> Array:
        """q = [w, x, y, z] of the rotation NED -> tracking frame."""
        return np.asarray(quat_from_rpy(*np.radians(self.rpy_deg)), dtype=float)

    def apply(self, pos: Array, quat: Array) -> tuple[Array, Array]:
        """Poses in NED -> poses in the tracking frame."""
        q = self.quaternion
        r = rotation_matrix(q)
        return pos @ r.T + np.asarray(self.translation_m), quat_multiply(q, quat)


@dataclass(frozen=True)
class Interval:
    """One artifact interval on one body's stream.

    Attributes:
        body: tracked body.
        kind: ``"missing"`` (no message), ``"nan"`` (NaN pose) or ``"frozen"`` (repeated pose).
        start: first affected sample index (frozen: the first repeat).
        samples: number of affected samples.
        t_start: time of the first affected sample, s from the run's start.
    """

    body: str
    kind: str
    start: int
    samples: int
    t_start: float


@dataclass(frozen=True)
class ArtifactLog:
    """The artifacts injected into one run's motion capture.

    Attributes:
        noise_m: position noise, m (1 sigma per axis).
        noise_deg: attitude noise, deg (1 sigma per axis).
        intervals: dropouts and frozen repeats.
        latency_s: (min, max) record-time latency after the header stamp, s.
    """

    noise_m: float
    noise_deg: float
    intervals: tuple[Interval, ...] = field(default_factory=tuple)
    latency_s: tuple[float, float] = (0.0, 0.0)

    def count(self, kind: str, body: str | None = None) -> int:
        """Affected samples of ``kind`` (all bodies, or one)."""
        return sum(i.samples for i in self.intervals
                   if i.kind == kind and (body is None or i.body == body))


def _small_rotation(rv: Array) -> Array:
    """exp of rotation vectors (n, 3) as unit quaternions (n, 4)."""
    angle = np.linalg.norm(rv, axis=1)
    half = 0.5 * angle
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(angle > 1e-12, np.sin(half) / angle, 0.5)
    return np.column_stack([np.cos(half), rv * k[:, None]])


def draw_intervals(rng: np.random.Generator, bodies: Sequence[str], t: Array,
                   config: SynthConfig, protected: Sequence[float] = ()) -> list[Interval]:
    """Draw non-overlapping dropout and frozen intervals on the given bodies' streams.

    Intervals stay 1 s away from the record's ends and 0.5 s away from each ``protected``
    time (the release or the thruster step), and 0.2 s away from each other.
    """
    rate = 1.0 / float(np.median(np.diff(t)))
    n = t.size
    margin = round(1.0 * rate)
    guard = round(0.5 * rate)
    gap = round(0.2 * rate)
    busy = np.zeros(n, dtype=bool)
    busy[:margin] = busy[n - margin:] = True
    for tp in protected:
        k = int(np.searchsorted(t, tp))
        busy[max(k - guard, 0):k + guard] = True
    wanted: list[tuple[str, int]] = []
    for _ in range(int(rng.integers(config.dropouts[0], config.dropouts[1] + 1))):
        length = max(1, round(rng.uniform(*config.dropout_s) * rate))
        wanted.append((str(rng.choice(["missing", "nan"])), length))
    for _ in range(int(rng.integers(config.frozen[0], config.frozen[1] + 1))):
        wanted.append(("frozen", int(rng.integers(config.frozen_samples[0],
                                                  config.frozen_samples[1] + 1))))
    out = []
    for kind, length in wanted:
        body = str(rng.choice(list(bodies)))
        for _ in range(100):
            start = int(rng.integers(margin, max(margin + 1, n - margin - length)))
            if not busy[max(start - gap, 0):start + length + gap].any():
                busy[start:start + length] = True
                out.append(Interval(body, kind, start, length, round(float(t[start]), 6)))
                break
    out.sort(key=lambda i: (i.start, i.body))
    return out


def apply_artifacts(
    t: Array, start_ns: int, tracks: dict[str, tuple[Array, Array]], topics: dict[str, str],
    config: SynthConfig, rng: np.random.Generator, protected: Sequence[float] = (),
) -> tuple[list[PoseStream], ArtifactLog]:
    """Turn true poses (already in the tracking frame) into the driver's pose streams.

    Args:
        t: sample times, s from the run's start, (n,).
        start_ns: the run's start, ns since the epoch.
        tracks: body -> (position (n, 3), quaternion (n, 4)).
        topics: body -> topic.
        config: noise levels and interval counts.
        rng: the run's random stream.
        protected: times (s) kept free of dropouts and frozen repeats.
    """
    bodies = list(tracks)
    intervals = draw_intervals(rng, bodies, t, config, protected)
    stamp = start_ns + np.rint(t * 1e9).astype(np.int64)
    sigma_a = math.radians(config.marker_noise_deg)
    streams = []
    for body in bodies:
        pos, quat = tracks[body]
        p = pos + config.marker_noise_m * rng.standard_normal(pos.shape)

        q = quat_multiply(quat, _small_rotation(sigma_a * rng.standard_normal(pos.shape)))
        keep = np.ones(t.size, dtype=bool)
        for iv in intervals:
            if iv.body != body:
                continue
            sl = slice(iv.start, iv.start + iv.samples)
            if iv.kind == "frozen":
                p[sl] = p[iv.start - 1]
                q[sl] = q[iv.start - 1]
            elif iv.kind == "nan":
                p[sl] = np.nan
                q[sl] = np.nan
            else:
                keep[sl] = False
        q = np.where(q[:, :1] < 0, -q, q)
        latency = rng.uniform(*config.latency_s, t.size)
        record = stamp + np.rint(latency * 1e9).astype(np.int64)
        streams.append(PoseStream(topics[body], stamp[keep], record[keep], p[keep], q[keep]))
    log = ArtifactLog(config.marker_noise_m, config.marker_noise_deg, tuple(intervals),
                      config.latency_s)
    return streams, log
