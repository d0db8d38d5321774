"""Simulation versus experiment: time and frame alignment, then the metrics of one run.

Time alignment: sim t = 0 at the event (release / onset); the measured series is shifted by
``t_event`` and interpolated onto the simulation's samples inside the compared window.

Frame alignment (:mod:`pipeline.core.frames`): one rigid transform per run, shared by all
bodies, ``tracking = R model + t``. Two estimates are computed and both reported:

- ``umeyama``: Umeyama's least squares (no scale) of the measured against the simulated
  positions of all bodies over the alignment window (default: the compared window), with the
  rotation ``rigid`` (6 DOF) or ``yaw``: restricted to ``R_tilt Rz(psi)`` with the tilt the
  simulation assumed (4 DOF). ``yaw`` is the default when the simulation's tilt was
  *assumed* (hydrostatic runs: zero), so that the alignment cannot tilt the measurement away
  from the initial attitude the simulation started from, nor absorb the equilibrium-angle
  error that a free decay tests;
- ``initial``: the transform implied by the initial state (simulate-run placed the measured
  pose at the event, de-tilted by the static-segment estimate, on the template's position
  and yaw), i.e. a static-segment estimate from the held pose's attitude and position.

The one applied is ``umeyama`` for free decays, whose simulated and measured trajectories
stay close, and ``initial`` for thrust steps: there the measured trajectory may leave the
simulated one entirely (misaligned thrusters, wrong damping: the paper's Fig. 6; the demo's
"identical" run turns by over 90 deg while the model goes straight), and a trajectory fit
would turn that model error into a bogus frame rotation. A large disagreement between the two
becomes a warning.

Metrics, all over the compared window and stated with units:

- per channel (``BODY.x|y|z`` in m, ``BODY.roll|pitch|yaw`` in rad, angle differences
  wrapped to [-pi, pi)): MSE (m^2, rad^2) and RMSE (m, rad);
- per run: ``position_m2`` (mean of the position-channel MSEs), ``angle_rad2`` (mean of the
  angle-channel MSEs) and ``primary``.

``primary`` is what the paper's Table II reports. Table II lists one MSE per hydrostatic run,
0.002-0.015, with no unit. Of the candidates only an angle in rad fits: the free decay swings
the modules' roll through about +-0.8 rad (A from level to its -45 deg equilibrium), so an
RMSE of 0.045-0.12 rad (2.6-7 deg) is the visible mismatch of Fig. 5; in deg^2 the same
numbers would mean an RMSE of 0.05-0.12 deg, far below the tracking noise, and a position MSE
in m^2 would be 4.5-12 cm RMSE on a motion of a few centimetres of the CG. So for a free decay
(hydrostatic run) ``primary`` is the mean MSE of the decay channels, rad^2: per body the Euler
angle with the largest simulated range, the roll of every module in the paper's set-up. For a
thrust step (hydrodynamic run) it is ``position_m2`` (m^2): Fig. 6 compares trajectories.

Free decays: per decay channel the damped-sinusoid fit ``x(t) = x_eq + a exp(-sigma t)
cos(omega_d t + phi)`` gives the period ``2 pi / omega_d`` (s), the logarithmic decrement
``sigma 2 pi / omega_d`` and the equilibrium ``x_eq`` (rad), measured and simulated side by
side, cross-checked by the zero-crossing period and the peak-to-peak decrement.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy.optimize import curve_fit

from model.rotation import continuous_sign, rpy_from_quat
from pipeline.compare.joints import JointThresholds, joint_integrity
from pipeline.core.errors import CompareError
from pipeline.core.frames import RigidTransform, umeyama_rigid, umeyama_yaw
from pipeline.core.posetable import (
    EULER_AXES,
    POSITION_AXES,
    check_bodies,
    drop_invalid,
    positions,
    quaternions,
    spline_pose,
    wrap_angle,
)
from pipeline.runsim.events import EventReport

ROTATIONS = ("auto", "rigid", "yaw")
ALIGNMENTS = ("auto", "umeyama", "initial")
PAPER_TABLE_II = (0.002, 0.0042, 0.0038, 0.0154, 0.0064)


@dataclass(frozen=True)
class JointGeometry:
    """A rigid joint of the scenario, as the joint check needs it.

    Attributes:
        name: joint name. a, b: module names.
        r_a, r_b: joint point from each CG, body frames, m.
        q_rel: relative attitude u_A* (x) u_B.
    """

    name: str
    a: str
    b: str
    r_a: np.ndarray
    r_b: np.ndarray
    q_rel: np.ndarray


@dataclass(frozen=True)
class CompareOptions:
    """Settings of a comparison.

    Attributes:
        window: compared window (start, end), s in sim time; None: all of the overlap.
        align_window: window of the frame alignment, s in sim time; None: the compared one.
        alignment: ``auto``, ``umeyama`` (trajectory) or ``initial`` (initial pose; module
            docstring); ``auto`` is ``initial`` for hydrodynamic runs simulated by
            simulate-run, else ``umeyama``.
        rotation: ``auto``, ``rigid`` or ``yaw`` (module docstring) for the Umeyama
            alignment; ``auto`` is ``rigid`` when the simulation's tilt came from a static
            segment, else ``yaw`` (assumed zero, or the joint estimate, whose least squares
            already chose the tilt).
        joint_thresholds: limits of the joint check.
    """

    window: tuple[float, float] | None = None
    align_window: tuple[float, float] | None = None
    alignment: str = "auto"
    rotation: str = "auto"
    joint_thresholds: JointThresholds = field(default_factory=JointThresholds)

    def __post_init__(self) -> None:
        if self.alignment not in ALIGNMENTS:
            raise CompareError("compare", f"alignment must be one of {', '.join(ALIGNMENTS)}, "
                                          f"got {self.alignment!r}")
        if self.rotation not in ROTATIONS:
            raise CompareError("compare", f"rotation must be one of {', '.join(ROTATIONS)}, "
                                          f"got {self.rotation!r}")
        for name in ("window", "align_window"):
            w = getattr(self, name)
            if w is not None and not (len(w) == 2 and w[1] > w[0]):
                raise CompareError("compare", f"{name} must be START:END with END > START, "
                                              f"got {w}")


@dataclass(frozen=True)
class SimSetup:
    """What the run-matched simulation assumed (sim.parquet metadata ``run_simulation``).

    Attributes:
        tilt: R_tilt used for the initial state (identity if unknown).
        tilt_method: how the tilt was obtained (``zero: ...``, ``static: ...``, ``joint: ...``).
        initial_alignment: model -> tracking transform implied by the initial state, if known.
    """

    tilt: np.ndarray = field(default_factory=lambda: np.eye(3))
    tilt_method: str = "zero: assumed"
    initial_alignment: RigidTransform | None = None

    @classmethod
    def from_metadata(cls, meta: Mapping[str, Any] | None) -> SimSetup:
        if not meta:
            return cls()
        tilt = meta.get("tilt", {})
        ia = meta.get("initial_state_alignment")
        return cls(
            tilt=RigidTransform.from_quaternion(tilt.get("quaternion", [1, 0, 0, 0]),
                                                [0, 0, 0]).rotation,
            tilt_method=str(tilt.get("method", "zero: assumed")),
            initial_alignment=None if not ia else RigidTransform.from_quaternion(
                ia["quaternion"], ia["translation_m"]),
        )


def _damped(t: np.ndarray, x_eq: float, a: float, sigma: float, omega: float,
            phi: float) -> np.ndarray:
    return x_eq + a * np.exp(-sigma * t) * np.cos(omega * t + phi)


def _crossings(t: np.ndarray, d: np.ndarray) -> tuple[float | None, float | None]:
    """Zero-crossing period (s) and mean peak decrement of ``d`` (a decay about zero).

    The crossings use hysteresis: the sign only flips once ``|d|`` exceeds ``h`` (5 noise
    sigmas, at least 2 % of the largest excursion), so that the noise about the settled
    equilibrium adds none. The decrement per cycle is ``2 ln(a_k / a_k+1)`` over successive
    half-cycle peaks above 10 noise sigmas.
    """
    noise = float(np.median(np.abs(np.diff(d)))) / (0.6745 * np.sqrt(2.0))
    h = max(5.0 * noise, 0.02 * float(np.max(np.abs(d))))
    state = 0
    tc_list, marks = [], []
    for i in np.flatnonzero(np.abs(d) > h):
        sgn = 1 if d[i] > 0 else -1
        if sgn != state:
            if state != 0:
                j = i
                while j > 0 and np.sign(d[j - 1]) == sgn:
                    j -= 1
                if j > 0:  # interpolate the zero crossing between j - 1 and j
                    tc_list.append(t[j - 1] - d[j - 1] * (t[j] - t[j - 1]) / (d[j] - d[j - 1]))
                    marks.append(j)
            state = sgn
    if len(tc_list) < 3:
        return None, None
    period = float(2.0 * np.mean(np.diff(tc_list)))
    pk = np.asarray([np.max(np.abs(d[a:b])) for a, b in itertools.pairwise(marks)])
    pk = pk[pk > 10.0 * max(noise, 1e-12)]
    dec = float(2.0 * np.mean(np.log(pk[:-1] / pk[1:]))) if len(pk) >= 2 else None
    return period, dec


def decay_metrics(t: np.ndarray, x: np.ndarray) -> dict[str, float | None]:
    """Period (s), logarithmic decrement and equilibrium (signal unit) of a free decay.

    A damped-sinusoid least-squares fit ``x_eq + a exp(-sigma t) cos(omega t + phi)``,
    started from the zero crossings about the final mean; the zero-crossing period and the
    mean decrement of successive peaks about the fitted equilibrium are cross-checks.
    """
    t = np.asarray(t, dtype=float) - t[0]
    x = np.asarray(x, dtype=float)
    out: dict[str, float | None] = {"period_s": None, "log_decrement": None,
                                    "equilibrium": None, "period_zero_crossings_s": None,
                                    "log_decrement_peaks": None, "fit_rms": None}
    n = len(t)
    if n < 20:
        return out
    x_eq0 = float(np.mean(x[int(0.7 * n):]))
    period0, dec0 = _crossings(t, x - x_eq0)
    out["period_zero_crossings_s"], out["log_decrement_peaks"] = period0, dec0
    omega0 = 2 * np.pi / period0 if period0 else 2 * np.pi / max(t[-1] / 2, 1e-3)
    d0 = x - x_eq0
    a0 = float(d0[0]) if abs(d0[0]) > 1e-9 else float(np.max(np.abs(d0)))
    sigma0 = max(omega0 * (dec0 or 0.1) / (2 * np.pi), 1e-3)
    try:
        popt, _ = curve_fit(_damped, t, x, p0=[x_eq0, a0, sigma0, omega0, 0.0], maxfev=20000)
    except (RuntimeError, ValueError):
        return out
    x_eq, _a, sigma, omega, _phi = popt
    if not (omega > 0 and np.isfinite(popt).all()):
        return out
    out["period_s"] = float(2 * np.pi / omega)
    out["log_decrement"] = float(sigma * 2 * np.pi / omega)
    out["equilibrium"] = float(x_eq)
    out["fit_rms"] = float(np.sqrt(np.mean((x - _damped(t, *popt)) ** 2)))
    out["period_zero_crossings_s"], out["log_decrement_peaks"] = _crossings(t, x - x_eq)
    return out


def _samples(sim: pd.DataFrame, measured: pd.DataFrame, t_event: float,
             window: tuple[float, float] | None) -> tuple[np.ndarray, np.ndarray,
                                                          tuple[float, float]]:
    """The measured samples compared: their indices, their sim times ``t - t_event`` and the
    window actually covered (s, sim time)."""
    ts = sim["t"].to_numpy(dtype=float)
    tau = measured["t"].to_numpy(dtype=float) - t_event
    lo, hi = max(ts[0], tau[0]), min(ts[-1], tau[-1])
    if window is not None:
        lo, hi = max(lo, window[0]), min(hi, window[1])
    idx = np.flatnonzero((tau >= lo - 1e-9) & (tau <= hi + 1e-9))
    if len(idx) < 10:
        raise CompareError("compare", f"the simulation and the measurement overlap in only "
                                      f"{len(idx)} samples (window {lo:.3f}..{hi:.3f} s "
                                      "after the event); check the window and t_event")
    return idx, np.clip(tau[idx], ts[0], ts[-1]), (float(tau[idx][0]), float(tau[idx][-1]))


def sim_at(sim: pd.DataFrame, body: str, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The simulated pose of ``body`` at sim times ``tau`` (cubic spline)."""
    return spline_pose(sim["t"].to_numpy(dtype=float), positions(sim, body),
                       quaternions(sim, body), tau)


