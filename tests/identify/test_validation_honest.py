"""A validation run predicted from data that is not its motion
(:mod:`pipeline.identify.validation`), on generated free decays of the paper's two spheres seen
by a tracking frame turned and shifted by a known amount.

Seeds: the tracking noise of these runs is drawn from 7301-7303, used nowhere else.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import model
from model.parameters import scenario_with
from model.rotation import axis_angle_matrix, quat_from_matrix, quat_multiply, rotation_matrix
from pipeline.compare.compare import CompareOptions, compare
from pipeline.core.posetable import pose_frame, positions, quaternions
from pipeline.identify import validation as V
from pipeline.identify.problem import held_nuisance_sd
from pipeline.runsim.record import TiltEstimate
from pipeline.runsim.simulate import simulate_run

sys.path.insert(0, str(Path(__file__).parent))
from identify_generated import RATE, measured, scenario

YAW = axis_angle_matrix([0.0, 0.0, 1.0], math.radians(7.0))  # tracking <- model rotation
SHIFT = np.array([0.3, -0.2, 0.05])  # m, tracking origin offset
BODIES = ["A", "B"]
NOMINAL = scenario("hydrostatic.toml")
K_P = "hydrostatic.linear_damping.K_p"
I_XX = "hydrostatic.inertia.xx"


def tracked(truth: dict[str, float], seed: int):
    """The decay with ``truth``'s parameters, measured in the turned and shifted frame."""
    table = model.simulate(scenario_with(NOMINAL, truth), duration=15.0, rate=RATE)
    m = measured(table, seed)
    q_frame = np.tile(quat_from_matrix(YAW), (len(m), 1))
    poses = {b: (positions(m, b) @ YAW.T + SHIFT, quat_multiply(q_frame, quaternions(m, b)))
             for b in BODIES}
    return pose_frame(m["t"].to_numpy(), poses)


def today_and_honest(meas):
    """(today's simulation, its comparison, the honest prediction) with the nominal model."""
    sim = simulate_run(NOMINAL, "hydrostatic", BODIES, meas)
    fitted = compare(sim.table, meas, BODIES, "hydrostatic", sim.record.event, (), sim.record,
                     CompareOptions(), run="v")
    p = V.predict("v", "hydrostatic", NOMINAL, BODIES, meas, None, None, (),
                  V.Calibration(None, (), 0.0), fitted)
    return sim, fitted, p


def angle_deg(r: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0))))


@pytest.fixture(scope="module")
def runs():
    """The same held segment and noise; the validation truth the model's, with K_p doubled,
    and with I_xx 10 % larger (a longer period)."""
    k_p = NOMINAL.modules["A"].linear_damping[3]
    i_xx = NOMINAL.modules["A"].inertia[0, 0]
    return {name: today_and_honest(tracked(truth, 7301)) for name, truth in (
        ("model", {}), ("damping", {K_P: 2.0 * k_p}), ("inertia", {I_XX: 1.1 * i_xx}))}


def test_the_held_segment_recovers_the_frame_and_the_initial_attitude():
    meas = tracked({}, 7302)
    _, _, p = today_and_honest(meas)
    tr = p.comparison.frame_alignment.applied.transform.transform
    assert p.comparison.frame_alignment.applied.method == "initial-pose"
    sd = held_nuisance_sd(meas, BODIES, "A", p.record.event.t_event)
    # the frame: yaw about the vertical and the origin, within 4 of the held segment's sd
    assert angle_deg(YAW.T @ tr.rotation) <= 4.0 * sd["alignment.yaw_deg"]
    for k, axis in enumerate("xyz"):
        assert abs(tr.translation[k] - SHIFT[k]) <= 4.0 * sd[f"alignment.shift_{axis}_m"]
    # the initial attitude: the truth starts at the template's
    true_q = NOMINAL.initial["A"].quaternion
    r = rotation_matrix(np.asarray(true_q)).T @ rotation_matrix(
        np.asarray(p.record.initial_state.quaternion))
    roll = math.degrees(math.atan2(r[2, 1], r[2, 2]))
    pitch = math.degrees(-math.asin(float(np.clip(r[2, 0], -1.0, 1.0))))
    assert abs(roll) <= 4.0 * sd["initial.roll_deg"]
    assert abs(pitch) <= 4.0 * sd["initial.pitch_deg"]
    # the release: the truth's is at the end of the generated hold
    assert p.record.event.t_event == pytest.approx(2.0, abs=0.02)
    assert [e.quantity for e in p.estimated] == ["event time", "frame tilt",
                                                 "frame yaw and position", "initial attitude"]


