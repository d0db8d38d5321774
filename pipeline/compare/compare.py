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

Free decays: per decay channel the period (s), logarithmic decrement and equilibrium (rad),
measured and simulated side by side (:mod:`pipeline.compare.decay`).

The result is a :class:`~pipeline.compare.result.Comparison`; :func:`compare` runs the steps
(samples and windows, frame alignment, channels, metrics, decay, joint check), one function
each.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from model.rotation import continuous_sign, rpy_from_quat
from pipeline.compare.alignment import (
    UMEYAMA_DESCRIPTION,
    Assumed,
    CompareSources,
    alignment_record,
    compared_samples,
    frame_alignment,
    initial_residual,
    resolve_methods,
    sim_at,
)
from pipeline.compare.decay import decay_channels, decay_metrics
from pipeline.compare.joints import JointCheck, JointThresholds, joint_integrity
from pipeline.compare.paper import PAPER_TABLE_II
from pipeline.compare.result import (
    ChannelError,
    Comparison,
    DecayComparison,
    FrameAlignment,
    FrameEstimate,
    MseSummary,
    Pair,
    Window,
)
from pipeline.core.errors import CompareError
from pipeline.core.frames import RigidTransform
from pipeline.core.posetable import (
    EULER_AXES,
    POSITION_AXES,
    check_bodies,
    drop_invalid,
    positions,
    quaternions,
    wrap_angle,
)
from pipeline.core.stages import HYDROSTATIC
from pipeline.runsim.document import TransformRecord, concerning
from pipeline.runsim.events import EventReport
from pipeline.runsim.record import RunSimulation

__all__ = ["PAPER_TABLE_II", "CompareOptions", "CompareSources", "JointGeometry", "compare"]

ROTATIONS = ("auto", "rigid", "yaw")
ALIGNMENTS = ("auto", "umeyama", "initial")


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
            raise CompareError(None, f"alignment must be one of {', '.join(ALIGNMENTS)}, "
                                     f"got {self.alignment!r}", key="alignment")
        if self.rotation not in ROTATIONS:
            raise CompareError(None, f"rotation must be one of {', '.join(ROTATIONS)}, "
                                     f"got {self.rotation!r}", key="rotation")
        for name in ("window", "align_window"):
            w = getattr(self, name)
            if w is not None and not (len(w) == 2 and w[1] > w[0]):
                raise CompareError(None, f"{name} must be START:END with END > START, "
                                         f"got {w}", key=name)


def model_frame_poses(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str],
                      idx: np.ndarray, tau: np.ndarray, tr: RigidTransform
                      ) -> tuple[dict[str, tuple], dict[str, tuple]]:
    """(measured, simulated) per body: positions (m) and attitudes in the model frame at the
    compared samples; the measured mapped by the inverse of ``tr``."""
    inv = tr.inverse()
    meas, simp = {}, {}
    for b in bodies:
        pm, qm = positions(measured, b)[idx], quaternions(measured, b)[idx]
        meas[b] = (inv.apply_points(pm), continuous_sign(inv.apply_quaternions(qm)))
        simp[b] = sim_at(sim, b, tau)
    return meas, simp


def channel_errors(sim_model: Mapping[str, tuple], measured_model: Mapping[str, tuple],
                   euler: Mapping[str, tuple[np.ndarray, np.ndarray]], bodies: Sequence[str]
                   ) -> dict[str, ChannelError]:
    """Per channel MSE, RMSE and bias; ``euler``: per body (measured, simulated) angles."""
    out: dict[str, ChannelError] = {}
    for b in bodies:
        pm, ps = measured_model[b][0], sim_model[b][0]
        em, es = euler[b]
        for i, a in enumerate(POSITION_AXES):
            e = pm[:, i] - ps[:, i]
            mse = float(np.mean(e * e))
            out[f"{b}.{a}"] = ChannelError(mse, float(np.sqrt(mse)), "m", "m^2",
                                           float(np.mean(e)))
        for i, a in enumerate(EULER_AXES):
            e = wrap_angle(em[:, i] - es[:, i])
            mse = float(np.mean(e * e))
            out[f"{b}.{a}"] = ChannelError(mse, float(np.sqrt(mse)), "rad", "rad^2",
                                           float(np.mean(e)))
    return out