def frame_alignment(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str],
                    t_event: float, window: tuple[float, float] | None, rotation: str,
                    tilt: np.ndarray) -> tuple[RigidTransform, float, tuple[float, float], int]:
    """Umeyama alignment (model -> tracking) of measured against simulated positions of all
    bodies over ``window`` (sim time); returns the transform, its RMS residual (m), the
    window used and the number of point pairs."""
    idx, tau, win = _samples(sim, measured, t_event, window)
    xs, ys = [], []
    for b in bodies:
        xs.append(sim_at(sim, b, tau)[0])
        ys.append(positions(measured, b)[idx])
    x, y = np.concatenate(xs), np.concatenate(ys)
    if rotation == "yaw":
        tr, rms = umeyama_yaw(x, y, tilt)
    else:
        tr, rms = umeyama_rigid(x, y)
    return tr, rms, win, len(x)


def _initial_residual(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str],
                      t_event: float, tr: RigidTransform) -> float:
    """RMS distance (m) of the bodies at the event between the measurement and the mapped
    simulated initial positions."""
    tm = measured["t"].to_numpy(dtype=float)
    d = []
    for b in bodies:
        pm = np.array([np.interp(t_event, tm, positions(measured, b)[:, k]) for k in range(3)])
        d.append(pm - tr.apply_points(positions(sim, b)[:1])[0])
    return float(np.sqrt(np.mean(np.sum(np.square(d), axis=1))))


