"""Small sweeps built from the model's packaged scenarios (no campaign needed)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

import model
from model.rotation import quat_from_rpy
from model.simulation import sample_times
from pipeline.core.settings_uncertainty import Shared, Stated, UncertaintyConfig
from pipeline.uncertainty.batch import plan_sweep
from pipeline.uncertainty.distributions import RunContext, build_design
from pipeline.uncertainty.outputs import RunTarget

SCENARIOS = Path(model.__file__).resolve().parent / "scenarios"


def scenario(name: str, duration_s: float, rate_hz: float) -> model.Scenario:
    sc = model.load_scenario(SCENARIOS / f"{name}.toml")
    return replace(sc, duration=duration_s, rate=rate_hz)


def free_decay(duration_s: float = 4.0, rate_hz: float = 20.0) -> model.Scenario:
    """The packaged hydrostatic scenario, released from 30 deg of roll."""
    sc = scenario("hydrostatic", duration_s, rate_hz)
    ref = next(iter(sc.initial))
    ini = sc.initial[ref]
    q = quat_from_rpy(np.radians(30.0), 0.0, 0.0)
    return replace(sc, initial={ref: model.InitialState(ini.position, q, ini.velocity)})


def target_of(sc: model.Scenario, kind: str = "hydrostatic", measured: np.ndarray | None = None
              ) -> RunTarget:
    """A target whose 'measurement' is the nominal simulation (or ``measured``)."""
    from pipeline.uncertainty.batch import poses, simulate_values

    t = sample_times(sc.duration, sc.rate)
    plan = plan_sweep(sc, t)
    bodies = tuple(sc.modules)
    if measured is None:
        p = poses(plan, simulate_values(plan, [({}, {})]))
        rows = []
        for b in bodies:
            rows += [p[f"{b}.pos"][0, :, i] for i in range(3)]
            rows += [p[f"{b}.rpy"][0, :, i] for i in range(3)]
        measured = np.array(rows)
    prim = tuple(f"{b}.roll" for b in bodies) if kind == "hydrostatic" else \
        tuple(f"{b}.{a}" for b in bodies for a in "xyz")
    return RunTarget("r", kind, bodies, plan, measured, prim,
                     "rad^2" if kind == "hydrostatic" else "m^2",
                     prim if kind == "hydrostatic" else ())


def config(*params: Stated | Shared, **kw) -> UncertaintyConfig:
    return UncertaintyConfig(tuple(params), **kw)


def design_for(cfg: UncertaintyConfig, sc: model.Scenario, fits=None, fit_docs=None):
    ctx = RunContext("r", sc, dict(fits or {}))
    return ctx, build_design(cfg, [ctx], fit_docs or {}, None, "campaign.toml")
