"""Generated plateau means and load-cell logs for the checks of a thrust fit (outlying
plateaus, up/down difference, minimums): a rig whose plateaus scatter about the curve by a
plateau-to-plateau component tau_i = sqrt(a + b f_i^2) far above their own se (as the
demo's, 36 to 55 times), optionally with one plateau shifted and a down-minus-up offset.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

K_L = 3.123e-2   # N/us (paper Table IV)
K_Q = 2.52e-4    # N/us^2
NEUTRAL_US = 1500.0
SE_N = 0.004     #: each plateau's own standard error, N
TAU_A = 0.0  #: constant part of the component, N^2 (none: as the demo's rig)
TAU_B = 0.03**2  #: proportional part (3 % of the thrust, 1 sigma)
UP = tuple(float(v) for v in range(1500, 1701, 20))
UP_DOWN = UP + UP[-2::-1]  #: 1500 (start), up to 1700, down to 1500: 21 plateaus


def thrust_n(pwm: np.ndarray) -> np.ndarray:
    """The true curve, N."""
    n = np.asarray(pwm, dtype=float) - NEUTRAL_US
    return K_L * n + K_Q * np.abs(n) * n


def total_sd(pwm: np.ndarray) -> np.ndarray:
    """The true per-plateau total standard deviation sqrt(se^2 + a + b f^2), N."""
    f = thrust_n(pwm)
    return np.sqrt(SE_N**2 + TAU_A + TAU_B * f**2)


def plateau_means(rng: np.random.Generator, levels: tuple[float, ...] = UP_DOWN,
                  shift: tuple[int, float] | None = None, down_offset_n: float = 0.0
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(pwm, mean) of the plateaus: the curve, the component, their own noise, plus
    ``shift = (plateau, N)`` on one plateau and ``down_offset_n`` on every plateau reached
    from a higher command."""
    pwm = np.asarray(levels, dtype=float)
    f = thrust_n(pwm)
    y = f + np.sqrt(TAU_A + TAU_B * f**2) * rng.standard_normal(pwm.size) \
        + SE_N * rng.standard_normal(pwm.size)
    down = np.r_[False, np.diff(pwm) < 0]
    y = y + down_offset_n * down
    if shift is not None:
        y[shift[0]] += shift[1]
    return pwm, y


def staircase_log(seed: int, levels: tuple[float, ...] = UP_DOWN, shift: tuple[int, float]
                  | None = None, down_offset_n: float = 0.0, tare_s: float = 20.0,
                  dwell_s: float = 15.0, rate_hz: float = 50.0, noise_n: float = 0.05
                  ) -> pd.DataFrame:
    """A raw log (``t`` s, ``pwm`` us, ``cell_1`` N): ``tare_s`` at neutral, then the levels
    held ``dwell_s`` each at their plateau means (:func:`plateau_means`, the same seed),
    a 0.2 s first-order lag, white cell noise and a 0.3 N scale offset."""
    from scipy import signal

    rng = np.random.default_rng(seed)
    pwm_levels, means = plateau_means(rng, levels, shift, down_offset_n)
    values = np.r_[NEUTRAL_US, pwm_levels]
    target_levels = np.r_[0.0, means]
    counts = np.rint(np.r_[tare_s, np.full(len(levels), dwell_s)] * rate_hz).astype(int)
    pwm = np.repeat(values, counts)
    target = np.repeat(target_levels, counts)
    a = np.exp(-1.0 / (rate_hz * 0.2))
    f = signal.lfilter([1 - a], [1, -a], target, zi=[a * target[0]])[0]
    cell = f + 0.3 + noise_n * rng.standard_normal(f.size)
    return pd.DataFrame({"t": np.arange(pwm.size) / rate_hz, "pwm": pwm, "cell_1": cell})
