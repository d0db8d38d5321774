"""The files a scenario references (model.scenario_files): the ones the loader reads, named
by their keys, as the make rules, the report and the simulation's provenance use them."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from model_builders import SCENARIOS

import model
from model.errors import ScenarioError
from model.scenario_files import scenario_files

MODULE = (SCENARIOS / "vehicles" / "standard.toml").read_text()


def _fit(path: Path, k_l: float) -> None:
    """A thrust-fit document the loader accepts, told apart by its K_L."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"K_L": k_l, "K_Q": 0.0}))


THRUSTER = 'name = "T1"\nposition = [0.0, 0.0, 0.0]\ndirection = [1.0, 0.0, 0.0]\n'
BODY = MODULE.split("[[thrusters]]")[0]
JOINT = ('[[joints]]\na = "{a}"\nb = "{b}"\nr_a = [0.2, 0.0, 0.0]\nr_b = [-0.2, 0.0, 0.0]\n'
         'rpy_rel_deg = [0.0, 0.0, 0.0]\n')


def test_a_shipped_scenario_names_its_module_files():
    files = scenario_files(SCENARIOS / "hydrodynamic_small.toml")
    assert files.modules == ("A", "B")
    params = [r for r in files.references if r.is_params]
    assert [(r.module, r.key, r.path.name) for r in params] == [
        ("A", "modules.A.params", "standard.toml"), ("B", "modules.B.params", "small.toml")]
    assert all(r.path.is_absolute() and r.path.is_file() for r in params)
    assert files.module_files() == {"A": params[0].path, "B": params[1].path}
    assert files.tomls[0] == (SCENARIOS / "hydrodynamic_small.toml").resolve()
    # what the loader reads: the same two files, in that order
    loaded = model.load_scenario(SCENARIOS / "hydrodynamic_small.toml")
    assert [m.name for m in loaded.modules.values()] == [p.path.stem for p in params]


def test_fits_are_relative_to_the_file_holding_the_thruster(tmp_path):
    """A module file's fit is relative to the module file; a scenario's inline thrusters
    replace the module file's and are read relative to the module file too (the loader's
    rule), while an inline module's are relative to the scenario."""
    (tmp_path / "v").mkdir()
    (tmp_path / "v/m.toml").write_text(
        BODY + f'[[thrusters]]\n{THRUSTER}fit = "fits/own.json"\n')
    _fit(tmp_path / "v/fits/own.json", 11.0)
    _fit(tmp_path / "v/fits/inline.json", 22.0)
    _fit(tmp_path / "fits/scenario.json", 33.0)
    inline = BODY.replace("[linear_damping]", "[modules.C.linear_damping]").replace(
        "[quadratic_damping]", "[modules.C.quadratic_damping]")
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        'duration = 1.0\nrate = 10.0\n'
        '[modules.A]\nparams = "v/m.toml"\n'
        '[modules.B]\nparams = "v/m.toml"\n'
        f'[[modules.B.thrusters]]\n{THRUSTER}fit = "fits/inline.json"\n'
        f'[modules.C]\n{inline}\n'
        f'[[modules.C.thrusters]]\n{THRUSTER}fit = "fits/scenario.json"\n'
        + JOINT.format(a="A", b="B") + JOINT.format(a="B", b="C")
        + '[initial.A]\nposition = [0.0, 0.0, 0.0]\nrpy_deg = [0.0, 0.0, 0.0]\n')
    files = scenario_files(scenario)
    fits = {r.module: r for r in files.references if not r.is_params}
    assert fits["A"].path == (tmp_path / "v/fits/own.json").resolve()
    assert (fits["A"].key, fits["A"].source) == ("thrusters[0].fit",
                                                 (tmp_path / "v/m.toml").resolve())
    assert fits["B"].path == (tmp_path / "v/fits/inline.json").resolve()
    assert (fits["B"].key, fits["B"].source) == ("modules.B.thrusters[0].fit",
                                                 scenario.resolve())
    assert fits["C"].path == (tmp_path / "fits/scenario.json").resolve()
    assert files.module_files()["C"] == scenario  # defined inline
    assert files.parameter_files() == [tmp_path / "v/m.toml"]  # once, as spelled
    # the loader reads exactly these documents (each told apart by its K_L)
    loaded = model.load_scenario(scenario)
    k_l = {m: p.thrusters[0].curve.K_L for m, p in loaded.modules.items()}
    assert k_l == {"A": 11.0, "B": 22.0, "C": 33.0}


def test_an_unreadable_scenario_or_module_names_nothing(tmp_path):
    missing = scenario_files(tmp_path / "nothing.toml")
    assert missing.references == () and missing.tomls == ((tmp_path / "nothing.toml"),)
    (tmp_path / "bad.toml").write_text("[modules.A\n")
    assert scenario_files(tmp_path / "bad.toml").references == ()
    shutil.copy(SCENARIOS / "hydrostatic.toml", tmp_path / "s.toml")
    files = scenario_files(tmp_path / "s.toml")  # its module files are not beside it
    assert [r.key for r in files.references] == ["modules.A.params", "modules.B.params"]
    assert not any(p.exists() for p in files.tomls[1:])  # listed, for the rules to watch
    with pytest.raises(ScenarioError, match=r"modules\.A\.params"):
        model.load_scenario(tmp_path / "s.toml")  # the loader is the one that says so
