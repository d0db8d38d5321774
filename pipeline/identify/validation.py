"""Validation runs predicted from data that is not the motion they predict.

After the fit every run is simulated and compared again the way the run simulation and the
comparison do it (:func:`~pipeline.identify.campaign.redo`): a detected release is shifted
by least squares against the first seconds of measured motion, and a free decay's frame is
Umeyama's fit of the measured against the simulated trajectory over the compared window. On
a validation run that fits the time shift and the frame (yaw and position) on the very motion
the identified model is meant to predict, and its MSE is then lower than the prediction
deserves. Here a validation run is predicted once more with nothing taken from its motion:

- **initial attitude and placement**: the reference module's mean pose over the last
  ``rest_s`` of the held segment before the event (:func:`~pipeline.runsim.state.measured_state`),
  de-tilted by the frame's tilt, moved rigidly onto the template's initial position and yaw;
- **frame**: the initial-pose alignment (:data:`~pipeline.compare.alignment.INITIAL_DESCRIPTION`):
  tracking = R model + t implied by that placement, R = R_tilt Rz(psi). The tilt R_tilt of a
  free decay, whose held pose is not an equilibrium, is the campaign's frame calibration: the
  mean static tilt of the training thrust steps (their held segments rest at the level
  equilibrium). This assumes the tracking frame is shared across the campaign's runs (the
  motion-capture system was not re-calibrated between them); without such a training run the
  tilt is the run simulation's (zero: level). A thrust step takes its own static tilt from
  its segment before the step;
- **event time**: the manifest's, else the PWM table's first step, else the detector's
  first departure from rest refined by the run simulation's least-squares time shift, with
  its free amplitude ratio, over only the first :data:`ONSET_S` of motion and at most
  :data:`SEARCH_S` from the detection: the start of the first swing from rest, whose shape
  the damping hardly sets (on generated decays, tripling a validation run's quadratic damping
  moves this time by under a millisecond, the 3 s refinement's by 5 to 6 ms toward the
  motion; shorter windows than 0.7 s made the refinement unreliable, by up to 30 ms, and over
  0.7 s it still errs by up to 15 ms on some noise draws: the price of not fitting the
  motion, which the validation MSE then carries).

The MSE of this prediction is the validation MSE; the one of :func:`redo` is kept beside it,
labelled "alignment fitted on the predicted motion".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

import model
from model.rotation import rotation_matrix
from pipeline.compare.compare import CompareOptions, JointGeometry, compare
from pipeline.compare.result import Comparison
from pipeline.core.frames import RigidTransform, mean_quaternion
from pipeline.core.stages import HYDRODYNAMIC, HYDROSTATIC
from pipeline.runsim.record import RunSimulation, TiltEstimate
from pipeline.runsim.simulate import SimOptions, simulate_run

#: Motion after a detected start from rest that the release-time refinement sees, s.
ONSET_S = 0.7
#: Largest shift of that refinement from the detection, s (its grid: a 60th of twice this;
#: the demo's detector lags a release by up to 63 ms).
SEARCH_S = 0.1
#: Level runs' tilts further apart than this many combined standard errors: frame not shared.
AGREE_SD = 4.0
#: ... and than this, deg (the static tilt's model error: modules trimmed level to ~0.05 deg).
AGREE_FLOOR_DEG = 0.05
#: The kind whose held segment rests at the level equilibrium (its static tilt is the frame's).
LEVEL_KIND = HYDRODYNAMIC


@dataclass(frozen=True)
class Calibration:
    """The campaign's frame calibration from the training runs.

    Attributes:
        tilt: R_tilt of the shared tracking frame (None: no training run rests level).
        runs: the training runs it is the mean of.
        spread_deg: largest angle of a run's tilt from the mean, deg (0: one run); when
            rejected, the angle between the two tilts that disagree.
        rejected: why the level runs' tilts were not used ("" when they were or there are
            none).
    """

    tilt: np.ndarray | None
    runs: tuple[str, ...]
    spread_deg: float
    rejected: str = ""

    def to_document(self) -> dict:
        """The identification JSON's ``validation.calibration`` block (docs/formats.md)."""
        if self.tilt is None:
            return {"tilt": None, "runs": list(self.runs), "spread_deg": self.spread_deg,
                    "rejected": self.rejected, "assumption": ASSUMPTION}
        tilt = TiltEstimate.of(self.tilt, "")
        return {"tilt": {"quaternion": list(tilt.quaternion), "rpy_deg": list(tilt.rpy_deg),
                         "angle_deg": tilt.angle_deg},
                "runs": list(self.runs), "spread_deg": self.spread_deg, "rejected": "",
                "assumption": ASSUMPTION}


