"""The comparison of one run as a typed result, and its JSON document (docs/formats.md,
"Comparison JSON"): written by :func:`write_comparison` and read by
:func:`read_comparison` / :meth:`Comparison.from_document`, nowhere else.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.compare.joints import JointCheck
from pipeline.core.io import Provenance, read_json, write_json
from pipeline.core.schemas import schema_version
from pipeline.runsim.document import Fields, TransformRecord
from pipeline.runsim.events import EventReport

SCHEMA_VERSION = schema_version("comparison")
"""Version of the comparison document (bumped when its fields change)."""

UNITS = {"position": "m", "angle": "rad", "mse_position": "m^2", "mse_angle": "rad^2",
         "time": "s"}
"""The units of a comparison's numbers (the document's ``units`` entry)."""


@dataclass(frozen=True)
class Window:
    """The compared window.

    Attributes:
        start_s, end_s: first and last compared sample, s after the event (sim time).
        reference: the event (``release`` / ``onset``).
        samples: measured samples compared.
        record_samples_without_pose: measured samples left out (no finite pose).
        time_base: how the series were put on one time base.
    """

    start_s: float
    end_s: float
    reference: str
    samples: int
    record_samples_without_pose: int
    time_base: str

    def to_document(self) -> dict[str, Any]:
        return {"start": self.start_s, "end": self.end_s, "unit": "s",
                "reference": self.reference, "samples": self.samples,
                "record_samples_without_pose": self.record_samples_without_pose,
                "time_base": self.time_base}

    @classmethod
    def from_fields(cls, f: Fields) -> Window:
        if f.text("unit") != "s":
            f.fail("expected unit \"s\"", "unit")
        return cls(f.num("start"), f.num("end"), f.text("reference"), f.int("samples"),
                   f.int("record_samples_without_pose"), f.text("time_base"))


@dataclass(frozen=True)
class FrameEstimate:
    """One estimate of the model -> tracking transform.

    Attributes:
        method: ``umeyama-rigid``, ``umeyama-yaw`` or ``initial-pose``.
        description: what it is.
        transform: tracking = R model + t.
        rms_residual_m: RMS residual, m (see ``residual``).
        window: alignment window, s after the event.
        samples: point pairs fitted (Umeyama), else None.
        residual: what ``rms_residual_m`` measures when not the fit's residual.
    """

    method: str
    description: str
    transform: TransformRecord
    rms_residual_m: float
    window: tuple[float, float]
    samples: int | None = None
    residual: str | None = None

    def to_document(self) -> dict[str, Any]:
        doc = {"method": self.method, "description": self.description,
               **self.transform.to_document(), "rms_residual_m": self.rms_residual_m,
               "window": list(self.window)}
        if self.samples is not None:
            doc["samples"] = self.samples
        if self.residual is not None:
            doc["residual"] = self.residual
        return doc

    @classmethod
    def from_fields(cls, f: Fields) -> FrameEstimate:
        return cls(f.text("method"), f.text("description"), TransformRecord.from_fields(f),
                   f.num("rms_residual_m"), f.nums("window", 2),  # type: ignore[arg-type]
                   None if f.raw("samples", True) is None else f.int("samples"),
                   None if f.raw("residual", True) is None else f.text("residual"))


@dataclass(frozen=True)
class Difference:
    """How far another transform is from the applied one: angle (deg) and offset (m)."""

    deg: float
    m: float


@dataclass(frozen=True)
class FrameAlignment:
    """The frame alignment applied and its cross-checks.

    Attributes:
        applied: the transform the metrics used.
        tilt_method: how the simulation's tilt was obtained.
        tilt: the simulation's tilt (no translation).
        umeyama: the trajectory fit, when the applied one is the initial pose.
        umeyama_difference: its difference from the applied one.
        initial_state: the initial-state transform, when the applied one is Umeyama's.
        initial_difference: its difference from the applied one.
        initial_description: what the initial-state transform is.
    """

    applied: FrameEstimate
    tilt_method: str
    tilt: TransformRecord
    umeyama: FrameEstimate | None = None
    umeyama_difference: Difference | None = None
    initial_state: TransformRecord | None = None
    initial_difference: Difference | None = None
    initial_description: str = ""

    def to_document(self) -> dict[str, Any]:
        doc = self.applied.to_document()
        doc["tilt_used_by_simulation"] = {"method": self.tilt_method,
                                          **self.tilt.to_document()}
        if self.umeyama is not None and self.umeyama_difference is not None:
            doc["umeyama"] = {**self.umeyama.to_document(),
                              "difference_deg": self.umeyama_difference.deg,
                              "difference_m": self.umeyama_difference.m}
        if self.initial_state is not None and self.initial_difference is not None:
            doc["initial_state_alignment"] = {
                **self.initial_state.to_document(),
                "difference_deg": self.initial_difference.deg,
                "difference_m": self.initial_difference.m,
                "description": self.initial_description}
        return doc

    @classmethod
    def from_fields(cls, f: Fields) -> FrameAlignment:
        tilt = f.obj("tilt_used_by_simulation")
        um, ia = f.opt_obj("umeyama"), f.opt_obj("initial_state_alignment")
        return cls(
            FrameEstimate.from_fields(f), tilt.text("method"), TransformRecord.from_fields(tilt),
            None if um is None else FrameEstimate.from_fields(um),
            None if um is None else Difference(um.num("difference_deg"),
                                               um.num("difference_m")),
            None if ia is None else TransformRecord.from_fields(ia),
            None if ia is None else Difference(ia.num("difference_deg"),
                                               ia.num("difference_m")),
            "" if ia is None else ia.text("description"))


@dataclass(frozen=True)
class ChannelError:
    """The error of one channel (``BODY.x`` ... ``BODY.yaw``) over the window.

    Attributes:
        mse: mean square error, ``mse_unit``. rmse: its root, ``unit``.
        unit: ``m`` or ``rad``. mse_unit: ``m^2`` or ``rad^2``.
        bias: mean error (measured - simulated), ``unit``.
    """

    mse: float
    rmse: float
    unit: str
    mse_unit: str
    bias: float

    def to_document(self) -> dict[str, Any]:
        return {"mse": self.mse, "rmse": self.rmse, "unit": self.unit,
                "mse_unit": self.mse_unit, "bias": self.bias}

    @classmethod
    def from_fields(cls, f: Fields) -> ChannelError:
        return cls(f.num("mse"), f.num("rmse"), f.text("unit"), f.text("mse_unit"),
                   f.num("bias"))


@dataclass(frozen=True)
class MseSummary:
    """The run's MSE figures.

    Attributes:
        position_m2: mean of the position-channel MSEs, m^2.
        angle_rad2: mean of the Euler-angle-channel MSEs, rad^2.
        primary: the campaign metric (Table II), ``primary_unit``.
        primary_unit: ``rad^2`` (free decay) or ``m^2`` (thrust step).
        primary_channels: the channels averaged into ``primary``.
        primary_definition: what ``primary`` is.
    """

    position_m2: float
    angle_rad2: float
    primary: float
    primary_unit: str
    primary_channels: tuple[str, ...]
    primary_definition: str

    def to_document(self) -> dict[str, Any]:
        return {"position_m2": self.position_m2, "angle_rad2": self.angle_rad2,
                "primary": self.primary, "primary_unit": self.primary_unit,
                "primary_channels": list(self.primary_channels),
                "primary_definition": self.primary_definition}

    @classmethod
    def from_fields(cls, f: Fields) -> MseSummary:
        return cls(f.num("position_m2"), f.num("angle_rad2"), f.num("primary"),
                   f.text("primary_unit"), f.texts("primary_channels"),
                   f.text("primary_definition"))


@dataclass(frozen=True)
class Pair:
    """A quantity measured beside simulated (None: not found)."""

    measured: float | None
    simulated: float | None

    @property
    def difference(self) -> float | None:
        """simulated - measured, or None."""
        if self.measured is None or self.simulated is None:
            return None
        return self.simulated - self.measured

    def to_document(self) -> dict[str, Any]:
        return {"measured": self.measured, "simulated": self.simulated}

    @classmethod
    def from_fields(cls, f: Fields) -> Pair:
        return cls(f.opt_num("measured"), f.opt_num("simulated"))


DECAY_QUANTITIES = ("period_s", "period_zero_crossings_s", "log_decrement",
                    "log_decrement_peaks", "equilibrium_rad", "fit_rms_rad")
"""The free-decay quantities, in the report's order (the suffix is the unit)."""


