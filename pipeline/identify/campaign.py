"""A campaign's identification: its runs' problems from the processed outputs, the fit,
and each run's simulation and comparison repeated with the identified parameters.

The nominal run simulation's record (event, tilt, initial state; processed/<c>/<run>/sim.parquet)
and comparison (window, frame alignment) are reused as they are: the scenario simulated is
rebuilt from the record and the run's inputs (PWM table, thrust fits) without re-detecting
anything. Once fitted, every training and validation run goes through
:func:`~pipeline.runsim.simulate.simulate_run` and :func:`~pipeline.compare.compare.compare`
again with the identified parameters (event refinement, tilt and alignment redone), and
each validation run is predicted once more with its time, frame and initial attitude from
data that is not its motion (:mod:`pipeline.identify.validation`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import model
from model.parameters import scenario_with
from pipeline.compare.compare import CompareOptions, JointGeometry, compare
from pipeline.compare.result import Comparison, read_comparison
from pipeline.core.engine import Engine, LocalEngine
from pipeline.core.errors import CompareError, located
from pipeline.core.io import read_json, read_table
from pipeline.core.layout import run_paths
from pipeline.core.manifest import Campaign, Run
from pipeline.core.settings_identify import IdentifySettings, ParameterSpec
from pipeline.core.stages import HYDROSTATIC, MOTION_KINDS
from pipeline.core.status import run_failure
from pipeline.identify.adequacy import Adequacy, assess
from pipeline.identify.fit import FitResult, identify
from pipeline.identify.free import (
    FreeParameter,
    Models,
    default_specs,
    resolve,
    run_values,
    unique,
)
from pipeline.identify.pool import SimulationPool
from pipeline.identify.problem import RunProblem, prepare
from pipeline.identify.settings import Split, split_runs
from pipeline.identify.validation import Calibration, Prediction, calibration, predict
from pipeline.runsim.inputs import with_fits
from pipeline.runsim.rebuild import simulated_scenario
from pipeline.runsim.record import RunSimulation
from pipeline.runsim.simulate import simulate_run


@dataclass(frozen=True)
class RunData:
    """A motion run's processed inputs.

    Attributes:
        run: the manifest's run. template: its scenario (thrust fits applied).
        measured: filtered pose table. pwm: PWM table or None. fits: thrust-fit documents.
        sim: the nominal simulated table. comparison: the nominal comparison.
        files: the files read (provenance).
    """

    run: Run
    template: model.Scenario
    measured: pd.DataFrame
    pwm: pd.DataFrame | None
    sim: pd.DataFrame
    comparison: Comparison
    files: tuple[str, ...]


def run_inputs(campaign: Campaign, run: Run, processed: str) -> dict[str, str]:
    """The processed files identification reads for one motion run, by role."""
    o = run_paths(campaign, run, processed)
    out = {k: o.need(k) for k in ("mocap_filtered", "sim", "comparison")}
    if o.pwm is not None:
        out["pwm"] = o.pwm
    for thruster, fit_run in sorted(run.thrust_fits.items()):
        out[f"fit:{thruster}"] = run_paths(campaign, campaign.runs[fit_run], processed).need("fit")
    return out


def load_run(campaign: Campaign, run: Run, processed: str) -> RunData:
    """Read a motion run's inputs (missing files: an error naming the file and the rule)."""
    files = run_inputs(campaign, run, processed)
    for path in files.values():
        if not Path(path).exists():
            raise CompareError(path, "missing; identification reads the run simulations and "
                                     "comparisons: run `make` (or simulate-run and compare-run) "
                                     "first")
    assert run.scenario is not None
    template = model.load_scenario(run.scenario)
    fits = {k.removeprefix("fit:"): read_json(v, "thrust_fit") for k, v in files.items()
            if k.startswith("fit:")}
    template = with_fits(template, fits)
    with located(files["comparison"]):
        comparison = read_comparison(files["comparison"])
    pwm = read_table(files["pwm"]) if "pwm" in files else None
    return RunData(run, template, read_table(files["mocap_filtered"]), pwm,
                   read_table(files["sim"]), comparison,
                   (str(run.scenario), *files.values()))


def models_of(campaign: Campaign, templates: Mapping[str, model.Scenario]) -> Models:
    """The vehicles' nominal parameters and each motion run's modules."""
    vehicles = {}
    for v in campaign.vehicles.values():
        params = model.load_module(v.params)
        vehicles[params.name] = params
    for s in templates.values():
        for p in s.modules.values():
            vehicles.setdefault(p.name, p)
    return Models(vehicles, {r: dict(s.modules) for r, s in templates.items()})