@pytest.mark.parametrize("truth", ["damping", "inertia"])
def test_the_alignment_does_not_follow_the_predicted_motion(runs, truth):
    sim_a, _, honest_a = runs["model"]
    sim_b, fit_b, honest_b = runs[truth]
    # today's: the 3 s refinement moves the release toward the changed motion (measured:
    # 6.6 ms for the damping, 2.4 ms for the inertia); the honest time stays
    moved_fitted = abs(sim_b.record.event.t_event - sim_a.record.event.t_event)
    moved_honest = abs(honest_b.record.event.t_event - honest_a.record.event.t_event)
    assert moved_fitted > 2e-3
    assert moved_honest < 1e-3
    assert honest_b.record.event.t_event == pytest.approx(2.0, abs=2e-3)
    ta = honest_a.comparison.frame_alignment.applied.transform.transform
    tb = honest_b.comparison.frame_alignment.applied.transform.transform
    # the frame and the initial attitude come from the held segment alone: the same in both
    assert np.allclose(ta.rotation, tb.rotation, atol=1e-12)
    assert np.allclose(ta.translation, tb.translation, atol=1e-12)
    ia, ib = honest_a.record.initial_state, honest_b.record.initial_state
    assert (ia.position_m, ia.quaternion, ia.velocity) == (ib.position_m, ib.quaternion,
                                                           ib.velocity)
    shift = honest_b.shift_from_fitted(sim_b.record)
    assert shift["t_event_s"] == pytest.approx(sim_b.record.event.t_event
                                               - honest_b.record.event.t_event)
    assert shift["initial_attitude_deg"] == pytest.approx(0.0, abs=1e-9)
    if truth == "inertia":
        # a longer period: today's time shift buys back phase, its MSE is the lower one
        # (measured 4.6e-5 against 5.5e-5 rad^2)
        assert honest_b.comparison.mse.primary > 1.1 * fit_b.mse.primary


def test_the_calibration_is_the_mean_static_tilt_of_the_level_runs(runs):
    sim_a = runs["model"][0]
    tilts = [axis_angle_matrix([1.0, 0.0, 0.0], math.radians(a)) for a in (0.4, 0.6)]
    records = {f"step{i}": dataclasses.replace(sim_a.record, tilt=TiltEstimate.of(
        r, "static: level equilibrium")) for i, r in enumerate(tilts)}
    records["decay"] = sim_a.record  # a free decay's zero tilt is no calibration
    kinds = {"step0": "hydrodynamic", "step1": "hydrodynamic", "decay": "hydrostatic"}
    cal = V.calibration(records, kinds, {"step0": 0.05, "step1": 0.05})
    assert cal.runs == ("step0", "step1") and not cal.rejected
    assert angle_deg(cal.tilt.T @ axis_angle_matrix([1.0, 0.0, 0.0], math.radians(0.5))) \
        == pytest.approx(0.0, abs=1e-6)
    assert cal.spread_deg == pytest.approx(0.1, abs=1e-6)
    assert V.calibration({"decay": sim_a.record}, {"decay": "hydrostatic"}).tilt is None
    # 0.2 deg apart, each known to 0.01 deg: two frames, not one (as the demo's runs)
    apart = V.calibration(records, kinds, {"step0": 0.01, "step1": 0.01})
    assert apart.tilt is None and "not shared" in apart.rejected
    assert apart.spread_deg == pytest.approx(0.2, abs=1e-6)