def _channels(sim_model: Mapping[str, tuple], measured_model: Mapping[str, tuple],
              euler: Mapping[str, tuple[np.ndarray, np.ndarray]], bodies: Sequence[str]
              ) -> dict[str, dict[str, Any]]:
    """Per channel MSE, RMSE and bias; ``euler``: per body (measured, simulated) angles."""
    out: dict[str, dict[str, Any]] = {}
    for b in bodies:
        pm, ps = measured_model[b][0], sim_model[b][0]
        em, es = euler[b]
        for i, a in enumerate(POSITION_AXES):
            e = pm[:, i] - ps[:, i]
            mse = float(np.mean(e * e))
            out[f"{b}.{a}"] = {"mse": mse, "rmse": float(np.sqrt(mse)), "unit": "m",
                               "mse_unit": "m^2", "bias": float(np.mean(e))}
        for i, a in enumerate(EULER_AXES):
            e = wrap_angle(em[:, i] - es[:, i])
            mse = float(np.mean(e * e))
            out[f"{b}.{a}"] = {"mse": mse, "rmse": float(np.sqrt(mse)), "unit": "rad",
                               "mse_unit": "rad^2", "bias": float(np.mean(e))}
    return out


def decay_channels(sim_euler: Mapping[str, np.ndarray], bodies: Sequence[str]) -> list[str]:
    """Per body the Euler channel with the largest simulated range (the roll, in the paper);
    ``sim_euler``: per body the simulated (n, 3) roll, pitch, yaw, rad."""
    out = []
    for b in bodies:
        e = np.unwrap(sim_euler[b], axis=0)
        out.append(f"{b}.{EULER_AXES[int(np.argmax(np.ptp(e, axis=0)))]}")
    return out