def default_parameters(models: Models, split: Split, runs: Mapping[str, RunData]
                       ) -> list[ParameterSpec]:
    """The defaults of the training runs' kinds (the decay channels: their comparisons')."""
    out = []
    for r in split.training:
        d = runs[r]
        out += default_specs(d.run.kind, r, models.run_vehicles(r),
                             d.comparison.mse.primary_channels if d.run.kind ==
                             HYDROSTATIC else (),
                             {m: [t.name for t in p.thrusters]
                              for m, p in d.template.modules.items()})
    return unique(out)


def check_moves(params: Sequence[FreeParameter], split: Split, models: Models,
                settings: IdentifySettings) -> None:
    """At least one free parameter must move a training run."""
    if not any(p.moves(r, models.run_vehicles(r)) for p in params for r in split.training):
        raise settings.fail("parameters", "nothing to fit: no free parameter moves a training "
                                          f"run ({', '.join(split.training)})")


@dataclass(frozen=True)
class Redone:
    """A run simulated and compared again with the identified parameters.

    Attributes:
        table: the simulated pose table. record: how it was set up. comparison: its
            comparison with the measurement.
    """

    table: pd.DataFrame
    record: RunSimulation
    comparison: Comparison


def joints_of(scenario: model.Scenario) -> list[JointGeometry]:
    """The scenario's joints as the joint check needs them."""
    return [JointGeometry(j.name, j.a, j.b, j.r_a, j.r_b, j.q_rel) for j in scenario.joints]


def identified_template(data: RunData, params: Sequence[FreeParameter],
                        x: np.ndarray) -> model.Scenario:
    """The run's scenario (thrust fits applied) with the parameters at ``x``."""
    vehicles = {m: p.name for m, p in data.template.modules.items()}
    vehicle, module = run_values(params, x, data.run.name, vehicles)
    return scenario_with(data.template, vehicle, module)


def redo(data: RunData, params: Sequence[FreeParameter], x: np.ndarray,
         campaign_name: str) -> Redone:
    """The run's simulation and comparison with the parameters at ``x``."""
    r = data.run
    template = identified_template(data, params, x)
    manifest_time = r.release_time_s if r.kind == HYDROSTATIC else r.onset_time_s
    sim = simulate_run(template, r.kind, list(r.bodies), data.measured,
                       manifest_time=manifest_time, pwm=data.pwm)
    setup = sim.record
    result = compare(sim.table, data.measured, list(r.bodies), r.kind, setup.event,
                     joints_of(template), setup, CompareOptions(), run=r.name)
    return Redone(sim.table, setup, dataclasses.replace(result, campaign=campaign_name))


@dataclass(frozen=True)
class RedoJob:
    """What every run's redo shares: the runs' data, the free parameters, their values
    ``x``, the campaign's name."""

    runs: Mapping[str, RunData]
    params: tuple[FreeParameter, ...]
    x: np.ndarray
    campaign: str


def redo_run(job: RedoJob, name: str) -> Redone:
    """:func:`redo` of the run ``name`` (an engine's task)."""
    return redo(job.runs[name], job.params, job.x, job.campaign)


@dataclass(frozen=True)
class Identification:
    """The campaign's identification.

    Attributes:
        split: training and validation runs.
        fit: the fit's numbers.
        problems: the training runs' problems (noise levels, channels).
        before: run -> nominal comparison. after: run -> redone run.
        files: the files read.
        validation: validation run -> its prediction from data that is not its motion.
        calibration: the frame calibration those predictions used.
        adequacy: whether the fitted model explains each training run to its noise level
            (:mod:`pipeline.identify.adequacy`).
    """

    split: Split
    fit: FitResult
    problems: tuple[RunProblem, ...]
    before: Mapping[str, Comparison]
    after: Mapping[str, Redone]
    files: tuple[str, ...]
    validation: Mapping[str, Prediction] = field(default_factory=dict)
    calibration: Calibration | None = None
    adequacy: Adequacy | None = None


@dataclass(frozen=True)
class PredictJob:
    """What every validation run's prediction shares: the runs' data, the free parameters,
    their values ``x``, the frame calibration, the runs' redone comparisons (the alignment
    fitted on the predicted motion, for the side-by-side MSE) and the campaign's name."""

    runs: Mapping[str, RunData]
    params: tuple[FreeParameter, ...]
    x: np.ndarray
    calibration: Calibration
    after: Mapping[str, Comparison]
    campaign: str


def predict_run(job: PredictJob, name: str) -> Prediction:
    """The validation run ``name`` predicted from data that is not its motion (an engine's
    task)."""
    d = job.runs[name]
    r = d.run
    template = identified_template(d, job.params, job.x)
    return predict(name, r.kind, template, list(r.bodies), d.measured,
                   r.release_time_s if r.kind == HYDROSTATIC else r.onset_time_s,
                   d.pwm, joints_of(template), job.calibration, job.after[name],
                   job.campaign)


