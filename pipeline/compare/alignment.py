"""Frame alignment of one comparison: the compared samples, the Umeyama estimate (blaming a
degenerate point set on the file it comes from), the initial-pose transform, and the record
of both (:class:`~pipeline.compare.result.FrameAlignment`). The method is described in
:mod:`pipeline.compare.compare`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.compare.result import Difference, FrameAlignment, FrameEstimate
from pipeline.core.errors import CompareError
from pipeline.core.frames import RigidTransform, umeyama_rigid, umeyama_yaw
from pipeline.core.posetable import positions, quaternions, spline_pose
from pipeline.core.stages import HYDROSTATIC
from pipeline.runsim.document import TransformRecord, concerning
from pipeline.runsim.record import RunSimulation


@dataclass(frozen=True)
class CompareSources:
    """The files compared, named by the errors about their data (None: unknown)."""

    sim: Path | None = None
    measured: Path | None = None


@dataclass(frozen=True)
class Assumed:
    """What the simulation assumed: its tilt (R_tilt and how it was found) and the
    model -> tracking transform of its initial state (None: not written by simulate-run)."""

    tilt: np.ndarray
    tilt_method: str
    initial: RigidTransform | None

    @classmethod
    def of(cls, setup: RunSimulation | None) -> Assumed:
        if setup is None:
            return cls(np.eye(3), "zero: assumed", None)
        return cls(setup.tilt.rotation, setup.tilt.method,
                   setup.initial_state_alignment.transform)


def compared_samples(sim: pd.DataFrame, measured: pd.DataFrame, t_event: float,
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
        raise CompareError(None, f"the simulation and the measurement overlap in only "
                                 f"{len(idx)} samples (window {lo:.3f}..{hi:.3f} s "
                                 "after the event); check the window and t_event")
    return idx, np.clip(tau[idx], ts[0], ts[-1]), (float(tau[idx][0]), float(tau[idx][-1]))


def sim_at(sim: pd.DataFrame, body: str, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The simulated pose of ``body`` at sim times ``tau`` (cubic spline)."""
    return spline_pose(sim["t"].to_numpy(dtype=float), positions(sim, body),
                       quaternions(sim, body), tau)


def _degenerate(points: np.ndarray, rotation: str) -> bool:
    """Points that fix no rotation: on a line (rigid) or without horizontal spread (yaw)."""
    x = points[np.isfinite(points).all(axis=1)]
    if len(x) < 3:
        return True
    xc = x - x.mean(axis=0)
    if rotation == "yaw":
        return float(np.sum(xc[:, :2] ** 2)) < 1e-18
    d = np.linalg.svd(xc, compute_uv=False)
    return bool(d[1] < 1e-9 * max(d[0], 1e-300))


def frame_alignment(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str],
                    t_event: float, window: tuple[float, float] | None, rotation: str,
                    tilt: np.ndarray, sources: CompareSources | None = None
                    ) -> tuple[RigidTransform, float, tuple[float, float], int]:
    """Umeyama alignment (model -> tracking) of measured against simulated positions of all
    bodies over ``window`` (sim time); returns the transform, its RMS residual (m), the
    window used and the number of point pairs. A degenerate point set is blamed on the
    simulation when its points fix no rotation, else on the measurement."""
    src = sources or CompareSources()
    idx, tau, win = compared_samples(sim, measured, t_event, window)
    x = np.concatenate([sim_at(sim, b, tau)[0] for b in bodies])
    y = np.concatenate([positions(measured, b)[idx] for b in bodies])
    with concerning(src.sim if _degenerate(x, rotation) else src.measured):
        tr, rms = umeyama_yaw(x, y, tilt) if rotation == "yaw" else umeyama_rigid(x, y)
    return tr, rms, win, len(x)


def initial_residual(sim: pd.DataFrame, measured: pd.DataFrame, bodies: Sequence[str],
                      t_event: float, tr: RigidTransform) -> float:
    """RMS distance (m) of the bodies at the event between the measurement and the mapped
    simulated initial positions."""
    tm = measured["t"].to_numpy(dtype=float)
    d = []
    for b in bodies:
        pm = np.array([np.interp(t_event, tm, positions(measured, b)[:, k]) for k in range(3)])
        d.append(pm - tr.apply_points(positions(sim, b)[:1])[0])
    return float(np.sqrt(np.mean(np.sum(np.square(d), axis=1))))


def resolve_methods(kind: str, alignment: str, rotation: str,
                    assumed: Assumed) -> tuple[str, str]:
    """(alignment applied, Umeyama rotation) for ``auto`` settings
    (:mod:`pipeline.compare.compare`'s docstring)."""
    if rotation == "auto":
        rotation = "rigid" if assumed.tilt_method.startswith("static") else "yaw"
    method = alignment
    if method == "auto":
        method = "umeyama" if kind == HYDROSTATIC or assumed.initial is None else "initial"
    if method == "initial" and assumed.initial is None:
        raise CompareError(None, "the initial-pose alignment needs a simulation written by "
                                 "simulate-run (its metadata holds the initial state); use "
                                 "--alignment umeyama", key="alignment")
    return method, rotation


UMEYAMA_DESCRIPTION = ("least-squares rigid transform without scale, tracking = R model + t, "
                       "of the measured against the simulated positions of all bodies over "
                       "the window")
INITIAL_DESCRIPTION = ("tracking = R model + t implied by the measured pose at the event "
                       "(held segment: tilt from the level equilibrium, yaw and position "
                       "from the reference body) and the simulation's initial pose; not "
                       "biased by a trajectory that diverges from the model")


def _difference(a: RigidTransform, b: RigidTransform) -> Difference:
    """Angle (deg) of a^T b and distance (m) of the translations."""
    return Difference(RigidTransform(a.rotation.T @ b.rotation, np.zeros(3)).angle_deg,
                      float(np.linalg.norm(b.translation - a.translation)))


def alignment_record(method: str, rotation: str, um: FrameEstimate | None,
                     um_tr: RigidTransform,
                     applied: RigidTransform, initial_rms: float,
                     assumed: Assumed) -> FrameAlignment:
    """The frame alignment applied (``method``) with its cross-check."""
    tilt = TransformRecord.of(RigidTransform(assumed.tilt, np.zeros(3)))
    if method == "initial":
        est = FrameEstimate("initial-pose", INITIAL_DESCRIPTION, TransformRecord.of(applied),
                            initial_rms, (0.0, 0.0),
                            residual="RMS distance of the bodies at the event, m")
        if um is None:  # the cross-check could not be computed
            return FrameAlignment(est, assumed.tilt_method, tilt)
        return FrameAlignment(est, assumed.tilt_method, tilt, um, _difference(applied, um_tr))
    # the Umeyama fit is the alignment applied: the caller has it unless the method is "initial"
    assert um is not None
    if assumed.initial is None:
        return FrameAlignment(um, assumed.tilt_method, tilt)
    ia = assumed.initial
    return FrameAlignment(um, assumed.tilt_method, tilt, initial_state=TransformRecord.of(ia),
                          initial_difference=Difference(
                              RigidTransform(ia.rotation.T @ applied.rotation,
                                             np.zeros(3)).angle_deg,
                              float(np.linalg.norm(ia.translation - applied.translation))),
                          initial_description="the transform implied by placing the measured "
                                              "state at the event on the template's initial "
                                              "position and yaw")
