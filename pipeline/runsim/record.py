"""How a run-matched simulation was set up: the typed ``run_simulation`` record.

simulate-run stores it in sim.parquet's metadata under ``run_simulation``; compare-run and
the report read it back with :meth:`RunSimulation.from_document` (the one reader) or
:func:`run_simulation_of` (from a table's metadata).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.core.frames import RigidTransform
from pipeline.core.schemas import schema_version
from pipeline.runsim.document import Fields, TransformRecord
from pipeline.runsim.events import EventReport

SCHEMA_VERSION = schema_version("run_simulation")
"""Version of the ``run_simulation`` record (bumped when its fields change)."""


@dataclass(frozen=True)
class TiltEstimate:
    """R_tilt of the tracking frame used for the initial state.

    Attributes:
        method: how it was obtained (``zero: ...``, ``static: ...``, ``joint: ...``).
        quaternion: R_tilt as [w, x, y, z].
        rpy_deg: R_tilt as ZYX Euler angles, degrees.
        angle_deg: its rotation angle, degrees.
    """

    method: str
    quaternion: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    angle_deg: float = 0.0

    @classmethod
    def of(cls, rotation: np.ndarray, method: str) -> TiltEstimate:
        rec = TransformRecord.of(RigidTransform(rotation, np.zeros(3)))
        return cls(method, rec.quaternion, rec.rpy_deg, rec.angle_deg)

    @property
    def rotation(self) -> np.ndarray:
        """R_tilt, 3x3."""
        return RigidTransform.from_quaternion(self.quaternion, (0.0, 0.0, 0.0)).rotation

    @property
    def mode(self) -> str:
        """``zero``, ``static`` or ``joint``: the method's first word."""
        return self.method.split(":", 1)[0]

    def to_document(self) -> dict[str, Any]:
        return {"method": self.method, "quaternion": list(self.quaternion),
                "rpy_deg": list(self.rpy_deg), "angle_deg": self.angle_deg}

    @classmethod
    def from_fields(cls, f: Fields) -> TiltEstimate:
        return cls(f.text("method"), f.nums("quaternion", 4), f.nums("rpy_deg", 3),  # type: ignore[arg-type]
                   f.num("angle_deg"))


@dataclass(frozen=True)
class InitialStateRecord:
    """The reference module's initial state in the model frame.

    Attributes:
        position_m: eta_1, m (NED). quaternion: attitude [w, x, y, z].
        velocity: nu [u, v, w (m/s), p, q, r (rad/s)], body frame.
        method: how the measured state was taken.
        velocity_at_event_fd: nu by finite differences at the event (a check at rest).
    """

    position_m: tuple[float, ...]
    quaternion: tuple[float, ...]
    velocity: tuple[float, ...]
    method: str
    velocity_at_event_fd: tuple[float, ...]

    def to_document(self) -> dict[str, Any]:
        return {"position_m": list(self.position_m), "quaternion": list(self.quaternion),
                "velocity": list(self.velocity), "method": self.method,
                "velocity_at_event_fd": list(self.velocity_at_event_fd)}

    @classmethod
    def from_fields(cls, f: Fields) -> InitialStateRecord:
        return cls(f.nums("position_m", 3), f.nums("quaternion", 4), f.nums("velocity", 6),
                   f.text("method"), f.nums("velocity_at_event_fd"))


@dataclass(frozen=True)
class TiltIteration:
    """One evaluation of the ``joint`` tilt estimate.

    Attributes:
        tilt_rpy_deg: the tilt tried, ZYX Euler angles, degrees.
        time_shift_s: the event-time shift tried, s.
        rms_residual_m: RMS position residual per body point, m.
        change_deg: tilt change from the previous evaluation, degrees.
    """

    tilt_rpy_deg: tuple[float, float, float]
    time_shift_s: float
    rms_residual_m: float
    change_deg: float

    def to_document(self) -> dict[str, Any]:
        return {"tilt_rpy_deg": list(self.tilt_rpy_deg), "time_shift_s": self.time_shift_s,
                "rms_residual_m": self.rms_residual_m, "change_deg": self.change_deg}

    @classmethod
    def from_fields(cls, f: Fields) -> TiltIteration:
        return cls(f.nums("tilt_rpy_deg", 3), f.num("time_shift_s"),  # type: ignore[arg-type]
                   f.num("rms_residual_m"), f.num("change_deg"))


@dataclass(frozen=True)
class RunSimulation:
    """How the run-matched simulation of one run was set up.

    Attributes:
        event: where sim t = 0 is in the measured time base.
        reference_body: the module whose measured state started the simulation.
        tilt: the tracking frame's tilt used for the initial state.
        initial_state_alignment: model -> tracking transform implied by the initial state.
        initial_state: the reference module's initial state (model frame).
        iterations: the ``joint`` tilt estimate's evaluations (empty otherwise).
        inputs: the thruster inputs simulated (``MODULE.THRUSTER``).
        duration_s: simulated time after the event, s.
        rate_hz: output rate, Hz.
        notes: remarks for the report (fallbacks taken).
    """

    event: EventReport
    reference_body: str
    tilt: TiltEstimate
    initial_state_alignment: TransformRecord
    initial_state: InitialStateRecord
    iterations: tuple[TiltIteration, ...] = ()
    inputs: tuple[str, ...] = ()
    duration_s: float = 0.0
    rate_hz: float = 0.0
    notes: tuple[str, ...] = ()

    def to_document(self) -> dict[str, Any]:
        """The JSON record (sim.parquet metadata ``run_simulation``)."""
        return {
            "schema_version": SCHEMA_VERSION,
            "event": self.event.to_document(),
            "reference_body": self.reference_body,
            "tilt": self.tilt.to_document(),
            "initial_state_alignment": self.initial_state_alignment.to_document(),
            "initial_state": self.initial_state.to_document(),
            "iterations": [i.to_document() for i in self.iterations],
            "inputs": list(self.inputs),
            "duration_s": self.duration_s,
            "rate_hz": self.rate_hz,
            "notes": list(self.notes),
        }

    @classmethod
    def from_document(cls, doc: Mapping[str, Any],
                      path: str | Path | None = None) -> RunSimulation:
        """Read the record; a CompareError naming ``path`` and the field if malformed."""
        f = Fields(doc, path, "run_simulation")
        f.schema(SCHEMA_VERSION, "a run_simulation record")
        return cls(
            event=EventReport.from_fields(f.obj("event")),
            reference_body=f.text("reference_body"),
            tilt=TiltEstimate.from_fields(f.obj("tilt")),
            initial_state_alignment=TransformRecord.from_fields(f.obj("initial_state_alignment")),
            initial_state=InitialStateRecord.from_fields(f.obj("initial_state")),
            iterations=tuple(TiltIteration.from_fields(i) for i in f.list_of_objs("iterations")),
            inputs=f.texts("inputs"), duration_s=f.num("duration_s"), rate_hz=f.num("rate_hz"),
            notes=f.texts("notes"))


def run_simulation_of(table: pd.DataFrame, path: str | Path | None = None
                      ) -> RunSimulation | None:
    """The record stored in a simulated table's metadata (None: not written by
    simulate-run)."""
    meta = table.attrs.get("metadata") or {}
    doc = meta.get("run_simulation")
    return None if doc is None else RunSimulation.from_document(doc, path)
