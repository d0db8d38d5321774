"""The typed stage results and their documents: round trips, refusal of malformed or old
documents, and the joint tilt estimate recovering a known tilt."""

from __future__ import annotations

import copy
import json

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from model.rotation import quat_from_rpy
from pipeline.compare.result import Comparison
from pipeline.core.errors import CompareError
from pipeline.core.frames import RigidTransform, rot_z
from pipeline.core.posetable import pose_frame
from pipeline.runsim.document import TransformRecord
from pipeline.runsim.events import EventReport
from pipeline.runsim.record import (
    InitialStateRecord,
    RunSimulation,
    TiltEstimate,
    TiltIteration,
)
from pipeline.runsim.refine import TiltProblem, refine_tilt, tilt_of, vec_of
from tests.compare.conftest import sample_comparison

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
maybe = st.one_of(st.none(), finite)
text = st.text(max_size=20)
angles = st.floats(min_value=-0.5, max_value=0.5)


@st.composite
def events(draw) -> EventReport:
    return EventReport(draw(st.sampled_from(["release", "onset"])), draw(finite), draw(text),
                       draw(st.booleans()), draw(maybe), draw(maybe), draw(text), draw(maybe),
                       tuple(draw(st.lists(text, max_size=3))))


@st.composite
def run_simulations(draw) -> RunSimulation:
    tilt = TiltEstimate.of(tilt_of(np.array([draw(angles), draw(angles)])), draw(text))
    tr = RigidTransform.from_quaternion(quat_from_rpy(draw(angles), draw(angles), draw(angles)),
                                        [draw(finite), draw(finite), draw(finite)])
    state = InitialStateRecord(tuple(draw(st.lists(finite, min_size=3, max_size=3))),
                               (1.0, 0.0, 0.0, 0.0),
                               tuple(draw(st.lists(finite, min_size=6, max_size=6))), draw(text),
                               tuple(draw(st.lists(finite, min_size=6, max_size=6))))
    its = tuple(TiltIteration((draw(finite), draw(finite), draw(finite)), draw(finite),
                              draw(finite), draw(finite))
                for _ in range(draw(st.integers(0, 3))))
    return RunSimulation(draw(events()), draw(text), tilt, TransformRecord.of(tr), state, its,
                         tuple(draw(st.lists(text, max_size=3))), draw(finite), draw(finite),
                         tuple(draw(st.lists(text, max_size=2))))


@settings(max_examples=40, deadline=None)
@given(run_simulations())
def test_run_simulation_round_trips_through_json(record):
    doc = json.loads(json.dumps(record.to_document()))
    back = RunSimulation.from_document(doc, "sim.parquet")
    assert back == record
    assert back.to_document() == doc


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(["hydrostatic", "hydrodynamic"]), finite, st.booleans(), text)
def test_comparison_round_trips_through_json(kind, primary, ok, run):
    c = sample_comparison(kind, primary, "rad^2" if kind == "hydrostatic" else "m^2", ok, run)
    doc = json.loads(json.dumps(c.to_document()))
    assert Comparison.from_document(doc) == c
    assert Comparison.from_document(doc).to_document() == doc


def test_an_old_run_simulation_record_is_refused_naming_the_file():
    doc = sample_record().to_document()
    del doc["schema_version"]
    with pytest.raises(CompareError, match=r"^sim\.parquet: a run_simulation record of "
                                           r"schema_version none"):
        RunSimulation.from_document(doc, "sim.parquet")
    doc["schema_version"] = 1
    doc["tilt"] = copy.deepcopy(doc["tilt"])
    doc["tilt"]["quaternion"] = "level"
    with pytest.raises(CompareError, match=r"^sim\.parquet: run_simulation\.tilt\.quaternion: "
                                           r"expected a list of 4 numbers"):
        RunSimulation.from_document(doc, "sim.parquet")


def sample_record() -> RunSimulation:
    ev = EventReport("release", 2.0, "detected", False, 2.0, None, "angular_rate", 0.01)
    state = InitialStateRecord((0.0, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0), (0.0,) * 6, "at rest",
                               (0.0,) * 6)
    return RunSimulation(ev, "A", TiltEstimate("zero: assumed"),
                         TransformRecord.of(RigidTransform.identity()), state)


# --- the joint tilt estimate -------------------------------------------------------------


def _trajectory(n: int = 400) -> pd.DataFrame:
    """Two bodies tracing a 3-D curve (model frame), 50 Hz, from t = 0."""
    t = np.arange(n) / 50.0
    q = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    a = np.stack([0.3 * np.sin(0.9 * t), 0.2 * np.cos(0.7 * t), 0.1 * np.sin(1.3 * t)], -1)
    b = a + np.stack([0 * t, 0.6 + 0 * t, 0.05 * np.sin(t)], -1)
    return pose_frame(t, {"A": (a, q), "B": (b, q)})


@pytest.mark.parametrize(("tilt_rad", "shift_s", "start_rad"), [
    ((0.02, -0.015), 0.0, (0.0, 0.0)),
    ((-0.01, 0.03), 0.012, (0.0, 0.0)),
    ((0.03, 0.01), 0.0, (0.028, 0.012)),  # from a static estimate near the truth
])
def test_least_squares_recovers_a_known_tilt_and_time_shift(tilt_rad, shift_s, start_rad):
    """Measured = R_tilt Rz(psi) sim + c, sampled 2 s + shift after the start: the residual
    is zero at the true tilt and shift, and least_squares finds them to the tolerance."""
    sim = _trajectory()
    true_tilt = tilt_of(np.array(tilt_rad))
    rot = true_tilt @ rot_z(0.7)
    t_event = 2.0 + shift_s
    tm = 2.0 + np.arange(-50, 350) / 50.0 + 0.004
    tau = np.clip(tm - t_event, 0.0, sim["t"].iloc[-1])
    from pipeline.core.posetable import positions, quaternions, spline_pose

    poses = {}
    for b in ("A", "B"):
        p, _ = spline_pose(sim["t"].to_numpy(), positions(sim, b), quaternions(sim, b), tau)
        poses[b] = (p @ rot.T + [1.0, -2.0, 0.5], np.tile([1.0, 0.0, 0.0, 0.0], (len(tm), 1)))
    measured = pose_frame(tm, poses)
    calls = []

    def simulate(r: np.ndarray):
        calls.append(r)
        return sim, None, RigidTransform.identity()

    idx = np.flatnonzero((tm - 2.0 >= 0.1) & (tm - 2.0 <= 6.0))
    problem = TiltProblem(measured, ["A", "B"], 2.0, idx, simulate, with_time=shift_s != 0.0)
    fit = refine_tilt(problem, tilt_of(np.array(start_rad)), tolerance_deg=0.005,
                      max_iterations=6)
    assert calls[0][:2, 2].tolist() == pytest.approx(tilt_of(np.array(start_rad))[:2, 2])
    assert fit.converged
    err = RigidTransform(true_tilt.T @ tilt_of(fit.p[:2]), np.zeros(3)).angle_deg
    assert err < 0.005
    assert fit.p[2] == pytest.approx(shift_s, abs=1e-4)
    assert np.abs(problem.residuals(fit.p)).max() < 1e-3
    assert fit.iterations[-1].change_deg < 0.005
    assert len(calls) == len({(float(r[0, 2]), float(r[1, 2])) for r in calls})  # cached
    np.testing.assert_allclose(vec_of(true_tilt), tilt_rad, atol=1e-12)
