"""Synthetic load-cell logs of the static thruster tests (paper section VI-C).

A thruster on its vehicle hangs from a bracket held by three load cells that share the
thrust. Each cell is read by a coarse ADC (rating * g / 2**bits per count) with a tare
offset (the bracket's preload), white noise of several counts and turbulence noise
proportional to the thrust. The thrust follows the PWM staircase through a first-order
lag. Output: the CSV columns ``t, pwm, cell_1, cell_2, cell_3`` in raw counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from pipeline.synth.config import SynthError

Array = NDArray[np.float64]


@dataclass(frozen=True)
class TrueThrust:
    """The true static thrust curve of one vehicle's thruster near its hull.

    f = K_L n + K_Q |n| n for n = PWM - neutral >= 0, and the reverse coefficients for n < 0.

    Attributes:
        K_L: forward linear coefficient, N/us.
        K_Q: forward quadratic coefficient, N/us^2.
        K_L_reverse: reverse linear coefficient, N/us.
        K_Q_reverse: reverse quadratic coefficient, N/us^2.
        neutral: PWM of zero thrust, us.
    """

    K_L: float
    K_Q: float
    K_L_reverse: float
    K_Q_reverse: float
    neutral: float = 1500.0

    def __post_init__(self) -> None:
        values = (self.K_L, self.K_Q, self.K_L_reverse, self.K_Q_reverse, self.neutral)
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise SynthError("truth thrust curve", f"coefficients must be >= 0, got {values}")

    def thrust(self, pwm: Array) -> Array:
        """Thrust, N, for PWM commands, us."""
        n = np.asarray(pwm, dtype=float) - self.neutral
        kl = np.where(n < 0, self.K_L_reverse, self.K_L)
        kq = np.where(n < 0, self.K_Q_reverse, self.K_Q)
        result: Array = kl * n + kq * np.abs(n) * n
        return result


@dataclass(frozen=True)
class LoadCellRig:
    """The three-cell rig and its ADC.

    Attributes:
        scale_n: N per count (the same for every cell).
        shares: fraction of the thrust each cell carries (sums to 1).
        zero_counts: each cell's calibrated electrical zero, counts (the manifest offset).
        tare_n: each cell's preload from the bracket and the vehicle, N (unknown to the
            pipeline; removed by taring on the no-thrust segment).
        noise_counts: white noise per cell, counts (1 sigma).
        noise_rel: turbulence noise, fraction of the cell's thrust share (1 sigma).
        lag_s: first-order time constant of the thrust after a PWM step, s.
        rate_hz: sample rate, Hz.
    """

    scale_n: float
    shares: tuple[float, float, float]
    zero_counts: tuple[float, float, float]
    tare_n: tuple[float, float, float]
    noise_counts: float
    noise_rel: float
    lag_s: float
    rate_hz: float

    def __post_init__(self) -> None:
        if not self.scale_n > 0 or not self.rate_hz > 0:
            raise SynthError("load-cell rig", "scale_n and rate_hz must be > 0")
        if abs(sum(self.shares) - 1.0) > 1e-9 or min(self.shares) <= 0:
            raise SynthError("load-cell rig", f"shares must be > 0 and sum to 1, got {self.shares}")


def staircase(levels: list[float], tare_s: float, dwell_s: float, rate_hz: float
              ) -> tuple[Array, Array]:
    """Sample times (s from the log's start) and the PWM command (us) of a staircase.

    The log starts with ``tare_s`` of neutral (1500 us) for taring, then holds each level
    for ``dwell_s``.
    """
    n_tare = round(tare_s * rate_hz)
    n_dwell = round(dwell_s * rate_hz)
    if n_dwell < 1:
        raise SynthError("load-cell log", f"dwell_s {dwell_s} is shorter than one sample")
    pwm = np.concatenate([np.full(n_tare, 1500.0), np.repeat(np.asarray(levels, float), n_dwell)])
    t = np.arange(pwm.size) / rate_hz
    return t, pwm


def staircase_levels(start: float, stop: float, step: float) -> list[float]:
    """PWM levels from ``start`` to ``stop`` (inclusive) in steps of ``step`` (either sign)."""
    n = round(abs(stop - start) / step)
    sign = 1.0 if stop >= start else -1.0
    return [start + sign * i * step for i in range(n + 1)]


def plateau_index(pwm: Array) -> NDArray[np.int64]:
    """Index of the constant-PWM segment each sample belongs to (0 for the first)."""
    pwm = np.asarray(pwm, dtype=float)
    return np.concatenate([[0], np.cumsum(pwm[1:] != pwm[:-1])]).astype(np.int64)


def cell_counts(pwm: Array, curve: TrueThrust, rig: LoadCellRig, rng: np.random.Generator,
                plateau_factor: Array | None = None) -> tuple[Array, NDArray[np.int64]]:
    """The true thrust (N, after the lag) and the three cells' raw readings (counts).

    f = lag(plateau_factor[k] * curve(pwm)) on segment k (the factor models what changes
    from one plateau to the next: the tank's recirculation, the battery sagging);
    counts_i = round(zero_i + (tare_i + share_i f + noise_i) / scale), with
    noise_i ~ N(0, (noise_counts scale)^2 + (noise_rel share_i f)^2).
    """
    f_static = curve.thrust(pwm)
    if plateau_factor is not None:
        f_static = f_static * np.asarray(plateau_factor, dtype=float)[plateau_index(pwm)]
    a = math.exp(-1.0 / (rig.rate_hz * rig.lag_s)) if rig.lag_s > 0 else 0.0
    f = lfilter([1.0 - a], [1.0, -a], f_static, zi=[a * f_static[0]])[0]
    shares = np.asarray(rig.shares)
    load = np.asarray(rig.tare_n) + f[:, None] * shares
    sigma = np.hypot(rig.noise_counts * rig.scale_n, rig.noise_rel * np.abs(f[:, None]) * shares)
    noisy = load + sigma * rng.standard_normal(load.shape)
    counts = np.rint(np.asarray(rig.zero_counts) + noisy / rig.scale_n).astype(np.int64)
    return f, counts


def loadcell_csv(t: Array, pwm: Array, counts: NDArray[np.int64]) -> str:
    """The log as CSV text: ``t`` (s, ms resolution), ``pwm`` (us), ``cell_1..cell_k`` (counts)."""
    k = counts.shape[1]
    header = ",".join(["t", "pwm", *(f"cell_{i + 1}" for i in range(k))])
    ms = np.rint(np.asarray(t) * 1000.0).astype(np.int64)
    cols = [(ms // 1000).tolist(), (ms % 1000).tolist(),
            np.rint(pwm).astype(np.int64).tolist(), *(counts[:, i].tolist() for i in range(k))]
    fmt = "{}.{:03d}" + ",{}" * (k + 1)
    return header + "\n" + "\n".join(fmt.format(*row) for row in zip(*cols, strict=True)) + "\n"
