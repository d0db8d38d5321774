"""A Crazyflie load-cell log in the format bitcraze's system-id scripts write
(crazyflie-firmware tools/system_id/collect_data.py): ``weight[g],pwm,vbat[V],rpm1..rpm4,
v[V],i[A],p[W]``, one row per log packet, no time column; the motor command ``pwm`` is the
16-bit motor power (0..65535, neutral 0) and the thrust is the load cell's ``weight[g]``.

No licensed real log was found, so tests/data/crazyflie_loadcell/ holds this seeded fixture
(see its README); :func:`crazyflie_log` rebuilds it exactly.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

G0 = 9.80665
RATE_HZ = 10.0  #: about what the radio delivers (the issue's ~10 Hz log)
K_L = 1.0e-7  #: N/count
K_Q = 5.5e-11  #: N/count^2
LEVELS = tuple(range(5000, 45001, 5000))  #: counts, after a 10 s tare at 0
DWELL_S = 10.0
TARE_G = 0.8  #: offset of the scale, g
NOISE_G = 0.2  #: white noise, g
LAG_S = 0.1  #: first-order motor/propeller lag, s
DATA = Path(__file__).resolve().parents[1] / "data" / "crazyflie_loadcell"
FILE = DATA / "data_static_crazyflie.csv"


def thrust_n(counts: np.ndarray) -> np.ndarray:
    """The true thrust, N, at a command in counts."""
    n = np.asarray(counts, dtype=float)
    return K_L * n + K_Q * np.abs(n) * n


def crazyflie_log(seed: int = 20261217) -> pd.DataFrame:
    """The fixture log (deterministic for a seed)."""
    rng = np.random.default_rng(seed)
    per = int(DWELL_S * RATE_HZ)
    pwm = np.concatenate([np.zeros(per), np.repeat(np.asarray(LEVELS, float), per)])
    target = thrust_n(pwm)
    a = 1.0 - np.exp(-1.0 / (RATE_HZ * LAG_S))
    force = np.empty_like(target)
    acc = 0.0
    for i, v in enumerate(target):  # first-order lag
        acc += a * (v - acc)
        force[i] = acc
    weight = force / G0 * 1000.0 + TARE_G + NOISE_G * rng.standard_normal(pwm.size)
    rpm = np.round(np.sqrt(np.maximum(pwm, 0.0)) * 100.0)
    vbat = 4.1 - 0.3 * pwm / 65535.0
    cur = 0.05 + 1.8 * (pwm / 65535.0) ** 1.5
    return pd.DataFrame({
        "weight[g]": np.round(weight, 4), "pwm": pwm.astype(int), "vbat[V]": np.round(vbat, 3),
        "rpm1": rpm.astype(int), "rpm2": 0, "rpm3": 0, "rpm4": 0,
        "v[V]": np.round(vbat, 3), "i[A]": np.round(cur, 3), "p[W]": np.round(vbat * cur, 3),
    })


if __name__ == "__main__":  # rebuild the committed fixture
    DATA.mkdir(parents=True, exist_ok=True)
    crazyflie_log().to_csv(FILE, index=False)
