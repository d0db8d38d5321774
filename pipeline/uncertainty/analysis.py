"""From a sweep's outputs to its results: bands, MSE distributions, Sobol' and Morris.

- Bands: per channel and sample the 5, 25, 50, 75 and 95 % quantiles of the simulated
  channel over the independent draws, and the share of measured samples inside the 5-95 %
  band (per channel and over all channels).
- MSE: the primary MSE's distribution over the draws beside the nominal MSE.
- Sobol' (SALib ``sobol.analyze``, first-order S1 and total ST with bootstrap intervals at
  95 %) of every scalar output with variance, per group; Morris (mu*, sigma) likewise.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
CONF_LEVEL = 0.95


@dataclass(frozen=True)
class Bands:
    """quantiles: (5, C, K) at ``QUANTILES``; inside: (C,) share of measured samples inside
    the 5-95 % band per channel; coverage: over all channels."""

    quantiles: np.ndarray
    inside: np.ndarray
    coverage: float


def bands(series: np.ndarray, measured: np.ndarray) -> Bands:
    """Bands of series (S, C, K) and the share of ``measured`` (C, K) inside 5-95 %."""
    q = np.quantile(series, QUANTILES, axis=0)
    ins = (measured >= q[0]) & (measured <= q[-1])
    return Bands(q, ins.mean(axis=1), float(ins.mean()))


@dataclass(frozen=True)
class Indices:
    """Sobol' indices of one output per group: S1, ST with their 95 % half-widths."""

    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray


def sobol_indices(problem: Mapping[str, Any], y: np.ndarray, resamples: int,
                  seed: int) -> Indices | None:
    """SALib's first-order and total indices of ``y`` (None: no variance or not finite)."""
    from SALib.analyze import sobol

    y = np.asarray(y, dtype=float)
    if not np.all(np.isfinite(y)) or not np.var(y) > 1e-300 * max(1.0, float(np.mean(y)) ** 2):
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        si = sobol.analyze(dict(problem), y, calc_second_order=False, num_resamples=resamples,
                           conf_level=CONF_LEVEL, seed=seed)
    return Indices(*(np.asarray(si[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")))


def morris_indices(problem: Mapping[str, Any], x: np.ndarray, y: np.ndarray, resamples: int,
                   seed: int, levels: int) -> dict[str, np.ndarray] | None:
    """SALib's Morris mu*, its 95 % half-width and sigma (None: y not finite)."""
    from SALib.analyze import morris

    if not np.all(np.isfinite(y)):
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = morris.analyze(dict(problem), x, np.asarray(y, dtype=float),
                           num_resamples=resamples, conf_level=CONF_LEVEL, num_levels=levels,
                           seed=seed)
    return {k: np.asarray(m[k], dtype=float) for k in ("mu_star", "mu_star_conf", "sigma")}


def distribution(values: Sequence[float]) -> dict[str, float]:
    """Mean, sd and quantiles of a sample."""
    v = np.asarray(values, dtype=float)
    q = np.quantile(v, QUANTILES)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            **{f"q{round(p * 100):02d}": float(x) for p, x in zip(QUANTILES, q,
                                                                      strict=True)}}
