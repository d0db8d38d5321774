"""The thruster inputs of a run-matched simulation (the run simulation's step 4): thrust
curves from the thrust fits, commands from the PWM table (or the template's, shifted)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import model
from pipeline.core.errors import CompareError


def with_fits(scenario: model.Scenario, fits: Mapping[str, Mapping[str, Any]],
              files: Mapping[str, Path] | None = None) -> model.Scenario:
    """Replace thruster curves by thrust-fit documents (``MODULE.THRUSTER -> document``;
    ``files``: the same keys -> the fit files, for error messages)."""
    if not fits:
        return scenario
    modules = dict(scenario.modules)
    for key, doc in fits.items():
        mod, _, thr = key.partition(".")
        if mod not in modules or thr not in [t.name for t in modules[mod].thrusters]:
            known = [f"{m}.{t.name}" for m, p in modules.items() for t in p.thrusters]
            raise CompareError((files or {}).get(key),
                               f"thrust fit for {key!r} names no thruster of the scenario; "
                               f"use one of {known}", key="thrust_fits")
        try:
            curve = model.ThrustCurve.from_fit(doc)
        except model.ModelError as err:
            raise CompareError((files or {}).get(key), f"thrust fit for {key}: "
                                                       f"{err.message}") from err
        p = modules[mod]
        modules[mod] = replace(p, thrusters=tuple(
            replace(t, curve=curve) if t.name == thr else t for t in p.thrusters))
    return replace(scenario, modules=modules)


def pwm_inputs(pwm: pd.DataFrame, t_event: float,
               scenario: model.Scenario) -> dict[str, model.InputSignal]:
    """Thruster inputs from a PWM table (``t, MODULE.THRUSTER ...`` in us), sim time."""
    known = {f"{m}.{t.name}" for m, p in scenario.modules.items() for t in p.thrusters}
    chans = [c for c in pwm.columns if c != "t"]
    bad = [c for c in chans if c not in known]
    if bad:
        raise CompareError(None, f"PWM channel {bad[0]!r} names no thruster of the scenario "
                                 f"(thrusters: {sorted(known)}); fix the run's pwm_channels",
                           key="pwm_channels")
    t = pwm["t"].to_numpy(dtype=float) - t_event
    out = {}
    for c in chans:
        v = pwm[c].to_numpy(dtype=float)
        ok = np.isfinite(v)
        tc, vc = t[ok], v[ok]
        if len(tc) == 0:
            raise CompareError(None, f"PWM channel {c!r} holds no finite value")
        before = np.flatnonzero(tc <= 0.0)
        v0 = vc[before[-1]] if len(before) else vc[0]
        after = tc > 0.0
        ts = np.concatenate([[0.0], tc[after]])
        vs = np.concatenate([[v0], vc[after]])
        keep = np.concatenate([[True], np.diff(ts) > 0])
        out[c] = model.InputSignal("pwm", ts[keep], vs[keep], "previous")
    return out


def shifted_template_inputs(scenario: model.Scenario) -> dict[str, model.InputSignal]:
    """Template inputs shifted so that their first change falls on t = 0."""
    firsts = [float(s.breakpoints()[0]) for s in scenario.inputs.values()
              if len(s.breakpoints())]
    if not firsts:
        return dict(scenario.inputs)
    shift = min(firsts)
    out = {}
    for key, s in scenario.inputs.items():
        t = s.t - shift
        keep = t > 0
        v0 = s(shift)
        ts = np.concatenate([[0.0], t[keep]])
        vs = np.concatenate([[v0], s.value[keep]])
        out[key] = model.InputSignal(s.kind, ts, vs, s.interpolation)
    return out


def sim_inputs(template: model.Scenario, event: str, t_event: float,
               pwm: pd.DataFrame | None) -> dict[str, model.InputSignal]:
    """The inputs in sim time: the PWM table's, else (onset) the template's shifted onto
    t = 0, else (release) the template's as they are."""
    if pwm is not None:
        return pwm_inputs(pwm, t_event, template)
    if event == "onset":
        return shifted_template_inputs(template)
    return dict(template.inputs)
