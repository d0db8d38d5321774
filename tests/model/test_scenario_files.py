"""Scenario and module files: the shipped ones load; broken ones give one line and exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from model_builders import SCENARIOS

import model
from model.simulation import LOADS, POSE, VELOCITY
from pipeline.cli import main
from pipeline.core.io import read_table

MODULE = (SCENARIOS / "vehicles" / "standard.toml").read_text()
SCENARIO = (SCENARIOS / "hydrodynamic_identical.toml").read_text()


@pytest.mark.parametrize("name", ["hydrostatic", "hydrodynamic_identical", "hydrodynamic_small"])
def test_shipped_scenarios_load(name):
    sc = model.load_scenario(SCENARIOS / f"{name}.toml")
    assert set(sc.modules) == {"A", "B"} and [j.name for j in sc.joints] == ["rod"]
    assert sc.duration > 0 and sc.rate > 0


def test_table_iii_parameters_are_read():
    p = model.load_module(SCENARIOS / "vehicles" / "standard.toml")
    assert p.mass == 14.3
    assert np.allclose(np.diag(p.added_mass), [6.49, 8.1, 7.41, 0.0074, 0.0317, 0.0453])
    assert np.allclose(p.quadratic_damping, [3.8, 18.9, 12.1, 0.0082, 0.05, 0.108])
    assert np.allclose(p.linear_damping, [0.61, 3.0, 1.9, 0.05, 0.0353, 0.0764])
    assert np.allclose(np.diag(p.inertia), [0.13, 0.16, 0.16])
    assert p.r_b[2] == -0.0114 and p.weight == p.buoyancy == pytest.approx(14.3 * 9.80665)


def test_table_i_parameters_are_read():
    p = model.load_module(SCENARIOS / "vehicles" / "hydrostatic.toml")
    assert p.mass == 14.0
    assert np.allclose(p.added_mass, np.diag([7.06, 7.06, 7.06, 0.0, 0.0, 0.0]))
    assert np.allclose(p.quadratic_damping, [3.8, 3.8, 3.8, 0.0082, 0.0082, 0.0082])
    assert np.allclose(p.linear_damping, [0.67, 0.67, 0.67, 0.048, 0.048, 0.048])
    assert np.allclose(p.inertia, np.diag([0.13, 0.16, 0.15]))
    # Table I's BG_z = -0.0114: the CB 0.0114 m above the CG (z down), neutrally buoyant
    assert np.allclose(p.r_g, 0.0) and np.allclose(p.r_b, [0.0, 0.0, -0.0114])
    assert p.weight == p.buoyancy == pytest.approx(14.0 * 9.80665)
    assert p.thrusters == ()


def test_small_module_is_table_iii_scaled_as_documented():
    """vehicles/small.toml: Table III scaled by s = (10/14.3)^(1/3): mass and translational
    added mass s^3, inertia and rotational added mass s^5, translational damping s^2,
    rotational linear damping s^4, rotational quadratic damping s^5, BG s."""
    big = model.load_module(SCENARIOS / "vehicles" / "standard.toml")
    small = model.load_module(SCENARIOS / "vehicles" / "small.toml")
    s = (10.0 / 14.3) ** (1 / 3)
    assert small.mass == pytest.approx(big.mass * s**3, rel=1e-12)
    assert np.allclose(small.inertia, big.inertia * s**5, rtol=1e-5)
    k_added = np.array([3, 3, 3, 5, 5, 5])
    assert np.allclose(np.diag(small.added_mass), np.diag(big.added_mass) * s**k_added, rtol=1e-5)
    assert np.allclose(small.linear_damping, big.linear_damping * s ** np.array([2, 2, 2, 4, 4, 4]),
                       rtol=1e-5)
    assert np.allclose(small.quadratic_damping,
                       big.quadratic_damping * s ** np.array([2, 2, 2, 5, 5, 5]), rtol=1e-5)
    assert np.allclose(small.r_b, big.r_b * s, rtol=1e-5)
    assert small.weight == small.buoyancy == pytest.approx(10.0 * 9.80665)
    t_big, t_small = big.thruster("T1"), small.thruster("T1")
    assert np.allclose(t_small.direction, [1, 0, 0]) and np.allclose(t_big.direction, [1, 0, 0])
    assert (t_small.curve.K_L, t_small.curve.K_Q) == (t_big.curve.K_L, t_big.curve.K_Q) == (
        3.123e-2, 2.52e-4)  # Table IV


@pytest.mark.parametrize("name", ["hydrodynamic_identical", "hydrodynamic_small"])
def test_hydrodynamic_geometry(name):
    """Scenarios 2 and 3: B's centre 0.596 m from A's along +y_A, zero relative attitude,
    A level at rest; both thrusters step 1500 -> 1600 us."""
    from model.system import System

    sc = model.load_scenario(SCENARIOS / f"{name}.toml")
    system = System(sc)
    s = system.split(system.initial_state())
    assert np.allclose(s.p[1] - s.p[0], [0.0, 0.596, 0.0], atol=1e-12)
    assert np.allclose(s.R[0], np.eye(3), atol=1e-15) and np.allclose(s.R[1], np.eye(3),
                                                                        atol=1e-15)
    assert np.abs(s.nu).max() == 0.0
    for key in ("A.T1", "B.T1"):
        sig = sc.inputs[key]
        assert sig.kind == "pwm" and sig(1.0) == 1500.0 and sig(2.5) == 1600.0


def _write(tmp_path: Path, scenario: str, module: str = MODULE) -> Path:
    (tmp_path / "vehicles").mkdir(exist_ok=True)
    (tmp_path / "vehicles" / "standard.toml").write_text(module)
    path = tmp_path / "scenario.toml"
    path.write_text(scenario)
    return path


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_simulate_cli_writes_the_pose_table(tmp_path, suffix):
    path = _write(tmp_path, SCENARIO)
    out = tmp_path / f"sim{suffix}"
    assert main(["simulate", str(path), "--out", str(out), "--duration", "3", "--rate", "5"]) == 0
    table = read_table(out)
    expected = ["t"] + [f"{m}.{c}" for m in "AB" for c in (*POSE, *VELOCITY)] + [
        f"rod.{c}" for c in LOADS]
    assert list(table.columns) == expected
    assert np.allclose(table["t"], np.arange(16) / 5.0)
    assert table.attrs["provenance"]["stage"] == "simulate"
    api = model.simulate(model.load_scenario(path), duration=3, rate=5)
    pd.testing.assert_frame_equal(table, api, check_exact=False, check_dtype=False, rtol=1e-8,
                                  atol=1e-8)


BAD = {
    "unknown key": (SCENARIO.replace("rate = 50.0", "rate = 50.0\nspeed = 2"), MODULE,
                    "unknown key"),
    "unknown module key": (SCENARIO, MODULE.replace("mass = 14.3", "mass = 14.3\nmas = 1"),
                           "unknown key"),
    "missing parameter": (SCENARIO, MODULE.replace("mass = 14.3\n", ""), "missing key"),
    "missing damping term": (SCENARIO, MODULE.replace("N_r = 0.0764\n", ""), "N_r"),
    "inertia not positive definite": (
        SCENARIO, MODULE.replace("inertia = [0.13, 0.16, 0.16]", "inertia = [0.13, -0.16, 0.16]"),
        "inertia must be positive definite"),
    "M not positive definite": (
        SCENARIO, MODULE.replace(
            "added_mass = [6.49, 8.1, 7.41, 0.0074, 0.0317, 0.0453]",
            "added_mass = [[6.49, 0, 0, 0, 0, 0], [0, 8.1, 0, 0, 0, 40.0], [0, 0, 7.41, 0, 0, 0],"
            " [0, 0, 0, 0.0074, 0, 0], [0, 0, 0, 0, 0.0317, 0], [0, 40.0, 0, 0, 0, 0.0453]]"),
        "M = M_RB \\+ M_A must be positive definite"),
    "joint names a missing module": (SCENARIO.replace('b = "B"', 'b = "C"'), MODULE,
                                     "module 'C', which is not defined"),
    "zero quaternion": (SCENARIO.replace("rpy_deg = [0.0, 0.0, 0.0]",
                                         "quaternion = [0.0, 0.0, 0.0, 0.0]"), MODULE,
                        "zero quaternion"),
    "zero relative quaternion": (SCENARIO.replace("rpy_rel_deg = [0.0, 0.0, 0.0]",
                                                  "q_rel = [0, 0, 0, 0]"), MODULE,
                                 "zero quaternion"),
    "negative duration": (SCENARIO.replace("duration = 30.0", "duration = -1.0"), MODULE,
                          "duration must be > 0"),
    "input names no thruster": (SCENARIO.replace('[inputs."B.T1"]', '[inputs."B.T9"]'), MODULE,
                                "names no thruster"),
    "not TOML": ("duration = = 3", MODULE, "not valid TOML"),
    "mass not positive": (SCENARIO, MODULE.replace("mass = 14.3", "mass = 0.0"),
                          "mass must be > 0"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenario_one_line_exit_2(tmp_path, capsys, case):
    scenario, module, message = BAD[case]
    path = _write(tmp_path, scenario, module)
    out = tmp_path / "sim.csv"
    status = main(["simulate", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ") and str(tmp_path) in lines[0]
    assert pytest.importorskip("re").search(message, lines[0]), lines[0]
    assert not out.exists()


def test_negative_duration_on_the_command_line(tmp_path, capsys):
    path = _write(tmp_path, SCENARIO)
    status = main(["simulate", str(path), "--out", str(tmp_path / "x.csv"), "--duration", "-2"])
    assert status == 2
    assert "duration must be > 0" in capsys.readouterr().err


def test_inconsistent_initial_states_are_rejected(tmp_path):
    text = SCENARIO + "\n[initial.B]\nposition = [0.0, 0.0, 1.0]\nrpy_deg = [0.0, 0.0, 0.0]\n"
    path = _write(tmp_path, text)
    with pytest.raises(model.ModelError, match="initial states violate joint 'rod'"):
        model.simulate(model.load_scenario(path), duration=1.0)


def test_shared_params_with_inline_override(tmp_path):
    text = SCENARIO.replace('[modules.B]\nparams = "vehicles/standard.toml"',
                            '[modules.B]\nparams = "vehicles/standard.toml"\nmass = 10.0')
    sc = model.load_scenario(_write(tmp_path, text))
    assert sc.modules["A"].mass == 14.3 and sc.modules["B"].mass == 10.0


def test_thrust_fit_file_is_used(tmp_path):
    shutil.copy(SCENARIOS / "vehicles" / "standard.toml", tmp_path / "m.toml")
    fit = '{"K_L": 0.02, "K_Q": 0.0003, "neutral_pwm": 1490.0, "deadband": 10.0}'
    (tmp_path / "fit.json").write_text(fit)
    text = (tmp_path / "m.toml").read_text().replace(
        "K_L = 3.123e-2\nK_Q = 2.52e-4\nneutral = 1500.0\ndeadband = 0.0", 'fit = "fit.json"')
    (tmp_path / "m.toml").write_text(text)
    curve = model.load_module(tmp_path / "m.toml").thruster("T1").curve
    assert curve.thrust(1600.0) == pytest.approx(0.02 * 110 + 0.0003 * 110**2)
    assert curve.thrust(1495.0) == 0.0
