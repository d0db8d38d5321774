"""Physical parameters named by their place in a vehicle file, read and changed by name.

Identification and uncertainty name the parameters they vary as ``VEHICLE.PATH`` (the
vehicle file's ``name``, then the path inside it), e.g. ``sphere.linear_damping.K_p``,
``standard.quadratic_damping.X_uu``, ``sphere.r_b.z``, ``sphere.added_mass.K_pdot``,
``standard.thrusters.T1.yaw_deg``. The paths inside one module (``PATH``):

=================================  ========================================  ==========
path                               value                                     unit
=================================  ========================================  ==========
``mass``, ``weight``, ``buoyancy``  m, W, B (W and B do not follow m)         kg, N, N
``inertia.{xx,yy,zz,xy,xz,yz}``    I_g entries (symmetric)                   kg m^2
``added_mass.{X_udot,...,N_rdot}`` diagonal of M_A                           kg, kg m^2
``linear_damping.{X_u,...,N_r}``   diagonal of D_L                           SNAME
``quadratic_damping.{X_uu,...}``   diagonal of D_Q                           SNAME
``r_g.{x,y,z}``, ``r_b.{x,y,z}``   CG and CB in the body frame               m
``thrusters.T.K_L``, ``.K_Q``      forward thrust-curve coefficients         N/us, N/us^2
``thrusters.T.thrust_scale``       factor on the whole curve (nominal 1)     1
``thrusters.T.yaw_deg``            misalignment about body z (nominal 0)     deg
``thrusters.T.pitch_deg``          misalignment about body y (nominal 0)     deg
``thrusters.T.position.{x,y,z}``   thruster position                         m
=================================  ========================================  ==========

A misalignment turns the file's direction ``d`` into ``Rz(yaw) Ry(pitch) d`` (body frame):
for a thruster along +x, a positive yaw points it towards +y (starboard), a positive pitch
towards -z (up). ``thrust_scale``, ``yaw_deg`` and ``pitch_deg`` are changes from the file,
so their nominal values are 1, 0 and 0. Values are always applied to the *nominal*
parameters (:func:`with_values`), never accumulated.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from model.errors import ParameterError
from model.params import SNAME_LINEAR, SNAME_QUADRATIC, ModuleParams, ThrustCurve, Thruster
from model.rotation import axis_angle_matrix
from model.scenario import Scenario

AXES = ("x", "y", "z")
ADDED_MASS = ("X_udot", "Y_vdot", "Z_wdot", "K_pdot", "M_qdot", "N_rdot")
INERTIA = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}
THRUSTER_SCALARS = ("K_L", "K_Q", "thrust_scale", "yaw_deg", "pitch_deg")
RELATIVE_NOMINAL = {"thrust_scale": 1.0, "yaw_deg": 0.0, "pitch_deg": 0.0}


ROTATIONAL_AXES = ("K", "M", "N")  # SNAME names of the rotational axes (roll, pitch, yaw)
#: The unit a name's last part states (``yaw_deg``, ``time_shift_s``, ``shift_x_m``).
SUFFIX_UNITS = {"deg": "deg", "s": "s", "m": "m"}


def unit_of(path: str) -> str:
    """The unit of a parameter path (the table above; SNAME damping and added mass per
    translational or rotational axis), or of a name whose last part ends in ``_deg``,
    ``_s`` or ``_m``; "" when neither says one."""
    head, _, rest = path.partition(".")
    rotational = rest[:1] in ROTATIONAL_AXES
    if head == "mass":
        return "kg"
    if head in ("weight", "buoyancy"):
        return "N"
    if head == "inertia":
        return "kg m^2"
    if head == "added_mass":
        return "kg m^2" if rotational else "kg"
    if head == "linear_damping":
        return "N m s/rad" if rotational else "N s/m"
    if head == "quadratic_damping":
        return "N m s^2/rad^2" if rotational else "N s^2/m^2"
    if head in ("r_g", "r_b"):
        return "m"
    key = path.rsplit(".", 1)[-1]
    named = {"thrust_scale": "1", "K_L": "N/us", "K_Q": "N/us^2", "x": "m", "y": "m", "z": "m"}
    if key in named:
        return named[key]
    return SUFFIX_UNITS.get(key.rsplit("_", 1)[-1], "") if "_" in key else ""


def module_paths(params: ModuleParams) -> list[str]:
    """Every parameter path of one module, in file order."""
    out = ["mass", "weight", "buoyancy"]
    out += [f"inertia.{k}" for k in INERTIA]
    out += [f"added_mass.{k}" for k in ADDED_MASS]
    out += [f"linear_damping.{k}" for k in SNAME_LINEAR]
    out += [f"quadratic_damping.{k}" for k in SNAME_QUADRATIC]
    out += [f"r_g.{a}" for a in AXES] + [f"r_b.{a}" for a in AXES]
    for t in params.thrusters:
        out += [f"thrusters.{t.name}.{k}" for k in THRUSTER_SCALARS]
        out += [f"thrusters.{t.name}.position.{a}" for a in AXES]
    return out


def _unknown(params: ModuleParams, path: str) -> ParameterError:
    known = module_paths(params)
    section = path.split(".", 1)[0]
    near = [p for p in known if p.startswith(section + ".")] or known
    return ParameterError(f"vehicle {params.name}",
                          f"no parameter {path!r}; choose one of {', '.join(near)}")


def nominal_value(params: ModuleParams, path: str) -> float:
    """The value of ``path`` in the nominal parameters (1 or 0 for the relative ones)."""
    head, _, rest = path.partition(".")
    if head in ("mass", "weight", "buoyancy") and not rest:
        return float(getattr(params, head))
    if head == "inertia" and rest in INERTIA:
        return float(params.inertia[INERTIA[rest]])
    if head == "added_mass" and rest in ADDED_MASS:
        i = ADDED_MASS.index(rest)
        return float(params.added_mass[i, i])
    if head == "linear_damping" and rest in SNAME_LINEAR:
        return float(params.linear_damping[SNAME_LINEAR.index(rest)])
    if head == "quadratic_damping" and rest in SNAME_QUADRATIC:
        return float(params.quadratic_damping[SNAME_QUADRATIC.index(rest)])
    if head in ("r_g", "r_b") and rest in AXES:
        return float(getattr(params, head)[AXES.index(rest)])
    if head == "thrusters":
        name, _, key = rest.partition(".")
        thruster = _thruster(params, name, path)
        if key in RELATIVE_NOMINAL:
            return RELATIVE_NOMINAL[key]
        if key in ("K_L", "K_Q"):
            return float(getattr(thruster.curve, key))
        axis = key.removeprefix("position.")
        if key.startswith("position.") and axis in AXES:
            return float(thruster.position[AXES.index(axis)])
    raise _unknown(params, path)


def _thruster(params: ModuleParams, name: str, path: str) -> Thruster:
    try:
        return params.thruster(name)
    except KeyError:
        raise _unknown(params, path) from None


def _check_finite(params: ModuleParams, path: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"vehicle {params.name}", f"{path} must be finite, got {value!r}")
    return v


def _thruster_with(t: Thruster, changes: Mapping[str, float]) -> Thruster:
    curve = dataclasses.replace(t.curve, K_L=changes.get("K_L", t.curve.K_L),
                                K_Q=changes.get("K_Q", t.curve.K_Q))
    curve = curve_scaled(curve, changes.get("thrust_scale", 1.0))
    direction = t.direction
    yaw = math.radians(changes.get("yaw_deg", 0.0))
    pitch = math.radians(changes.get("pitch_deg", 0.0))
    if yaw or pitch:
        turn = axis_angle_matrix([0.0, 0.0, 1.0], yaw) @ axis_angle_matrix([0.0, 1.0, 0.0], pitch)
        direction = turn @ direction
    position = np.array(t.position, dtype=float)
    for i, a in enumerate(AXES):
        if f"position.{a}" in changes:
            position[i] = changes[f"position.{a}"]
    return Thruster(name=t.name, position=position, direction=direction, curve=curve)


def with_values(params: ModuleParams, values: Mapping[str, float]) -> ModuleParams:
    """The nominal ``params`` with the given ``{path: value}`` (module paths) set.

    Raises:
        ParameterError: an unknown path (the message lists the known ones), a value that is
            not finite, or a set that breaks an invariant (M not positive definite, ...).
    """
    if not values:
        return params
    fields: dict[str, float] = {}
    inertia = np.array(params.inertia)
    added = np.array(params.added_mass)
    arrays = {k: np.array(getattr(params, k)) for k in
              ("linear_damping", "quadratic_damping", "r_g", "r_b")}
    per_thruster: dict[str, dict[str, float]] = {}
    for path, raw in values.items():
        nominal_value(params, path)  # unknown paths fail here, with the list
        value = _check_finite(params, path, raw)
        head, _, rest = path.partition(".")
        if head in ("mass", "weight", "buoyancy"):
            fields[head] = value
        elif head == "inertia":
            i, j = INERTIA[rest]
            inertia[i, j] = inertia[j, i] = value
        elif head == "added_mass":
            i = ADDED_MASS.index(rest)
            added[i, i] = value
        elif head in ("linear_damping", "quadratic_damping"):
            names = SNAME_LINEAR if head == "linear_damping" else SNAME_QUADRATIC
            arrays[head][names.index(rest)] = value
        elif head in ("r_g", "r_b"):
            arrays[head][AXES.index(rest)] = value
        else:
            name, _, key = rest.partition(".")
            per_thruster.setdefault(name, {})[key] = value
    thrusters = tuple(_thruster_with(t, per_thruster[t.name]) if t.name in per_thruster else t
                      for t in params.thrusters)
    return ModuleParams(
        mass=float(fields.get("mass", params.mass)), inertia=inertia, added_mass=added,
        linear_damping=arrays["linear_damping"], quadratic_damping=arrays["quadratic_damping"],
        r_g=arrays["r_g"], r_b=arrays["r_b"],
        weight=float(fields.get("weight", params.weight)),
        buoyancy=float(fields.get("buoyancy", params.buoyancy)),
        thrusters=thrusters, name=params.name,
    )


def split_name(name: str) -> tuple[str, str]:
    """``"sphere.linear_damping.K_p"`` -> (``"sphere"``, ``"linear_damping.K_p"``)."""
    vehicle, sep, path = name.partition(".")
    if not sep or not vehicle or not path:
        raise ParameterError("parameters", f"{name!r} is not VEHICLE.PATH "
                             "(e.g. sphere.linear_damping.K_p)")
    return vehicle, path


def curve_scaled(curve: ThrustCurve, scale: float) -> ThrustCurve:
    """The thrust curve times ``scale`` (both branches; the same curve for 1)."""
    if scale == 1.0:
        return curve
    reverse = None if curve.reverse is None else (curve.reverse[0] * scale,
                                                  curve.reverse[1] * scale)
    return dataclasses.replace(curve, K_L=curve.K_L * scale, K_Q=curve.K_Q * scale,
                               reverse=reverse)


def scenario_with(scenario: Scenario, vehicle_values: Mapping[str, float] | None = None,
                  module_values: Mapping[str, Mapping[str, float]] | None = None) -> Scenario:
    """The scenario with parameters set by name, from its nominal modules.

    Args:
        vehicle_values: ``{"VEHICLE.PATH": value}``, set in every module of that vehicle
            (the vehicle file's ``name``): shared by all modules of one type.
        module_values: ``{MODULE: {PATH: value}}``, set in one module only (one piece of
            hardware); where both set one path, the module's value is the one used.
    """
    by_vehicle: dict[str, dict[str, float]] = {}
    for name, value in (vehicle_values or {}).items():
        vehicle, path = split_name(name)
        by_vehicle.setdefault(vehicle, {})[path] = value
    vehicles = sorted({p.name for p in scenario.modules.values()})
    for vehicle in by_vehicle:
        if vehicle not in vehicles:
            raise ParameterError(scenario.source, f"no module of vehicle {vehicle!r}; the "
                                 f"scenario's vehicles are {', '.join(vehicles)}")
    for module in module_values or {}:
        if module not in scenario.modules:
            raise ParameterError(scenario.source, f"no module {module!r}; the scenario's "
                                 f"modules are {', '.join(scenario.modules)}")
    modules = {}
    for name, params in scenario.modules.items():
        values = {**by_vehicle.get(params.name, {}), **(module_values or {}).get(name, {})}
        modules[name] = with_values(params, values)
    return dataclasses.replace(scenario, modules=modules)
