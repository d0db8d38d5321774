"""Scenario and module parameter files (TOML, docs/formats.md): parsing and validation.

Unknown keys are errors; so are missing parameters. Module parameter sets can live in their
own files (``params = "vehicles/standard.toml"``, relative to the scenario) and be shared;
inline keys override them. Every error names the file and the key and says what to do.
"""

from __future__ import annotations

import dataclasses
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from model.errors import ModelError, ScenarioError
from model.inputs import InputSignal
from model.joints import Joint
from model.params import (
    G_STANDARD,
    SNAME_LINEAR,
    SNAME_QUADRATIC,
    ModuleParams,
    ThrustCurve,
    Thruster,
)
from model.rotation import quat_from_rpy

MODULE_KEYS = {
    "name", "description", "mass", "inertia", "added_mass", "r_g", "r_b", "weight",
    "buoyancy", "linear_damping", "quadratic_damping", "thrusters",
}
MODULE_REQUIRED = ("mass", "inertia", "added_mass", "r_g", "r_b", "linear_damping",
                   "quadratic_damping")
THRUSTER_KEYS = {"name", "position", "direction", "K_L", "K_Q", "neutral", "deadband",
                 "deadband_form", "fit", "thrust_scale"}
SCENARIO_KEYS = {"description", "duration", "rate", "current", "modules", "joints", "initial",
                 "inputs", "solver", "connectors"}
JOINT_KEYS = {"name", "a", "b", "r_a", "r_b", "rpy_rel_deg", "q_rel"}
INITIAL_KEYS = {"position", "rpy_deg", "quaternion", "velocity"}
INPUT_KEYS = {"kind", "steps", "t", "value", "interpolation"}
SOLVER_KEYS = {"method", "rtol", "atol", "baumgarte", "path", "max_step"}
SOLVER_PATHS = ("fast", "banded", "reference")
SOLVER_METHODS = ("LSODA", "DOP853", "RK45", "RK23")
SolverMethod = Literal["LSODA", "DOP853", "RK45", "RK23"]


@dataclass(frozen=True)
class SolverSettings:
    """Integration settings (scenario table ``[solver]``, all optional).

    Attributes:
        method: ``"LSODA"`` (scipy.integrate.odeint, the default: fastest at these
            tolerances) or a scipy.integrate.solve_ivp method (DOP853, RK45, RK23).
        rtol, atol: integration tolerances.
        baumgarte: alpha (1/s) of the critically damped Baumgarte stabilisation
            c_ddot + 2 alpha c_dot + alpha^2 c = 0 of every joint; 0 switches it off.
        path: ``"fast"`` (the compiled kernel, model.kernels), ``"banded"`` (the same
            algorithm in numpy/scipy, model.solver.BandedSolver) or ``"reference"`` (the
            dense eq. 16 with the pseudo-inverse, model.solver.ReferenceSolver).
        max_step: largest integration step, s (inf: no limit).
    """

    method: SolverMethod = "LSODA"
    rtol: float = 1e-10
    atol: float = 1e-12
    baumgarte: float = 0.5
    path: str = "fast"
    max_step: float = math.inf

    def __post_init__(self) -> None:
        if self.method not in SOLVER_METHODS:
            raise ScenarioError("solver",
                                f"method must be one of {SOLVER_METHODS}, got {self.method!r}")
        if self.path not in SOLVER_PATHS:
            raise ScenarioError("solver", f"path must be one of {SOLVER_PATHS}, got {self.path!r}")
        for key in ("rtol", "atol", "max_step"):
            v = getattr(self, key)
            if not v > 0:
                raise ScenarioError("solver", f"{key} must be > 0, got {v}")
        if not (math.isfinite(self.baumgarte) and self.baumgarte >= 0):
            raise ScenarioError("solver", f"baumgarte must be >= 0 1/s, got {self.baumgarte}")


