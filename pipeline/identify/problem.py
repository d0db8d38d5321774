"""One run's part of the least squares: the weighted residual for given parameter values.

Set up once from the run's nominal run-matched simulation and its comparison: the simulated
scenario (its measured initial state, tilt and inputs stay), the compared samples and the
frame alignment the comparison applied (the measured poses mapped into the model frame
once). Each evaluation re-simulates the scenario with the parameters changed
(:func:`model.parameters.scenario_with`) and returns, per fitted channel (the comparison's
primary channels: a free decay's decay angles, rad; a thrust step's positions, m), the
measured minus simulated value divided by the channel's noise level, channel after channel.

Noise level: the standard deviation of the channel over the held segment before the event
(the modules at rest; the filtered tracking noise), floored at :data:`NOISE_FLOOR`; without
a held segment the RMS of the nominal residual (weights then only balance the channels).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

import model
from model.parameters import scenario_with
from model.rotation import axis_angle_matrix, quat_from_matrix, rotation_matrix, rpy_from_quat
from pipeline.compare.alignment import compared_samples, sim_at
from pipeline.compare.compare import model_frame_poses
from pipeline.compare.result import Comparison
from pipeline.core.frames import RigidTransform
from pipeline.core.posetable import EULER_AXES, POSITION_AXES, drop_invalid, wrap_angle
from pipeline.core.posetable import positions as positions_of
from pipeline.core.posetable import quaternions as quaternions_of
from pipeline.identify.covariance import autocorrelation, geyer

NOISE_FLOOR = {"m": 1e-5, "rad": 1e-5}
HELD_S = (5.0, 0.15)  # the held segment: from 5 s to 0.15 s before the event
REST_S = 0.5  # its last part, the initial placement's (SimOptions.rest_s)


@dataclass(frozen=True)
class RunProblem:
    """A training (or validation) run prepared for the fit.

    Attributes:
        run: run name. kind: its kind.
        scenario: the scenario simulated (initial state, inputs, duration, rate of the run;
            nominal modules).
        vehicles: module -> vehicle.
        channels: fitted channels (``BODY.x`` ..., ``BODY.roll`` ...).
        units: their units (``m`` or ``rad``).
        tau: compared samples' sim times, s.
        target: the measured channels at ``tau`` in the model frame, (n, channels).
        sigma: noise level per channel (its unit).
        noise_method: how ``sigma`` was found.
        nuisance_sd: standard errors of what the held segment gave the alignment and the
            initial attitude (:func:`held_nuisance_sd`; ``alignment.KEY``,
            ``initial.KEY``): the priors of the run's nuisance parameters.
        pivot: the point the alignment's rotation turns about, model frame, m: the
            reference module's initial position, onto which the initial placement put its
            measured rest position (a tilt or heading error of the placement turns the
            measured poses about it).
        held: the fitted channels over the held segment, model frame, (m, channels), or
            None without one: the data of the channels' noise models
            (:mod:`pipeline.identify.noise`).
    """

    run: str
    kind: str
    scenario: model.Scenario
    vehicles: Mapping[str, str]
    channels: tuple[str, ...]
    units: tuple[str, ...]
    tau: np.ndarray
    target: np.ndarray
    sigma: np.ndarray
    noise_method: str
    nuisance_sd: Mapping[str, float] = dataclasses.field(default_factory=dict)
    pivot: np.ndarray | None = None
    held: np.ndarray | None = None

    @property
    def size(self) -> int:
        """Residual length."""
        return int(self.target.size)

    def simulate(self, vehicle_values: Mapping[str, float],
                 module_values: Mapping[str, Mapping[str, float]],
                 initial_values: Mapping[str, float] | None = None) -> pd.DataFrame:
        """The run simulated with the given parameter values (``initial_values``: the
        reference module's initial attitude turned, :data:`~pipeline.identify.free.INITIAL`)."""
        scenario = scenario_with(self.scenario, vehicle_values, module_values)
        if initial_values and any(initial_values.values()):
            scenario = turned_initial(scenario, initial_values)
        return model.simulate(scenario, joint_loads=False)

    def predicted(self, sim: pd.DataFrame) -> np.ndarray:
        """The fitted channels of a simulation at ``tau``, (n, channels)."""
        return channel_values(sim, self.channels, self.tau)

    def residual(self, sim: pd.DataFrame, alignment: Mapping[str, float] | None = None
                 ) -> np.ndarray:
        """(measured - simulated) / sigma, channel after channel (angles wrapped);
        ``alignment``: the run's alignment parameters (:data:`~pipeline.identify.free.ALIGNMENT`):
        the simulation read ``time_shift_s`` later, the measured positions turned and
        shifted (:func:`_turned`)."""
        a = alignment or {}
        tau = self.tau
        if a.get("time_shift_s"):
            t = sim["t"].to_numpy(dtype=float)
            tau = np.clip(tau - a["time_shift_s"], t[0], t[-1])
        target = _turned(self.target, list(self.channels), a, self.pivot) if any(
            v for k, v in a.items() if k != "time_shift_s") else self.target
        e = target - channel_values(sim, self.channels, tau)
        for j, u in enumerate(self.units):
            if u == "rad":
                e[:, j] = wrap_angle(e[:, j])
        weighted: np.ndarray = (e / self.sigma).T.ravel()
        return weighted


def turned_initial(scenario: model.Scenario, values: Mapping[str, float]) -> model.Scenario:
    """The scenario with its reference module's initial attitude turned about the model
    frame's axes: ``R = Ry(pitch_deg) Rx(roll_deg) R_0`` (position and body velocity
    kept)."""
    ref = next(iter(scenario.initial))
    init = scenario.initial[ref]
    turn = axis_angle_matrix([0.0, 1.0, 0.0], np.radians(values.get("pitch_deg", 0.0))) @ \
        axis_angle_matrix([1.0, 0.0, 0.0], np.radians(values.get("roll_deg", 0.0)))
    q = quat_from_matrix(turn @ rotation_matrix(np.asarray(init.quaternion, dtype=float)))
    if np.dot(q, init.quaternion) < 0:
        q = -q
    return dataclasses.replace(scenario, initial={
        **scenario.initial, ref: dataclasses.replace(init, quaternion=q)})


def _turned(target: np.ndarray, channels: Sequence[str], a: Mapping[str, float],
            pivot: np.ndarray | None = None) -> np.ndarray:
    """The target's position channels rotated (``tilt_x_deg``, ``tilt_y_deg``, ``yaw_deg``:
    Rz Rx Ry about ``pivot``, default the first sample's centroid) and shifted
    (``shift_*_m``)."""
    out = target.copy()
    bodies = dict.fromkeys(c.partition(".")[0] for c in channels)
    cols = {b: [channels.index(f"{b}.{x}") if f"{b}.{x}" in channels else -1
                for x in POSITION_AXES] for b in bodies}
    full = [c for c in cols.values() if min(c) >= 0]
    if not full:
        return out
    R = axis_angle_matrix([0.0, 0.0, 1.0], np.radians(a.get("yaw_deg", 0.0))) @ \
        axis_angle_matrix([1.0, 0.0, 0.0], np.radians(a.get("tilt_x_deg", 0.0))) @ \
        axis_angle_matrix([0.0, 1.0, 0.0], np.radians(a.get("tilt_y_deg", 0.0)))
    shift = np.array([a.get(f"shift_{x}_m", 0.0) for x in POSITION_AXES])
    centre = np.mean([target[0, c] for c in full], axis=0) if pivot is None else pivot
    for c in full:
        out[:, c] = centre + (target[:, c] - centre) @ R.T + shift
    return out


def channel_values(sim: pd.DataFrame, channels: Sequence[str], tau: np.ndarray) -> np.ndarray:
    """Positions (m) and Euler angles (rad, unwrapped in time) of ``channels`` at ``tau``."""
    cache: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    cols = []
    for c in channels:
        body, _, axis = c.partition(".")
        if body not in cache:
            p, q = sim_at(sim, body, tau)
            cache[body] = (p, np.unwrap(rpy_from_quat(q), axis=0))
        p, e = cache[body]
        cols.append(p[:, POSITION_AXES.index(axis)] if axis in POSITION_AXES
                    else e[:, EULER_AXES.index(axis)])
    return np.column_stack(cols)


def _measured_channels(poses: Mapping[str, tuple], channels: Sequence[str]) -> np.ndarray:
    cols = []
    euler = {b: np.unwrap(rpy_from_quat(q), axis=0) for b, (_, q) in poses.items()}
    for c in channels:
        body, _, axis = c.partition(".")
        cols.append(poses[body][0][:, POSITION_AXES.index(axis)] if axis in POSITION_AXES
                    else euler[body][:, EULER_AXES.index(axis)])
    return np.column_stack(cols)


def prepare(run: str, kind: str, scenario: model.Scenario, sim: pd.DataFrame,
            measured: pd.DataFrame, comparison: Comparison) -> RunProblem:
    """The run's problem from its nominal simulation (``scenario``: the one simulated) and
    comparison (window, event time, frame alignment)."""
    bodies = list(comparison.bodies)
    measured, _ = drop_invalid(measured, bodies, None)  # type: ignore[arg-type]
    t_event = comparison.time_alignment.t_event
    window = (comparison.window.start_s, comparison.window.end_s)
    idx, tau, _ = compared_samples(sim, measured, t_event, window)
    tr = comparison.frame_alignment.applied.transform.transform
    channels = tuple(comparison.mse.primary_channels)
    units = tuple("rad" if c.partition(".")[2] in EULER_AXES else "m" for c in channels)
    meas, _ = model_frame_poses(sim, measured, bodies, idx, tau, tr)
    target = _measured_channels(meas, channels)
    # the measured angles on the simulated branch (whole turns)
    pred = channel_values(sim, channels, tau)
    for j, u in enumerate(units):
        if u == "rad":
            target[:, j] += 2 * np.pi * np.round((pred[0, j] - target[0, j]) / (2 * np.pi))
    sigma, method = noise_levels(sim, measured, bodies, channels, units, t_event, tr,
                                 target - pred)
    held = held_channels(sim, measured, bodies, channels, t_event, tr)
    vehicles = {m: p.name for m, p in scenario.modules.items()}
    reference = next(iter(scenario.initial))
    return RunProblem(run, kind, scenario, vehicles, channels, units, tau, target, sigma,
                      method, held_nuisance_sd(measured, bodies, reference, t_event),
                      np.array(scenario.initial[reference].position, dtype=float), held)


def mean_variance(x: np.ndarray, n: int) -> float:
    """The variance of the mean of ``n`` consecutive samples of the stationary series whose
    sample is ``x`` (``n <= len(x)``): ``s^2 / n (1 + 2 sum_k (1 - k/n) rho_k)``, with the
    variance ``s^2`` and autocorrelation ``rho_k`` of the whole of ``x`` (summed up to where
    Geyer's initial positive sequence ends). A short part's own autocorrelation would
    understate it: over 0.5 s of 5 Hz filtered noise at 50 Hz its 95 % intervals held 84 %."""
    x = x - x.mean()
    rho = autocorrelation(x)
    _, last = geyer(rho)
    k = np.arange(1, min(last, n - 1) + 1)
    factor = 1.0 + 2.0 * float(np.sum((1.0 - k / n) * rho[k]))
    return float(np.var(x, ddof=1) * max(factor, 1.0) / n)


def held_nuisance_sd(measured: pd.DataFrame, bodies: Sequence[str], reference: str,
                     t_event: float) -> dict[str, float]:
    """Standard errors of what the comparison's alignment and the simulation's initial
    attitude took from the held segment, each the standard error of a mean of correlated
    samples (:func:`mean_variance`, the noise from the whole segment): the static tilt
    (``alignment.tilt_x_deg``, ``alignment.tilt_y_deg``, deg), the mean roll/pitch of all
    bodies over the segment; the initial placement's heading (``alignment.yaw_deg``, deg)
    and position (``alignment.shift_*_m``, m) and the initial attitude
    (``initial.roll_deg`` ..., deg), the ``reference`` body's over the segment's last
    :data:`REST_S` (empty: no held segment)."""
    t = measured["t"].to_numpy(dtype=float)
    held = np.flatnonzero((t >= t_event - HELD_S[0]) & (t <= t_event - HELD_S[1]))
    # heading and position: the initial placement's (the last rest_s of the held segment)
    n_rest = int(np.count_nonzero((t >= t_event - HELD_S[1] - REST_S)
                                  & (t <= t_event - HELD_S[1])))
    if len(held) < 20 or n_rest < 5:
        return {}
    tilt: dict[int, list[float]] = {0: [], 1: []}
    for b in bodies:
        rpy = np.unwrap(rpy_from_quat(quaternions_of(measured, b)[held]), axis=0)
        for i in (0, 1):
            tilt[i].append(mean_variance(rpy[:, i], len(held)))
    n = len(bodies)
    rpy_ref = np.unwrap(rpy_from_quat(quaternions_of(measured, reference)[held]), axis=0)
    p = positions_of(measured, reference)[held]
    out = {"alignment.tilt_x_deg": float(np.degrees(np.sqrt(np.sum(tilt[0]) / n ** 2))),
           "alignment.tilt_y_deg": float(np.degrees(np.sqrt(np.sum(tilt[1]) / n ** 2))),
           "alignment.yaw_deg": float(np.degrees(np.sqrt(mean_variance(rpy_ref[:, 2],
                                                                       n_rest))))}
    out.update({f"alignment.shift_{a}_m": float(np.sqrt(mean_variance(p[:, i], n_rest)))
                for i, a in enumerate(POSITION_AXES)})
    out.update({f"initial.{k}": float(np.degrees(np.sqrt(mean_variance(rpy_ref[:, i],
                                                                       n_rest))))
                for i, k in enumerate(("roll_deg", "pitch_deg"))})
    return out


def held_channels(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str],
                  channels: Sequence[str], t_event: float, tr: RigidTransform
                  ) -> np.ndarray | None:
    """The fitted channels over the held segment (:data:`HELD_S` before the event) in the
    model frame, (m, channels); None with fewer than 20 samples there."""
    t = measured["t"].to_numpy(dtype=float)
    held = np.flatnonzero((t >= t_event - HELD_S[0]) & (t <= t_event - HELD_S[1]))
    if len(held) < 20:
        return None
    poses, _ = model_frame_poses(sim, measured, bodies, held, np.zeros(len(held)), tr)
    return _measured_channels(poses, channels)


def noise_levels(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str],
                 channels: Sequence[str], units: Sequence[str], t_event: float,
                 tr: RigidTransform,
                 nominal_residual: np.ndarray) -> tuple[np.ndarray, str]:
    """Per channel noise level and how it was found (module docstring)."""
    values = held_channels(sim, measured, bodies, channels, t_event, tr)
    floor = np.array([NOISE_FLOOR[u] for u in units])
    if values is not None:
        held = values
        sd = np.std(values - values.mean(axis=0), axis=0, ddof=1)
        return np.maximum(sd, floor), (
            f"standard deviation over the held segment {HELD_S[0]:g}..{HELD_S[1]:g} s "
            f"before the event ({len(held)} samples), floored at 1e-5")
    rms = np.sqrt(np.mean(nominal_residual ** 2, axis=0))
    return np.maximum(rms, floor), "RMS of the nominal residual (no held segment)"