@dataclass(frozen=True)
class DecayComparison:
    """Free-decay metrics of one channel, measured beside simulated.

    Attributes:
        period_s: damped period 2 pi / omega_d of the fit, s.
        period_zero_crossings_s: period from the zero crossings, s.
        log_decrement: sigma 2 pi / omega_d of the fit.
        log_decrement_peaks: mean decrement of successive peaks.
        equilibrium_rad: fitted x_eq, rad.
        fit_rms_rad: RMS residual of the fit, rad.
        method: how they were obtained.
    """

    period_s: Pair
    period_zero_crossings_s: Pair
    log_decrement: Pair
    log_decrement_peaks: Pair
    equilibrium_rad: Pair
    fit_rms_rad: Pair
    method: str

    def quantities(self) -> list[tuple[str, Pair]]:
        """(name, pair) in the report's order."""
        return [(q, getattr(self, q)) for q in DECAY_QUANTITIES]

    def to_document(self) -> dict[str, Any]:
        return {**{q: p.to_document() for q, p in self.quantities()}, "method": self.method}

    @classmethod
    def from_fields(cls, f: Fields) -> DecayComparison:
        pairs = {q: Pair.from_fields(f.obj(q)) for q in DECAY_QUANTITIES}
        return cls(**pairs, method=f.text("method"))


