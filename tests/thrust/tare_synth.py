"""Generated thrust-stand logs that begin (or not) with their tare.

The rig of the issue: three cells at 200 Hz, 1.2 N white noise per cell, readings
quantised to 0.18 N, tare offsets of a few newtons drawn per seed; the thruster follows
f = K_L n + K_Q |n| n through a 0.4 s first-order lag; PWM 1525..1700 us in 25 us steps
held 30 s. Shapes (:data:`SHAPES`):

- ``tare_first``: 30 s at neutral first, the whole segment is the tare (detected);
- ``short_tare``: 4 s at neutral (shorter than a plateau: the tare is no plateau);
- ``partial_tare``: 30 s at neutral, ``tare_s = 10``: the neutral plateau is partly tare,
  partly an independent zero-force measurement;
- ``drift``: as ``tare_first`` with every cell's zero drifting linearly, 0.03 N in all;
- ``up_down``: up 1525..1700, down to 1525 and a final 30 s at neutral (a real zero
  measurement after the tare);
- ``no_tare_plateau``: the tare is the first 30 s (``tare_s = 30``) but the log starts at
  neutral for only those 30 s and ends with the first step down to 1525 (no second
  zero point): as ``tare_first`` with reversed step order (down from 1700).

Each log is a DataFrame (``t`` s, ``pwm`` us, ``cell_1..cell_3`` N) and the tare_s the
manifest would give (None: detected).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import signal

K_L = 3.123e-2   # N/us (paper Table IV)
K_Q = 2.52e-4    # N/us^2
NEUTRAL_US = 1500.0
FS_HZ = 200.0
SHARES = (0.5, 0.3, 0.2)
NOISE_N = 1.2
QUANTUM_N = 0.18
LAG_S = 0.4
DWELL_S = 30.0
LEVELS_US = tuple(float(v) for v in range(1525, 1701, 25))
SHAPES = ("tare_first", "short_tare", "partial_tare", "drift", "up_down", "no_tare_plateau")


def thrust_n(pwm: np.ndarray) -> np.ndarray:
    """The true static curve, N."""
    n = np.asarray(pwm, dtype=float) - NEUTRAL_US
    return K_L * n + K_Q * np.abs(n) * n


def tare_log(shape: str, seed: int, dwell_s: float = DWELL_S) -> tuple[pd.DataFrame,
                                                                        float | None]:
    """(raw log, tare_s) of one shape and seed (see the module docstring)."""
    if shape not in SHAPES:
        raise ValueError(f"unknown shape {shape!r}; one of {SHAPES}")
    rng = np.random.default_rng([seed, SHAPES.index(shape)])
    levels = list(LEVELS_US)
    if shape == "up_down":
        levels = levels + levels[-2::-1] + [NEUTRAL_US]
    if shape == "no_tare_plateau":
        levels = levels[::-1]
    lead_s = 4.0 if shape == "short_tare" else dwell_s
    tare_s = {"partial_tare": 10.0, "no_tare_plateau": dwell_s}.get(shape)
    durations = [lead_s] + [dwell_s] * len(levels)
    values = [NEUTRAL_US, *levels]
    counts = np.rint(np.asarray(durations) * FS_HZ).astype(int)
    pwm = np.repeat(values, counts)
    t = np.arange(pwm.size) / FS_HZ
    target = thrust_n(pwm)
    a = np.exp(-1.0 / (FS_HZ * LAG_S))
    f = signal.lfilter([1 - a], [1, -a], target, zi=[a * target[0]])[0]
    tare = rng.uniform(-5.0, 5.0, len(SHARES))
    cells = f[:, None] * np.asarray(SHARES)[None, :] + tare[None, :]
    if shape == "drift":
        cells = cells + (0.03 / len(SHARES)) * (t / t[-1])[:, None]
    cells = cells + NOISE_N * rng.standard_normal(cells.shape)
    cells = np.round(cells / QUANTUM_N) * QUANTUM_N
    df = pd.DataFrame({"t": t, "pwm": pwm,
                       **{f"cell_{i + 1}": cells[:, i] for i in range(len(SHARES))}})
    return df, tare_s


def tare_plateaus(shape: str, seed: int):
    """The generated log as the pipeline sees it: filtered with the built-in settings, its
    plateaus detected, and its tare reference (``(PlateauSet, TareReference | None)``)."""
    from pipeline.core.manifest import FilterSettings, LoadCellCalibration
    from pipeline.filter.filtering import FilterParams
    from pipeline.thrust import PlateauSettings, detect_plateaus, series_from_log
    from pipeline.thrust.plateaus import tare_reference

    df, tare_s = tare_log(shape, seed)
    series = series_from_log(df, source=f"{shape} {seed}",
                             calibration=LoadCellCalibration(units="N", tare_s=tare_s),
                             filter_params=FilterParams.from_settings(FilterSettings(),
                                                                      "loadcell"))
    plateaus = detect_plateaus(series.t, series.pwm, series.force,
                               PlateauSettings(min_trim_s=series.settle_s))
    return plateaus, tare_reference(plateaus, series.metadata)
