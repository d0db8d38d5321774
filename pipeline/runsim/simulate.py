"""Run-matched simulation: the manifest's scenario started from the run's measured state.

For one hydrostatic or hydrodynamic run:

1. find sim t = 0 (release / onset, :mod:`pipeline.runsim.events`; a manifest value overrides);
2. estimate the tilt of the tracking frame (``R = R_tilt Rz(psi)``, :mod:`pipeline.core.frames`):
   ``static`` from the held segment before the event, where the modules rest at a known
   equilibrium (level modules: the hydrodynamic runs); ``zero`` (the hydrostatic runs, whose
   held pose is not an equilibrium); ``joint``: start from the static (or zero) estimate, then
   minimise over the tilt's two angles the position residual that the yaw-restricted Umeyama
   alignment of measured against simulated positions leaves (Gauss-Newton, one
   re-simulation per evaluation) until a step is below ``tilt_tolerance_deg``;
3. initial state: the reference module's (the first one with ``[initial]`` in the template)
   measured pose at the event, de-tilted, then moved rigidly (rotation about the vertical and
   translation, which the dynamics do not see) onto the template's initial position and yaw;
   after a held segment the modules start from rest (pose: mean of the segment's last
   ``rest_s``; nu = 0), otherwise nu comes from finite differences of the filtered pose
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
from typing import Any

import numpy as np
import pandas as pd

import model
from model.rotation import axis_angle_matrix, quat_from_matrix, rotation_matrix
from pipeline.core.errors import CompareError
from pipeline.core.frames import RigidTransform, mean_quaternion, rot_z, split_tilt_yaw, umeyama_yaw
from pipeline.core.posetable import (
    body_velocities,
    check_bodies,
    drop_invalid,
    interpolate_pose,
    positions,
    quaternions,
    spline_pose,
)
from pipeline.runsim.events import EventReport, EventSettings, find_event, static_window
from pipeline.runsim.tilt import static_tilt

TILT_MODES = ("auto", "zero", "static", "joint")
KIND_EVENT = {"hydrostatic": "release", "hydrodynamic": "onset"}


@dataclass(frozen=True)
class SimOptions:
    """Settings of the run-matched simulation.

    Attributes:
        tilt: ``auto`` (``static`` for hydrodynamic runs, ``zero`` for hydrostatic runs),
            ``zero``, ``static`` or ``joint`` (see the module docstring).
        rate: output rate, Hz (None: the template's).
        duration: simulated time after the event, s (None: to the end of the record).
        static_max_s: longest held segment used for the static tilt, s.
        static_guard_s: gap between the static segment and the event (filter smear), s.
        rest_s: last part of the static segment averaged for the initial pose, s.
        refine_window_s: motion fitted by the release-time refinement, s after the event.
        refine_search_s: largest shift of the release-time refinement, s.
        max_iterations: iterations of the ``joint`` tilt estimate.
        tilt_tolerance_deg: convergence of the ``joint`` tilt estimate, degrees.
        events: release / onset detection settings.
    """

    tilt: str = "auto"
    rate: float | None = None
    duration: float | None = None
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
            raise CompareError("simulate-run", f"tilt must be one of {', '.join(TILT_MODES)}, "
                                               f"got {self.tilt!r}")
        for name in ("rate", "duration"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise CompareError("simulate-run", f"{name} must be positive, got {v}")
        if self.max_iterations < 1:
            raise CompareError("simulate-run", "max_iterations must be at least 1")


@dataclass(frozen=True)
class RunSimulation:
    """A run-matched simulation and how it was set up.

    Attributes:
        table: the simulated pose table (sim time: t = 0 at the event).
        scenario: the scenario simulated.
        event: where t = 0 is in the run's time base.
        tilt: R_tilt of the tracking frame used for the initial state.
        tilt_method: how it was obtained.
        placement: tracking -> model transform applied to the measured state at the event.
        reference: the module whose measured state started the simulation.
        iterations: tilt of each ``joint`` iteration, degrees (rpy), with its Umeyama residual.
        notes: remarks for the report (fallbacks taken).
    """

    table: pd.DataFrame
    scenario: model.Scenario
    event: EventReport
    tilt: np.ndarray
    tilt_method: str
    placement: RigidTransform
    reference: str
    state_method: str = ""
    velocity_at_event: tuple[float, ...] = ()
    iterations: tuple[dict[str, Any], ...] = ()
    notes: tuple[str, ...] = ()

    def metadata(self) -> dict[str, Any]:
        """JSON-ready record stored in sim.parquet's metadata under ``run_simulation``."""
        ref = self.scenario.initial[self.reference]
        tilt_t = RigidTransform(self.tilt, np.zeros(3))
        return {
            "event": self.event.document(),
            "reference_body": self.reference,
            "tilt": {"method": self.tilt_method, "quaternion": tilt_t.quaternion.tolist(),
                     "rpy_deg": tilt_t.rpy_deg.tolist(), "angle_deg": tilt_t.angle_deg},
            "initial_state_alignment": self.placement.inverse().document(),
            "initial_state": {"position_m": ref.position.tolist(),
                              "quaternion": ref.quaternion.tolist(),
                              "velocity": ref.velocity.tolist(),
                              "method": self.state_method,
                              "velocity_at_event_fd": list(self.velocity_at_event)},
            "iterations": list(self.iterations),
            "inputs": sorted(self.scenario.inputs),
            "duration_s": float(self.table["t"].iloc[-1]),
            "rate_hz": self.scenario.rate,
            "notes": list(self.notes),
        }


def check_scenario_bodies(scenario: model.Scenario, bodies: Sequence[str], where: str) -> None:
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
        raise CompareError(where, "the scenario does not match the run's bodies: "
                                  + "; ".join(parts) + f" (scenario modules: {sorted(mods)}, "
                                  f"run bodies: {sorted(tracked)}); fix the run's bodies or "
                                  "its scenario")


def _reference(scenario: model.Scenario) -> str:
    for name in scenario.modules:
        if name in scenario.initial:
            return name
    raise CompareError(scenario.source, "the scenario gives no [initial] state")


def _with_fits(scenario: model.Scenario, fits: Mapping[str, Mapping[str, Any]],
               where: str) -> model.Scenario:
    """Replace thruster curves by thrust-fit documents (``MODULE.THRUSTER -> document``)."""
    if not fits:
        return scenario
    modules = dict(scenario.modules)
    for key, doc in fits.items():
        mod, _, thr = key.partition(".")
        if mod not in modules or thr not in [t.name for t in modules[mod].thrusters]:
            known = [f"{m}.{t.name}" for m, p in modules.items() for t in p.thrusters]
            raise CompareError(where, f"thrust fit for {key!r} names no thruster of the "
                                      f"scenario; use one of {known}")
        try:
            curve = model.ThrustCurve.from_fit(doc)
        except model.ModelError as err:
            raise CompareError(where, f"thrust fit for {key}: {err.message}") from err
        p = modules[mod]
        modules[mod] = replace(p, thrusters=tuple(
            replace(t, curve=curve) if t.name == thr else t for t in p.thrusters))
    return replace(scenario, modules=modules)


def pwm_inputs(pwm: pd.DataFrame, t_event: float, scenario: model.Scenario,
               where: str = "pwm") -> dict[str, model.InputSignal]:
    """Thruster inputs from a PWM table (``t, MODULE.THRUSTER ...`` in us), sim time."""
    known = {f"{m}.{t.name}" for m, p in scenario.modules.items() for t in p.thrusters}
    chans = [c for c in pwm.columns if c != "t"]
    bad = [c for c in chans if c not in known]
    if bad:
        raise CompareError(where, f"PWM channel {bad[0]!r} names no thruster of the scenario "
                                  f"(thrusters: {sorted(known)}); fix the run's pwm_channels")
    t = pwm["t"].to_numpy(dtype=float) - t_event
    out = {}
    for c in chans:
        v = pwm[c].to_numpy(dtype=float)
        ok = np.isfinite(v)
        tc, vc = t[ok], v[ok]
        if len(tc) == 0:
            raise CompareError(where, f"PWM channel {c!r} holds no finite value")
        before = np.flatnonzero(tc <= 0.0)
        v0 = vc[before[-1]] if len(before) else vc[0]
        after = tc > 0.0
        ts = np.concatenate([[0.0], tc[after]])
        vs = np.concatenate([[v0], vc[after]])
        keep = np.concatenate([[True], np.diff(ts) > 0])
        out[c] = model.InputSignal("pwm", ts[keep], vs[keep], "previous")
    return out


def _shifted_template_inputs(scenario: model.Scenario) -> dict[str, model.InputSignal]:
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


@dataclass(frozen=True)
class MeasuredState:
    """The measured state that starts the simulation (tracking frame).

    Attributes:
        positions: body -> position at the event, m.
        quaternions: body -> attitude at the event.
        velocity: the reference body's nu at the event (body frame, frame-invariant).
        method: how it was taken.
        velocity_at_event: nu from finite differences at the event (a check when at rest).
    """

    positions: Mapping[str, np.ndarray]
    quaternions: Mapping[str, np.ndarray]
    velocity: np.ndarray
    method: str
    velocity_at_event: np.ndarray


def _mean_quat(q: np.ndarray) -> np.ndarray:
    m = mean_quaternion(q)
    return m if m @ q[-1] >= 0 else -m


def measured_state(measured: pd.DataFrame, bodies: Sequence[str], reference: str,
                   t_event: float, rest: tuple[float, float] | None) -> MeasuredState:
    """Pose and velocity at the event.

    After a held, static segment (``rest``: its last part, s) the modules start from rest:
    pose = mean over ``rest`` (noise averaged), nu = 0. Otherwise the pose interpolated at
    the event and nu from central finite differences of the filtered pose (eq. 3 inverted).
    """
    t = measured["t"].to_numpy(dtype=float)
    p, q = positions(measured, reference), quaternions(measured, reference)
    nu_all = body_velocities(t, p, q)
    nu_ev = np.array([np.interp(t_event, t, nu_all[:, k]) for k in range(6)])
    pos, att = {}, {}
    if rest is not None:
        sel = (t >= rest[0]) & (t <= rest[1])
        for b in bodies:
            pos[b] = positions(measured, b)[sel].mean(axis=0)
            att[b] = _mean_quat(quaternions(measured, b)[sel])
        return MeasuredState(pos, att, np.zeros(6),
                             f"at rest: mean pose over {rest[0]:.3f}..{rest[1]:.3f} s, nu = 0",
                             nu_ev)
    for b in bodies:
        pb, qb = interpolate_pose(t, positions(measured, b), quaternions(measured, b),
                                  np.array([t_event]))
        pos[b], att[b] = pb[0], qb[0]
    return MeasuredState(pos, att, nu_ev, "pose at the event, nu by central finite "
                                          "differences of the filtered pose", nu_ev)


def initial_placement(state: MeasuredState, reference: str, tilt: np.ndarray,
                      template: model.InitialState) -> tuple[model.InitialState, RigidTransform]:
    """The reference module's initial state in the model frame and the placement used.

    The placement ``P`` (tracking -> model) is ``x -> Rz(dpsi) R_tilt^T x + c``, with dpsi
    and c chosen so that the reference body lands on the template's initial yaw and position.
    """
    p0, q0 = state.positions[reference], state.quaternions[reference]
    r_detilt = tilt.T @ rotation_matrix(q0)
    _, yaw_meas = split_tilt_yaw(r_detilt)
    _, yaw_tmpl = split_tilt_yaw(rotation_matrix(template.quaternion))
    rot = rot_z(yaw_tmpl - yaw_meas) @ tilt.T
    placement = RigidTransform(rot, template.position - rot @ p0)
    q_model = quat_from_matrix(rot @ rotation_matrix(q0))
    if np.dot(q_model, q0) < 0:
        q_model = -q_model
    init = model.InitialState(position=np.array(template.position), quaternion=q_model,
                              velocity=np.array(state.velocity))
    return init, placement


def _simulate_once(template: model.Scenario, reference: str, state: MeasuredState,
                   tilt: np.ndarray, inputs: Mapping[str, model.InputSignal],
                   duration: float, rate: float) -> tuple[pd.DataFrame, model.Scenario,
                                                          RigidTransform]:
    init, placement = initial_placement(state, reference, tilt, template.initial[reference])
    scenario = replace(template, initial={reference: init}, inputs=dict(inputs),
                       duration=duration, rate=rate)
    return model.simulate(scenario), scenario, placement


def _rotvec(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (rad) of unit quaternions (n, 4), the log map."""
    q = np.where(q[:, :1] < 0, -q, q)
    v = q[:, 1:]
    s = np.linalg.norm(v, axis=1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[:, :1])
    return np.where(s > 1e-12, v * angle / np.maximum(s, 1e-300), 2.0 * v)


def refine_event_time(measured: pd.DataFrame, sim: pd.DataFrame, bodies: Sequence[str],
                      state: MeasuredState, t_event: float, window_s: float,
                      search_s: float) -> tuple[float, float, float]:
    """Least-squares time shift of a simulated start from rest against the measured motion.

    A simulation started from rest at the held pose with inputs fixed in sim time does not
    depend on when the motion started, so the start is found by shifting the measurement.
    The motion since the start is compared frame-invariantly: per body the rotation vector
    of ``u_0* (x) u(tau)`` (rad) and ``R_0^T (p(tau) - p_0)`` (m), over ``tau`` in
    [0, window_s]. The simulated motion is scaled by an amplitude ratio ``k`` fitted in closed
    form at each shift (``k = <s, m> / <s, s>``), so that a model whose acceleration is off
    by some per cent (wrong inertia, a rod mass the model lacks) does not bias the start;
    the shift minimises ``|m|^2 - <s, m>^2 / |s|^2``.

    Returns:
        (refined t_event, RMS misfit per component, amplitude ratio k).
    """
    from scipy.optimize import minimize_scalar

    from model.rotation import quat_conjugate, quat_multiply

    tm = measured["t"].to_numpy(dtype=float)
    ts = sim["t"].to_numpy(dtype=float)
    if ts[-1] < window_s or int(np.sum(ts <= window_s)) < 5:
        return t_event, float("nan"), float("nan")
    sims, meas = [], []
    for b in bodies:
        ps, qs = positions(sim, b), quaternions(sim, b)
        sims.append((ps, qs, rotation_matrix(qs[0])))
        q0 = np.asarray(state.quaternions[b])
        meas.append((q0, rotation_matrix(q0), state.positions[b], positions(measured, b),
                     quaternions(measured, b)))

    def parts(delta: float) -> tuple[float, float, float, int]:
        start = t_event + delta
        k = np.flatnonzero((tm >= start) & (tm <= start + window_s))
        tau = tm[k] - start
        ss = sm = mm = 0.0
        for (ps, qs, rs0), (q0, r0, p0, pm, qm) in zip(sims, meas, strict=True):
            pi, qi = spline_pose(ts, ps, qs, tau)
            s_vec = np.hstack([_rotvec(quat_multiply(quat_conjugate(qs[0]), qi)),
                               (pi - ps[0]) @ rs0])
            m_vec = np.hstack([_rotvec(quat_multiply(quat_conjugate(q0), qm[k])),
                               (pm[k] - p0) @ r0])
            ss += float(np.sum(s_vec * s_vec))
            sm += float(np.sum(s_vec * m_vec))
            mm += float(np.sum(m_vec * m_vec))
        return ss, sm, mm, len(k) * len(sims) * 6

    def cost(delta: float) -> float:
        ss, sm, mm, n = parts(delta)
        return (mm - sm * sm / ss) / n if ss > 0 else mm / n

    lo = max(-search_s, tm[0] - t_event)
    hi = min(search_s, tm[-1] - t_event - window_s)
    if hi <= lo:
        return t_event, float("nan"), float("nan")
    grid = np.linspace(lo, hi, 61)
    costs = [cost(d) for d in grid]
    i = int(np.argmin(costs))
    a, b = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = minimize_scalar(cost, bounds=(a, b), method="bounded", options={"xatol": 1e-5})
    ss, sm, _, _ = parts(float(res.x))
    return t_event + float(res.x), float(np.sqrt(max(res.fun, 0.0))), sm / ss if ss else 1.0


def _tilt_of(v: np.ndarray) -> np.ndarray:
    """Tilt matrix of a horizontal rotation vector ``[a, b]`` (rad): Rodrigues' formula."""
    w = np.array([v[0], v[1], 0.0])
    angle = float(np.linalg.norm(w))
    if angle < 1e-15:
        return np.eye(3)
    return axis_angle_matrix(w / angle, angle)


def _vec_of(tilt: np.ndarray) -> np.ndarray:
    """Horizontal rotation vector ``[a, b]`` (rad) of a tilt matrix."""
    c = np.clip((np.trace(tilt) - 1) / 2, -1.0, 1.0)
    angle = float(np.arccos(c))
    axis = np.array([tilt[2, 1] - tilt[1, 2], tilt[0, 2] - tilt[2, 0]])
    s = np.sin(angle)
    return axis * (angle / (2 * s)) if s > 1e-12 else axis / 2


def _position_residuals(measured: pd.DataFrame, sim: pd.DataFrame, bodies: Sequence[str],
                        t_event: float, tilt: np.ndarray,
                        idx: np.ndarray) -> tuple[np.ndarray, RigidTransform]:
    """Measured minus aligned simulated positions (m) of all bodies at the measured samples
    ``idx``, the alignment being the yaw-restricted Umeyama with the given tilt. Before its
    start the simulation holds its initial pose (the modules were held there)."""
    tm = measured["t"].to_numpy(dtype=float)[idx] - t_event
    ts = sim["t"].to_numpy(dtype=float)
    tau = np.clip(tm, ts[0], ts[-1])
    xs, ys = [], []
    for b in bodies:
        xs.append(spline_pose(ts, positions(sim, b), quaternions(sim, b), tau)[0])
        ys.append(positions(measured, b)[idx])
    x, y = np.concatenate(xs), np.concatenate(ys)
    tr, _ = umeyama_yaw(x, y, tilt)
    return (y - tr.apply_points(x)).ravel(), tr


def simulate_run(template: model.Scenario, kind: str, bodies: Sequence[str],
                 measured: pd.DataFrame, *, manifest_time: float | None = None,
                 pwm: pd.DataFrame | None = None,
                 fits: Mapping[str, Mapping[str, Any]] | None = None,
                 options: SimOptions | None = None,
                 where: str = "simulate-run") -> RunSimulation:
    """Simulate a run from its measured initial state (module docstring: the steps).

    Args:
        template: the run's scenario (from the manifest).
        kind: ``hydrostatic`` (free decay: release) or ``hydrodynamic`` (thrust step: onset).
        bodies: the run's tracked bodies (must equal the scenario's modules).
        measured: the filtered pose table (tracking frame, run time base).
        manifest_time: the manifest's release_time / onset_time (overrides the detection).
        pwm: the run's PWM table (``t, MODULE.THRUSTER ...``, us), if any.
        fits: ``MODULE.THRUSTER -> thrust-fit document``.
        options: settings.
        where: file name for error messages.

    Raises:
        CompareError: bodies not matching, a body missing from the data, no motion, ...
    """
    opts = options or SimOptions()
    if kind not in KIND_EVENT:
        raise CompareError(where, f"a {kind} run has no motion to simulate; only hydrostatic "
                                  "and hydrodynamic runs are simulated")
    check_scenario_bodies(template, bodies, where)
    check_bodies(measured, bodies, where)
    measured, n_invalid = drop_invalid(measured, bodies, where)
    template = _with_fits(template, fits or {}, where)
    event = find_event(measured, bodies, KIND_EVENT[kind], manifest_time, pwm, opts.events,
                       where)
    t = measured["t"].to_numpy(dtype=float)
    t_event = event.t_event
    duration = t[-1] - t_event if opts.duration is None else opts.duration
    if duration <= 0:
        raise CompareError(where, f"the event at {t_event:.3f} s leaves no record to simulate")
    rate = opts.rate or template.rate
    if duration * rate < 10:
        raise CompareError(where, f"only {duration:.3f} s after the event at {t_event:.3f} s; "
                                  "too short to compare")
    if pwm is not None:
        inputs = pwm_inputs(pwm, t_event, template, where)
    elif event.event == "onset":
        inputs = _shifted_template_inputs(template)
    else:
        inputs = dict(template.inputs)
    reference = _reference(template)
    win = static_window(t[0], t_event, opts.static_guard_s, opts.static_max_s)
    moving = event.detected is not None and \
        event.detected < t_event - opts.events.manifest_tolerance_s
    if moving and win is not None:
        # a manifest time after the motion started: nothing before it is static; keep the
        # held segment before the detected start for the tilt, and start from the motion
        win = static_window(t[0], event.detected, opts.static_guard_s, opts.static_max_s)
    rest = None if win is None or moving else (max(win[0], win[1] - opts.rest_s), win[1])
    state = measured_state(measured, bodies, reference, t_event, rest)

    mode = opts.tilt
    if mode == "auto":
        mode = "static" if kind == "hydrodynamic" else "zero"
    notes: list[str] = []
    if n_invalid:
        notes.append(f"{n_invalid} measured samples without a finite pose were left out")
    tilt, method = np.eye(3), "zero: tracking frame assumed level (held pose not an equilibrium)"
    if mode in ("static", "joint"):
        if win is None:
            notes.append("no static segment before the event: tilt taken as zero")
            method = "zero: no static segment before the event"
        elif mode == "static" or kind == "hydrodynamic":
            tilt = static_tilt(measured, bodies, win)
            method = (f"static: level equilibrium over {win[0]:.2f}..{win[1]:.2f} s "
                      "(mean down axis of the modules)")
    iterations: list[dict[str, Any]] = []
    sim, scenario, placement = _simulate_once(template, reference, state, tilt, inputs,
                                              duration, rate)
    if rest is not None and not event.from_manifest and event.signal != "pwm":
        t_new, misfit, ratio = refine_event_time(measured, sim, bodies, state, t_event,
                                                 opts.refine_window_s, opts.refine_search_s)
        if np.isfinite(misfit):
            event = replace(event, t_event=t_new, detected=t_new, method=(
                f"{event.method}; then a least-squares time shift of the simulated start "
                f"from rest against the first {opts.refine_window_s:g} s of measured motion "
                f"(shift {t_new - t_event:+.4f} s, amplitude ratio measured/simulated "
                f"{ratio:.3f}, RMS misfit {misfit:.2g})"))
            t_event = t_new
    if mode == "joint":
        # Gauss-Newton over the tilt's two angles and the event time; a tilt evaluation
        # re-simulates from the initial state de-tilted by the candidate (forward
        # differences: 1 mrad, 1 ms); the time only shifts the measured samples
        tm = t - t_event
        idx = np.flatnonzero((tm >= 0.1) & (tm <= duration - 0.1))
        refine_time = not event.from_manifest and event.signal != "pwm"

        def residuals(p: np.ndarray, out) -> np.ndarray:
            return _position_residuals(measured, out[0], bodies, t_event + p[2],
                                       _tilt_of(p[:2]), idx)[0]

        def simulate_at(p: np.ndarray):
            return _simulate_once(template, reference, state, _tilt_of(p[:2]), inputs,
                                  duration, rate)

        p = np.array([*_vec_of(tilt), 0.0])
        out = simulate_at(p)
        res = residuals(p, out)
        converged = False
        steps = (1e-3, 1e-3, 1e-3)
        for _ in range(opts.max_iterations):
            cols = []
            for k, h in enumerate(steps[: 3 if refine_time else 2]):
                dp = np.zeros(3)
                dp[k] = h
                o = simulate_at(p + dp) if k < 2 else out
                cols.append((residuals(p + dp, o) - res) / h)
            step, *_ = np.linalg.lstsq(np.column_stack(cols), -res, rcond=None)
            step = np.concatenate([step, np.zeros(3 - len(step))])
            p_new = p + step
            out_new = simulate_at(p_new)
            res_new = residuals(p_new, out_new)
            iterations.append({"tilt_rpy_deg": RigidTransform(_tilt_of(p_new[:2]), np.zeros(3))
                               .rpy_deg.tolist(), "time_shift_s": float(p_new[2]),
                               "rms_residual_m": float(np.sqrt(np.mean(res_new**2) * 3)),
                               "change_deg": float(np.degrees(np.linalg.norm(step[:2])))})
            if res_new @ res_new <= res @ res:
                p, res, out = p_new, res_new, out_new
            if iterations[-1]["change_deg"] < opts.tilt_tolerance_deg and abs(step[2]) < 1e-4:
                converged = True
                break
        if not converged:
            notes.append(f"joint tilt estimate did not converge to "
                         f"{opts.tilt_tolerance_deg} deg in {opts.max_iterations} iterations")
        tilt = _tilt_of(p[:2])
        sim, scenario, placement = out
        if refine_time and p[2] != 0.0:
            event = replace(event, t_event=t_event + float(p[2]),
                            detected=t_event + float(p[2]),
                            method=f"{event.method}; adjusted by {p[2]:+.4f} s jointly with "
                                   "the tilt")
        method = (f"joint: least squares over the tilt (and the release time) of the "
                  f"position residual left by the yaw-restricted Umeyama alignment "
                  f"(Gauss-Newton, {len(iterations)} iterations, each re-simulating); "
                  f"last step {iterations[-1]['change_deg']:.2g} deg")
    return RunSimulation(table=sim, scenario=scenario, event=event, tilt=tilt,
                         tilt_method=method, placement=placement, reference=reference,
                         state_method=state.method,
                         velocity_at_event=tuple(float(v) for v in state.velocity_at_event),
                         iterations=tuple(iterations), notes=tuple(notes))