ASSUMPTION = ("the tracking frame is shared by the campaign's runs (the motion-capture "
              "system was not re-calibrated between them)")


def calibration(training: Mapping[str, RunSimulation], kinds: Mapping[str, str],
                tilt_sd_deg: Mapping[str, float] | None = None) -> Calibration:
    """The frame's tilt from the training runs' simulations (``training``: run -> record,
    ``kinds``: run -> kind): the mean of the static tilts of those resting level, when they
    agree; ``tilt_sd_deg``: run -> the standard error of its static tilt, deg
    (:func:`~pipeline.identify.problem.held_nuisance_sd`). Two tilts further apart than
    :data:`AGREE_SD` times their combined standard error (at least :data:`AGREE_FLOOR_DEG`)
    say the frame was not shared: no calibration (``rejected`` says why)."""
    level = [r for r, rec in training.items() if kinds[r] == LEVEL_KIND
             and rec.tilt.method.startswith("static")]
    if not level:
        return Calibration(None, (), 0.0)
    sd = tilt_sd_deg or {}
    for i, a in enumerate(level):
        for b in level[i + 1:]:
            apart = RigidTransform(training[a].tilt.rotation.T @ training[b].tilt.rotation,
                                   np.zeros(3)).angle_deg
            limit = max(AGREE_SD * float(np.hypot(sd.get(a, 0.0), sd.get(b, 0.0))),
                        AGREE_FLOOR_DEG)
            if apart > limit:
                return Calibration(None, tuple(level), apart, (
                    f"the static tilts of the training thrust steps {a} and {b} differ by "
                    f"{apart:.3f} deg (more than {limit:.3g} deg, {AGREE_SD:g} times their "
                    "standard error): the tracking frame was not shared, so no tilt is "
                    "carried over"))
    q = mean_quaternion(np.array([training[r].tilt.quaternion for r in level], dtype=float))
    tilt = rotation_matrix(q)
    spread = max(RigidTransform(tilt.T @ training[r].tilt.rotation, np.zeros(3)).angle_deg
                 for r in level)
    return Calibration(tilt, tuple(level), float(spread))


@dataclass(frozen=True)
class Estimated:
    """One quantity a validation prediction needed, and the data it came from.

    Attributes:
        quantity: what. value: its value as text (units). source: the data it came from.
    """

    quantity: str
    value: str
    source: str


@dataclass(frozen=True)
class Prediction:
    """A validation run predicted from data that is not its motion.

    Attributes:
        run: run name. table: the simulated pose table. record: its set-up.
        comparison: its comparison (initial-pose alignment).
        estimated: what was estimated on the run, and from which data.
        fitted: the comparison with alignment fitted on the predicted motion (:func:`redo`'s).
    """

    run: str
    table: pd.DataFrame
    record: RunSimulation
    comparison: Comparison
    estimated: tuple[Estimated, ...]
    fitted: Comparison

    def shift_from_fitted(self, fitted_record: RunSimulation) -> dict[str, float]:
        """How far the fitted-on-the-motion alignment moved from this one: event time (s),
        frame rotation (deg) and translation (m), initial attitude (deg)."""
        a = self.comparison.frame_alignment.applied.transform.transform
        b = self.fitted.frame_alignment.applied.transform.transform
        att = rotation_matrix(np.asarray(self.record.initial_state.quaternion)).T @ \
            rotation_matrix(np.asarray(fitted_record.initial_state.quaternion))
        return {"t_event_s": fitted_record.event.t_event - self.record.event.t_event,
                "frame_deg": RigidTransform(a.rotation.T @ b.rotation, np.zeros(3)).angle_deg,
                "frame_m": float(np.linalg.norm(b.translation - a.translation)),
                "initial_attitude_deg": RigidTransform(att, np.zeros(3)).angle_deg}


