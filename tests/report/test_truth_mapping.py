"""pipeline.report.truth: identify's parameter names mapped onto a generated campaign's
truth.toml (the structure pipeline/synth writes), and the page's count line."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.core.errors import ManifestError
from pipeline.report.truth import compare_to_truth, truth_summary, truth_value

PATH = Path("truth.toml")
TRUTH = {
    "rod": {"extra_buoyancy_per_module_n": 2.0},
    "vehicles": {
        "sphere": {"linear_damping_factor": [0.1, 0.2, 0.3, 0.8, 0.5, 0.6],
                   "quadratic_damping_factor": [1.1, 1.2, 1.3, 1.4, 1.5, 1.6]},
        "standard": {"linear_damping_factor": [0.7] * 6, "quadratic_damping_factor": [1.3] * 6,
                     "thrust_curve": {"K_L": 0.031, "K_Q": 0.00025}},
    },
    "runs": {"step": {"vehicles": {"A": "standard", "B": "standard"},
                      "thruster_misalignment_deg": {"A.T1": {"yaw": 1.5, "pitch": -0.5}}},
             "step_2": {"vehicles": {"A": "sphere"}}},
}


@pytest.mark.parametrize(("name", "nominal", "expected"), [
    ("sphere.linear_damping.K_p", 0.05, 0.05 * 0.8),  # SNAME order: K_p is the 4th
    ("sphere.quadratic_damping.N_rr", 0.1, 0.1 * 1.6),
    ("sphere.buoyancy", 137.0, 139.0),
    ("sphere.inertia.xx", 0.13, 0.13),  # the truth leaves the file's value
    ("standard.thrusters.T1.K_L", 0.03, 0.031),
    ("standard.thrusters.T1.position.x", 0.2, 0.2),
    ("runs.step.A.T1.yaw_deg", 0.0, 1.5),
    ("runs.step.A.thrusters.T1.pitch_deg", 0.0, -0.5),
    ("runs.step.B.T1.yaw_deg", 0.0, None),  # the truth does not misalign B.T1
    ("runs.step.A.linear_damping.X_u", 0.6, 0.6 * 0.7),  # the run's module: its vehicle
    ("runs.step_2.A.linear_damping.K_p", 0.05, 0.05 * 0.8),  # the longer run name wins
    ("runs.step.alignment.yaw_deg", 0.0, None),
    ("runs.step.initial.roll_deg", 0.0, None),
    ("standard.thrusters.T1.thrust_scale", 1.0, None),
    ("standard.thrusters.T1.yaw_deg", 0.0, None),  # vehicle-wide: the truth's is per run
    ("small.linear_damping.X_u", 0.5, None),  # a vehicle the truth does not know
])
def test_truth_values_follow_the_truth_files_structure(name, nominal, expected):
    got = truth_value(PATH, TRUTH, name, nominal)
    assert got == (None if expected is None else pytest.approx(expected, rel=1e-12))


def test_z_and_the_interval_against_the_truth_and_the_count_line():
    def param(name, estimate, sd):
        ci = None if sd is None else [estimate - 1.959964 * sd, estimate + 1.959964 * sd]
        return {"name": name, "nominal": 0.05, "estimate": estimate, "sd": sd, "ci95": ci}

    got = compare_to_truth([
        param("sphere.linear_damping.K_p", 0.041, 0.000625),  # truth 0.04: z = 1.6, inside
        param("sphere.linear_damping.M_q", 0.03, 0.001),  # truth 0.025: z = 5, outside
        param("sphere.linear_damping.X_u", 0.05, None),  # held: truth 0.005, no z
        param("runs.step.alignment.yaw_deg", 0.1, 0.01),  # no truth: left out
    ], TRUTH, PATH)
    assert sorted(got) == ["sphere.linear_damping.K_p", "sphere.linear_damping.M_q",
                           "sphere.linear_damping.X_u"]
    k_p, m_q, x_u = (got[f"sphere.linear_damping.{k}"] for k in ("K_p", "M_q", "X_u"))
    assert k_p.z == pytest.approx(1.6) and k_p.holds is True
    assert m_q.z == pytest.approx(5.0) and m_q.holds is False
    assert x_u.truth == pytest.approx(0.005) and x_u.z is None and x_u.holds is None
    line = truth_summary(got)
    assert line.startswith("1 of 2 fitted parameters with a truth inside their 95 % interval")
    assert "largest |z| 5" in line


@pytest.mark.parametrize(("doc", "where"), [
    ({"vehicles": {"sphere": {"linear_damping_factor": [1.0, 2.0]}}},
     "vehicles.sphere.linear_damping_factor: expected 6 numbers"),
    ({"vehicles": {"sphere": {"linear_damping_factor": [1, 1, 1, "x", 1, 1]}}},
     "vehicles.sphere.linear_damping_factor: expected a number"),
    ({"vehicles": ["sphere"]}, "vehicles: expected a table"),
    ({"runs": {"step": {"thruster_misalignment_deg": {"A.T1": 3}}}},
     'runs.step.thruster_misalignment_deg."A.T1": expected a table'),
])
def test_a_truth_of_the_wrong_shape_names_its_key(doc, where):
    with pytest.raises(ManifestError) as err:
        for name in ("sphere.linear_damping.K_p", "runs.step.A.T1.yaw_deg"):
            truth_value(PATH, doc, name, 0.05)
    assert err.value.message.startswith(where), err.value.message
    assert err.value.path == str(PATH)
