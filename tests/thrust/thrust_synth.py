"""Generated load-cell logs with a known thrust curve (test helper, vectorised).

The rig of the paper (sec. VI-C): three cells rated 18 kg sampled at 200 Hz, far coarser
than the force (resolution 0.05 N, noise 0.6 N per cell), with tare offsets. The thruster
follows f = K_L n + K_Q |n| n through a first-order lag after each PWM step, with slow
turbulent fluctuation proportional to the thrust. Samples are dropped at random and in a
few gaps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import signal


@dataclass(frozen=True)
class Rig:
    K_L: float = 3.123e-2          # N/us (paper Table IV)
    K_Q: float = 2.52e-4           # N/us^2
    neutral: float = 1500.0
    levels: tuple[float, ...] = tuple(float(v) for v in range(1500, 1701, 20))
    dwell_s: float = 30.0
    fs: float = 200.0
    shares: tuple[float, ...] = (0.5, 0.3, 0.2)
    tare_n: tuple[float, ...] = (12.0, -7.5, 3.2)
    noise_n: float = 0.6           # per cell, white
    resolution_n: float = 0.05     # per cell
    lag_s: float = 0.4             # thruster spin-up time constant
    turbulence: float = 0.02       # relative sd of the slow fluctuation
    turbulence_s: float = 0.5      # its correlation time
    drop_fraction: float = 0.01
    gaps: tuple[tuple[float, float], ...] = ((47.0, 0.1), (133.0, 0.15))


def thrust_of(rig: Rig, pwm: np.ndarray) -> np.ndarray:
    n = np.asarray(pwm, dtype=float) - rig.neutral
    return rig.K_L * n + rig.K_Q * np.abs(n) * n


def make_log(rig: Rig, seed: int) -> pd.DataFrame:
    """A raw log: t (s), pwm (us), cell_1..cell_k (N)."""
    rng = np.random.default_rng(seed)
    n_total = round(len(rig.levels) * rig.dwell_s * rig.fs)
    t = np.arange(n_total) / rig.fs
    k = np.minimum((t // rig.dwell_s).astype(int), len(rig.levels) - 1)
    pwm = np.asarray(rig.levels)[k]
    target = thrust_of(rig, pwm)
    a = np.exp(-1.0 / (rig.fs * rig.lag_s))
    f = signal.lfilter([1 - a], [1, -a], target, zi=[a * target[0]])[0]
    b = np.exp(-1.0 / (rig.fs * rig.turbulence_s))
    slow = signal.lfilter([np.sqrt(1 - b * b)], [1, -b], rng.standard_normal(n_total))
    f = f * (1.0 + rig.turbulence * slow)
    shares = np.asarray(rig.shares)[None, :]
    cells = f[:, None] * shares + np.asarray(rig.tare_n)[None, :]
    cells = cells + rig.noise_n * rng.standard_normal(cells.shape)
    cells = np.round(cells / rig.resolution_n) * rig.resolution_n
    keep = rng.random(n_total) >= rig.drop_fraction
    for start, length in rig.gaps:
        keep &= ~((t >= start) & (t < start + length))
    df = pd.DataFrame({"t": t, "pwm": pwm})
    for j in range(cells.shape[1]):
        df[f"cell_{j + 1}"] = cells[:, j]
    return df[keep].reset_index(drop=True)


def log_plateaus(log: pd.DataFrame, source: str):
    """A generated log (t, pwm, cell_* in N) as the pipeline sees it: ingest into a series,
    the load-cell filter, then its plateaus (a PlateauSet) and the series' metadata."""
    from pipeline.core.manifest import FilterSettings, LoadCellCalibration
    from pipeline.filter.filtering import FilterParams
    from pipeline.thrust import PlateauSettings, detect_plateaus, series_from_log

    series = series_from_log(log, source=source, calibration=LoadCellCalibration(units="N"),
                             filter_params=FilterParams.from_settings(FilterSettings(),
                                                                      "loadcell"))
    plateaus = detect_plateaus(series.t, series.pwm, series.force,
                               PlateauSettings(min_trim_s=series.settle_s))
    return plateaus, series.metadata
