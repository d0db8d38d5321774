"""``reconflab params derive``: the derived vehicle file loads, names its rules, and bad
input is one line with exit 2 and nothing written."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import model
from model.derive import DragInputs, RotationInputs, derive_damping, sphere_area
from pipeline.cli import build_parser, main

VEHICLES = Path(model.__file__).parent / "scenarios" / "vehicles"
STANDARD = VEHICLES / "standard.toml"


def test_derive_writes_a_loadable_vehicle(tmp_path):
    out = tmp_path / "derived.toml"
    assert main(["params", "derive", str(STANDARD), "--cd-x", "0.2", "--area", "0.07",
                 "--xi-roll", "0.04", "--nrr", "0.2", "--out", str(out)]) == 0
    got = model.load_module(out)
    nominal = model.load_module(STANDARD)
    expected = derive_damping(nominal, DragInputs(cd=(0.2, 0.47, 0.47), area_m2=(0.07,) * 3),
                              RotationInputs(xi=(0.04, 0.05), quadratic=(0.0082, 0.05, 0.2)))
    np.testing.assert_allclose(got.linear_damping, expected.linear, rtol=1e-12)
    np.testing.assert_allclose(got.quadratic_damping, expected.quadratic, rtol=1e-12)
    assert got.quadratic_damping[0] == pytest.approx(0.5 * 1000 * 0.2 * 0.07)
    # everything but the damping is the input's
    assert got.name == nominal.name and got.mass == nominal.mass
    np.testing.assert_array_equal(got.added_mass, nominal.added_mass)
    assert got.thrusters[0].curve == nominal.thrusters[0].curve
    header = [line for line in out.read_text().splitlines() if line.startswith("#")]
    for c in expected.coefficients:
        assert any(line.lstrip("# ").startswith(c.name) and c.rule in line for line in header)
    assert (tmp_path / "derived.toml.provenance.json").exists()


def test_default_area_is_the_displaced_sphere(tmp_path, capsys):
    assert main(["params", "derive", str(VEHICLES / "hydrostatic.toml"), "--print"]) == 0
    text = capsys.readouterr().out
    area = sphere_area(model.load_module(VEHICLES / "hydrostatic.toml"))
    x_uu = 0.5 * 1000 * 0.47 * area
    row = next(line for line in text.splitlines() if line.startswith("X_uu"))
    assert math.isclose(float(row.split("=")[1].split()[0]), x_uu, rel_tol=1e-5)
    assert "eq. 28" in row
    for name in ("X_u", "K_p", "N_r", "N_rr"):
        assert any(line.startswith(name + " ") for line in text.splitlines())


def test_thruster_fit_path_follows_the_output(tmp_path):
    src = tmp_path / "a"
    src.mkdir()
    (src / "fit.json").write_text(json.dumps({"K_L": 0.03, "K_Q": 2.5e-4}))
    text = STANDARD.read_text().replace("K_L = 3.123e-2\nK_Q = 2.52e-4\n", 'fit = "fit.json"\n')
    (src / "v.toml").write_text(text)
    out = tmp_path / "b" / "derived.toml"
    assert main(["params", "derive", str(src / "v.toml"), "--out", str(out)]) == 0
    assert model.load_module(out).thrusters[0].curve.K_L == 0.03


@pytest.mark.parametrize(("args", "message"), [
    (["--cd-x", "-1"], "cd must be finite and > 0"),
    (["--rho", "0"], "--rho must be > 0"),
    (["--xi-pitch", "1.5"], "xi (damping ratio) must be < 1"),
    (["--stiffness-roll", "0"], "restoring stiffness"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, capsys, args, message):
    out = tmp_path / "derived.toml"
    assert main(["params", "derive", str(STANDARD), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"error: {STANDARD}: ") and message in err
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_bad_files(tmp_path, capsys):
    assert main(["params", "derive", str(tmp_path / "nope.toml"), "--print"]) == 2
    assert "nope.toml: file not found" in capsys.readouterr().err
    flat = tmp_path / "flat.toml"
    flat.write_text(STANDARD.read_text().replace("r_b = [0.0, 0.0, -0.0114]", "r_b = [0, 0, 0]"))
    assert main(["params", "derive", str(flat), "--out", str(tmp_path / "o.toml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {flat}: ") and "restoring stiffness" in err
    assert main(["params", "derive", str(STANDARD), "--out", str(tmp_path / "o.csv")]) == 2
    assert "must end in .toml" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flat.toml"]


def test_help_documents_units():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    params = sub.choices["params"]
    derive = next(a for a in params._actions if a.dest == "params_command").choices["derive"]
    text = derive.format_help()
    for unit in ("kg/m^3", "m^2", "N m/rad", "N s/m", "N m s/rad", "N s^2/m^2",
                 "N m s^2/rad^2", "eq. 28", "eq. 29", "eq. 30", "eq. 32"):
        assert unit in text
