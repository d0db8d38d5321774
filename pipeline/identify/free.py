"""Free parameters resolved against the campaign's models: start values, bounds, priors, units,
and which runs each one moves.

A vehicle parameter (``VEHICLE.PATH``) is set in every module of that vehicle in every run;
a run parameter (``runs.RUN.MODULE.PATH``) in one module of one run, on top of the vehicle's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from model.errors import ModelError
from model.parameters import nominal_value, unit_of
from model.params import ModuleParams
from pipeline.core.settings_identify import IdentifySettings, ParameterSpec
from pipeline.core.stages import HYDROSTATIC

AXIS_OF_ANGLE = {"roll": ("K_p", "K_pp", "xx"), "pitch": ("M_q", "M_qq", "yy"),
                 "yaw": ("N_r", "N_rr", "zz")}


@dataclass(frozen=True)
class FreeParameter:
    """One parameter the identification may move.

    Attributes:
        name: ``VEHICLE.PATH`` or ``runs.RUN.MODULE.PATH`` (PATH: :mod:`model.parameters`).
        path: the module path. unit: its unit.
        vehicle: the vehicle (vehicle parameters) or None.
        run, module: the run and module (run parameters) or None.
        start: start value (the vehicle file's unless the manifest gives one).
        nominal: the vehicle file's value.
        bounds: (lower, upper).
        prior: (mean, sd) of a Gaussian prior, or None.
        key: the manifest key that named it ("" for a default).
    """

    name: str
    path: str
    unit: str
    vehicle: str | None
    run: str | None
    module: str | None
    start: float
    nominal: float
    bounds: tuple[float, float]
    prior: tuple[float, float] | None = None
    key: str = ""

    def moves(self, run: str, vehicles: Mapping[str, str]) -> bool:
        """Whether it changes ``run`` (``vehicles``: the run's module -> vehicle)."""
        if self.run is not None:
            return self.run == run
        return self.vehicle in vehicles.values()


#: A run's alignment parameters (``runs.RUN.alignment.KEY``): nuisance parameters of the fit
#: that stand for what the comparison's alignment fixed from noisy data: a shift of the
#: event time (s), a rotation of the measured frame about x, y and z (deg, about the first
#: compared sample's centroid) and a shift of it (m). Fitted with the
#: model parameters, they carry their uncertainty into the model parameters' intervals.
ALIGNMENT = ("time_shift_s", "tilt_x_deg", "tilt_y_deg", "yaw_deg", "shift_x_m", "shift_y_m",
             "shift_z_m")

#: A run's initial-attitude parameters (``runs.RUN.initial.KEY``): nuisance parameters for
#: the reference module's initial attitude, which the simulation took from the mean of a
#: noisy held pose, turned about the model frame's x and y axes (deg). A free decay's
#: initial angle sets the amplitude every later swing is measured against. (The initial
#: heading is the template's by construction; its error is the alignment's ``yaw_deg``.)
INITIAL = ("roll_deg", "pitch_deg")

#: The run-level nuisance families (never held for a correlation; priors from the held segment).
NUISANCE = ("alignment.", "initial.")

#: A decay channel's angle -> its initial-attitude parameter.
INITIAL_OF_ANGLE = {"roll": "roll_deg", "pitch": "pitch_deg"}


def is_nuisance(p: FreeParameter) -> bool:
    """Whether ``p`` is a run's alignment or initial-attitude parameter."""
    return p.module is None and p.path.startswith(NUISANCE)


def default_bounds(path: str, nominal: float) -> tuple[float, float]:
    """Bounds when the manifest gives none: damping 0..10x, angles +-10 deg, scales 0.5..1.5,
    inertia and masses 0.5..2x, positions +-0.1 m, anything else +-50 %."""
    head = path.partition(".")[0]
    key = path.rsplit(".", 1)[-1]
    if head in ("alignment", "initial"):
        return {"s": (-0.5, 0.5), "deg": (-2.0, 2.0), "m": (-0.05, 0.05)}[key.rsplit("_", 1)[-1]]
    if head in ("linear_damping", "quadratic_damping"):
        return 0.0, max(10.0 * abs(nominal), 1e-3)
    if key in ("yaw_deg", "pitch_deg"):
        return -10.0, 10.0
    if key == "thrust_scale":
        return 0.5, 1.5
    if head in ("inertia", "mass", "added_mass") and nominal > 0:
        return 0.5 * nominal, 2.0 * nominal
    if head in ("r_g", "r_b") or (path.startswith("thrusters.") and ".position." in path):
        return nominal - 0.1, nominal + 0.1
    span = max(0.5 * abs(nominal), 1e-6)
    return nominal - span, nominal + span


def _module_path(rest: str, params: ModuleParams) -> str:
    """``T1.yaw_deg`` -> ``thrusters.T1.yaw_deg`` when T1 is a thruster of the module."""
    head = rest.partition(".")[0]
    if head in {t.name for t in params.thrusters}:
        return f"thrusters.{rest}"
    return rest


@dataclass(frozen=True)
class Models:
    """What the names are checked against.

    Attributes:
        vehicles: vehicle name -> its nominal module parameters.
        runs: motion run -> module -> the module's nominal parameters in the run's scenario.
    """

    vehicles: Mapping[str, ModuleParams]
    runs: Mapping[str, Mapping[str, ModuleParams]]

    def run_vehicles(self, run: str) -> dict[str, str]:
        """The run's module -> vehicle (the module file's ``name``)."""
        return {m: p.name for m, p in self.runs[run].items()}


def resolve(spec: ParameterSpec, models: Models, settings: IdentifySettings) -> FreeParameter:
    """A manifest parameter checked against the models (unknown name or path, start outside
    the bounds, a prior outside them: errors naming the key)."""
    key = spec.key.removeprefix("identify.")
    name = spec.name
    run = module = vehicle = None
    if name.startswith("runs."):
        rest = name[len("runs."):]
        runs = sorted((r for r in models.runs if rest.startswith(r + ".")), key=len)
        if not runs:
            raise settings.fail(key, f"no motion run in {name!r}; name one of "
                                     f"{', '.join(models.runs)} (runs.RUN.MODULE.PATH)")
        run = runs[-1]
        mod, _, rest = rest[len(run) + 1:].partition(".")
        if mod in ("alignment", "initial"):
            known = ALIGNMENT if mod == "alignment" else INITIAL
            if rest not in known:
                raise settings.fail(key, f"no {mod} parameter {rest!r}; use "
                                         f"{', '.join(known)}")
            lo, hi = spec.bounds or default_bounds(f"{mod}.{rest}", 0.0)
            start = 0.0 if spec.start is None else spec.start
            if not lo <= start <= hi:
                raise settings.fail(key, f"the bounds [{lo:g}, {hi:g}] exclude the start "
                                         f"value {start:g}")
            prior = None if spec.prior_sd is None else (
                start if spec.prior is None else spec.prior, spec.prior_sd)
            return FreeParameter(name, f"{mod}.{rest}", unit_of(f"{mod}.{rest}"),
                                 None, run, None, float(start), 0.0, (lo, hi), prior, spec.key)
        if mod not in models.runs[run]:
            raise settings.fail(key, f"run {run!r} has no module {mod!r}; its modules are "
                                     f"{', '.join(models.runs[run])}")
        module, params = mod, models.runs[run][mod]
        path = _module_path(rest, params)
    else:
        vehicle, _, path = name.partition(".")
        if vehicle not in models.vehicles:
            raise settings.fail(key, f"no vehicle {vehicle!r}; the campaign's vehicles are "
                                     f"{', '.join(models.vehicles)} (VEHICLE.PATH or "
                                     "runs.RUN.MODULE.PATH)")
        params = models.vehicles[vehicle]
    try:
        nominal = nominal_value(params, path)
    except ModelError as err:
        raise settings.fail(key, f"the {'module' if module else 'vehicle'} has no such "
                                 f"parameter: {err.message}") from None
    start = nominal if spec.start is None else spec.start
    bounds = spec.bounds or default_bounds(path, nominal)
    if not bounds[0] <= start <= bounds[1]:
        raise settings.fail(key, f"the bounds [{bounds[0]:g}, {bounds[1]:g}] exclude the "
                                 f"start value {start:g}; widen them or give start = ...")
    prior = None
    if spec.prior_sd is not None:
        mean = start if spec.prior is None else spec.prior
        if not bounds[0] <= mean <= bounds[1]:
            raise settings.fail(key, f"the prior mean {mean:g} is outside the bounds")
        prior = (mean, spec.prior_sd)
    return FreeParameter(name, path, unit_of(path), vehicle, run, module, float(start),
                         float(nominal), (float(bounds[0]), float(bounds[1])), prior, spec.key)


def default_specs(kind: str, run: str, vehicles: Mapping[str, str],
                  decay_channels: Sequence[str], thrusters: Mapping[str, Sequence[str]]
                  ) -> list[ParameterSpec]:
    """The free parameters of one training run when the manifest lists none.

    A free decay frees, per vehicle of a decaying body, the decaying axis' linear and
    quadratic damping and its inertia (the period fixes only the stiffness/inertia ratio, so
    the stiffness stays), the run's event-time shift and its initial angle about each
    decaying axis (:data:`INITIAL`). A thrust step frees each
    vehicle's surge and yaw damping (linear and quadratic), each module's thruster yaw and
    pitch misalignment in that run, and the run's frame tilt (:data:`ALIGNMENT`).
    ``decay_channels``: the comparison's (``BODY.roll`` ...); ``thrusters``: module ->
    thruster names.
    """
    out: list[ParameterSpec] = []
    if kind == HYDROSTATIC:
        for channel in decay_channels:
            body, _, angle = channel.partition(".")
            lin, quad, inertia = AXIS_OF_ANGLE[angle]
            v = vehicles[body]
            out += [ParameterSpec(f"{v}.linear_damping.{lin}"),
                    ParameterSpec(f"{v}.quadratic_damping.{quad}"),
                    ParameterSpec(f"{v}.inertia.{inertia}")]
        out.append(ParameterSpec(f"runs.{run}.alignment.time_shift_s"))
        for angle in dict.fromkeys(c.partition(".")[2] for c in decay_channels):
            if angle in INITIAL_OF_ANGLE:
                out.append(ParameterSpec(f"runs.{run}.initial.{INITIAL_OF_ANGLE[angle]}"))
    else:
        out += [ParameterSpec(f"runs.{run}.alignment.{k}") for k in ALIGNMENT[1:]]
        for module, v in vehicles.items():
            out += [ParameterSpec(f"{v}.linear_damping.X_u"),
                    ParameterSpec(f"{v}.quadratic_damping.X_uu"),
                    ParameterSpec(f"{v}.linear_damping.N_r"),
                    ParameterSpec(f"{v}.quadratic_damping.N_rr")]
            for t in thrusters.get(module, ()):
                out += [ParameterSpec(f"runs.{run}.{module}.{t}.yaw_deg"),
                        ParameterSpec(f"runs.{run}.{module}.{t}.pitch_deg")]
    return out


def unique(specs: Sequence[ParameterSpec]) -> list[ParameterSpec]:
    """The specs without repeats, first occurrence kept."""
    seen: dict[str, ParameterSpec] = {}
    for s in specs:
        seen.setdefault(s.name, s)
    return list(seen.values())


def run_values(params: Sequence[FreeParameter], x: np.ndarray, run: str,
               vehicles: Mapping[str, str]
               ) -> tuple[dict[str, float], dict[str, dict[str, float]]]:
    """``(vehicle_values, module_values)`` of :func:`model.parameters.scenario_with` for
    ``run`` (``vehicles``: its module -> vehicle) at the parameter vector ``x``."""
    vehicle: dict[str, float] = {}
    module: dict[str, dict[str, float]] = {}
    present = set(vehicles.values())
    for p, v in zip(params, x, strict=True):
        if p.run is None and p.vehicle in present:
            vehicle[f"{p.vehicle}.{p.path}"] = float(v)
        elif p.run == run and p.module is not None:
            module.setdefault(p.module, {})[p.path] = float(v)
    return vehicle, module


def alignment_values(params: Sequence[FreeParameter], x: np.ndarray, run: str
                     ) -> dict[str, float]:
    """The run's alignment parameters at ``x`` (``KEY -> value``, :data:`ALIGNMENT`)."""
    return {p.path.removeprefix("alignment."): float(v) for p, v in zip(params, x, strict=True)
            if p.run == run and p.module is None and p.path.startswith("alignment.")}


def initial_values(params: Sequence[FreeParameter], x: np.ndarray, run: str
                   ) -> dict[str, float]:
    """The run's initial-attitude parameters at ``x`` (``KEY -> value``, :data:`INITIAL`)."""
    return {p.path.removeprefix("initial."): float(v) for p, v in zip(params, x, strict=True)
            if p.run == run and p.module is None and p.path.startswith("initial.")}