def predict(run: str, kind: str, template: model.Scenario, bodies: Sequence[str],
            measured: pd.DataFrame, manifest_time: float | None, pwm: pd.DataFrame | None,
            joints: Sequence[JointGeometry], cal: Calibration, fitted: Comparison,
            campaign_name: str = "") -> Prediction:
    """A validation run simulated with the identified ``template`` and compared, its time,
    frame and initial attitude from data that is not its motion (module docstring);
    ``fitted``: the run's comparison by :func:`redo`."""
    tilt = None
    if kind != LEVEL_KIND and cal.tilt is not None:
        tilt = (cal.tilt, "calibration: mean static tilt of the training thrust steps "
                          f"{', '.join(cal.runs)} (tracking frame shared by the runs)")
    onset = SimOptions(refine_window_s=ONSET_S, refine_search_s=SEARCH_S)
    sim = simulate_run(template, kind, list(bodies), measured, manifest_time=manifest_time,
                       pwm=pwm, options=onset, given_tilt=tilt)
    result = compare(sim.table, measured, list(bodies), kind, sim.record.event, joints,
                     sim.record, CompareOptions(alignment="initial"), run=run)
    result = dataclasses.replace(result, campaign=campaign_name)
    return Prediction(run, sim.table, sim.record, result,
                      estimated_of(sim.record, kind, cal, tilt is not None), fitted)


def mse_of(c: Comparison) -> dict:
    """A comparison's MSE figures (the identification JSON's ``mse_after`` entry's)."""
    return {"primary": c.mse.primary, "unit": c.mse.primary_unit,
            "position_m2": c.mse.position_m2, "angle_rad2": c.mse.angle_rad2}


def validation_document(predictions: Mapping[str, Prediction], cal: Calibration | None,
                        fitted_records: Mapping[str, RunSimulation]) -> dict:
    """The identification JSON's ``validation`` block (docs/formats.md): per validation run
    the honest MSE (``mse``), the one with the alignment fitted on the predicted motion
    (``mse_fitted_alignment``), what was estimated from which data and how far the fitted
    alignment moved from it; the frame calibration."""
    runs = {}
    for name, p in predictions.items():
        runs[name] = {
            "mse": mse_of(p.comparison),
            "mse_fitted_alignment": mse_of(p.fitted),
            "estimated": [{"quantity": e.quantity, "value": e.value, "source": e.source}
                          for e in p.estimated],
            "fitted_minus_honest": p.shift_from_fitted(fitted_records[name]),
            "alignment": p.comparison.frame_alignment.applied.method,
        }
    return {"method": METHOD, "runs": runs,
            "calibration": None if cal is None else cal.to_document()}


METHOD = ("each validation run simulated with the identified parameters and compared with "
          "its time, frame and initial attitude from data that is not the motion predicted: "
          "initial attitude and frame (yaw, position) from the held segment before the "
          "event, the frame's tilt from the training thrust steps' static tilt for a free "
          "decay (tracking frame shared by the runs) or the step's own segment before the "
          f"step, the event from the manifest, the PWM step or the detection refined over "
          f"the first {ONSET_S:g} s of motion only; mse_fitted_alignment: as computed "
          "before, alignment fitted on the predicted motion")


def estimated_of(record: RunSimulation, kind: str, cal: Calibration,
                 calibrated_tilt: bool) -> tuple[Estimated, ...]:
    """What the prediction took from the run, and from where (for the page and the JSON)."""
    ev = record.event
    tilt = record.tilt
    tilt_source = ("the campaign's frame calibration: the training thrust steps' static tilt "
                   f"({', '.join(cal.runs)}; spread {cal.spread_deg:.3f} deg), "
                   "the tracking frame assumed shared" if calibrated_tilt
                   else f"the run simulation's: {tilt.method}"
                   + (f" ({cal.rejected})" if cal.rejected else ""))
    placement = record.initial_state_alignment.transform
    yaw = float(np.degrees(np.arctan2(placement.rotation[1, 0], placement.rotation[0, 0])))
    rpy = RigidTransform.from_quaternion(record.initial_state.quaternion, (0, 0, 0))
    r = rpy.rotation
    roll = float(np.degrees(np.arctan2(r[2, 1], r[2, 2])))
    pitch = float(np.degrees(-np.arcsin(np.clip(r[2, 0], -1.0, 1.0))))
    where = ", ".join(f"{v:.4f}" for v in placement.translation)
    segment = "the held segment before the release" if kind == HYDROSTATIC \
        else "the segment before the step"
    return (
        Estimated("event time", f"{ev.t_event:.4f} s", ev.method),
        Estimated("frame tilt", f"{tilt.angle_deg:.3f} deg", tilt_source),
        Estimated("frame yaw and position",
                  f"yaw {yaw:.3f} deg, t = ({where}) m",
                  f"the reference module's mean pose over {segment} "
                  f"({record.initial_state.method}), placed on the template's initial "
                  "position and yaw"),
        Estimated("initial attitude", f"roll {roll:.3f} deg, pitch {pitch:.3f} deg",
                  f"{segment}, de-tilted by the frame tilt"),
    )