def mse_summary(channels: Mapping[str, ChannelError], bodies: Sequence[str], kind: str,
                sim_euler: Mapping[str, np.ndarray]) -> MseSummary:
    """The run's MSE figures; ``primary``: the decay channels' mean (rad^2) for a free decay,
    the position channels' (m^2) for a thrust step (module docstring)."""
    pos = float(np.mean([channels[f"{b}.{a}"].mse for b in bodies for a in POSITION_AXES]))
    ang = float(np.mean([channels[f"{b}.{a}"].mse for b in bodies for a in EULER_AXES]))
    if kind == HYDROSTATIC:
        prim = decay_channels(sim_euler, bodies)
        return MseSummary(pos, ang, float(np.mean([channels[c].mse for c in prim])), "rad^2",
                          tuple(prim), "mean MSE of the free-decay channels (per body the "
                          "Euler angle with the largest simulated range), rad^2; the paper's "
                          "Table II metric")
    return MseSummary(pos, ang, pos, "m^2",
                      tuple(f"{b}.{a}" for b in bodies for a in POSITION_AXES),
                      "mean MSE of the position channels of all bodies, m^2")


DECAY_METHOD = ("damped-sinusoid least-squares fit x_eq + a exp(-sigma t) cos(omega t + phi) "
                "over the window; cross-checks: zero crossings about the final mean, "
                "successive peaks")


def decay_comparisons(tau: np.ndarray, euler: Mapping[str, tuple[np.ndarray, np.ndarray]],
                      channels: Sequence[str]) -> dict[str, DecayComparison]:
    """Free-decay metrics of the decay channels, measured beside simulated."""
    out = {}
    for c in channels:
        b, a = c.split(".")
        i = EULER_AXES.index(a)
        xm = np.unwrap(euler[b][0][:, i])
        xs = np.unwrap(euler[b][1][:, i])
        # the same branch for both: shift the measured by whole turns to the simulated
        xm = xm + 2 * np.pi * np.round((xs[0] - xm[0]) / (2 * np.pi))
        dm, ds = decay_metrics(tau, xm), decay_metrics(tau, xs)

        def pair(key: str, dm: dict[str, float | None] = dm,
                 ds: dict[str, float | None] = ds) -> Pair:
            return Pair(dm[key], ds[key])

        out[c] = DecayComparison(pair("period_s"), pair("period_zero_crossings_s"),
                                 pair("log_decrement"), pair("log_decrement_peaks"),
                                 pair("equilibrium"), pair("fit_rms"), DECAY_METHOD)
    return out


def joint_checks(measured: pd.DataFrame, joints: Sequence[JointGeometry],
                 bodies: Sequence[str], thresholds: JointThresholds,
                 window: tuple[float, float]) -> dict[str, JointCheck]:
    """The joint check of every joint between compared bodies (``window``: measured time)."""
    return {f"{j.a}-{j.b}": joint_integrity(measured, j.a, j.b, j.r_a, j.r_b, j.q_rel,
                                            thresholds, window, j.name)
            for j in joints if j.a in bodies and j.b in bodies}


def warnings_of(event: EventReport, decay: Mapping[str, DecayComparison] | None,
                joints: Mapping[str, JointCheck], fa: FrameAlignment) -> tuple[str, ...]:
    """What the comparison found suspicious, in the document's order."""
    out = list(event.warnings)
    for c, d in (decay or {}).items():
        if d.period_s.measured is None:
            out.append(f"{c}: no free-decay oscillation found in the measurement")
    for j in joints.values():
        if not j.ok:
            th = j.thresholds
            out.append(
                f"joint {j.joint} ({j.bodies[0]}-{j.bodies[1]}) did not hold: distance varied "
                f"by up to {j.distance.max_dev * 1000:.1f} mm, relative attitude by up to "
                f"{j.relative_angle.max_dev:.2f} deg (limits {th.distance_m * 1000:g} mm, "
                f"{th.angle_deg:g} deg): broken or slipping")
    if fa.umeyama is not None and fa.umeyama_difference is not None \
            and fa.umeyama_difference.deg > 1.0:
        out.append(
            f"the trajectory alignment (Umeyama) differs from the initial-pose alignment "
            f"by {fa.umeyama_difference.deg:.1f} deg (RMS residual "
            f"{fa.umeyama.rms_residual_m:.3g} m): the measured trajectory diverges from the "
            "simulated one")
    return tuple(out)


