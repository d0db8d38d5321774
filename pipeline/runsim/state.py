"""The measured state that starts a run-matched simulation, and its placement in the model
frame (the run simulation's step 3)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

import model
from model.rotation import quat_from_matrix, rotation_matrix
from pipeline.core.frames import RigidTransform, mean_quaternion, rot_z, split_tilt_yaw
from pipeline.core.posetable import body_velocities, interpolate_pose, positions, quaternions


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


def tilt_from_level_deg(state: MeasuredState, reference: str, tilt: np.ndarray) -> float:
    """The angle between the reference body's de-tilted measured attitude and level, deg
    (its down axis against the vertical)."""
    r = tilt.T @ rotation_matrix(state.quaternions[reference])
    return float(np.degrees(np.arccos(np.clip(r[2, 2], -1.0, 1.0))))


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
                      template: model.InitialState, level: bool = False
                      ) -> tuple[model.InitialState, RigidTransform]:
    """The reference module's initial state in the model frame and the placement used.

    The placement ``P`` (tracking -> model) is ``x -> Rz(dpsi) R_tilt^T x + c``, with dpsi
    and c chosen so that the reference body lands on the template's initial yaw and position.
    ``level``: the module starts level at the template's yaw (the equilibrium a static tilt
    was taken at), not at the de-tilted measured attitude, whose roll and pitch then differ
    from level only by the noise of the rest mean against the tilt's segment mean.
    """
    p0, q0 = state.positions[reference], state.quaternions[reference]
    r_detilt = tilt.T @ rotation_matrix(q0)
    _, yaw_meas = split_tilt_yaw(r_detilt)
    _, yaw_tmpl = split_tilt_yaw(rotation_matrix(template.quaternion))
    rot = rot_z(yaw_tmpl - yaw_meas) @ tilt.T
    placement = RigidTransform(rot, template.position - rot @ p0)
    q_model = quat_from_matrix(rot_z(yaw_tmpl) if level else rot @ rotation_matrix(q0))
    if np.dot(q_model, q0) < 0:
        q_model = -q_model
    init = model.InitialState(position=np.array(template.position), quaternion=q_model,
                              velocity=np.array(state.velocity))
    return init, placement
