"""Run-matched simulation: the manifest's scenario started from the run's measured state.

For one hydrostatic or hydrodynamic run:

1. find sim t = 0 (release / onset, :mod:`pipeline.runsim.events`; a manifest value overrides);
2. estimate the tilt of the tracking frame (``R = R_tilt Rz(psi)``, :mod:`pipeline.core.frames`):
   ``static`` from the held segment before the event, where the modules rest at a known
   equilibrium (level modules: the hydrodynamic runs); ``zero`` (the hydrostatic runs, whose
   held pose is not an equilibrium); ``joint``: start from the static (or zero) estimate, then
   minimise over the tilt's two angles (and a detected event time) the position residual that
   the yaw-restricted Umeyama alignment of measured against simulated positions leaves
   (:func:`scipy.optimize.least_squares`, one re-simulation per evaluation;
   :mod:`pipeline.runsim.refine`) until a step is below ``tilt_tolerance_deg``;
3. initial state: the reference module's (the first one with ``[initial]`` in the template)
   measured pose at the event, de-tilted, then moved rigidly (rotation about the vertical and
   translation, which the dynamics do not see) onto the template's initial position and yaw;
   after a held segment the modules start from rest (pose: mean of the segment's last
   ``rest_s``; nu = 0; with a ``static`` tilt level, the equilibrium that tilt assumes,
   since the rest mean differs from it only by tracking noise, which would otherwise tilt
   the thrust), otherwise nu comes from finite differences of the filtered pose
   (frame-invariant); the other modules are placed by the joints;
4. inputs: the PWM table's commands shifted to sim time (value in force at the event held at
   t = 0); thrust curves from the thrust fits; without a PWM table the template's inputs,
   shifted so that their first change falls on the onset;
5. simulate to the end of the measured record (or ``duration``);
6. a detected (not manifest, not PWM) start from rest is refined by a least-squares time
   shift of the simulated motion against the measured one (:func:`refine_event_time`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

import model
from pipeline.core.errors import CompareError
from pipeline.core.frames import RigidTransform
from pipeline.core.posetable import check_bodies, drop_invalid
from pipeline.core.stages import HYDRODYNAMIC, HYDROSTATIC
from pipeline.runsim.document import TransformRecord, concerning
from pipeline.runsim.events import (
    EventReport,
    EventSettings,
    detect_pwm_onset,
    find_event,
    static_window,
)
from pipeline.runsim.inputs import sim_inputs, with_fits
from pipeline.runsim.record import InitialStateRecord, RunSimulation, TiltEstimate
from pipeline.runsim.refine import TiltFit, TiltProblem, refine_event_time, refine_tilt, tilt_of
from pipeline.runsim.state import (
    MeasuredState,
    initial_placement,
    measured_state,
    tilt_from_level_deg,
)
from pipeline.runsim.tilt import static_tilt

TILT_MODES = ("auto", "zero", "static", "joint")
KIND_EVENT = {HYDROSTATIC: "release", HYDRODYNAMIC: "onset"}


@dataclass(frozen=True)
class SimOptions:
    """Settings of the run-matched simulation.

    Attributes:
        tilt: ``auto`` (``static`` for hydrodynamic runs, ``zero`` for hydrostatic runs),
            ``zero``, ``static`` or ``joint`` (see the module docstring).
        rate_hz: output rate, Hz (None: the template's).
        duration_s: simulated time after the event, s (None: to the end of the record).
        static_max_s: longest held segment used for the static tilt, s.
        static_guard_s: gap between the static segment and the event (filter smear), s.
        rest_s: last part of the static segment averaged for the initial pose, s.
        refine_window_s: motion fitted by the release-time refinement, s after the event.
        refine_search_s: largest shift of the release-time refinement, s.
        max_iterations: iterations of the ``joint`` tilt estimate (at most
            ``2 max_iterations + 1`` evaluations of its residual).
        tilt_tolerance_deg: convergence of the ``joint`` tilt estimate, degrees.
        events: release / onset detection settings.
    """

    tilt: str = "auto"
    rate_hz: float | None = None
    duration_s: float | None = None
    static_max_s: float = 5.0
    static_guard_s: float = 0.15
    rest_s: float = 0.5
    refine_window_s: float = 3.0
    refine_search_s: float = 0.3
    max_iterations: int = 6
    tilt_tolerance_deg: float = 0.005
    events: EventSettings = field(default_factory=EventSettings)

    def __post_init__(self) -> None:
        if self.tilt not in TILT_MODES:
            raise CompareError(None, f"tilt must be one of {', '.join(TILT_MODES)}, "
                                     f"got {self.tilt!r}", key="tilt")
        for name in ("rate_hz", "duration_s"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise CompareError(None, f"{name} must be positive, got {v}", key=name)
        if self.max_iterations < 1:
            raise CompareError(None, "max_iterations must be at least 1", key="max_iterations")


@dataclass(frozen=True)
class Sources:
    """The files a run simulation's inputs came from, for error messages (None: unknown).

    Attributes:
        measured: the filtered pose table. pwm: the PWM table. scenario: the scenario.
        fits: ``MODULE.THRUSTER`` -> thrust-fit file.
    """

    measured: Path | None = None
    pwm: Path | None = None
    scenario: Path | None = None
    fits: Mapping[str, Path] = field(default_factory=dict)


@dataclass(frozen=True)
class SimulatedRun:
    """A run-matched simulation: the simulated table, the scenario simulated, the record.

    Attributes:
        table: the simulated pose table (sim time: t = 0 at the event; model frame).
        scenario: the scenario simulated (initial state and inputs of the run).
        record: how it was set up (stored in the table's metadata).
    """

    table: pd.DataFrame
    scenario: model.Scenario
    record: RunSimulation


def check_scenario_bodies(scenario: model.Scenario, bodies: Sequence[str]) -> None:
    """The run's tracked bodies must be exactly the scenario's modules."""
    mods, tracked = set(scenario.modules), set(bodies)
    if mods != tracked:
        extra = sorted(tracked - mods)
        untracked = sorted(mods - tracked)
        parts = []
        if extra:
            parts.append(f"tracked bodies {extra} are not modules of the scenario")
        if untracked:
            parts.append(f"modules {untracked} are not tracked")
        raise CompareError(None, "the scenario does not match the run's bodies: "
                                 + "; ".join(parts) + f" (scenario modules: {sorted(mods)}, "
                                 f"run bodies: {sorted(tracked)}); fix the run's bodies or "
                                 "its scenario")


def reference_body(scenario: model.Scenario) -> str:
    """The module whose measured state starts the simulation: the first with [initial]."""
    for name in scenario.modules:
        if name in scenario.initial:
            return name
    raise CompareError(scenario.source, "the scenario gives no [initial] state")




def simulate_once(template: model.Scenario, reference: str, state: MeasuredState,
                  tilt: np.ndarray, inputs: Mapping[str, model.InputSignal],
                  duration: float, rate: float, level: bool = False
                  ) -> tuple[pd.DataFrame, model.Scenario, RigidTransform]:
    """One simulation from the measured state de-tilted by ``tilt``: (table, scenario,
    placement tracking -> model); ``level``: see :func:`initial_placement`."""
    init, placement = initial_placement(state, reference, tilt, template.initial[reference],
                                        level)
    scenario = replace(template, initial={reference: init}, inputs=dict(inputs),
                       duration=duration, rate=rate)
    return model.simulate(scenario), scenario, placement


def check_kind(kind: str) -> str:
    """The event of a run kind (``release`` / ``onset``); other kinds have no motion."""
    if kind not in KIND_EVENT:
        raise CompareError(None, f"a {kind} run has no motion to simulate; only hydrostatic "
                                 "and hydrodynamic runs are simulated")
    return KIND_EVENT[kind]


def sim_span(t: np.ndarray, t_event: float, opts: SimOptions,
             template: model.Scenario) -> tuple[float, float]:
    """Simulated duration (s) and output rate (Hz); too short a record is an error."""
    duration = t[-1] - t_event if opts.duration_s is None else opts.duration_s
    if duration <= 0:
        raise CompareError(None, f"the event at {t_event:.3f} s leaves no record to simulate")
    rate = opts.rate_hz or template.rate
    if duration * rate < 10:
        raise CompareError(None, f"only {duration:.3f} s after the event at {t_event:.3f} s; "
                                 "too short to compare")
    return duration, rate


@dataclass(frozen=True)
class Held:
    """The held segment before the event.

    Attributes:
        window: static segment used for the tilt, s (None: none).
        rest: its last part, averaged for a start from rest, s (None: not at rest).
    """

    window: tuple[float, float] | None
    rest: tuple[float, float] | None


def held_segment(t: np.ndarray, event: EventReport, opts: SimOptions) -> Held:
    """The static segment before the event, and whether the modules start from rest.

    A manifest time after the motion started: nothing before it is static; the segment
    before the detected start is kept for the tilt and the state is taken in motion.
    """
    win = static_window(t[0], event.t_event, opts.static_guard_s, opts.static_max_s)
    detected = event.detected
    moving = detected is not None and \
        detected < event.t_event - opts.events.manifest_tolerance_s
    if moving and win is not None and detected is not None:  # (moving implies detected)
        win = static_window(t[0], detected, opts.static_guard_s, opts.static_max_s)
    rest = None if win is None or moving else (max(win[0], win[1] - opts.rest_s), win[1])
    return Held(win, rest)


def tilt_mode(opts: SimOptions, kind: str) -> str:
    """``zero``, ``static`` or ``joint`` (``auto``: static for thrust steps, else zero)."""
    if opts.tilt == "auto":
        return "static" if kind == HYDRODYNAMIC else "zero"
    return opts.tilt


def initial_tilt(measured: pd.DataFrame, bodies: Sequence[str], kind: str, mode: str,
                 held: Held) -> tuple[np.ndarray, str, list[str]]:
    """The tilt the simulation starts from: (R_tilt, method, notes)."""
    if mode not in ("static", "joint"):
        return np.eye(3), "zero: tracking frame assumed level (held pose not an equilibrium)", []
    if held.window is None:
        return (np.eye(3), "zero: no static segment before the event",
                ["no static segment before the event: tilt taken as zero"])
    if mode == "static" or kind == HYDRODYNAMIC:
        win = held.window
        return (static_tilt(measured, bodies, win),
                f"static: level equilibrium over {win[0]:.2f}..{win[1]:.2f} s "
                "(mean down axis of the modules)", [])
    return np.eye(3), "zero: tracking frame assumed level (held pose not an equilibrium)", []


def refine_start(measured: pd.DataFrame, sim: pd.DataFrame, bodies: Sequence[str],
                 state: MeasuredState, event: EventReport, opts: SimOptions) -> EventReport:
    """A detected start from rest, shifted by :func:`refine_event_time` (when it fits)."""
    t_new, misfit, ratio = refine_event_time(measured, sim, bodies, state, event.t_event,
                                             opts.refine_window_s, opts.refine_search_s)
    if not np.isfinite(misfit):
        return event
    return replace(event, t_event=t_new, detected=t_new, method=(
        f"{event.method}; then a least-squares time shift of the simulated start "
        f"from rest against the first {opts.refine_window_s:g} s of measured motion "
        f"(shift {t_new - event.t_event:+.4f} s, amplitude ratio measured/simulated "
        f"{ratio:.3f}, RMS misfit {misfit:.2g})"))


@dataclass(frozen=True)
class JointTilt:
    """The ``joint`` tilt estimate applied to a run.

    Attributes:
        tilt: R_tilt found. event: the event, its time adjusted with the tilt when detected.
        simulation: (table, scenario, placement) at the tilt found. method: for the record.
        fit: the least-squares result. notes: remarks (no convergence).
    """

    tilt: np.ndarray
    event: EventReport
    simulation: tuple[pd.DataFrame, model.Scenario, RigidTransform]
    method: str
    fit: TiltFit
    notes: tuple[str, ...]


def joint_tilt(measured: pd.DataFrame, bodies: Sequence[str], event: EventReport,
               tilt0: np.ndarray, duration: float, opts: SimOptions,
               simulate: Any) -> JointTilt:
    """Least squares over the tilt (and a detected event time) of the position residual
    left by the yaw-restricted Umeyama alignment (:func:`~pipeline.runsim.refine.refine_tilt`);
    ``simulate``: tilt matrix -> (table, scenario, placement)."""
    tm = measured["t"].to_numpy(dtype=float) - event.t_event
    idx = np.flatnonzero((tm >= 0.1) & (tm <= duration - 0.1))
    refine_time = not event.from_manifest and event.signal != "pwm"
    problem = TiltProblem(measured, bodies, event.t_event, idx, simulate, refine_time)
    fit = refine_tilt(problem, tilt0, opts.tilt_tolerance_deg, opts.max_iterations)
    notes = () if fit.converged else (
        f"joint tilt estimate did not converge to {opts.tilt_tolerance_deg} deg in "
        f"{opts.max_iterations} iterations",)
    dt = float(fit.p[2])
    if refine_time and dt != 0.0:
        event = replace(event, t_event=event.t_event + dt, detected=event.t_event + dt,
                        method=f"{event.method}; adjusted by {dt:+.4f} s jointly with the tilt")
    last = fit.iterations[-1].change_deg if fit.iterations else 0.0
    method = (f"joint: least squares over the tilt (and the release time) of the position "
              f"residual left by the yaw-restricted Umeyama alignment (scipy least_squares, "
              f"{len(fit.iterations)} iterations, each re-simulating); last step {last:.2g} deg")
    return JointTilt(tilt_of(fit.p[:2]), event, fit.simulation, method, fit, notes)


def run_record(sim: pd.DataFrame, scenario: model.Scenario, event: EventReport,
               reference: str, tilt: TiltEstimate, placement: RigidTransform,
               state: MeasuredState, iterations: tuple = (),
               notes: Sequence[str] = ()) -> RunSimulation:
    """The record of how the simulation was set up."""
    ref = scenario.initial[reference]
    return RunSimulation(
        event=event, reference_body=reference, tilt=tilt,
        initial_state_alignment=TransformRecord.of(placement.inverse()),
        initial_state=InitialStateRecord(
            tuple(ref.position.tolist()), tuple(ref.quaternion.tolist()),
            tuple(ref.velocity.tolist()), state.method,
            tuple(float(v) for v in state.velocity_at_event)),
        iterations=tuple(iterations), inputs=tuple(sorted(scenario.inputs)),
        duration_s=float(sim["t"].iloc[-1]), rate_hz=scenario.rate, notes=tuple(notes))


def simulate_run(template: model.Scenario, kind: str, bodies: Sequence[str],
                 measured: pd.DataFrame, *, manifest_time: float | None = None,
                 pwm: pd.DataFrame | None = None,
                 fits: Mapping[str, Mapping[str, Any]] | None = None,
                 options: SimOptions | None = None,
                 sources: Sources | None = None,
                 given_tilt: tuple[np.ndarray, str] | None = None) -> SimulatedRun:
    """Simulate a run from its measured initial state (module docstring: the steps).

    Args:
        template: the run's scenario (from the manifest).
        kind: ``hydrostatic`` (free decay: release) or ``hydrodynamic`` (thrust step: onset).
        bodies: the run's tracked bodies (must equal the scenario's modules).
        measured: the filtered pose table (tracking frame, run time base).
        manifest_time: the manifest's release_time_s / onset_time_s (overrides the detection).
        pwm: the run's PWM table (``t, MODULE.THRUSTER ...``, us), if any.
        fits: ``MODULE.THRUSTER -> thrust-fit document``.
        options: settings.
        sources: the files of the inputs, named by the errors about their data.
        given_tilt: ``(R_tilt, method)`` found elsewhere (step 2 skipped), e.g. a validation
            run's from the campaign's frame calibration (:mod:`pipeline.identify.validation`).

    Raises:
        CompareError: bodies not matching, a body missing from the data, no motion, ...
    """
    opts = options or SimOptions()
    src = sources or Sources()
    event_name = check_kind(kind)
    with concerning(src.scenario):
        check_scenario_bodies(template, bodies)
        reference = reference_body(template)
    template = with_fits(template, fits or {}, src.fits)
    with concerning(src.measured):
        check_bodies(measured, bodies, None)  # type: ignore[arg-type]
        measured, n_invalid = drop_invalid(measured, bodies, None)  # type: ignore[arg-type]
    onset = None
    if pwm is not None and event_name == "onset":
        with concerning(src.pwm):
            onset = detect_pwm_onset(pwm, opts.events)
    t = measured["t"].to_numpy(dtype=float)
    with concerning(src.measured):
        event = find_event(measured, bodies, event_name, manifest_time, onset, opts.events)
        duration, rate = sim_span(t, event.t_event, opts, template)
    with concerning(src.pwm):
        inputs = sim_inputs(template, event.event, event.t_event, pwm)
    mode = tilt_mode(opts, kind)
    with concerning(src.measured):
        held = held_segment(t, event, opts)
        state = measured_state(measured, bodies, reference, event.t_event, held.rest)
        tilt, method, notes = initial_tilt(measured, bodies, kind, mode, held)
    if given_tilt is not None:
        tilt, method = given_tilt
    if n_invalid:
        notes.insert(0, f"{n_invalid} measured samples without a finite pose were left out")
    # a static tilt says the modules rest level: started from rest, they start level
    level = mode == "static" and held.window is not None and held.rest is not None
    if level:
        state = replace(state, method=f"{state.method}; roll and pitch: level, the "
                        "equilibrium the static tilt was taken at (measured: "
                        f"{tilt_from_level_deg(state, reference, tilt):.3f} deg from level)")

    def simulate(r: np.ndarray) -> tuple[pd.DataFrame, model.Scenario, RigidTransform]:
        return simulate_once(template, reference, state, r, inputs, duration, rate, level)

    sim, scenario, placement = simulate(tilt)
    if held.rest is not None and not event.from_manifest and event.signal != "pwm":
        event = refine_start(measured, sim, bodies, state, event, opts)
    iterations: tuple = ()
    if mode == "joint":
        jt = joint_tilt(measured, bodies, event, tilt, duration, opts, simulate)
        tilt, event, method = jt.tilt, jt.event, jt.method
        (sim, scenario, placement), iterations = jt.simulation, jt.fit.iterations
        notes.extend(jt.notes)
    record = run_record(sim, scenario, event, reference, TiltEstimate.of(tilt, method),
                        placement, state, iterations, notes)
    return SimulatedRun(sim, scenario, record)
