"""(PWM, thrust) points: the input of the fit, from plateaus or from a table.

A manufacturer's chart (e.g. BlueRobotics' T200 performance CSV) or any table of
measured points is read here from a DataFrame: the command and force columns are chosen by
name and the force is converted to newtons (the units of
:mod:`pipeline.core.forceunits`: N, kgf, gf, lbf, ozf with g = 9.80665 m/s^2). The command is
in microseconds unless a :class:`pipeline.core.command.CommandUnit` states another unit.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipeline.core.command import CommandUnit
from pipeline.core.errors import ThrustFitError
from pipeline.core.forceunits import FORCE_UNITS, G0, force_unit_from_name, unit_contradiction

__all__ = ["FORCE_UNITS", "G0", "PWM_PLAUSIBLE_US", "ThrustPoints", "check_pwm_plausible",
           "points_from_table", "unit_from_name"]
PWM_PLAUSIBLE_US = CommandUnit("us").plausible  #: hobby-ESC PWM commands outside are not PWM


@dataclass(frozen=True, eq=False)
class ThrustPoints:
    """Measured thrust at PWM levels.

    Attributes:
        pwm: PWM command of each point, us.
        force: thrust, N.
        se: standard error of each point, N (None: unknown, e.g. a chart; fit unweighted).
        labels: optional tag per point (e.g. the plateau index), for reporting.
    """

    pwm: np.ndarray
    force: np.ndarray
    se: np.ndarray | None = None
    labels: tuple[int, ...] = field(default=())

    def __post_init__(self) -> None:
        pwm = np.asarray(self.pwm, dtype=float).reshape(-1)
        force = np.asarray(self.force, dtype=float).reshape(-1)
        if pwm.shape != force.shape:
            raise ThrustFitError(None, f"pwm and force differ in length "
                                           f"({pwm.size} vs {force.size})")
        if not (np.all(np.isfinite(pwm)) and np.all(np.isfinite(force))):
            raise ThrustFitError(None, "pwm and force must be finite numbers")
        object.__setattr__(self, "pwm", pwm)
        object.__setattr__(self, "force", force)
        if self.se is not None:
            se = np.asarray(self.se, dtype=float).reshape(-1)
            if se.shape != pwm.shape or not np.all(np.isfinite(se)) or np.any(se < 0):
                raise ThrustFitError(None, "se must be one finite value >= 0 per point")
            object.__setattr__(self, "se", se)
        labels = tuple(self.labels) or tuple(range(pwm.size))
        if len(labels) != pwm.size:
            raise ThrustFitError(None, "labels must give one tag per point")
        object.__setattr__(self, "labels", labels)

    def __len__(self) -> int:
        return int(self.pwm.size)

    def select(self, mask: np.ndarray) -> ThrustPoints:
        """The points where ``mask`` is true."""
        m = np.asarray(mask, dtype=bool)
        return ThrustPoints(
            self.pwm[m], self.force[m], None if self.se is None else self.se[m],
            tuple(lab for lab, keep in zip(self.labels, m, strict=True) if keep),
        )


def unit_from_name(column: str) -> str | None:
    """The force unit a column name states (``Force (Kg f)`` -> ``kgf``, ``weight[g]`` ->
    ``gf``), or None (:func:`pipeline.core.forceunits.force_unit_from_name`)."""
    return force_unit_from_name(column)


def _pick(columns: Sequence[str], wanted: str | None, patterns: Sequence[str], what: str,
          source: str, option: str) -> str:
    if wanted is not None:
        if wanted not in columns:
            raise ThrustFitError(source, f"no column {wanted!r} (columns: {', '.join(columns)})")
        return wanted
    hits = [c for c in columns if any(re.search(p, c.lower()) for p in patterns)]
    if len(hits) != 1:
        found = "none" if not hits else ", ".join(hits)
        raise ThrustFitError(source, f"cannot tell the {what} column (candidates: {found}); "
                                     f"name it with {option}")
    return hits[0]


def points_from_table(
    table: pd.DataFrame,
    *,
    pwm_column: str | None = None,
    force_column: str | None = None,
    force_unit: str | None = None,
    source: str = "table",
    command: CommandUnit | None = None,
) -> tuple[ThrustPoints, dict[str, str]]:
    """Read (command, thrust) points from a table, force converted to N.

    Args:
        table: one row per point.
        pwm_column: command column; default: the one column whose name contains "pwm".
        force_column: force column; default: the one column named like force/thrust.
        force_unit: ``N``, ``mN``, ``kgf``, ``gf``, ``lbf`` or ``ozf``; default: stated by
            the column name; one that contradicts the name is refused.
        source: file name for error messages.
        command: the command's unit (default us).

    Returns:
        the points (no standard errors) and the columns/unit used.
    """
    cols = [str(c) for c in table.columns]
    pcol = _pick(cols, pwm_column, [r"pwm"], "PWM", source, "--pwm-column")
    fcol = _pick(cols, force_column, [r"force", r"thrust", r"weight"], "force", source,
                 "--force-column")
    if force_unit is not None:
        wrong = unit_contradiction([fcol], force_unit, f"--force-unit {force_unit}",
                                   "give --force-unit {unit}, or leave it out to read the "
                                   "unit the name states")
        if wrong is not None:
            raise ThrustFitError(source, wrong)
    unit = force_unit or unit_from_name(fcol)
    if unit is None:
        raise ThrustFitError(source, f"the unit of column {fcol!r} is not stated in its name "
                                     f"(e.g. 'Thrust (kgf)', 'weight[g]', 'thrust_N'); give "
                                     f"--force-unit ({', '.join(FORCE_UNITS)})")
    if unit not in FORCE_UNITS:
        raise ThrustFitError(source, f"unknown force unit {unit!r}; use one of "
                                     f"{', '.join(FORCE_UNITS)}")
    pwm = pd.to_numeric(table[pcol], errors="coerce").to_numpy(float)
    force = pd.to_numeric(table[fcol], errors="coerce").to_numpy(float)
    ok = np.isfinite(pwm) & np.isfinite(force)
    if not ok.any():
        raise ThrustFitError(source, f"no numeric rows in columns {pcol!r} and {fcol!r}")
    if (~ok).any():
        bad = int(np.flatnonzero(~ok)[0]) + 2
        raise ThrustFitError(source, f"row {bad} (line {bad} of a CSV): non-numeric or empty "
                                     f"{pcol!r}/{fcol!r}; fix or remove it")
    (command or CommandUnit()).check(pwm, source)
    return (ThrustPoints(pwm, force * FORCE_UNITS[unit]),
            {"pwm_column": pcol, "force_column": fcol, "force_unit": unit})


def check_pwm_plausible(pwm: np.ndarray, source: str,
                        command: CommandUnit | None = None) -> None:
    """Raise ThrustFitError unless every finite command is plausible in its unit (us:
    800..2200 us; :class:`pipeline.core.command.CommandUnit`)."""
    (command or CommandUnit()).check(pwm, source)
