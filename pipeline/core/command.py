"""Thrust commands and their units: microseconds, raw counts, duty cycle, RPM.

A thrust command is stored as a number in one unit (the *command unit*), stated beside it
wherever it is written (load-cell metadata, fit documents, report labels):

==========  =====================================  ===========  ===========================
unit        meaning                                neutral      plausible range
==========  =====================================  ===========  ===========================
``us``      ESC pulse width, microseconds          1500         800 .. 2200 us
``counts``  raw counts of a ``full_scale`` range   0            0 .. full_scale (e.g. 65535)
``percent`` duty cycle, % (negative: reverse)      0            -100 .. 100 %
``rpm``     rotor speed, revolutions per minute    0            -200000 .. 200000 rpm
==========  =====================================  ===========  ===========================

``counts`` need their full scale (``command_full_scale``: the largest count, 65535 for a
16-bit PWM such as the Crazyflie's motor power). Nothing is guessed: the unit is ``us``
unless a manifest or an option states another. The fit coefficients then are N/<unit> and
N/<unit>^2 (:func:`coefficient_units`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.core.errors import ManifestError, PipelineError, ThrustFitError

COMMAND_UNITS = ("us", "counts", "percent", "rpm")
#: unit -> (neutral, plausible low, plausible high, plateau tolerance, neutral tolerance);
#: None: scaled by the full scale (counts)
_TABLE: dict[str, tuple[float, float, float | None, float, float]] = {
    "us": (1500.0, 800.0, 2200.0, 2.0, 0.5),
    "counts": (0.0, 0.0, None, 2.0, 0.5),
    "percent": (0.0, -100.0, 100.0, 0.2, 0.05),
    "rpm": (0.0, -200000.0, 200000.0, 50.0, 0.5),
}
SYMBOLS = {"us": "us", "counts": "counts", "percent": "%", "rpm": "rpm"}


@dataclass(frozen=True)
class CommandUnit:
    """One command unit with its neutral and plausible range.

    Attributes:
        unit: ``us``, ``counts``, ``percent`` or ``rpm``.
        full_scale: the largest count (``counts`` only; e.g. 65535 for 16 bits).
    """

    unit: str = "us"
    full_scale: float | None = None

    def __post_init__(self) -> None:
        if self.unit not in COMMAND_UNITS:
            raise ManifestError(None, f"must be one of {', '.join(COMMAND_UNITS)}, got "
                                      f"{self.unit!r}", key="command_unit")
        if self.unit == "counts":
            if self.full_scale is None:
                raise ManifestError(None, "raw counts need their full scale (e.g. 65535 for "
                                          "16 bits)", key="command_full_scale")
            if not self.full_scale > 0:
                raise ManifestError(None, f"must be positive, got {self.full_scale:g}",
                                    key="command_full_scale")
        elif self.full_scale is not None:
            raise ManifestError(None, f"applies to command_unit = 'counts', not "
                                      f"{self.unit!r}", key="command_full_scale")

    @property
    def symbol(self) -> str:
        """The unit as written beside a value (``us``, ``counts``, ``%``, ``rpm``)."""
        return SYMBOLS[self.unit]

    @property
    def neutral(self) -> float:
        """The default command of zero thrust, in the unit."""
        return _TABLE[self.unit][0]

    @property
    def plausible(self) -> tuple[float, float]:
        """Commands outside this range are not commands in this unit."""
        _, lo, hi, _, _ = _TABLE[self.unit]
        return lo, (self.full_scale if hi is None else hi)  # type: ignore[return-value]

    @property
    def tolerance(self) -> float:
        """Default jitter within one plateau, in the unit."""
        return _TABLE[self.unit][3]

    @property
    def neutral_tolerance(self) -> float:
        """Largest distance from neutral that still counts as neutral (tare), in the unit."""
        return _TABLE[self.unit][4]

    def describe(self) -> str:
        """``"counts (full scale 65535)"``, ``"us"``, ..."""
        if self.unit == "counts":
            return f"counts (full scale {self.full_scale:g})"
        return self.symbol

    def as_dict(self, neutral: float | None = None) -> dict[str, object]:
        """JSON-ready: unit, full scale, neutral and the fit coefficients' units."""
        lin, quad = coefficient_units(self.unit)
        return {"unit": self.unit, "full_scale": self.full_scale,
                "neutral": self.neutral if neutral is None else float(neutral),
                "plausible": list(self.plausible), "K_L_unit": lin, "K_Q_unit": quad}

    def check(self, values: object, source: str | Path | None, what: str | None = None,
              error: type[PipelineError] | None = None) -> None:
        """Raise (ThrustFitError by default) unless every finite value is plausible."""
        import numpy as np

        what = what or ("PWM" if self.unit == "us" else "the command")
        lo, hi = self.plausible
        v = np.asarray(values, dtype=float)
        finite = v[np.isfinite(v)]
        if finite.size and (finite.min() < lo or finite.max() > hi):
            hint = ("is the column right and in microseconds? For raw counts, duty cycle or "
                    "rpm state the unit (--command-unit, or command_unit in the manifest)"
                    if self.unit == "us" else
                    "is the column right, and its unit (and full scale)?")
            of = f" of {self.describe()}" if self.unit == "counts" else ""
            raise (error or ThrustFitError)(
                source, f"{what} ranges {finite.min():g}..{finite.max():g} {self.symbol}, "
                        f"outside any plausible command ({lo:g}..{hi:g} {self.symbol}{of}); "
                        f"{hint}")


def coefficient_units(unit: str) -> tuple[str, str]:
    """Units of K_L and K_Q for commands in ``unit``: ``("N/us", "N/us^2")``."""
    s = SYMBOLS.get(unit, unit)
    return f"N/{s}", f"N/{s}^2"
