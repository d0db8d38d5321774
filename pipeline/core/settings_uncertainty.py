"""The manifest's ``[uncertainty]`` table, parsed and checked when the manifest is loaded
(:func:`pipeline.core.manifest.load_campaign`; docs/formats.md). Whether a named parameter
exists in the swept runs' models is checked by the stage (pipeline.uncertainty.distributions),
on the same key.

    [uncertainty]
    samples = 32            # Sobol base sample N (a power of two): N (G + 2) simulations per run
    seed = 1
    engine = "pool"         # "pool" (local processes, all cores) or "dask"
    scheduler = "tcp://10.0.0.5:8786"   # dask only (else --scheduler, DASK_SCHEDULER_ADDRESS)
    chunk = 64              # simulations per task
    bootstrap = 200         # resamples of the Sobol and Morris confidence intervals
    morris_trajectories = 10
    runs = ["hydrostatic_1"]            # default: every motion run

    [uncertainty.parameters]
    "sphere.linear_damping.K_p" = { dist = "uniform", rel = 0.3 }     # +-30 % of nominal
    "sphere.r_b.z" = { dist = "normal", sd = 0.002 }                  # nominal +- sd
    "sphere.mass" = { dist = "uniform", low = 1.9, high = 2.1 }       # bounds
    "sphere.r_g.z" = { dist = "normal", sd = 0.001, low = 0.0, high = 0.01 }  # truncated
    "standard.thrusters.T1" = "fit"          # K_L, K_Q from the thrust fit's covariance
    "sphere.linear_damping.K_p" = "identified"   # from identify/identification.json
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.core.errors import ManifestError
from pipeline.core.keys import UNCERTAINTY_KEYS, UNCERTAINTY_STATED_KEYS
from pipeline.core.settings_table import Written
from pipeline.core.stages import THRUST

ENGINES = ("pool", "dask")
DISTRIBUTIONS = ("uniform", "normal")
SHARED = ("fit", "identified")
TOP_KEYS = set(UNCERTAINTY_KEYS)
STATED_KEYS = set(UNCERTAINTY_STATED_KEYS)


#: the manifest, for error messages (None: the caller names it)
ManifestPath = str | Path | None

@dataclass(frozen=True)
class Stated:
    """A distribution stated in the manifest.

    Attributes:
        name: ``VEHICLE.PATH``. dist: ``uniform`` or ``normal``.
        rel: uniform half-width relative to the nominal value (0.3: +-30 %).
        sd: normal standard deviation, in the parameter's unit.
        low, high: uniform bounds, or the truncation of a normal, in the parameter's unit.
    """

    name: str
    dist: str
    rel: float | None = None
    sd: float | None = None
    low: float | None = None
    high: float | None = None


@dataclass(frozen=True)
class Shared:
    """A distribution taken from a document: ``fit`` (a thruster ``VEHICLE.thrusters.T``:
    K_L, K_Q from its thrust fit) or ``identified`` (the identification's covariance)."""

    name: str
    source: str


@dataclass(frozen=True)
class UncertaintyConfig(Written):
    """The ``[uncertainty]`` table (module docstring; ``table``: as written, :class:`Written`).

    Attributes:
        parameters: the distributions, in manifest order.
        samples: Sobol base sample size N. seed: of every random draw.
        engine: ``pool`` or ``dask``. scheduler: the Dask scheduler's address (None: from
            the command line or DASK_SCHEDULER_ADDRESS). chunk: simulations per task.
        bootstrap: bootstrap resamples of the confidence intervals.
        morris_trajectories: Morris trajectories (screening with more than ten parameters).
        runs: the motion runs swept (None: all).
    """

    parameters: tuple[Stated | Shared, ...]
    samples: int = 32
    seed: int = 1
    engine: str = "pool"
    scheduler: str | None = None
    chunk: int = 64
    bootstrap: int = 200
    morris_trajectories: int = 10
    runs: tuple[str, ...] | None = None


def _fail(manifest: ManifestPath, key: str, message: str) -> ManifestError:
    return ManifestError(manifest, f"uncertainty.{key}: {message}")


def _int(raw: Mapping[str, Any], key: str, default: int, low: int, manifest: ManifestPath) -> int:
    v = raw.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int):
        raise _fail(manifest, key, f"expected an integer, got {v!r}")
    if v < low:
        raise _fail(manifest, key, f"must be at least {low}, got {v}")
    return v


def _number(spec: Mapping[str, Any], key: str, where: str, manifest: ManifestPath) -> float | None:
    v = spec.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise _fail(manifest, f"{where}.{key}", f"expected a finite number, got {v!r}")
    return float(v)