def compare(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str], kind: str,
            event: EventReport, joints: Sequence[JointGeometry] = (),
            setup: RunSimulation | None = None, options: CompareOptions | None = None,
            run: str = "", sources: CompareSources | None = None) -> Comparison:
    """The comparison of one run (docs/formats.md, "Comparison JSON").

    Args:
        sim: simulated pose table (sim time, model frame).
        measured: filtered measured pose table (run time, tracking frame).
        bodies: the bodies to compare (present in both).
        kind: ``hydrostatic`` (free decay metrics) or ``hydrodynamic``.
        event: the time alignment (``t_event`` in the measured time base).
        joints: the scenario's joints, for the joint check.
        setup: how the simulation was set up (tilt, initial state); None: unknown.
        options: windows and alignment settings.
        run: run name for the result.
        sources: the files compared, named by the errors about their data.
    """
    opts = options or CompareOptions()
    src = sources or CompareSources()
    assumed = Assumed.of(setup)
    if not bodies:
        raise CompareError(None, "no bodies to compare", key="bodies")
    with concerning(src.sim):
        check_bodies(sim, bodies, None)  # type: ignore[arg-type]
    with concerning(src.measured):
        check_bodies(measured, bodies, None)  # type: ignore[arg-type]
        measured, n_invalid = drop_invalid(measured, bodies, None)  # type: ignore[arg-type]
    t_event = event.t_event
    method, rotation = resolve_methods(kind, opts.alignment, opts.rotation, assumed)
    idx, tau, win = compared_samples(sim, measured, t_event, opts.window)
    cross_check_note = ""
    try:
        um_tr, um_rms, awin, n_pairs = frame_alignment(sim, measured, bodies, t_event,
                                                       opts.align_window or win, rotation,
                                                       assumed.tilt, src)
    except CompareError as err:
        if method != "initial":
            raise
        # the initial-pose alignment needs no trajectory fit: its cross-check is a note
        um_tr = None
        cross_check_note = (f"the Umeyama cross-check of the initial-pose alignment was not "
                            f"possible: {err.message}")
    tr = um_tr
    if method == "initial":
        assert assumed.initial is not None
        tr = assumed.initial
        initial_rms = initial_residual(sim, measured, bodies, t_event, tr)
    assert tr is not None  # the Umeyama transform is found unless the method is "initial"
    if um_tr is None:
        fa = alignment_record(method, rotation, None, tr, tr, initial_rms, assumed)
    else:
        um = FrameEstimate(f"umeyama-{rotation}", UMEYAMA_DESCRIPTION + (
            "; rotation restricted to the simulation's tilt times a yaw" if rotation == "yaw"
            else ""), TransformRecord.of(um_tr), um_rms, awin, n_pairs)
        if method != "initial":
            initial_rms = um_rms
        fa = alignment_record(method, rotation, um, um_tr, tr, initial_rms, assumed)
    meas_model, sim_model = model_frame_poses(sim, measured, bodies, idx, tau, tr)
    # Euler angles once per body: (measured, simulated)
    euler = {b: (rpy_from_quat(meas_model[b][1]), rpy_from_quat(sim_model[b][1]))
             for b in bodies}
    channels = channel_errors(sim_model, meas_model, euler, bodies)
    mse = mse_summary(channels, bodies, kind, {b: euler[b][1] for b in bodies})
    decay = decay_comparisons(tau, euler, mse.primary_channels) \
        if kind == HYDROSTATIC else None
    with concerning(src.measured):
        checks = joint_checks(measured, joints, bodies, opts.joint_thresholds,
                              (t_event + win[0], t_event + win[1]))
    window = Window(win[0], win[1], event.event, len(idx), n_invalid,
                    "measured samples; the simulation is evaluated at t - t_event (cubic "
                    "spline)")
    return Comparison(run, kind, tuple(bodies), window, event, fa, channels, mse, checks,
                      (*warnings_of(event, decay, checks, fa),
                       *((cross_check_note,) if cross_check_note else ())), decay)
