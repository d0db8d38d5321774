"""Is a fitted thrust curve plausible for what was measured? Warnings, never errors.

A force read in the wrong unit fits as well as the right one (grams read as newtons give a
curve 102 times too high with the same R²), so the fit is checked against two scales that
do not depend on the unit the user declared:

- **the vehicle's weight** (when a vehicle with a mass is attached): a peak fitted thrust
  of the one thruster on the stand above :data:`MAX_THRUST_TO_WEIGHT` times the whole
  vehicle's weight in air, m g, is beyond what any vehicle carries. The weight in air, not
  in water: an underwater module is trimmed near neutral buoyancy, so its weight in water is
  near zero and bounds nothing;
- **the noise** (for a load-cell log): a peak fitted thrust below
  :data:`MIN_PEAK_TO_NOISE` times the sample noise (the median over the plateaus of the
  standard deviation of the force the plateaus were taken from) is a curve drawn through
  noise: no thrust reached the cell, or the wrong column was read.

The peak is the largest |f(n)| of the fitted curve (both branches when fitted) over the
commands it was fitted on (``pwm_range``); the fitted offset is not part of it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.core.forceunits import G0
from pipeline.thrust.document import curve_from_document

#: one thruster's peak fitted thrust / its whole vehicle's weight (m g, in air) above which
#: a curve is implausible. The most agile vehicles, racing quadrotors, lift about 10 times
#: their weight with all four thrusters together (2 to 4 each); a flying vehicle's single
#: thruster carries 1 to 3, an underwater module's well below 1 (demo: 0.12). 10 for one
#: thruster is beyond all of them by a factor of 2.5 or more, and a force unit wrong by
#: 102 (grams read as newtons) or 1000 (millinewtons) lands far above it on any of them
MAX_THRUST_TO_WEIGHT = 10.0
#: peak fitted thrust / the plateaus' sample noise (sd, N) below which a curve is noise: 3
#: sd is where a level shift starts to stand out of white noise sample by sample
MIN_PEAK_TO_NOISE = 3.0
GRID_POINTS = 201  #: commands at which the curve is evaluated for its peak


@dataclass(frozen=True)
class Plausibility:
    """The fit's peak against the vehicle's weight and the noise, with the warnings.

    Attributes:
        peak_n: largest |fitted thrust| over the fitted commands, N.
        weight_n: the vehicle's weight in air, m g, N (None: no vehicle mass).
        noise_n: the plateaus' median sample sd, N (None: no plateaus with an sd).
        warnings: one sentence per rule broken.
    """

    peak_n: float
    weight_n: float | None
    noise_n: float | None
    warnings: tuple[str, ...]

    def as_dict(self) -> dict[str, Any]:
        """The document's ``plausibility`` block, with the rules' thresholds."""
        return {"peak_n": self.peak_n, "weight_n": self.weight_n, "noise_n": self.noise_n,
                "max_thrust_to_weight": MAX_THRUST_TO_WEIGHT,
                "min_peak_to_noise": MIN_PEAK_TO_NOISE, "warnings": list(self.warnings)}


def peak_thrust_n(doc: Mapping[str, Any]) -> float:
    """Largest |f(n)| of a thrust-fit document's curve over its fitted commands, N."""
    lo, hi = (float(v) for v in doc["pwm_range"])
    grid = np.linspace(lo, hi, GRID_POINTS)
    return float(np.max(np.abs(curve_from_document(doc, grid))))


def plateau_noise_n(doc: Mapping[str, Any]) -> float | None:
    """Median sample sd of the document's plateaus, N, or None (a table of points)."""
    sds = [float(p["std"]) for p in doc.get("plateaus") or ()
           if isinstance(p.get("std"), (int, float)) and p["std"] > 0]
    return float(np.median(sds)) if sds else None


def plausibility(doc: Mapping[str, Any], vehicle_mass_kg: float | None) -> Plausibility:
    """Check a thrust-fit document (:func:`pipeline.thrust.document.fit_document`) against
    its vehicle's weight (``vehicle_mass_kg``, None when no vehicle or no mass) and its
    noise; see the module docstring."""
    peak = peak_thrust_n(doc)
    weight = vehicle_mass_kg * G0 if vehicle_mass_kg else None
    noise = plateau_noise_n(doc)
    unit = ((doc.get("columns") or {}).get("force_unit") or
            (doc.get("loadcell") or {}).get("units"))
    read = f"; the force was read in {unit}" if isinstance(unit, str) else ""
    warnings = []
    if weight is not None and peak > MAX_THRUST_TO_WEIGHT * weight:
        warnings.append(
            f"implausible: the fitted thrust peaks at {peak:.4g} N, {peak / weight:.3g} times "
            f"the vehicle's weight ({weight:.4g} N = {vehicle_mass_kg:g} kg x g), beyond "
            f"the {MAX_THRUST_TO_WEIGHT:g} times of any vehicle{read}: check the force "
            f"unit (grams read as newtons are 102 times too high)")
    if noise is not None and peak < MIN_PEAK_TO_NOISE * noise:
        warnings.append(
            f"implausible: the fitted thrust peaks at {peak:.3g} N, {peak / noise:.2g} times "
            f"the plateaus' sample noise ({noise:.3g} N sd), below the "
            f"{MIN_PEAK_TO_NOISE:g} times that stand out of it{read}: the curve is drawn "
            f"through noise; check that the thruster ran and the force column and unit")
    return Plausibility(peak, weight, noise, tuple(warnings))