def parse_parameter(name: str, spec: Any, manifest: ManifestPath) -> Stated | Shared:
    """One entry of ``[uncertainty.parameters]``."""
    where = f'parameters."{name}"'
    vehicle, dot, path = name.partition(".")
    if not dot or not vehicle or not path:
        raise _fail(manifest, where, "name a parameter VEHICLE.PATH, e.g. "
                    "sphere.linear_damping.K_p (model/parameters.py)")
    if isinstance(spec, str):
        if spec not in SHARED:
            raise _fail(manifest, where, f"unknown distribution {spec!r}; use \"fit\", "
                        "\"identified\" or a table { dist = \"uniform\" | \"normal\", ... }")
        if spec == "fit" and not (path.startswith("thrusters.") and path.count(".") == 1):
            raise _fail(manifest, where, "\"fit\" applies to a thruster, "
                        "VEHICLE.thrusters.T (its K_L and K_Q)")
        return Shared(name, spec)
    if not isinstance(spec, Mapping):
        raise _fail(manifest, where, f"expected a table or \"fit\" / \"identified\", got {spec!r}")
    unknown = sorted(set(spec) - STATED_KEYS)
    if unknown:
        raise _fail(manifest, f"{where}.{unknown[0]}",
                    f"unknown key; a stated distribution takes {', '.join(sorted(STATED_KEYS))}")
    dist = spec.get("dist")
    if dist not in DISTRIBUTIONS:
        raise _fail(manifest, f"{where}.dist", f"unknown distribution {dist!r}; use "
                    f"{' or '.join(DISTRIBUTIONS)} (or \"fit\" / \"identified\" for the entry)")
    rel, sd, low, high = (_number(spec, k, where, manifest) for k in ("rel", "sd", "low", "high"))
    if (low is None) != (high is None):
        raise _fail(manifest, where, "give both low and high, or neither")
    if low is not None and high is not None and not high > low:
        raise _fail(manifest, f"{where}.high", f"must be above low ({low}), got {high}")
    if dist == "uniform":
        if sd is not None:
            raise _fail(manifest, f"{where}.sd", "a uniform distribution takes rel or low/high")
        if (rel is None) == (low is None):
            raise _fail(manifest, where, "a uniform distribution takes rel (relative half-"
                        "width) or low and high, one of the two")
        if rel is not None and not 0 < rel < 10:
            raise _fail(manifest, f"{where}.rel", f"must be in (0, 10), got {rel}")
    else:
        if rel is not None:
            raise _fail(manifest, f"{where}.rel", "a normal distribution takes sd "
                        "(and optionally low/high to truncate it)")
        if sd is None or not sd > 0:
            raise _fail(manifest, f"{where}.sd", f"a normal distribution needs sd > 0, got {sd}")
    return Stated(name, dist, rel, sd, low, high)


def parse_uncertainty(raw: Any, manifest: ManifestPath, kinds: Mapping[str, str]
                      ) -> UncertaintyConfig:
    """The checked ``[uncertainty]`` table; errors name ``uncertainty.KEY``.

    Args:
        raw: the table as written.
        manifest: the manifest, for the errors.
        kinds: run -> kind, every run of the campaign in manifest order (``runs`` names
            motion runs).

    Raises:
        ManifestError: an unknown key, a bad value, an unknown run.
    """
    m = manifest
    if not isinstance(raw, Mapping):
        raise ManifestError(m, "uncertainty: expected a table")
    unknown = sorted(set(raw) - TOP_KEYS)
    if unknown:
        raise _fail(m, unknown[0], f"unknown key; use {', '.join(sorted(TOP_KEYS))}")
    params = raw.get("parameters")
    if not isinstance(params, Mapping) or not params:
        raise _fail(m, "parameters", "name at least one parameter and its distribution")
    parsed = tuple(parse_parameter(str(k), v, m) for k, v in params.items())
    engine = raw.get("engine", "pool")
    if engine not in ENGINES:
        raise _fail(m, "engine", f"must be one of {', '.join(ENGINES)}, got {engine!r}")
    scheduler = raw.get("scheduler")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise _fail(m, "scheduler", f"expected an address such as tcp://HOST:8786, got "
                    f"{scheduler!r}")
    runs = raw.get("runs")
    if runs is not None:
        if not isinstance(runs, list) or not all(isinstance(r, str) for r in runs):
            raise _fail(m, "runs", "expected a list of run names")
        for r in runs:
            if r not in kinds or kinds[r] == THRUST:
                motion = [n for n, k in kinds.items() if k != THRUST]
                raise _fail(m, "runs", f"{r!r} is not a motion run (runs: {', '.join(motion)})")
    seed = raw.get("seed", 1)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail(m, "seed", f"expected an integer >= 0, got {seed!r}")
    return UncertaintyConfig(
        parsed, samples=_int(raw, "samples", 32, 2, m), seed=seed, engine=engine,
        scheduler=scheduler, chunk=_int(raw, "chunk", 64, 1, m),
        bootstrap=_int(raw, "bootstrap", 200, 10, m),
        morris_trajectories=_int(raw, "morris_trajectories", 10, 2, m),
        runs=None if runs is None else tuple(runs), table=dict(raw))
