"""Free-decay metrics: period, logarithmic decrement and equilibrium of a damped oscillation.

Per decay channel the damped-sinusoid fit ``x(t) = x_eq + a exp(-sigma t) cos(omega_d t +
phi)`` gives the period ``2 pi / omega_d`` (s), the logarithmic decrement ``sigma 2 pi /
omega_d`` and the equilibrium ``x_eq`` (signal unit), cross-checked by the zero-crossing
period and the peak-to-peak decrement.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.optimize import curve_fit

from pipeline.core.posetable import EULER_AXES


def _damped(t: np.ndarray, x_eq: float, a: float, sigma: float, omega: float,
            phi: float) -> np.ndarray:
    result: np.ndarray = x_eq + a * np.exp(-sigma * t) * np.cos(omega * t + phi)
    return result


def _crossings(t: np.ndarray, d: np.ndarray) -> tuple[float | None, float | None]:
    """Zero-crossing period (s) and mean peak decrement of ``d`` (a decay about zero).

    The crossings use hysteresis: the sign only flips once ``|d|`` exceeds ``h`` (5 noise
    sigmas, at least 2 % of the largest excursion), so that the noise about the settled
    equilibrium adds none. The decrement per cycle is ``2 ln(a_k / a_k+1)`` over successive
    half-cycle peaks above 10 noise sigmas.
    """
    noise = float(np.median(np.abs(np.diff(d)))) / (0.6745 * np.sqrt(2.0))
    h = max(5.0 * noise, 0.02 * float(np.max(np.abs(d))))
    state = 0
    tc_list, marks = [], []
    for i in np.flatnonzero(np.abs(d) > h):
        sgn = 1 if d[i] > 0 else -1
        if sgn != state:
            if state != 0:
                j = i
                while j > 0 and np.sign(d[j - 1]) == sgn:
                    j -= 1
                if j > 0:  # interpolate the zero crossing between j - 1 and j
                    tc_list.append(t[j - 1] - d[j - 1] * (t[j] - t[j - 1]) / (d[j] - d[j - 1]))
                    marks.append(j)
            state = sgn
    if len(tc_list) < 3:
        return None, None
    period = float(2.0 * np.mean(np.diff(tc_list)))
    pk = np.asarray([np.max(np.abs(d[a:b])) for a, b in itertools.pairwise(marks)])
    pk = pk[pk > 10.0 * max(noise, 1e-12)]
    dec = float(2.0 * np.mean(np.log(pk[:-1] / pk[1:]))) if len(pk) >= 2 else None
    return period, dec


def decay_metrics(t: np.ndarray, x: np.ndarray) -> dict[str, float | None]:
    """Period (s), logarithmic decrement and equilibrium (signal unit) of a free decay.

    A damped-sinusoid least-squares fit ``x_eq + a exp(-sigma t) cos(omega t + phi)``,
    started from the zero crossings about the final mean; the zero-crossing period and the
    mean decrement of successive peaks about the fitted equilibrium are cross-checks.
    """
    t = np.asarray(t, dtype=float) - t[0]
    x = np.asarray(x, dtype=float)
    out: dict[str, float | None] = {"period_s": None, "log_decrement": None,
                                    "equilibrium": None, "period_zero_crossings_s": None,
                                    "log_decrement_peaks": None, "fit_rms": None}
    n = len(t)
    if n < 20:
        return out
    x_eq0 = float(np.mean(x[int(0.7 * n):]))
    period0, dec0 = _crossings(t, x - x_eq0)
    out["period_zero_crossings_s"], out["log_decrement_peaks"] = period0, dec0
    omega0 = 2 * np.pi / period0 if period0 else 2 * np.pi / max(t[-1] / 2, 1e-3)
    d0 = x - x_eq0
    a0 = float(d0[0]) if abs(d0[0]) > 1e-9 else float(np.max(np.abs(d0)))
    sigma0 = max(omega0 * (dec0 or 0.1) / (2 * np.pi), 1e-3)
    try:
        popt, _ = curve_fit(_damped, t, x, p0=[x_eq0, a0, sigma0, omega0, 0.0], maxfev=20000)
    except (RuntimeError, ValueError):
        return out
    x_eq, _a, sigma, omega, _phi = popt
    if not (omega > 0 and np.isfinite(popt).all()):
        return out
    out["period_s"] = float(2 * np.pi / omega)
    out["log_decrement"] = float(sigma * 2 * np.pi / omega)
    out["equilibrium"] = float(x_eq)
    out["fit_rms"] = float(np.sqrt(np.mean((x - _damped(t, *popt)) ** 2)))
    out["period_zero_crossings_s"], out["log_decrement_peaks"] = _crossings(t, x - x_eq)
    return out


def decay_channels(sim_euler: Mapping[str, np.ndarray], bodies: Sequence[str]) -> list[str]:
    """Per body the Euler channel with the largest simulated range (the roll, in the paper);
    ``sim_euler``: per body the simulated (n, 3) roll, pitch, yaw, rad."""
    out = []
    for b in bodies:
        e = np.unwrap(sim_euler[b], axis=0)
        out.append(f"{b}.{EULER_AXES[int(np.argmax(np.ptp(e, axis=0)))]}")
    return out