def test_a_calibrated_tilt_turns_the_frame_and_the_initial_attitude():
    """A tracking frame tilted by 0.5 deg about x: with the calibration the prediction's frame
    holds the tilt, without it (level assumed) it does not."""
    tilt = axis_angle_matrix([1.0, 0.0, 0.0], math.radians(0.5))
    table = model.simulate(NOMINAL, duration=8.0, rate=RATE)
    m = measured(table, 7303)
    frame = tilt @ YAW
    q_frame = np.tile(quat_from_matrix(frame), (len(m), 1))
    meas = pose_frame(m["t"].to_numpy(), {
        b: (positions(m, b) @ frame.T + SHIFT, quat_multiply(q_frame, quaternions(m, b)))
        for b in BODIES})
    sim = simulate_run(NOMINAL, "hydrostatic", BODIES, meas)
    fitted = compare(sim.table, meas, BODIES, "hydrostatic", sim.record.event, (), sim.record,
                     CompareOptions(), run="v")
    level = V.predict("v", "hydrostatic", NOMINAL, BODIES, meas, None, None, (),
                      V.Calibration(None, (), 0.0), fitted)
    cal = V.predict("v", "hydrostatic", NOMINAL, BODIES, meas, None, None, (),
                    V.Calibration(tilt, ("step",), 0.0), fitted)
    r_cal = cal.comparison.frame_alignment.applied.transform.transform.rotation
    r_level = level.comparison.frame_alignment.applied.transform.transform.rotation
    assert angle_deg(frame.T @ r_cal) < 0.1
    assert angle_deg(frame.T @ r_level) > 0.4
    assert cal.comparison.mse.primary < level.comparison.mse.primary
    assert "calibration" in cal.estimated[1].source


def test_the_document_and_the_page_tables_carry_both_mses(runs):
    from pipeline.report.validation_tables import estimated_table, validation_mse_table

    sim_b, fit_b, honest_b = runs["inertia"]
    block = V.validation_document({"v": honest_b}, V.Calibration(None, (), 0.0),
                                  {"v": sim_b.record})
    entry = block["runs"]["v"]
    assert entry["mse"]["primary"] == honest_b.comparison.mse.primary
    assert entry["mse_fitted_alignment"]["primary"] == fit_b.mse.primary
    assert entry["alignment"] == "initial-pose"
    doc = {"validation": block, "mse_before": {"v": {"primary": 1e-3}}}
    table = validation_mse_table(doc)
    (row,) = table.rows
    keys = [c.key for c in table.columns]
    assert row[keys.index("honest")] > row[keys.index("fitted")]
    assert row[keys.index("dt")] == pytest.approx(
        1e3 * (sim_b.record.event.t_event - honest_b.record.event.t_event))
    assert any("fitted on the predicted motion" in c.label for c in table.columns)
    assert [r[1] for r in estimated_table(doc).rows] == [
        "event time", "frame tilt", "frame yaw and position", "initial attitude"]
    assert validation_mse_table({}) is None and estimated_table({}) is None


def test_a_thrust_step_takes_its_frame_from_its_segment_before_the_step():
    """A step of the identical modules (X_u 0.7 times the model's) seen in a frame tilted by
    0.6 deg and turned: its own static tilt, the PWM step's time, the initial-pose frame."""
    nominal = scenario("hydrodynamic_identical.toml")
    vehicle = nominal.modules["A"].name
    x_u = nominal.modules["A"].linear_damping[0]
    truth = scenario_with(nominal, {f"{vehicle}.linear_damping.X_u": 0.7 * x_u})
    m = measured(model.simulate(truth, duration=9.0, rate=RATE), 7303, hold_s=0.0)
    frame = axis_angle_matrix([0.0, 1.0, 0.0], math.radians(0.6)) @ YAW
    q_frame = np.tile(quat_from_matrix(frame), (len(m), 1))
    meas = pose_frame(m["t"].to_numpy(), {
        b: (positions(m, b) @ frame.T + SHIFT, quat_multiply(q_frame, quaternions(m, b)))
        for b in BODIES})
    t = meas["t"].to_numpy()
    pwm = pd.DataFrame({"t": t, **{k: [sig(x) for x in t] for k, sig in nominal.inputs.items()}})
    sim = simulate_run(nominal, "hydrodynamic", BODIES, meas, pwm=pwm)
    fitted = compare(sim.table, meas, BODIES, "hydrodynamic", sim.record.event, (), sim.record,
                     CompareOptions(), run="s")
    p = V.predict("s", "hydrodynamic", nominal, BODIES, meas, None, pwm, (),
                  V.Calibration(np.eye(3), ("other",), 0.0), fitted)
    assert p.record.event.signal == "pwm"
    assert p.record.event.t_event == sim.record.event.t_event  # the PWM step, not the motion
    assert p.record.tilt.method.startswith("static")  # its own, not the calibration's
    tr = p.comparison.frame_alignment.applied.transform.transform
    assert angle_deg(frame.T @ tr.rotation) < 0.05
    assert np.linalg.norm(tr.translation - SHIFT) < 2e-3
    assert "segment before the step" in p.estimated[2].source