UNITS = {"position": "m", "angle": "rad", "mse_position": "m^2", "mse_angle": "rad^2",
         "time": "s"}
"""The units of a comparison document's numbers (its ``units`` entry)."""


def compare(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str], kind: str,
            event: EventReport, joints: Sequence[JointGeometry] = (),
            setup: SimSetup | None = None, options: CompareOptions | None = None,
            run: str = "", where: str = "compare") -> dict[str, Any]:
    """The comparison document (docs/formats.md, "Comparison JSON") without provenance.

    Args:
        sim: simulated pose table (sim time, model frame).
        measured: filtered measured pose table (run time, tracking frame).
        bodies: the bodies to compare (present in both).
        kind: ``hydrostatic`` (free decay metrics) or ``hydrodynamic``.
        event: the time alignment (``t_event`` in the measured time base).
        joints: the scenario's joints, for the joint check.
        setup: what the simulation assumed (tilt, initial-state alignment).
        options: windows and alignment settings.
        run: run name for the document.
        where: file name for error messages.
    """
    opts = options or CompareOptions()
    setup = setup or SimSetup()
    if not bodies:
        raise CompareError(where, "no bodies to compare")
    check_bodies(sim, bodies, where)
    check_bodies(measured, bodies, where)
    measured, n_invalid = drop_invalid(measured, bodies, where)
    t_event = event.t_event
    rotation = opts.rotation
    if rotation == "auto":
        rotation = "rigid" if setup.tilt_method.startswith("static") else "yaw"
    method = opts.alignment
    if method == "auto":
        method = "umeyama" if kind == "hydrostatic" or setup.initial_alignment is None \
            else "initial"
    if method == "initial" and setup.initial_alignment is None:
        raise CompareError(where, "the initial-pose alignment needs a simulation written by "
                                  "simulate-run (its metadata holds the initial state); use "
                                  "--alignment umeyama")
    idx, tau, win = _samples(sim, measured, t_event, opts.window)
    um, um_rms, awin, n_pairs = frame_alignment(sim, measured, bodies, t_event,
                                                opts.align_window or win, rotation, setup.tilt)
    if method == "initial":
        assert setup.initial_alignment is not None
        tr = setup.initial_alignment
        rms = _initial_residual(sim, measured, bodies, t_event, tr)
    else:
        tr, rms = um, um_rms
    inv = tr.inverse()
    meas_model, sim_model = {}, {}
    for b in bodies:
        pm, qm = positions(measured, b)[idx], quaternions(measured, b)[idx]
        meas_model[b] = (inv.apply_points(pm), continuous_sign(inv.apply_quaternions(qm)))
        sim_model[b] = sim_at(sim, b, tau)
    # Euler angles once per body: (measured, simulated)
    euler = {b: (rpy_from_quat(meas_model[b][1]), rpy_from_quat(sim_model[b][1]))
             for b in bodies}
    channels = _channels(sim_model, meas_model, euler, bodies)
    pos = [channels[f"{b}.{a}"]["mse"] for b in bodies for a in POSITION_AXES]
    ang = [channels[f"{b}.{a}"]["mse"] for b in bodies for a in EULER_AXES]
    mse: dict[str, Any] = {"position_m2": float(np.mean(pos)), "angle_rad2": float(np.mean(ang))}
    warnings = list(event.warnings)
    doc: dict[str, Any] = {"run": run, "kind": kind, "bodies": list(bodies)}
    free: dict[str, Any] = {}
    if kind == "hydrostatic":
        prim = decay_channels({b: euler[b][1] for b in bodies}, bodies)
        mse.update(primary=float(np.mean([channels[c]["mse"] for c in prim])),
                   primary_unit="rad^2", primary_channels=prim,
                   primary_definition="mean MSE of the free-decay channels (per body the Euler "
                                      "angle with the largest simulated range), rad^2; the "
                                      "paper's Table II metric")
        for c in prim:
            b, a = c.split(".")
            i = EULER_AXES.index(a)
            xm = np.unwrap(euler[b][0][:, i])
            xs = np.unwrap(euler[b][1][:, i])
            # the same branch for both: shift the measured by whole turns to the simulated
            xm = xm + 2 * np.pi * np.round((xs[0] - xm[0]) / (2 * np.pi))
            dm, ds = decay_metrics(tau, xm), decay_metrics(tau, xs)
            free[c] = {
                "period_s": {"measured": dm["period_s"], "simulated": ds["period_s"]},
                "log_decrement": {"measured": dm["log_decrement"],
                                  "simulated": ds["log_decrement"]},
                "equilibrium_rad": {"measured": dm["equilibrium"],
                                    "simulated": ds["equilibrium"]},
                "period_zero_crossings_s": {"measured": dm["period_zero_crossings_s"],
                                            "simulated": ds["period_zero_crossings_s"]},
                "log_decrement_peaks": {"measured": dm["log_decrement_peaks"],
                                        "simulated": ds["log_decrement_peaks"]},
                "fit_rms_rad": {"measured": dm["fit_rms"], "simulated": ds["fit_rms"]},
                "method": "damped-sinusoid least-squares fit x_eq + a exp(-sigma t) "
                          "cos(omega t + phi) over the window; cross-checks: zero crossings "
                          "about the final mean, successive peaks",
            }
            if dm["period_s"] is None:
                warnings.append(f"{c}: no free-decay oscillation found in the measurement")
    else:
        mse.update(primary=mse["position_m2"], primary_unit="m^2",
                   primary_channels=[f"{b}.{a}" for b in bodies for a in POSITION_AXES],
                   primary_definition="mean MSE of the position channels of all bodies, m^2")
    integrity: dict[str, Any] = {}
    for j in joints:
        if j.a in bodies and j.b in bodies:
            rep = joint_integrity(measured, j.a, j.b, j.r_a, j.r_b, j.q_rel,
                                  opts.joint_thresholds, (t_event + win[0], t_event + win[1]))
            rep["joint"] = j.name
            integrity[f"{j.a}-{j.b}"] = rep
            if not rep["ok"]:
                warnings.append(
                    f"joint {j.name} ({j.a}-{j.b}) did not hold: distance varied by up to "
                    f"{rep['distance_m']['max_dev'] * 1000:.1f} mm, relative attitude by up to "
                    f"{rep['relative_angle_deg']['max_dev']:.2f} deg (limits "
                    f"{opts.joint_thresholds.distance_m * 1000:g} mm, "
                    f"{opts.joint_thresholds.angle_deg:g} deg): broken or slipping")
    um_doc = {
        "method": f"umeyama-{rotation}",
        "description": ("least-squares rigid transform without scale, tracking = R model + t, "
                        "of the measured against the simulated positions of all bodies over "
                        "the window" + ("; rotation restricted to the simulation's tilt times "
                                        "a yaw" if rotation == "yaw" else "")),
        **um.document(), "rms_residual_m": um_rms, "window": list(awin), "samples": n_pairs,
    }
    if method == "initial":
        fa: dict[str, Any] = {
            "method": "initial-pose",
            "description": "tracking = R model + t implied by the measured pose at the event "
                           "(held segment: tilt from the level equilibrium, yaw and position "
                           "from the reference body) and the simulation's initial pose; not "
                           "biased by a trajectory that diverges from the model",
            **tr.document(), "rms_residual_m": rms, "window": [0.0, 0.0],
            "residual": "RMS distance of the bodies at the event, m",
        }
    else:
        fa = dict(um_doc)
    fa["tilt_used_by_simulation"] = {"method": setup.tilt_method,
                                     **RigidTransform(setup.tilt, np.zeros(3)).document()}
    if method == "initial":
        fa["umeyama"] = {**um_doc, "difference_deg": RigidTransform(
            tr.rotation.T @ um.rotation, np.zeros(3)).angle_deg,
            "difference_m": float(np.linalg.norm(um.translation - tr.translation))}
        if fa["umeyama"]["difference_deg"] > 1.0:
            warnings.append(
                f"the trajectory alignment (Umeyama) differs from the initial-pose alignment "
                f"by {fa['umeyama']['difference_deg']:.1f} deg (RMS residual {um_rms:.3g} m): "
                "the measured trajectory diverges from the simulated one")
    elif setup.initial_alignment is not None:
        ia = setup.initial_alignment
        fa["initial_state_alignment"] = {
            **ia.document(),
            "difference_deg": RigidTransform(ia.rotation.T @ tr.rotation,
                                             np.zeros(3)).angle_deg,
            "difference_m": float(np.linalg.norm(ia.translation - tr.translation)),
            "description": "the transform implied by placing the measured state at the event "
                           "on the template's initial position and yaw",
        }
    doc.update({
        "window": {"start": win[0], "end": win[1], "unit": "s", "reference": event.event,
                   "samples": len(idx), "record_samples_without_pose": n_invalid,
                   "time_base": "measured samples; the simulation is evaluated at "
                                "t - t_event (cubic spline)"},
        "time_alignment": event.document(),
        "frame_alignment": fa,
        "channels": channels,
        "mse": mse,
        "joint_integrity": integrity,
        "warnings": warnings,
        "units": UNITS,
    })
    if kind == "hydrostatic":
        doc["free_decay"] = free
    return doc
