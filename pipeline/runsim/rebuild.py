"""The scenario a run-matched simulation ran, rebuilt from its record (nothing detected again).

simulate-run stores how it set the simulation up in sim.parquet's ``run_simulation`` record
(event, reference module, initial state, duration, rate). With the run's template (its
thrust fits applied, :func:`~pipeline.runsim.inputs.with_fits`) and its PWM table, the record
gives back the scenario :func:`~pipeline.runsim.simulate.simulate_once` simulated: the
identification's run problems and the sweep's runs start from it.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

import model
from pipeline.core.errors import CompareError
from pipeline.runsim.inputs import sim_inputs
from pipeline.runsim.record import RunSimulation, run_simulation_of


def rebuilt_scenario(template: model.Scenario, record: RunSimulation,
                     pwm: pd.DataFrame | None) -> model.Scenario:
    """``template`` (thrust fits applied) started from the record's initial state of its
    reference module, with the inputs from the record's event time (``pwm``: the run's PWM
    table, us), its duration (s) and output rate (Hz)."""
    s = record.initial_state
    init = model.InitialState(np.array(s.position_m), np.array(s.quaternion),
                              np.array(s.velocity))
    inputs = sim_inputs(template, record.event.event, record.event.t_event, pwm)
    return replace(template, initial={record.reference_body: init}, inputs=dict(inputs),
                   duration=record.duration_s, rate=record.rate_hz)


def simulated_scenario(template: model.Scenario, sim: pd.DataFrame, sim_path: str | Path,
                       pwm: pd.DataFrame | None) -> model.Scenario:
    """The scenario of the simulated table ``sim`` (read from ``sim_path``), rebuilt from
    its record (:func:`rebuilt_scenario`); a table without one is an error naming the
    file."""
    record = run_simulation_of(sim, sim_path)
    if record is None:
        raise CompareError(sim_path, "not written by simulate-run (no run_simulation "
                                     "record); rebuild it with simulate-run")
    return rebuilt_scenario(template, record, pwm)