@dataclass(frozen=True, eq=False)
class InitialState:
    """Initial state of one module: position (m, NED), unit quaternion [w, x, y, z]
    (body->NED, normalised; zero is an error) and body velocity nu (6,)."""

    position: NDArray[np.float64]
    quaternion: NDArray[np.float64]
    velocity: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))

    def __post_init__(self) -> None:
        p = np.array(self.position, dtype=float)
        q = np.array(self.quaternion, dtype=float)
        v = np.array(self.velocity, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ScenarioError("initial", f"position must be a finite 3-vector, got {p.tolist()}")
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise ScenarioError("initial", f"quaternion must be [w, x, y, z], got {q.tolist()}")
        if np.linalg.norm(q) < 1e-9:
            raise ScenarioError("initial",
                "quaternion is zero; give a unit quaternion [w, x, y, z]")
        if v.shape != (6,) or not np.all(np.isfinite(v)):
            raise ScenarioError("initial", f"velocity must be a finite 6-vector, got {v.tolist()}")
        for name, arr in (("position", p), ("quaternion", q / np.linalg.norm(q)), ("velocity", v)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


@dataclass(frozen=True, eq=False)
class Scenario:
    """A simulation: modules, rigid joints, initial states, thruster inputs and settings.

    Attributes:
        modules: module name -> parameters (the order is the table's column order).
        joints: the rigid joints.
        initial: initial states; modules not given are placed by the joints.
        inputs: ``"MODULE.THRUSTER"`` -> input signal (thrusters not given produce nothing).
        duration: s (> 0). rate: output rate, Hz (> 0).
        current: constant irrotational current, m/s, NED (Assumption 1).
        solver: integration settings.
        source: the file it came from (for error messages).
        connectors: connector name -> its derived body (model.connectors.ConnectorBody);
            each is also one of ``modules`` (no thrusters) with its two ``joints``.
    """

    modules: Mapping[str, ModuleParams]
    joints: tuple[Joint, ...]
    initial: Mapping[str, InitialState]
    inputs: Mapping[str, InputSignal] = field(default_factory=dict)
    duration: float = 60.0
    rate: float = 50.0
    current: tuple[float, float, float] = (0.0, 0.0, 0.0)
    solver: SolverSettings = field(default_factory=SolverSettings)
    source: str = "<scenario>"
    connectors: Mapping[str, Any] = field(default_factory=dict)

    def __reduce__(self) -> tuple[Any, tuple[dict[str, Any]]]:
        """Picklable for worker processes: the read-only mapping proxies go as dicts."""
        state = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return (_scenario_of, ({k: dict(v) if isinstance(v, MappingProxyType) else v
                                for k, v in state.items()},))

    def __post_init__(self) -> None:
        src = self.source
        object.__setattr__(self, "connectors", MappingProxyType(dict(self.connectors)))
        object.__setattr__(self, "modules", MappingProxyType(dict(self.modules)))
        object.__setattr__(self, "initial", MappingProxyType(dict(self.initial)))
        object.__setattr__(self, "inputs", MappingProxyType(dict(self.inputs)))
        object.__setattr__(self, "joints", tuple(self.joints))
        object.__setattr__(self, "current", tuple(float(c) for c in self.current))
        if not self.modules:
            raise ScenarioError(src, "no modules; add a [modules.NAME] table")
        if not (math.isfinite(self.duration) and self.duration > 0):
            raise ScenarioError(src, f"duration must be > 0 s, got {self.duration}")
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ScenarioError(src, f"rate must be > 0 Hz, got {self.rate}")
        if len(self.current) != 3 or not all(math.isfinite(c) for c in self.current):
            raise ScenarioError(src,
                f"current.velocity must be a finite 3-vector, got {self.current}")
        names = [j.name for j in self.joints]
        if len(set(names)) != len(names):
            raise ScenarioError(src, f"joint names must be unique, got {names}")
        for j in self.joints:
            for end in (j.a, j.b):
                if end not in self.modules:
                    raise ScenarioError(
                        src, f"joint {j.name!r} names module {end!r}, which is not defined; "
                        f"define [modules.{end}] or use one of {sorted(self.modules)}"
                    )
        for name in self.initial:
            if name not in self.modules:
                raise ScenarioError(src, f"[initial.{name}] names an undefined module; "
                                    f"use one of {sorted(self.modules)}")
        for key in self.inputs:
            mod, _, thr = key.partition(".")
            if mod not in self.modules or thr not in [t.name for t in self.modules[mod].thrusters]:
                known = [f"{m}.{t.name}" for m, p in self.modules.items() for t in p.thrusters]
                raise ScenarioError(src, f"input {key!r} names no thruster; use one of {known}")
        if not self.initial:
            raise ScenarioError(src, "no initial state; add [initial.NAME] for at least one module")


# --------------------------------------------------------------------------- parsing helpers


def _scenario_of(state: dict[str, Any]) -> Scenario:
    """A scenario from its pickled state (:meth:`Scenario.__reduce__`)."""
    return Scenario(**state)


def _read_toml(path: Path) -> dict[str, Any]:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError as err:
        raise ScenarioError(path, "file not found; check the path") from err
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(path, f"not valid TOML ({err})") from err


def _check_keys(path: Path, where: str, table: Any, allowed: set[str],
                required: tuple[str, ...] = ()) -> Mapping[str, Any]:
    if not isinstance(table, Mapping):
        raise ScenarioError(path, f"{where} must be a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(path,
            f"unknown key(s) {unknown} in {where}; allowed: {sorted(allowed)}")
    missing = [k for k in required if k not in table]
    if missing:
        # the table is there; what it lacks is named, with what it takes
        raise ScenarioError(path, f"missing key {', '.join(map(repr, missing))} in {where} "
                                  f"(the table is there without it; its keys: "
                                  f"{', '.join(sorted(allowed))}; see docs/formats.md)")
    return table


def _vector(path: Path, where: str, value: Any, n: int) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ScenarioError(path, f"{where} must be {n} numbers, got {value!r}") from err
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ScenarioError(path, f"{where} must be {n} finite numbers, got {value!r}")
    return arr


def _number(path: Path, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(path, f"{where} must be a finite number, got {value!r}")
    return float(value)


def _matrix(path: Path, where: str, value: Any, n: int) -> NDArray[np.float64]:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ScenarioError(path,
            f"{where} must be {n} numbers or {n}x{n} nested, got {value!r}") from err
    if arr.shape == (n,):
        arr = np.diag(arr)
    if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
        raise ScenarioError(path, f"{where} must be {n} numbers or {n}x{n} nested, got {value!r}")
    return arr


def _sname(path: Path, where: str, table: Any, names: tuple[str, ...]) -> NDArray[np.float64]:
    _check_keys(path, where, table, set(names), names)
    return np.array([_number(path, f"{where}.{k}", table[k]) for k in names])


def _thruster(path: Path, where: str, t: Any) -> Thruster:
    _check_keys(path, where, t, THRUSTER_KEYS, ("name", "position", "direction"))
    if "fit" in t:
        if "K_L" in t or "K_Q" in t:
            raise ScenarioError(path, f"{where}: give either fit or K_L/K_Q, not both")
        fit_path = path.parent / str(t["fit"])
        try:
            doc = json.loads(fit_path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as err:
            raise ScenarioError(fit_path, f"cannot read the thrust fit of {where} ({err})") from err
        try:
            curve = ThrustCurve.from_fit(doc)
        except ModelError as err:
            raise ScenarioError(fit_path, err.message) from err
    else:
        _check_keys(path, where, t, THRUSTER_KEYS, ("K_L", "K_Q"))
        curve = ThrustCurve(
            K_L=_number(path, f"{where}.K_L", t["K_L"]),
            K_Q=_number(path, f"{where}.K_Q", t["K_Q"]),
            neutral=_number(path, f"{where}.neutral", t.get("neutral", 1500.0)),
            deadband=_number(path, f"{where}.deadband", t.get("deadband", 0.0)),
            deadband_form=str(t.get("deadband_form", "zeroed")),
        )
    if "thrust_scale" in t:  # a factor on the whole curve (identified), nominal 1
        scale = _number(path, f"{where}.thrust_scale", t["thrust_scale"])
        if not scale > 0:
            raise ScenarioError(path, f"{where}.thrust_scale must be positive, got {scale:g}")
        reverse = None if curve.reverse is None else (curve.reverse[0] * scale,
                                                      curve.reverse[1] * scale)
        curve = dataclasses.replace(curve, K_L=curve.K_L * scale, K_Q=curve.K_Q * scale,
                                    reverse=reverse)
    return Thruster(
        name=str(t["name"]),
        position=_vector(path, f"{where}.position", t["position"], 3),
        direction=_vector(path, f"{where}.direction", t["direction"], 3),
        curve=curve,
    )


def module_from_mapping(doc: Mapping[str, Any], path: str | Path = "<module>",
                        where: str = "module") -> ModuleParams:
    """Build ModuleParams from a parsed module table (format: docs/formats.md)."""
    path = Path(path)
    _check_keys(path, where, doc, MODULE_KEYS, MODULE_REQUIRED)
    mass = _number(path, f"{where}.mass", doc["mass"])
    weight = _number(path, f"{where}.weight", doc.get("weight", mass * G_STANDARD))
    thrusters = doc.get("thrusters", [])
    if not isinstance(thrusters, list):
        raise ScenarioError(path, f"{where}.thrusters must be an array of tables [[thrusters]]")
    try:
        return ModuleParams(
            name=str(doc.get("name", path.stem)),
            mass=mass,
            inertia=_matrix(path, f"{where}.inertia", doc["inertia"], 3),
            added_mass=_matrix(path, f"{where}.added_mass", doc["added_mass"], 6),
            linear_damping=_sname(path, f"{where}.linear_damping", doc["linear_damping"],
                                  SNAME_LINEAR),
            quadratic_damping=_sname(path, f"{where}.quadratic_damping",
                                     doc["quadratic_damping"], SNAME_QUADRATIC),
            r_g=_vector(path, f"{where}.r_g", doc["r_g"], 3),
            r_b=_vector(path, f"{where}.r_b", doc["r_b"], 3),
            weight=weight,
            buoyancy=_number(path, f"{where}.buoyancy", doc.get("buoyancy", weight)),
            thrusters=tuple(
                _thruster(path, f"{where}.thrusters[{i}]", t) for i, t in enumerate(thrusters)
            ),
        )
    except ScenarioError:
        raise
    except ModelError as err:
        raise ScenarioError(path, f"{where}: {err.message}") from err


def load_module(path: str | Path) -> ModuleParams:
    """Read a module parameter file (docs/formats.md, "Module parameter file")."""
    p = Path(path)
    return module_from_mapping(_read_toml(p), p, "module")


def _attitude(path: Path, where: str, table: Mapping[str, Any], rpy_key: str,
              quat_key: str, required: bool = True) -> NDArray[np.float64]:
    if rpy_key in table and quat_key in table:
        raise ScenarioError(path, f"{where}: give {rpy_key} or {quat_key}, not both")
    if rpy_key in table:
        rpy = np.radians(_vector(path, f"{where}.{rpy_key}", table[rpy_key], 3))
        return quat_from_rpy(*rpy)
    if quat_key in table:
        q = _vector(path, f"{where}.{quat_key}", table[quat_key], 4)
        if np.linalg.norm(q) < 1e-9:
            raise ScenarioError(path, f"{where}.{quat_key} is the zero quaternion; "
                                "give a unit quaternion [w, x, y, z]")
        return q / np.linalg.norm(q)
    if required:
        raise ScenarioError(path, f"{where}: missing attitude; give {rpy_key} or {quat_key}")
    return np.array([1.0, 0.0, 0.0, 0.0])


def _input(path: Path, where: str, table: Any) -> InputSignal:
    _check_keys(path, where, table, INPUT_KEYS, ("kind",))
    kind = table["kind"]
    try:
        if "steps" in table:
            if "t" in table or "value" in table:
                raise ScenarioError(path, f"{where}: give steps or t/value, not both")
            steps = table["steps"]
            if (not isinstance(steps, list) or not steps
                    or not all(isinstance(s, list) and len(s) == 2 for s in steps)):
                raise ScenarioError(path, f"{where}.steps must be [[t, value], ...]")
            if "interpolation" in table and table["interpolation"] != "previous":
                raise ScenarioError(path, f"{where}: steps are piecewise constant; "
                                    "drop interpolation or use t/value")
            sig = InputSignal.steps(kind, [(float(a), float(b)) for a, b in steps])
        elif "t" in table and "value" in table:
            sig = InputSignal(kind, table["t"], table["value"],
                              table.get("interpolation", "previous"))
        else:
            raise ScenarioError(path, f"{where}: give steps = [[t, value], ...] or t and value")
    except ScenarioError:
        raise
    except (ModelError, TypeError, ValueError) as err:
        msg = err.message if isinstance(err, ModelError) else str(err)
        raise ScenarioError(path, f"{where}: {msg}") from err
    return sig


def load_scenario(path: str | Path) -> Scenario:
    """Read a scenario file (docs/formats.md, "Scenario file") and its module files."""
    p = Path(path)
    doc = _read_toml(p)
    _check_keys(p, "the scenario", doc, SCENARIO_KEYS, ("duration", "rate", "modules"))
    duration = _number(p, "duration", doc["duration"])
    rate = _number(p, "rate", doc["rate"])
    if duration <= 0:
        raise ScenarioError(p, f"duration must be > 0 s, got {duration}")
    if rate <= 0:
        raise ScenarioError(p, f"rate must be > 0 Hz, got {rate}")
    current = (0.0, 0.0, 0.0)
    if "current" in doc:
        cur = _check_keys(p, "[current]", doc["current"], {"velocity"}, ("velocity",))
        current = tuple(_vector(p, "current.velocity", cur["velocity"], 3).tolist())

    modules_doc = _check_keys(p, "[modules]", doc["modules"], set(doc["modules"]))
    modules: dict[str, ModuleParams] = {}
    for name, table in modules_doc.items():
        where = f"[modules.{name}]"
        _check_keys(p, where, table, MODULE_KEYS | {"params"})
        merged: dict[str, Any] = {}
        src = p
        if "params" in table:
            src = p.parent / str(table["params"])
            if not src.is_file():  # name the key and the scenario that point at it
                raise ScenarioError(src, f"file not found (named by modules.{name}.params "
                                         f"in {p}); check the path")
            base = _read_toml(src)
            _check_keys(src, "module", base, MODULE_KEYS)
            merged.update(base)
        merged.update({k: v for k, v in table.items() if k != "params"})
        merged.setdefault("name", src.stem if src != p else name)
        try:
            modules[name] = module_from_mapping(merged, src, where if src == p else "module")
        except ScenarioError as err:
            if src != p and any(k in table for k in MODULE_KEYS):
                raise ScenarioError(p, f"{where} (with {src.name}): {err.message}") from err
            raise

    joints = []
    raw_joints = doc.get("joints", [])
    if not isinstance(raw_joints, list):
        raise ScenarioError(p, "joints must be an array of tables [[joints]]")
    for i, jt in enumerate(raw_joints):
        where = f"[[joints]] #{i + 1}"
        _check_keys(p, where, jt, JOINT_KEYS, ("a", "b", "r_a", "r_b"))
        name = str(jt.get("name", f"{jt['a']}-{jt['b']}"))
        try:
            joints.append(Joint(
                name=name, a=str(jt["a"]), b=str(jt["b"]),
                r_a=_vector(p, f"{where}.r_a", jt["r_a"], 3),
                r_b=_vector(p, f"{where}.r_b", jt["r_b"], 3),
                q_rel=_attitude(p, where, jt, "rpy_rel_deg", "q_rel"),
            ))
        except ScenarioError:
            raise
        except ModelError as err:
            raise ScenarioError(p, f"{where}: {err.message}") from err

    connectors: dict[str, Any] = {}
    if "connectors" in doc:
        # model.connectors builds on this module's parsers, hence imported here
        from model.connectors import connectors_from_mapping

        connectors = connectors_from_mapping(doc["connectors"], modules, joints, p)
        for name, body in connectors.items():
            modules[name] = body.module
            joints += [body.joint_a, body.joint_b]

    initial = {}
    raw_initial = _check_keys(p, "[initial]", doc.get("initial", {}), set(doc.get("initial", {})))
    for name, table in raw_initial.items():
        where = f"[initial.{name}]"
        _check_keys(p, where, table, INITIAL_KEYS, ("position",))
        velocity = _vector(p, f"{where}.velocity", table.get("velocity", [0.0] * 6), 6)
        initial[name] = InitialState(
            position=_vector(p, f"{where}.position", table["position"], 3),
            quaternion=_attitude(p, where, table, "rpy_deg", "quaternion"),
            velocity=velocity,
        )

    inputs = {}
    raw_inputs = _check_keys(p, "[inputs]", doc.get("inputs", {}), set(doc.get("inputs", {})))
    for key, table in raw_inputs.items():
        inputs[key] = _input(p, f'[inputs."{key}"]', table)

    solver = SolverSettings()
    if "solver" in doc:
        st = _check_keys(p, "[solver]", doc["solver"], SOLVER_KEYS)
        try:
            solver = SolverSettings(**dict(st))
        except (ModelError, TypeError) as err:
            msg = err.message if isinstance(err, ModelError) else str(err)
            raise ScenarioError(p, f"[solver]: {msg}") from err

    try:
        return Scenario(modules=modules, joints=tuple(joints), initial=initial, inputs=inputs,
                        duration=duration, rate=rate, current=current, solver=solver,
                        source=str(p), connectors=connectors)
    except ModelError as err:
        raise ScenarioError(p, err.message) from err