def predict_validation(runs: Mapping[str, RunData], split: Split,
                       params: Sequence[FreeParameter], x: np.ndarray,
                       after: Mapping[str, Redone], problems: Sequence[RunProblem],
                       campaign_name: str, engine: Engine
                       ) -> tuple[Calibration, dict[str, Prediction]]:
    """The validation runs predicted from data that is not their motion, with the frame
    calibration of the training runs (:mod:`pipeline.identify.validation`; ``problems``:
    the training runs', for their static tilts' standard errors), on ``engine``."""
    tilt_sd = {pr.run: float(np.hypot(pr.nuisance_sd.get("alignment.tilt_x_deg", 0.0),
                                      pr.nuisance_sd.get("alignment.tilt_y_deg", 0.0)))
               for pr in problems}
    cal = calibration({n: after[n].record for n in split.training},
                      {n: runs[n].run.kind for n in split.training}, tilt_sd)
    job = PredictJob(runs, tuple(params), x, cal,
                     {n: after[n].comparison for n in split.validation}, campaign_name)
    with engine.session(job, tasks=len(split.validation)) as session:
        predicted = session.map(predict_run, list(split.validation))
    return cal, dict(zip(split.validation, predicted, strict=True))


def identify_campaign(campaign: Campaign, settings: IdentifySettings, processed: str,
                      progress: Callable[[str], None] | None = None,
                      workers: int | None = None,
                      sweep: Mapping[str, Any] | None = None,
                      engine: Engine | None = None) -> Identification:
    """Identify the campaign's parameters (module docstring) on ``engine`` (an opened
    :mod:`pipeline.core.engine` engine; default: the local one with ``workers``
    processes). ``sweep``: the ``[uncertainty.parameters]`` distributions by name (a held
    parameter's spread)."""
    engine = engine if engine is not None else LocalEngine(workers)
    # a run whose build failed is listed on the campaign page; the fit goes on without it
    failed = {n for n, r in campaign.runs.items() if run_failure(
        run_paths(campaign, r, processed).outputs()) is not None}
    if failed and progress:
        progress(f"left out (their build failed): {', '.join(sorted(failed))}")
    kinds = {r.name: r.kind for r in campaign.runs.values() if r.name not in failed}
    motion = [r for r in campaign.runs.values()
              if r.kind in MOTION_KINDS and r.name not in failed]
    templates = {}
    for r in motion:
        assert r.scenario is not None
        templates[r.name] = model.load_scenario(r.scenario)
    vehicle_sets = {n: tuple(p.name for p in s.modules.values()) for n, s in templates.items()}
    if failed and settings.training is not None:  # the manifest's split, without them
        settings = dataclasses.replace(settings, training=tuple(
            n for n in settings.training if n not in failed))
    if failed and settings.validation is not None:
        settings = dataclasses.replace(settings, validation=tuple(
            n for n in settings.validation if n not in failed))
    split = split_runs(settings, kinds, vehicle_sets)
    models = models_of(campaign, templates)
    # the manifest's parameters are checked before any processed file is read
    params = None if settings.parameters is None else \
        [resolve(s, models, settings) for s in settings.parameters]
    if params is not None:
        check_moves(params, split, models, settings)
    runs = {name: load_run(campaign, campaign.runs[name], processed)
            for name in (*split.training, *split.validation)}
    if params is None:
        params = [resolve(s, models, settings) for s in default_parameters(models, split, runs)]
    problems = []
    for name in split.training:
        d = runs[name]
        with located(d.files[2]):
            scenario = simulated_scenario(d.template, d.sim, d.files[2], d.pwm)
            problems.append(prepare(name, d.run.kind, scenario, d.sim, d.measured,
                                    d.comparison))
    with SimulationPool(problems, engine=engine) as pool:
        fit = identify(problems, params, pool, max_evaluations=settings.max_evaluations,
                       correlation_limit=settings.correlation_limit, progress=progress,
                       sweep=sweep)
    names = [*split.training, *split.validation]
    if progress:
        progress(f"redoing {len(names)} run simulations and comparisons")
    with engine.session(RedoJob(runs, tuple(params), fit.x, campaign.name),
                        tasks=len(names)) as session:
        redone = session.map(redo_run, names)
    after = dict(zip(names, redone, strict=True))
    cal, predictions = predict_validation(runs, split, params, fit.x, after, problems,
                                          campaign.name, engine)
    files = tuple(dict.fromkeys(f for d in runs.values() for f in d.files))
    return Identification(split, fit, tuple(problems),
                          {n: runs[n].comparison for n in names}, after, files,
                          predictions, cal, assess(problems, fit.residuals))
