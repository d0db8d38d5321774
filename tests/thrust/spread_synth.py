"""Generated stand logs whose plateaus sit off the curve as a drifting rig's do.

Each plateau's thrust is the curve times 1 + N(0, spread) (voltage sag, temperature drift:
a spread proportional to the force), one draw per plateau. Two sizes of the same case:

- :func:`spread_log` / :func:`spread_plateaus`: a full log through the pipeline's ingest,
  filter and plateau detection (tests/thrust/tare_synth.py's rig: three cells at 200 Hz,
  1.2 N white noise per cell, 0.18 N quantisation, a 0.4 s lag, tare offsets of a few N;
  30 s at neutral for the tare, then 1525..1700 us in 25 us steps held 30 s);
- :func:`spread_points`: the plateau means drawn directly (the same levels, the sensor se
  of a 30 s plateau's mean, the tare plateau at neutral and a residual offset), for the
  fast coverage test.

Seeds: the tests draw from 7_300_000-7_300_999 and benchmarks/bench_thrust_coverage.py
from 7_310_000-7_319_999; no other test or benchmark uses these.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import signal
from tare_synth import FS_HZ, K_L, K_Q, LAG_S, LEVELS_US, NEUTRAL_US, NOISE_N, QUANTUM_N, SHARES

__all__ = ["HELD_OUT_US", "K_L", "K_Q", "LEVELS_US", "NEUTRAL_US", "spread_log",
           "spread_plateaus", "spread_points", "thrust_n"]

DWELL_S = 30.0
HELD_OUT_US = 1600.0  #: the level held out and predicted
#: sensor se of one plateau's mean (white noise of the cells' sum over ~25 s kept)
POINT_SE_N = float(np.sqrt(len(SHARES) * (NOISE_N**2 + QUANTUM_N**2 / 12.0) / (25.0 * FS_HZ)))


def thrust_n(pwm: np.ndarray) -> np.ndarray:
    """The true static curve, N."""
    n = np.asarray(pwm, dtype=float) - NEUTRAL_US
    return K_L * n + K_Q * np.abs(n) * n


def spread_log(spread: float, seed: int) -> pd.DataFrame:
    """A raw log (t s, pwm us, cell_1..cell_3 N) whose plateaus are off by 1 + N(0, spread)."""
    rng = np.random.default_rng(seed)
    values = [NEUTRAL_US, *LEVELS_US]
    count = round(DWELL_S * FS_HZ)
    pwm = np.repeat(values, count)
    factor = np.repeat(np.r_[1.0, 1.0 + spread * rng.standard_normal(len(LEVELS_US))], count)
    t = np.arange(pwm.size) / FS_HZ
    target = thrust_n(pwm) * factor
    a = np.exp(-1.0 / (FS_HZ * LAG_S))
    f = signal.lfilter([1 - a], [1, -a], target, zi=[a * target[0]])[0]
    tare = rng.uniform(-5.0, 5.0, len(SHARES))
    cells = f[:, None] * np.asarray(SHARES)[None, :] + tare[None, :]
    cells = cells + NOISE_N * rng.standard_normal(cells.shape)
    cells = np.round(cells / QUANTUM_N) * QUANTUM_N
    return pd.DataFrame({"t": t, "pwm": pwm,
                         **{f"cell_{i + 1}": cells[:, i] for i in range(len(SHARES))}})


def spread_plateaus(spread: float, seed: int):
    """The log as the pipeline sees it: (PlateauSet, TareReference | None)."""
    from thrust_synth import log_plateaus

    from pipeline.thrust.plateaus import tare_reference

    plateaus, metadata = log_plateaus(spread_log(spread, seed), f"spread {spread} seed {seed}")
    return plateaus, tare_reference(plateaus, metadata)


def spread_points(spread: float, seed: int, se_df: float = 60.0):
    """Plateau means drawn directly: ThrustPoints (the tare plateau first, label 0) with
    the se as a pooled noise model would estimate it (se * sqrt(chi2_k / k), k = se_df)."""
    from pipeline.thrust.points import ThrustPoints

    rng = np.random.default_rng(seed)
    pwm = np.r_[NEUTRAL_US, LEVELS_US]
    truth = thrust_n(pwm) * np.r_[1.0, 1.0 + spread * rng.standard_normal(len(LEVELS_US))]
    offset = rng.normal(0.0, 0.05)
    force = truth + offset + POINT_SE_N * rng.standard_normal(pwm.size)
    se = np.full(pwm.size, POINT_SE_N * np.sqrt(rng.chisquare(se_df) / se_df))
    return ThrustPoints(pwm, force, se, tuple(range(pwm.size)))
