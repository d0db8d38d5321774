"""The identification's parts against closed forms: the autocorrelation time of an AR(1)
series, the sandwich covariance of a linear least squares with correlated noise (coverage),
the default split, and identified vehicle files read back by model.load_module."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import model
from model.parameters import with_values
from pipeline.core.errors import ManifestError
from pipeline.core.settings_identify import parse_identify
from pipeline.identify.covariance import autocorrelation, geyer, sandwich
from pipeline.identify.settings import split_runs
from pipeline.identify.vehicles import identified_vehicle_text

VEHICLES = Path(__file__).resolve().parents[2] / "model" / "scenarios" / "vehicles"
SCENARIOS = Path(__file__).resolve().parents[2] / "model" / "scenarios"


def ar1(rng: np.random.Generator, phi: float, n: int) -> np.ndarray:
    e = rng.normal(size=n)
    x = np.empty(n)
    x[0] = e[0] / math.sqrt(1 - phi * phi)
    for i in range(1, n):
        x[i] = phi * x[i - 1] + e[i]
    return x


@pytest.mark.parametrize("phi", [0.0, 0.5, 0.9])
def test_geyer_autocorrelation_time_of_ar1(phi):
    x = ar1(np.random.default_rng(3), phi, 200_000)
    tau, _ = geyer(autocorrelation(x))
    assert tau == pytest.approx((1 + phi) / (1 - phi), rel=0.05)


def test_sandwich_covers_a_line_fit_through_correlated_noise():
    """y = a + b t + AR(1) noise (phi 0.7, tau 5.7 samples, as filtered tracking noise): the
    sandwich's 95 % intervals hold the truth 94-95 % of the time (1000 trials), the
    white-noise formula's about 60 %."""
    rng = np.random.default_rng(7)
    n, phi = 2000, 0.7
    t = np.linspace(0.0, 1.0, n)
    J = np.column_stack([np.ones(n), t])
    inside_sw = inside_white = 0
    trials = 300
    for _ in range(trials):
        y = 1.0 + 2.0 * t + ar1(rng, phi, n)
        x, *_ = np.linalg.lstsq(J, y, rcond=None)
        e = y - J @ x
        cov = sandwich([("c", -J, e)], np.zeros((0, 2)))
        inside_sw += abs(x[1] - 2.0) <= 1.96 * math.sqrt(cov.matrix[1, 1])
        inside_white += abs(x[1] - 2.0) <= 1.96 * math.sqrt(cov.naive[1, 1])
    assert 0.91 <= inside_sw / trials <= 0.99
    assert inside_white / trials < 0.7


def test_default_split_holds_out_the_last_run_of_each_group():
    kinds = {"d1": "hydrostatic", "d2": "hydrostatic", "d3": "hydrostatic",
             "s1": "hydrodynamic", "s2": "hydrodynamic", "t": "thrust"}
    sets = {"d1": ("sphere",) * 2, "d2": ("sphere",) * 2, "d3": ("sphere",) * 2,
            "s1": ("standard", "standard"), "s2": ("standard", "small")}
    split = split_runs(parse_identify({}), kinds, sets)
    assert split.validation == ("d3",)  # s1, s2: one run per vehicle set
    assert split.training == ("d1", "d2", "s1", "s2")
    given = split_runs(parse_identify({"validation": ["d1"]}), kinds, sets)
    assert given.training == ("d2", "d3", "s1", "s2")


def test_settings_reject_reversed_bounds():
    with pytest.raises(ManifestError, match=r'identify.parameters."a.b".bounds'):
        parse_identify({"parameters": {"a.b": {"bounds": [1.0, 0.0]}}})


def test_identified_vehicle_file_reads_back(tmp_path):
    src = VEHICLES / "standard.toml"
    nominal = model.load_module(src)
    values = {"linear_damping.X_u": 0.42, "quadratic_damping.N_rr": 0.2,
              "inertia.zz": 0.21, "r_b.z": -0.013, "thrusters.T1.yaw_deg": 1.5,
              "thrusters.T1.pitch_deg": -0.7, "thrusters.T1.thrust_scale": 0.93}
    target = tmp_path / "out" / "standard.toml"
    target.parent.mkdir()
    target.write_text(identified_vehicle_text(src, nominal, values, target, "test"))
    back = model.load_module(target)
    want = with_values(nominal, values)
    for attr in ("linear_damping", "quadratic_damping", "inertia", "r_b", "added_mass"):
        np.testing.assert_allclose(getattr(back, attr), getattr(want, attr), rtol=1e-12)
    tb, tw = back.thruster("T1"), want.thruster("T1")
    np.testing.assert_allclose(tb.direction, tw.direction, atol=1e-12)
    np.testing.assert_allclose([tb.curve.K_L, tb.curve.K_Q], [tw.curve.K_L, tw.curve.K_Q],
                               rtol=1e-12)


@pytest.mark.parametrize(("flags", "quiet"), [("s -j2 --jobserver-auth=3,4", True),
                                               ("-j2", False), ("", False),
                                               ("ks", True), ("k -- X=s", False)])
def test_progress_is_quiet_under_make_s(monkeypatch, flags, quiet):
    from pipeline.commands.identify import make_silent

    monkeypatch.setenv("MAKEFLAGS", flags)
    assert make_silent() is quiet


