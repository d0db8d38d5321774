"""Each swept run set up once from the processed outputs of the earlier stages.

The run-matched simulation's record and the run's inputs (the PWM table, the thrust fits
applied by :func:`~pipeline.runsim.inputs.with_fits`) rebuild the scenario that was
simulated (:func:`pipeline.runsim.rebuild.simulated_scenario`);
the comparison (comparison.json) gives the compared window, the time alignment and the
applied frame transform, so a sweep's metrics are the comparison's metrics for other
parameters. Nothing is detected or fitted again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import model
from model.rotation import continuous_sign, rpy_from_quat
from pipeline.compare.result import Comparison, read_comparison
from pipeline.core.errors import PipelineError
from pipeline.core.io import read_json, read_table
from pipeline.core.layout import run_paths
from pipeline.core.manifest import Campaign, Run
from pipeline.core.posetable import drop_invalid, positions, quaternions
from pipeline.core.stages import HYDROSTATIC
from pipeline.runsim.inputs import with_fits
from pipeline.runsim.rebuild import simulated_scenario
from pipeline.uncertainty.batch import plan_sweep
from pipeline.uncertainty.distributions import RunContext
from pipeline.uncertainty.outputs import RunTarget


@dataclass(frozen=True)
class RunSetup:
    """A swept run: its context (distributions), its target (simulations), its comparison,
    the files read."""

    context: RunContext
    target: RunTarget
    comparison: Comparison
    inputs: tuple[str, ...]


def _need(path: Path) -> Path:
    if not path.exists():
        raise PipelineError(path, "missing; build the campaign first (make) before its "
                            "uncertainty")
    return path


def fit_paths(campaign: Campaign, run: Run, processed: str | Path) -> dict[str, Path]:
    """``MODULE.THRUSTER`` -> the thrust-fit document the run uses."""
    return {k: Path(run_paths(campaign, campaign.run(v), processed).need("fit"))
            for k, v in run.thrust_fits.items()}


def measured_channels(measured: Any, bodies: tuple[str, ...], comparison: Comparison
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(tau (K,) s after the event, measured channels (6 B, K) in the model frame) of the
    compared samples (the comparison's window, time and frame alignment)."""
    measured, _ = drop_invalid(measured, list(bodies), None)  # type: ignore[arg-type]
    tau = measured["t"].to_numpy(dtype=float) - comparison.time_alignment.t_event
    w = comparison.window
    idx = np.flatnonzero((tau >= w.start_s - 1e-9) & (tau <= w.end_s + 1e-9))
    inv = comparison.frame_alignment.applied.transform.transform.inverse()
    rows = []
    for b in bodies:
        p = inv.apply_points(positions(measured, b)[idx])
        q = continuous_sign(inv.apply_quaternions(quaternions(measured, b)[idx]))
        rpy = rpy_from_quat(q)
        rows += [p[:, i] for i in range(3)] + [rpy[:, i] for i in range(3)]
    return np.clip(tau[idx], 0.0, None), np.array(rows)


def setup_run(campaign: Campaign, run: Run, processed: str | Path) -> RunSetup:
    """The run's sweep set-up from its processed files (module docstring)."""
    o = run_paths(campaign, run, processed)
    assert run.scenario is not None
    sim_path = _need(Path(o.need("sim")))
    comparison = read_comparison(_need(Path(o.need("comparison"))))
    fits = fit_paths(campaign, run, processed)
    template = with_fits(model.load_scenario(run.scenario),
                         {k: read_json(_need(p), "thrust_fit") for k, p in fits.items()}, fits)
    pwm = read_table(_need(Path(o.pwm))) if o.pwm is not None else None
    scenario = simulated_scenario(template, read_table(sim_path), sim_path, pwm)
    measured = read_table(_need(Path(o.need("mocap_filtered"))))
    bodies = tuple(comparison.bodies)
    tau, channels = measured_channels(measured, bodies, comparison)
    decay = tuple(comparison.mse.primary_channels) if run.kind == HYDROSTATIC else ()
    target = RunTarget(run.name, run.kind, bodies, plan_sweep(scenario, tau), channels,
                       tuple(comparison.mse.primary_channels), comparison.mse.primary_unit,
                       decay)
    files = [str(run.scenario), str(sim_path), str(Path(o.need("comparison"))),
             str(Path(o.need("mocap_filtered"))), *map(str, fits.values()),
             *([str(Path(o.pwm))] if o.pwm is not None else [])]
    return RunSetup(RunContext(run.name, scenario, dict(run.thrust_fits)), target, comparison,
                    tuple(files))
