"""Profile-likelihood intervals for the parameters where the Gaussian interval is not a
reliable summary: an estimate within its interval's half-width of a bound, or a cost that is
visibly not quadratic along the parameter.

The profile is taken along the linearised profile path ``x(d) = x_hat + d A^-1 e_j /
(A^-1)_jj`` (the other parameters at their conditional optimum for a cost quadratic in them;
exact for such a cost, one simulation per run and point, no refit; the parameters the path
moves by less than :data:`NEGLIGIBLE` of their curvature sd ``sqrt((A^-1)_kk)`` are left
where they are, so a point
simulates only the runs it really moves). With the sandwich's
variance ``C_jj`` and the Gauss-Newton one ``(A^-1)_jj`` the cost is calibrated as in a
composite likelihood (Chandler and Bate 2007): ``D(d) = 2 (cost(d) - cost(0)) (A^-1)_jj /
C_jj``, which is ``d^2 / C_jj`` for a quadratic cost. The interval holds the ``d`` with
``D(d) <= t^2`` (``t`` the parameter's Student quantile), read off a grid of
:data:`GRID` times ``t sd`` on each side (the signed root of ``D`` interpolated linearly;
beyond the grid, extrapolated from its last two points), and ends at a bound where the path
meets it first.

The test of non-quadratic: ``D(+-t sd) / t^2`` on either side outside
[1 / :data:`NONQUADRATIC`, :data:`NONQUADRATIC`] (the quadratic's interval end off by more than
about 20 %); tested for the vehicle parameters only (a run's alignment, initial attitude and
thruster misalignment are small angles and shifts, quadratic at the noise level), one point
per side.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

GRID = (0.5, 1.0, 1.5, 2.0, 3.0)
NONQUADRATIC = 1.5
NEGLIGIBLE = 0.05


@dataclass(frozen=True)
class Profile:
    """A profile-likelihood interval.

    Attributes:
        index: the parameter's place in the fitted order. reason: why it was profiled.
        lower, upper: the interval's ends, the parameter's unit. points: (d, D) evaluated.
        at_bound: which end is a bound ("lower", "upper" or "").
    """

    index: int
    reason: str
    lower: float
    upper: float
    points: tuple[tuple[float, float], ...]
    at_bound: str


def direction(A_inv: np.ndarray, j: int, sd: np.ndarray, reach: float) -> np.ndarray:
    """Parameter ``j``'s linearised profile path per unit of it: ``A^-1 e_j / (A^-1)_jj``,
    with the parameters it moves by less than :data:`NEGLIGIBLE` of their ``sd`` (the
    curvature's, ``sqrt((A^-1)_kk)``) over ``reach``
    left out (so that a point simulates only the runs the path really moves)."""
    step = A_inv[:, j] / A_inv[j, j]
    with np.errstate(divide="ignore", invalid="ignore"):
        small = np.abs(step) * reach < NEGLIGIBLE * sd
    step = np.where(small, 0.0, step)
    step[j] = 1.0
    return step


def path(z: np.ndarray, step: np.ndarray, d: float, lo: np.ndarray, hi: np.ndarray
         ) -> np.ndarray:
    """The point ``d`` along a profile path, inside the bounds."""
    point: np.ndarray = np.clip(z + d * step, lo, hi)
    return point


def crossing(ds: Sequence[float], Ds: Sequence[float], t: float) -> float | None:
    """The distance where ``sqrt(D)`` reaches ``t`` on one side (``ds`` increasing, >= 0,
    starting with (0, 0)); None when ``D`` does not grow."""
    r = np.sqrt(np.clip(np.asarray(Ds, dtype=float), 0.0, None))
    d = np.asarray(ds, dtype=float)
    for k in range(1, len(d)):
        if r[k] >= t:
            return float(d[k - 1] + (t - r[k - 1]) * (d[k] - d[k - 1]) / (r[k] - r[k - 1]))
    if len(d) >= 2 and r[-1] > r[-2]:
        return float(d[-1] + (t - r[-1]) * (d[-1] - d[-2]) / (r[-1] - r[-2]))
    return None


def nonquadratic(D_minus: float, D_plus: float, t: float) -> bool:
    """Whether the calibrated cost at ``-+ t sd`` is off the quadratic's ``t^2`` by more than
    :data:`NONQUADRATIC` on either side."""
    for D in (D_minus, D_plus):
        ratio = D / (t * t)
        if not 1.0 / NONQUADRATIC <= ratio <= NONQUADRATIC:
            return True
    return False


def profile_interval(index: int, reason: str, z: np.ndarray, step: np.ndarray,
                     sd: float, t: float, lo: np.ndarray, hi: np.ndarray, calibration: float,
                     delta_cost: Callable[[list[np.ndarray]], list[float]]) -> Profile:
    """Parameter ``index``'s profile interval (module docstring) along ``step``
    (:func:`direction`). ``calibration``: ``(A^-1)_jj / C_jj``; ``delta_cost``:
    cost(point) - cost(z_hat) for a batch of points."""
    j = index
    sides = []
    for sign, room in ((-1.0, z[j] - lo[j]), (1.0, hi[j] - z[j])):
        ds = [m * t * sd for m in GRID if m * t * sd < room]
        if 0 < room <= 2.0 * GRID[-1] * t * sd and (not ds or ds[-1] < room):
            ds.append(room)  # the bound itself, when it is near
        sides.append((sign, room, ds))
    points = [path(z, step, sign * d, lo, hi) for sign, _, ds in sides for d in ds]
    costs = delta_cost(points) if points else []
    ends, at_bound, evaluated, k = [], "", [], 0
    for (sign, room, ds), name in zip(sides, ("lower", "upper"), strict=True):
        D = [2.0 * c * calibration for c in costs[k:k + len(ds)]]
        k += len(ds)
        evaluated += [(sign * d, v) for d, v in zip(ds, D, strict=True)]
        x = crossing([0.0, *ds], [0.0, *D], t)
        if x is None or x >= room:
            ends.append(z[j] + sign * room)
            at_bound = name if not at_bound else "both"
        else:
            ends.append(z[j] + sign * x)
    return Profile(index, reason, float(ends[0]), float(ends[1]), tuple(evaluated), at_bound)
