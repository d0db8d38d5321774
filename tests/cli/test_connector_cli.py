"""``reconflab connector derive``: prints a connector's body with its rules, writes it as a
loadable module file, and bad input is one line with exit 2 and nothing written."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import model
from pipeline.cli import main

DATA = Path(__file__).resolve().parents[1] / "data" / "connectors"
ROD = DATA / "rod_pair.toml"


def test_prints_each_value_with_its_rule(capsys):
    assert main(["connector", "derive", str(ROD), "rod"]) == 0
    out = capsys.readouterr().out
    # the flooded steel tube of rod_pair.toml: D 20 mm, bore 16 mm, 0.596 m
    material = 7850.0 * math.pi * (0.01**2 - 0.008**2) * 0.596
    mass_row = next(line for line in out.splitlines() if line.strip().startswith("mass ="))
    water = 1000.0 * math.pi * 0.008**2 * 0.596
    assert float(mass_row.split("=")[1].split()[0]) == pytest.approx(material + water, rel=1e-5)
    assert "density x material volume" in mass_row
    for name in ("weight", "buoyancy", "inertia", "added_mass", "quadratic_damping",
                 "entrained water"):
        assert any(line.strip().startswith(name) for line in out.splitlines()), name


def test_writes_a_loadable_module_file(tmp_path):
    out = tmp_path / "rod.toml"
    assert main(["connector", "derive", str(ROD), "rod", "--out", str(out)]) == 0
    got = model.load_module(out)
    body = model.load_scenario(ROD).connectors["rod"]
    assert got.thrusters == ()
    for key in ("mass", "weight", "buoyancy"):
        assert getattr(got, key) == getattr(body.module, key)
    for key in ("inertia", "added_mass", "linear_damping", "quadratic_damping", "r_b"):
        np.testing.assert_array_equal(getattr(got, key), getattr(body.module, key))
    assert (tmp_path / "rod.toml.provenance.json").exists()
    assert out.read_text().startswith("# connector rod of")


@pytest.mark.parametrize("argv_tail", [["nope"], ["rod", "--out", "rod.json"]])
def test_bad_input_is_one_line(tmp_path, capsys, monkeypatch, argv_tail):
    monkeypatch.chdir(tmp_path)
    assert main(["connector", "derive", str(ROD), *argv_tail]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ")
    assert list(tmp_path.iterdir()) == []


def test_a_bad_connector_table_names_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    text = ROD.read_text().replace("inner_diameter = 0.016", "inner_diameter = 0.025")
    vehicle = Path(model.__file__).parent / "scenarios" / "vehicles" / "hydrostatic.toml"
    bad.write_text(text.replace("../../../model/scenarios/vehicles/hydrostatic.toml",
                                str(vehicle)))
    out = tmp_path / "out.toml"
    assert main(["connector", "derive", str(bad), "rod", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(bad) in err[0] and "connectors.rod.inner_diameter" in err[0]
    assert not out.exists()
