"""The spread of a held parameter's value and its effect on the fitted parameters.

A held parameter stays at its prior mean (else its start value), but that value is uncertain;
the fitted parameters lean on it. Its spread (sd, in its unit), in this order:

1. its prior sd (the manifest's ``prior_sd``);
2. the parameter sweep's distribution for it (``[uncertainty.parameters]``: a normal's
   ``sd``; a uniform's half-width ``rel |nominal|`` or ``(high - low) / 2`` over sqrt(3));
3. :data:`DEFAULT_RELATIVE` of its value (of its bounds' width when the value is 0).

With ``J_h`` the Jacobian of the weighted residuals in the held parameters at the solution,
the implicit function theorem at the (Gauss-Newton) optimum gives the fitted values'
sensitivity ``G = dx/dtheta_held = -A^-1 J^T J_h`` and the covariance they add,
``G diag(s_h^2) G^T`` (a held value known to ``s_h`` moves the fit by ``G s_h``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

DEFAULT_RELATIVE = 0.10  #: a held parameter's default spread: 10 % of its value
DEFAULT_WIDTH = 0.01  #: ... or 1 % of its bounds' width when its value is 0


@dataclass(frozen=True)
class HeldSpread:
    """A held parameter's spread.

    Attributes:
        name: the parameter. value: where it is held. sd: its spread, its unit.
        source: ``"prior"``, ``"uncertainty"`` (the sweep's distribution) or ``"default"``.
    """

    name: str
    value: float
    sd: float
    source: str


def sweep_sd(spec: Any, nominal: float) -> float | None:
    """The sd of an ``[uncertainty.parameters]`` distribution (None: not a stated one)."""
    dist = getattr(spec, "dist", None)
    if dist == "normal" and spec.sd is not None:
        return float(spec.sd)
    if dist == "uniform":
        if spec.rel is not None:
            return float(spec.rel) * abs(nominal) / math.sqrt(3.0)
        if spec.low is not None and spec.high is not None:
            return (float(spec.high) - float(spec.low)) / (2.0 * math.sqrt(3.0))
    return None


def held_spread(name: str, value: float, nominal: float, bounds: tuple[float, float],
                prior: tuple[float, float] | None, sweep: Mapping[str, Any]) -> HeldSpread:
    """The spread of one held parameter (module docstring: the order)."""
    if prior is not None and prior[1] > 0:
        return HeldSpread(name, value, float(prior[1]), "prior")
    sd = sweep_sd(sweep[name], nominal) if name in sweep else None
    if sd is not None and sd > 0:
        return HeldSpread(name, value, sd, "uncertainty")
    sd = DEFAULT_RELATIVE * abs(value) if value != 0 else \
        DEFAULT_WIDTH * (bounds[1] - bounds[0])
    return HeldSpread(name, value, float(sd), "default")


def held_covariance(A_inv: np.ndarray, JtJh: np.ndarray, sd: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(G, G diag(sd^2) G^T): the fitted parameters' sensitivity to the held ones and the
    covariance their spreads add (module docstring)."""
    G = -A_inv @ JtJh
    return G, (G * sd ** 2) @ G.T
