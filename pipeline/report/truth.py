"""A generated campaign's truth beside its identified estimates, for the identification page.

The manifest's top-level ``truth`` names the file (``pipeline.synth`` writes truth.toml
beside a generated campaign's manifest). Only this page reads it: the identification never
sees it, and nothing here goes back into identification.json.

Identify's parameter names (docs/identify.md) map onto truth.toml's structure
(``pipeline/synth/truth.py``, which changes the model's modules in three ways only:
damping, the rod's trim buoyancy and the thrusters):

- ``VEHICLE.linear_damping.X_u`` ... ``N_r``: the vehicle file's value times
  ``vehicles.VEHICLE.linear_damping_factor[i]`` (SNAME order u v w p q r); the quadratic
  terms likewise with ``quadratic_damping_factor``;
- ``VEHICLE.buoyancy``: the file's value plus ``rod.extra_buoyancy_per_module_n``;
- ``VEHICLE.thrusters.T.K_L`` / ``K_Q``: ``vehicles.VEHICLE.thrust_curve.K_L`` / ``K_Q``
  (forward coefficients);
- ``VEHICLE.mass``, ``weight``, ``inertia.*``, ``added_mass.*``, ``r_g.*``, ``r_b.*``,
  ``thrusters.T.position.*``: the truth leaves them at the file's value;
- ``runs.RUN.MODULE.T.yaw_deg`` / ``pitch_deg`` (also ``MODULE.thrusters.T.*``):
  ``runs.RUN.thruster_misalignment_deg."MODULE.T"``'s ``yaw`` / ``pitch``, both
  ``Rz(yaw) Ry(pitch)`` of the file's direction (model/parameters.py, synth/truth.py);
- ``runs.RUN.MODULE.PATH``, another module path: as the vehicle's, the module's vehicle
  from ``runs.RUN.vehicles``.

No truth (a dash): a run's alignment and initial-attitude parameters (corrections to what
the comparison took from the held segment, which the truth does not state), a thrust scale
(a factor on the fitted curve), a vehicle-wide misalignment (the truth's differs per
module and run), and every name the truth file does not cover.
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from model.params import SNAME_LINEAR, SNAME_QUADRATIC
from pipeline.core.errors import ManifestError

#: Module paths the truth leaves at the vehicle file's value (by their first part).
UNCHANGED = ("mass", "weight", "inertia", "added_mass", "r_g", "r_b")


class _Truth:
    """The parsed truth document; a part of the wrong shape is an error naming its key."""

    def __init__(self, path: Path, doc: Mapping[str, Any]) -> None:
        self.path, self.doc = path, doc

    def table(self, *keys: str) -> Mapping[str, Any]:
        """The table at ``keys`` ({} where absent)."""
        t: Any = self.doc
        for i, k in enumerate(keys):
            t = t.get(k, {})
            if not isinstance(t, Mapping):
                where = ".".join(f'"{x}"' if "." in x else x for x in keys[:i + 1])
                raise ManifestError(self.path, f"{where}: expected a table, got {t!r}")
        result: Mapping[str, Any] = t
        return result

    def number(self, where: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ManifestError(self.path, f"{where}: expected a number, got {value!r}")
        return float(value)


def read_truth(path: Path) -> dict[str, Any]:
    """The truth document; a file that is not TOML is an error naming it."""
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ManifestError(path, f"not a readable TOML file ({err})") from None


def _factor(truth: _Truth, vehicle: str, table: str, names: Sequence[str],
            key: str) -> float | None:
    """The truth / model factor of one damping term, None when the truth has no entry."""
    entry = truth.table("vehicles", vehicle)
    if table not in entry or key not in names:
        return None
    factors = entry[table]
    where = f"vehicles.{vehicle}.{table}"
    if not isinstance(factors, list) or len(factors) != len(names):
        raise ManifestError(truth.path, f"{where}: expected {len(names)} numbers "
                                        f"({' '.join(names)}), got {factors!r}")
    return truth.number(where, factors[names.index(key)])


def _module_truth(truth: _Truth, vehicle: str, module_path: str, nominal: float
                  ) -> float | None:
    """The true value of a module path of ``vehicle`` (``nominal``: the vehicle file's
    value), or None where the truth file does not say it."""
    if vehicle not in truth.table("vehicles"):
        return None
    head, _, rest = module_path.partition(".")
    if head == "linear_damping":
        f = _factor(truth, vehicle, "linear_damping_factor", SNAME_LINEAR, rest)
        return None if f is None else nominal * f
    if head == "quadratic_damping":
        f = _factor(truth, vehicle, "quadratic_damping_factor", SNAME_QUADRATIC, rest)
        return None if f is None else nominal * f
    if head == "buoyancy" and not rest:
        extra = truth.table("rod").get("extra_buoyancy_per_module_n")
        return None if extra is None else nominal + truth.number(
            "rod.extra_buoyancy_per_module_n", extra)
    if head in UNCHANGED:
        return nominal
    if head == "thrusters":
        _, _, key = rest.partition(".")
        if key.startswith("position."):
            return nominal
        curve = truth.table("vehicles", vehicle, "thrust_curve")
        if key in ("K_L", "K_Q") and key in curve:
            return truth.number(f"vehicles.{vehicle}.thrust_curve.{key}", curve[key])
    return None


def _run_truth(truth: _Truth, name: str, nominal: float) -> float | None:
    """The true value of ``runs.RUN.MODULE.PATH``, None where the truth does not say it."""
    runs = truth.table("runs")
    rest = name.removeprefix("runs.")
    run = max((r for r in runs if rest.startswith(r + ".")), key=len, default=None)
    if run is None:
        return None
    module, _, mpath = rest[len(run) + 1:].partition(".")
    if module in ("alignment", "initial"):
        return None
    mpath = mpath.removeprefix("thrusters.")
    thruster, _, key = mpath.partition(".")
    if key in ("yaw_deg", "pitch_deg"):
        pair = f"{module}.{thruster}"
        entry = truth.table("runs", run, "thruster_misalignment_deg", pair)
        angle = key.removesuffix("_deg")
        if angle not in entry:
            return None
        return truth.number(f'runs.{run}.thruster_misalignment_deg."{pair}".{angle}',
                            entry[angle])
    vehicle = truth.table("runs", run, "vehicles").get(module)
    if not isinstance(vehicle, str):
        return None
    full = mpath if mpath.partition(".")[0] in (
        *UNCHANGED, "linear_damping", "quadratic_damping", "buoyancy") else f"thrusters.{mpath}"
    return _module_truth(truth, vehicle, full, nominal)


def truth_value(path: Path, doc: Mapping[str, Any], name: str, nominal: float
                ) -> float | None:
    """The true value of identify's parameter ``name`` in the truth document ``doc`` (read
    from ``path``; ``nominal``: the vehicle file's value), or None (module docstring: the
    mapping)."""
    truth = _Truth(path, doc)
    if name.startswith("runs."):
        return _run_truth(truth, name, nominal)
    vehicle, _, module_path = name.partition(".")
    if module_path.startswith("thrusters.") and module_path.endswith(
            (".yaw_deg", ".pitch_deg", ".thrust_scale")):
        return None
    return _module_truth(truth, vehicle, module_path, nominal)


@dataclass(frozen=True)
class TruthComparison:
    """One estimate against its truth.

    Attributes:
        truth: the true value (the parameter's unit).
        z: (estimate - truth) / sd, None for a held parameter.
        holds: whether the 95 % interval holds the truth, None for a held parameter.
    """

    truth: float
    z: float | None
    holds: bool | None


def compare_to_truth(parameters: Sequence[Mapping[str, Any]], truth: Mapping[str, Any],
                     path: Path) -> dict[str, TruthComparison]:
    """Parameter name -> its comparison, for the identification document's parameters
    that have a truth (``truth``: the document read from ``path``)."""
    out = {}
    for p in parameters:
        value = truth_value(path, truth, p["name"], float(p["nominal"]))
        if value is None or not math.isfinite(value):
            continue
        sd, ci = p.get("sd"), p.get("ci95")
        z = (p["estimate"] - value) / sd if sd else None
        holds = bool(ci[0] <= value <= ci[1]) if ci else None
        out[p["name"]] = TruthComparison(value, z, holds)
    return out


def _shown(path: Path) -> Path:
    """``path`` relative to the working folder when it lies below it (as errors name files)."""
    rel = Path(os.path.relpath(path))
    return path if rel.parts[:1] == ("..",) else rel


def campaign_truth(truth_file: Path, manifest: Path, parameters: Sequence[Mapping[str, Any]]
                   ) -> dict[str, TruthComparison]:
    """The comparisons of the identification's ``parameters`` with the truth file the
    manifest's ``truth`` names; a missing or malformed file is one error naming the file
    and the key."""
    shown = _shown(truth_file)
    named = f"named by truth in {_shown(manifest)}"
    if not truth_file.is_file():
        raise ManifestError(shown, f"file not found ({named})")
    try:
        return compare_to_truth(parameters, read_truth(truth_file), shown)
    except ManifestError as err:
        raise err.at(shown, f"{err.message} ({named})") from None


def truth_summary(comparisons: Mapping[str, TruthComparison]) -> str:
    """One line: how many fitted parameters with a truth have it inside their 95 %
    interval, and the largest |z|."""
    fitted = [c for c in comparisons.values() if c.holds is not None]
    if not fitted:
        return (f"{len(comparisons)} parameters have a truth; none of them was fitted "
                "(held parameters have no interval).")
    inside = sum(bool(c.holds) for c in fitted)  # holds is set on each of them
    z = [abs(c.z) for c in fitted if c.z is not None]
    worst = f"; largest |z| {max(z):.3g}" if z else ""
    return (f"{inside} of {len(fitted)} fitted parameters with a truth inside their 95 % "
            f"interval (honest intervals on a model without unmodelled effects hold about "
            f"95 %; z = (identified - truth) / sd{worst}).")