def test_mean_variance_of_a_short_part_of_filtered_noise_covers():
    """The standard error of the mean of 25 samples (0.5 s at 50 Hz) of 5 Hz filtered noise,
    from the whole 93-sample segment's variance and autocorrelation: its 95 % intervals hold
    about 97 % (the part's own autocorrelation: 84 %)."""
    from scipy.signal import butter, sosfiltfilt

    from pipeline.identify.problem import mean_variance

    sos = butter(4, 5.0, fs=50.0, output="sos")
    rng = np.random.default_rng(1)
    inside, trials = 0, 1000
    for _ in range(trials):
        x = sosfiltfilt(sos, rng.normal(0.0, 1.0, 493))[200:293]
        inside += abs(x[-25:].mean()) <= 1.96 * math.sqrt(mean_variance(x, 25))
    assert 0.93 <= inside / trials <= 0.995


def test_an_initial_attitude_parameter_turns_the_reference_module():
    from model.rotation import rotation_matrix
    from pipeline.identify.problem import turned_initial

    scenario = model.load_scenario(SCENARIOS / "hydrostatic.toml")
    ref = next(iter(scenario.initial))
    turned = turned_initial(scenario, {"roll_deg": 1.5, "pitch_deg": -0.5})
    r0 = rotation_matrix(np.asarray(scenario.initial[ref].quaternion, dtype=float))
    r1 = rotation_matrix(np.asarray(turned.initial[ref].quaternion, dtype=float))
    rel = r1 @ r0.T
    angle = math.degrees(math.acos(np.clip((np.trace(rel) - 1) / 2, -1, 1)))
    assert angle == pytest.approx(math.hypot(1.5, 0.5), rel=1e-3)
    np.testing.assert_allclose(turned.initial[ref].position, scenario.initial[ref].position)


def test_a_decay_frees_its_initial_angle_by_default():
    from pipeline.identify.free import default_specs

    names = [s.name for s in default_specs("hydrostatic", "d1", {"A": "sphere", "B": "sphere"},
                                           ["A.roll", "B.roll"], {})]
    assert names.count("runs.d1.initial.roll_deg") == 1
    assert "runs.d1.alignment.time_shift_s" in names


def test_an_estimate_at_its_bound_says_so_on_the_page():
    from pipeline.report.identified import parameter_table

    doc = {"parameters": [
        {"name": "standard.linear_damping.N_r", "unit": "N m s/rad", "nominal": 0.0764,
         "estimate": 0.0, "ci95": [-0.05, 0.05], "sd": 0.026, "scope": "vehicle",
         "status": "fitted", "note": "at a bound: the interval is not a reliable summary"},
        {"name": "standard.linear_damping.X_u", "unit": "N s/m", "nominal": 0.61,
         "estimate": 0.5, "ci95": [0.4, 0.6], "sd": 0.05, "scope": "vehicle",
         "status": "fitted"}]}
    status = [r[-1] for r in parameter_table(doc).rows]
    assert status == ["fitted (at a bound: the interval is not a reliable summary)", "fitted"]


def test_an_estimate_just_inside_its_bound_or_far_from_its_prior_is_noted():
    from pipeline.identify.document import estimate_notes

    # the demo's values: trf keeps iterates strictly inside (1.3e-8 deg from -2 deg)
    assert estimate_notes(-1.9999999869592644, (-2.0, 2.0), None, "deg") == [
        "at a bound: the interval is not a reliable summary"]
    assert estimate_notes(6.3e-13, (0.0, 0.764), None, "N m s/rad")[0].startswith("at a bound")
    assert estimate_notes(-1.9, (-2.0, 2.0), None, "deg") == []
    # a prior 0 +- 0.0104 deg and an estimate 190 of its sd away
    notes = estimate_notes(-1.98, (-2.0, 2.0), (0.0, 0.0104), "deg")
    assert notes == ["190 prior sd from its prior 0 +- 0.0104 deg: may absorb an effect the "
                     "model lacks"]
    assert estimate_notes(0.04, (-2.0, 2.0), (0.0, 0.0104), "deg") == []  # 3.8 sd: no conflict
    both = estimate_notes(2.0 - 1e-9, (-2.0, 2.0), (0.0, 0.01), "deg")
    assert [n.split(":")[0] for n in both] == ["at a bound", "200 prior sd from its prior 0 +- 0.01 deg"]


def test_the_page_names_the_runs_whose_estimates_conflict_with_their_priors():
    from pipeline.identify.document import estimate_notes, prior_z
    from pipeline.report.identified import conflict_notes

    def entry(name, estimate, prior):
        notes = estimate_notes(estimate, (-2.0, 2.0), prior, "deg")
        return {"name": name, "note": "; ".join(notes) or None,
                "prior_z": prior_z(estimate, prior)}

    doc = {"parameters": [entry("runs.step_1.alignment.yaw_deg", -1.9, (0.0, 0.01)),
                          entry("runs.step_1.alignment.tilt_x_deg", 0.3, (0.0, 0.002)),
                          entry("runs.step_2.alignment.yaw_deg", 0.01, (0.0, 0.01)),
                          entry("standard.thrusters.T1.yaw_deg", 1.0, (0.0, 0.1))]}
    (line,) = conflict_notes(doc)
    assert line.startswith("3 estimates are more than 4 prior sd from their priors: "
                           "step_1 (2), vehicles (1).")
    doc["parameters"] = doc["parameters"][2:3]
    assert conflict_notes(doc) == ()
