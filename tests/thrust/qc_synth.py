"""Generated plateau means and load-cell logs for the checks of a thrust fit (outlying
plateaus, up/down difference, minimums): a rig whose plateaus scatter about the curve by a
plateau-to-plateau component tau_i = tau_rel f_i (3 % of the thrust, as the demo's rig's
plateau factor), far above their own se (the demo's scatter 36 to 55 times), optionally
with one plateau shifted and a down-minus-up offset.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

K_L = 3.123e-2   # N/us (paper Table IV)
K_Q = 2.52e-4    # N/us^2
NEUTRAL_US = 1500.0
SE_N = 0.004     #: each plateau's own standard error, N
TAU_REL = 0.03   #: the rig's plateau-to-plateau spread, relative to the thrust (1 sigma)
UP = tuple(float(v) for v in range(1500, 1701, 20))
UP_DOWN = UP + UP[-2::-1]  #: 1500 (start), up to 1700, down to 1500: 21 plateaus


def thrust_n(pwm: np.ndarray) -> np.ndarray:
    """The true curve, N."""
    n = np.asarray(pwm, dtype=float) - NEUTRAL_US
    return K_L * n + K_Q * np.abs(n) * n


def total_sd(pwm: np.ndarray, tau_rel: float = TAU_REL) -> np.ndarray:
    """The true per-plateau total standard deviation sqrt(se^2 + (tau_rel f)^2), N."""
    return np.hypot(SE_N, tau_rel * thrust_n(pwm))


def plateau_means(rng: np.random.Generator, levels: tuple[float, ...] = UP_DOWN,
                  shift: tuple[int, float] | None = None, down_offset_n: float = 0.0,
                  tau_rel: float = TAU_REL, first_down: bool = False
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(pwm, mean) of the plateaus: the curve, the rig's spread, their own noise, plus
    ``shift = (i, N)`` on plateau i and ``down_offset_n`` on every plateau reached from a
    higher command (``first_down``: the first is, too)."""
    pwm = np.asarray(levels, dtype=float)
    f = thrust_n(pwm)
    y = f + tau_rel * f * rng.standard_normal(pwm.size) + SE_N * rng.standard_normal(pwm.size)
    down = np.r_[first_down, np.diff(pwm) < 0]
    y = y + down_offset_n * down
    if shift is not None:
        y[shift[0]] += shift[1]
    return pwm, y


def staircase_log(seed: int, levels: tuple[float, ...] = UP_DOWN[1:],
                  shift: tuple[int, float] | None = None, down_offset_n: float = 0.0,
                  tau_rel: float = TAU_REL, tare_s: float = 20.0, dwell_s: float = 15.0,
                  rate_hz: float = 50.0, noise_n: float = 0.05) -> pd.DataFrame:
    """A raw log (``t`` s, ``pwm`` us, ``cell_1`` N): ``tare_s`` at neutral (plateau 0),
    then the levels (plateaus 1, 2, ...) held ``dwell_s`` each at their plateau means
    (:func:`plateau_means`; ``shift = (plateau, N)`` by the log's plateau index), a 0.2 s
    first-order lag, white cell noise and a 0.3 N scale offset."""
    from scipy import signal

    rng = np.random.default_rng(seed)
    where = None if shift is None else (shift[0] - 1, shift[1])
    _, means = plateau_means(rng, levels, where, down_offset_n, tau_rel,
                             first_down=levels[0] < NEUTRAL_US)
    counts = np.rint(np.r_[tare_s, np.full(len(levels), dwell_s)] * rate_hz).astype(int)
    pwm = np.repeat(np.r_[NEUTRAL_US, levels], counts)
    target = np.repeat(np.r_[0.0, means], counts)
    a = np.exp(-1.0 / (rate_hz * 0.2))
    f = signal.lfilter([1 - a], [1, -a], target, zi=[a * target[0]])[0]
    cell = f + 0.3 + noise_n * rng.standard_normal(f.size)
    return pd.DataFrame({"t": np.arange(pwm.size) / rate_hz, "pwm": pwm, "cell_1": cell})
