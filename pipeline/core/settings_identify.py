"""The manifest's ``[identify]`` table, parsed and checked when the manifest is loaded
(:func:`pipeline.core.manifest.load_campaign`; docs/formats.md, "[identify]").

::

    [identify]
    training = ["hydrostatic_1", "hydrostatic_2", "hydrodynamic_small"]   # optional
    validation = ["hydrostatic_4", "hydrostatic_5"]                       # optional
    max_evaluations = 40            # residual evaluations of the least squares (optional)
    correlation_limit = 0.95        # |r| above which one of two parameters is held
    scheduler = "tcp://10.0.0.5:8786"   # optional: simulate on this Dask cluster
    [identify.parameters]
    "sphere.linear_damping.K_p" = { bounds = [0.0, 0.5] }
    "sphere.quadratic_damping.K_pp" = { bounds = [0.0, 0.1], prior = 0.0082, prior_sd = 0.004 }
    "runs.hydrodynamic_small.A.T1.yaw_deg" = { bounds = [-5.0, 5.0], start = 0.0 }

A parameter is a vehicle's (``VEHICLE.PATH``: every module of that vehicle, every run) or
one module's in one run (``runs.RUN.MODULE.PATH``; ``MODULE.T1.yaw_deg`` is short for
``MODULE.thrusters.T1.yaw_deg``). ``PATH`` is :mod:`model.parameters`'. Every problem is a
:class:`~pipeline.core.errors.ManifestError` naming the key. What needs the campaign's
models (whether a named parameter exists, its start within its bounds) is checked by the
stage (:mod:`pipeline.identify.free`), on the same key.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.core.errors import ManifestError
from pipeline.core.keys import IDENTIFY_KEYS, IDENTIFY_PARAMETER_KEYS
from pipeline.core.settings_table import Written
from pipeline.core.stages import MOTION_KINDS

TABLE = "identify"
TOP_KEYS = IDENTIFY_KEYS
PARAMETER_KEYS = IDENTIFY_PARAMETER_KEYS


@dataclass(frozen=True)
class ParameterSpec:
    """One free parameter as the manifest gives it (values not yet checked against a model).

    Attributes:
        name: the parameter's name (``VEHICLE.PATH`` or ``runs.RUN.MODULE.PATH``).
        bounds: (lower, upper) in the parameter's unit; None: the default bounds.
        start: start value; None: the vehicle file's (nominal) value.
        prior: mean of the Gaussian prior; None: no prior (or the start, with prior_sd).
        prior_sd: its standard deviation; None: no prior.
        key: the manifest key, for error messages.
    """

    name: str
    bounds: tuple[float, float] | None = None
    start: float | None = None
    prior: float | None = None
    prior_sd: float | None = None
    key: str = ""


@dataclass(frozen=True)
class IdentifySettings(Written):
    """The ``[identify]`` table (``table``: as written, :class:`Written`).

    Attributes:
        training: training runs (None: the default split).
        validation: validation runs (None: the default split).
        max_evaluations: residual evaluations allowed to the least squares.
        correlation_limit: |r| above which one of two parameters is held.
        parameters: the free parameters (None: the defaults of the training runs' kinds).
        manifest: the manifest, for error messages.
        scheduler: the Dask scheduler the simulations run on (None: the local pool, unless
            ``--scheduler`` gives one).
    """

    training: tuple[str, ...] | None = None
    validation: tuple[str, ...] | None = None
    max_evaluations: int = 40
    correlation_limit: float = 0.95
    parameters: tuple[ParameterSpec, ...] | None = None
    manifest: Path | None = None
    scheduler: str | None = None

    def fail(self, key: str, message: str) -> ManifestError:
        """A manifest error on ``identify.KEY``."""
        return ManifestError(self.manifest, f"{TABLE}.{key}: {message}")


def _number(value: Any, key: str, manifest: Path | None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(float(value)):
        raise ManifestError(manifest, f"{key}: expected a finite number, got {value!r}")
    return float(value)


def _runs(value: Any, key: str, manifest: Path | None) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ManifestError(manifest, f"{key}: expected a list of run names, got {value!r}")
    if len(set(value)) != len(value):
        raise ManifestError(manifest, f"{key}: a run is listed twice")
    return tuple(value)


def _parameter(name: str, value: Any, manifest: Path | None) -> ParameterSpec:
    key = f'{TABLE}.parameters."{name}"'
    if not isinstance(value, Mapping):
        raise ManifestError(manifest, f"{key}: expected a table such as "
                                      "{ bounds = [0.0, 1.0] }, got " + repr(value))
    unknown = sorted(set(value) - set(PARAMETER_KEYS))
    if unknown:
        raise ManifestError(manifest, f"{key}.{unknown[0]}: unknown key; use "
                                      f"{', '.join(PARAMETER_KEYS)}")
    bounds = None
    if "bounds" in value:
        b = value["bounds"]
        if not isinstance(b, list) or len(b) != 2:
            raise ManifestError(manifest, f"{key}.bounds: expected [lower, upper], got {b!r}")
        lo, hi = (_number(x, f"{key}.bounds", manifest) for x in b)
        if not lo < hi:
            raise ManifestError(manifest, f"{key}.bounds: lower {lo:g} must be below upper "
                                          f"{hi:g}")
        bounds = (lo, hi)
    start = _number(value["start"], f"{key}.start", manifest) if "start" in value else None
    prior = _number(value["prior"], f"{key}.prior", manifest) if "prior" in value else None
    sd = _number(value["prior_sd"], f"{key}.prior_sd", manifest) if "prior_sd" in value \
        else None
    if sd is not None and not sd > 0:
        raise ManifestError(manifest, f"{key}.prior_sd: must be positive, got {sd:g}")
    if prior is not None and sd is None:
        raise ManifestError(manifest, f"{key}.prior: a Gaussian prior needs prior_sd too")
    return ParameterSpec(name, bounds, start, prior, sd, key)


def parse_identify(table: Mapping[str, Any] | None,
                   manifest: Path | None = None) -> IdentifySettings:
    """The ``[identify]`` table (None or empty: every default)."""
    if not table:
        return IdentifySettings(manifest=manifest)
    if not isinstance(table, Mapping):
        raise ManifestError(manifest, f"{TABLE}: expected a table")
    unknown = sorted(set(table) - set(TOP_KEYS))
    if unknown:
        raise ManifestError(manifest, f"{TABLE}.{unknown[0]}: unknown key; the table takes "
                                      f"{', '.join(TOP_KEYS)} (docs/formats.md)")
    training = _runs(table["training"], f"{TABLE}.training", manifest) \
        if "training" in table else None
    validation = _runs(table["validation"], f"{TABLE}.validation", manifest) \
        if "validation" in table else None
    n = table.get("max_evaluations", 40)
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ManifestError(manifest, f"{TABLE}.max_evaluations: expected an integer >= 2, "
                                      f"got {n!r}")
    limit = _number(table.get("correlation_limit", 0.95), f"{TABLE}.correlation_limit",
                    manifest)
    if not 0 < limit < 1:
        raise ManifestError(manifest, f"{TABLE}.correlation_limit: must be in (0, 1), got "
                                      f"{limit:g}")
    params = None
    if "parameters" in table:
        p = table["parameters"]
        if not isinstance(p, Mapping) or not p:
            raise ManifestError(manifest, f"{TABLE}.parameters: nothing to fit; name at least "
                                          "one parameter (or leave the table out for the "
                                          "defaults)")
        params = tuple(_parameter(k, v, manifest) for k, v in p.items())
    scheduler = table.get("scheduler")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise ManifestError(manifest, f"{TABLE}.scheduler: expected an address such as "
                                      f"tcp://HOST:8786, got {scheduler!r}")
    return IdentifySettings(training, validation, n, limit, params, manifest, scheduler,
                            table=dict(table))


def check_identify_runs(settings: IdentifySettings, kinds: Mapping[str, str]) -> None:
    """The training and validation lists against the campaign's runs (run -> kind): names
    of motion runs, no run in both; a ManifestError on ``identify.training`` or
    ``identify.validation`` otherwise."""
    for key, runs in (("training", settings.training), ("validation", settings.validation)):
        for r in runs or ():
            if r not in kinds:
                raise settings.fail(key, f"no run named {r!r} (runs: {', '.join(kinds)})")
            if kinds[r] not in MOTION_KINDS:
                raise settings.fail(key, f"run {r!r} is a {kinds[r]} run: no motion to fit "
                                         "or predict (only hydrostatic and hydrodynamic runs)")
    if settings.training is not None and settings.validation is not None:
        both = [r for r in settings.training if r in settings.validation]
        if both:
            raise settings.fail("validation", f"run {both[0]!r} is both training and "
                                              "validating; a run is one or the other")