@dataclass(frozen=True)
class Comparison:
    """Simulation against measurement of one run.

    Attributes:
        run: run name. kind: ``hydrostatic`` or ``hydrodynamic``. bodies: compared bodies.
        window: the compared window.
        time_alignment: where sim t = 0 is in the measured time base.
        frame_alignment: the model -> tracking transform applied, with its cross-checks.
        channels: per channel error, ``BODY.x|y|z`` (m), ``BODY.roll|pitch|yaw`` (rad).
        mse: the run's MSE figures.
        joint_integrity: per joined pair (``A-B``) the joint check.
        warnings: what the comparison found suspicious.
        free_decay: per decay channel the decay metrics (free decays only, else None).
        campaign: the campaign (compare-run), or None.
        units: the units of the numbers.
    """

    run: str
    kind: str
    bodies: tuple[str, ...]
    window: Window
    time_alignment: EventReport
    frame_alignment: FrameAlignment
    channels: Mapping[str, ChannelError]
    mse: MseSummary
    joint_integrity: Mapping[str, JointCheck] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    free_decay: Mapping[str, DecayComparison] | None = None
    campaign: str | None = None
    units: Mapping[str, str] = field(default_factory=lambda: dict(UNITS))

    @property
    def joints_ok(self) -> bool:
        """Every joint checked held."""
        return all(j.ok for j in self.joint_integrity.values())

    def to_document(self) -> dict[str, Any]:
        """The comparison document without provenance."""
        doc: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION, "run": self.run, "kind": self.kind,
            "bodies": list(self.bodies), "window": self.window.to_document(),
            "time_alignment": self.time_alignment.to_document(),
            "frame_alignment": self.frame_alignment.to_document(),
            "channels": {k: c.to_document() for k, c in self.channels.items()},
            "mse": self.mse.to_document(),
            "joint_integrity": {k: j.to_document() for k, j in self.joint_integrity.items()},
            "warnings": list(self.warnings), "units": dict(self.units)}
        if self.free_decay is not None:
            doc["free_decay"] = {k: d.to_document() for k, d in self.free_decay.items()}
        if self.campaign is not None:
            doc["campaign"] = self.campaign
        return doc

    @classmethod
    def from_document(cls, doc: Mapping[str, Any],
                      path: str | Path | None = None) -> Comparison:
        """Read a comparison document; a CompareError naming ``path`` and the field if it
        is malformed or of another schema version."""
        f = Fields(doc, path)
        f.schema(SCHEMA_VERSION, "a comparison document")
        units = f.obj("units")
        fd = f.opt_obj("free_decay")
        return cls(
            run=f.text("run"), kind=f.text("kind"), bodies=f.texts("bodies"),
            window=Window.from_fields(f.obj("window")),
            time_alignment=EventReport.from_fields(f.obj("time_alignment")),
            frame_alignment=FrameAlignment.from_fields(f.obj("frame_alignment")),
            channels={k: ChannelError.from_fields(c) for k, c in f.objs("channels")},
            mse=MseSummary.from_fields(f.obj("mse")),
            joint_integrity={k: JointCheck.from_fields(j) for k, j in f.objs("joint_integrity")},
            warnings=f.texts("warnings"),
            free_decay=None if fd is None else {
                k: DecayComparison.from_fields(d) for k, d in f.objs("free_decay")},
            campaign=None if f.raw("campaign", True) is None else f.text("campaign"),
            units={k: units.text(k) for k in units.doc})


def write_comparison(path: str | Path, comparison: Comparison, provenance: Provenance) -> None:
    """Write comparison.json (with its provenance)."""
    write_json(path, comparison.to_document(), provenance, kind="comparison")


def read_comparison(path: str | Path) -> Comparison:
    """Read comparison.json; a PipelineError naming the file if missing or malformed."""
    return Comparison.from_document(read_json(path, "comparison"), path)
