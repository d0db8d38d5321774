"""Seeded designs over the unit factors: SALib's Sobol' (Saltelli) and Morris samples.

The Sobol' design is SALib's scrambled Sobol' sequence with the Saltelli cross rows for
first-order and total indices (``calc_second_order=False``): ``N (G + 2)`` rows for G groups,
its A and B matrices (the first and last row of each block) being independent draws from the
distributions (what the Monte Carlo bands use). Morris: ``r (G + 1)`` rows.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

MORRIS_ABOVE = 10  # Morris screening when there are more groups than this
MORRIS_LEVELS = 4


@dataclass(frozen=True)
class Designs:
    """The rows simulated: ``sobol`` (N (G + 2), D) and ``morris`` ((r (G + 1), D) or None)."""

    sobol: np.ndarray
    morris: np.ndarray | None
    groups: int

    @property
    def step(self) -> int:
        return self.groups + 2

    @property
    def rows(self) -> np.ndarray:
        return self.sobol if self.morris is None else np.vstack([self.sobol, self.morris])


def n_groups(problem: Mapping[str, Any]) -> int:
    g = problem.get("groups")
    return problem["num_vars"] if g is None else len(dict.fromkeys(g))


def sobol_design(problem: Mapping[str, Any], n: int, seed: int) -> np.ndarray:
    """SALib's Sobol' design for first-order and total indices (``n`` a power of two)."""
    from SALib.sample import sobol

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a non-power-of-two n is the user's choice
        design: np.ndarray = sobol.sample(dict(problem), n, calc_second_order=False,
                                          scramble=True, seed=seed)
    return design


def morris_design(problem: Mapping[str, Any], trajectories: int, seed: int) -> np.ndarray:
    """SALib's Morris trajectories (``MORRIS_LEVELS`` levels)."""
    from SALib.sample import morris

    design: np.ndarray = morris.sample(dict(problem), trajectories, num_levels=MORRIS_LEVELS,
                                       seed=seed)
    return design


def designs(problem: Mapping[str, Any], n: int, seed: int, trajectories: int) -> Designs:
    """The Sobol' design, and Morris' when there are more than ten groups."""
    g = n_groups(problem)
    m = morris_design(problem, trajectories, seed) if g > MORRIS_ABOVE else None
    return Designs(sobol_design(problem, n, seed), m, g)
